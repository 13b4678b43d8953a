"""One cycle of the real server against this simulator's physics and defense, from recorded HFO runs.

    python experiments/hfo/one_cycle.py tests/fixtures/hfo/2v2_fullstate.npz tests/fixtures/hfo/4v5_fullstate.npz
    python experiments/hfo/one_cycle.py --commands REC.npz   # a recording of --actions simulator
    python experiments/hfo/one_cycle.py REC.npz --horizon 1 2 5 10 20   # the defense over several cycles

Reads recordings of ``experiments/hfo/transfer.py --record N --record-out REC.npz --fullstate yes``
(agent 0's HFO features and commands, cycle by cycle). For each pair of consecutive cycles of one
trial, it decodes the first, advances it one cycle with this simulator (noise off), and compares
with HFO's next cycle:

- the defenders: this simulator's defense commands against agent2d's real moves (median error
  per defender and cycle, beside coasting with no command and the distance they moved);
- ``--horizon K ...``: the defense over ``K`` cycles. From every cycle ``t`` of a trial, this
  simulator's defenders play ``K`` cycles on their own (their positions, velocities and bodies
  carried over), while the attackers and the ball are set to HFO's recorded ones every cycle;
  the median distance from each agent2d defender's real position at ``t + K``, beside defenders
  left where they stood at ``t`` (the distance agent2d's defenders moved);
- ``--commands``: the recording's attacker sent this simulator's own DASH / TURN / KICK
  (``--actions simulator``); its next position, velocity and body, and the ball, as this
  simulator predicts them, per command kind.
"""

from __future__ import annotations

import argparse
import json
import math

import jax
import jax.numpy as jnp
import numpy as np

from dcdac_jax.adapters import hfo as bridge
from dcdac_jax.soccer import make_env, skills
from dcdac_jax.soccer.defense import defense_commands
from dcdac_jax.soccer.params import DEFENSE_UNUMS
from dcdac_jax.soccer.physics import DASH, KICK, TURN, Command, concat_commands, simulate

HFO_KINDS = {bridge.HFO_ACTIONS["DASH"]: DASH, bridge.HFO_ACTIONS["TURN"]: TURN, bridge.HFO_ACTIONS["KICK"]: KICK}


def simulator(rec, overrides=None):
    """``(scenario, params)`` of this simulator for a recording, noise off, with ``EnvParams``
    ``overrides`` (``--env``: a candidate change, measured before it is made)."""
    env = make_env(str(rec["scenario"]), deterministic_mode=True, **(overrides or {}))
    return env.scenario, env.default_params


def trials(rec, sc, params):
    """The recording's trials: lists of ``(t, decoded cycle t)`` in order (a jump of > 3 m starts a new one)."""
    worlds = [bridge.decode(f, sc, params) for f in rec["features"]]
    out = [[(0, worlds[0])]]
    for t in range(1, len(worlds)):
        if np.linalg.norm(worlds[t].self_pos - worlds[t - 1].self_pos) > 3.0:
            out.append([])
        out[-1].append((t, worlds[t]))
    return out


def pairs(rec, sc, params):
    """(decoded cycle t, decoded cycle t + 1, t) within one trial (:func:`trials`)."""
    for trial in trials(rec, sc, params):
        for (t, w0), (_, w1) in zip(trial[:-1], trial[1:]):
            yield w0, w1, t


def defender_errors(rec, overrides=None):
    """``(error, coasting error, distance moved)`` per defender-cycle [n] each: this simulator's
    defense one cycle on from each decoded cycle against agent2d's real next position."""
    sc, params = simulator(rec, overrides)
    a, unum = sc.num_offense, int(rec["unum"])

    def advance(state):
        icpt_pts, icpt_cyc = skills.intercept_all(state, params)
        defense = concat_commands(Command.noop(a), defense_commands(state, icpt_pts, icpt_cyc, params, sc))
        key = jax.random.key(0)
        moved = simulate(state, defense, key, params).player_pos[a:]
        coasted = simulate(state, Command.noop(sc.num_players), key, params).player_pos[a:]
        return moved, coasted

    advance = jax.jit(advance)
    table = list(DEFENSE_UNUMS[: sc.num_defense])
    err, coast, dist = [], [], []
    for w0, w1, _ in pairs(rec, sc, params):
        state, _ = bridge.lane_state(w0, unum, sc, params)
        moved, coasted = (np.asarray(x) for x in advance(state))
        start = np.asarray(state.player_pos)[a:]
        for row in np.flatnonzero(w1.opps["valid"]):
            u = int(w1.opps["unum"][row])
            if u not in table or start[table.index(u), 0] < 0:  # not listed at t
                continue
            i, real = table.index(u), w1.opps["pos"][row]
            err.append(np.linalg.norm(moved[i] - real))
            coast.append(np.linalg.norm(coasted[i] - real))
            dist.append(np.linalg.norm(start[i] - real))
    return np.array(err), np.array(coast), np.array(dist)


def defenders(rec, overrides=None) -> str:
    err, coast, dist = defender_errors(rec, overrides)
    return (f"{rec['scenario']}: {len(err)} defender-cycles; this simulator's defense misses agent2d's next "
            f"position by {np.median(err):.3f} m (median; mean {np.mean(err):.3f}), coasting by "
            f"{np.median(coast):.3f} m; they moved {np.median(dist):.3f} m")  # fmt: skip


def drift_errors(rec, horizons, overrides=None):
    """This simulator's defense played ``K`` cycles against HFO's replayed attackers and ball, for
    each ``K`` of ``horizons``: ``(error, standing still)``, dicts ``(role, K) -> [n]`` of the
    distances from agent2d's defenders at ``t + K`` (role ``"goalie"`` or ``"field"``)."""
    sc, params = simulator(rec, overrides)
    a, unum, K = sc.num_offense, int(rec["unum"]), max(horizons)
    table = list(DEFENSE_UNUMS[: sc.num_defense])

    @jax.jit
    def replayed(state, truth):
        """One cycle of this simulator's defense, then HFO's attackers and ball put back."""
        icpt_pts, icpt_cyc = skills.intercept_all(state, params)
        defense = concat_commands(Command.noop(a), defense_commands(state, icpt_pts, icpt_cyc, params, sc))
        nxt = simulate(state, defense, jax.random.key(0), params)
        keep = lambda ours, real: jnp.concatenate([real[:a], ours[a:]])  # noqa: E731
        return truth.replace(player_pos=keep(nxt.player_pos, truth.player_pos),
                             player_vel=keep(nxt.player_vel, truth.player_vel),
                             player_body=keep(nxt.player_body, truth.player_body),
                             stamina=keep(nxt.stamina, truth.stamina))  # fmt: skip

    roles = ("goalie", "field") if sc.has_goalie else ("field",)
    err = {(r, k): [] for r in roles for k in horizons}
    still = {(r, k): [] for r in roles for k in horizons}
    for trial in trials(rec, sc, params):
        worlds = [w for _, w in trial]
        states = [bridge.lane_state(w, unum, sc, params)[0] for w in worlds]
        for t in range(len(worlds) - 1):
            state = states[t]
            start = np.asarray(state.player_pos)[a:]
            for k in range(1, min(K, len(worlds) - 1 - t) + 1):
                state = replayed(state, states[t + k])
                if k not in horizons:
                    continue
                ours, real = np.asarray(state.player_pos)[a:], worlds[t + k].opps
                for row in np.flatnonzero(real["valid"]):
                    u = int(real["unum"][row])
                    if u not in table or start[table.index(u), 0] < 0:
                        continue
                    i = table.index(u)
                    role = "goalie" if sc.has_goalie and i == 0 else "field"
                    err[role, k].append(np.linalg.norm(ours[i] - real["pos"][row]))
                    still[role, k].append(np.linalg.norm(start[i] - real["pos"][row]))
    return {k: np.array(v) for k, v in err.items()}, {k: np.array(v) for k, v in still.items()}


def drift(rec, horizons, overrides=None) -> str:
    err, still = drift_errors(rec, horizons, overrides)
    lines = [f"{rec['scenario']}: the defense over several cycles, HFO's attackers and ball replayed "
             f"({len(rec['features'])} recorded cycles); medians:"]  # fmt: skip
    for r in dict.fromkeys(role for role, _ in err):
        for k in horizons:
            e, st = err[r, k], still[r, k]
            if len(e):
                med, q75, still_med = np.median(e), np.percentile(e, 75), np.median(st)
                lines.append(f"  {r:6s} {k:3d} cycles: {len(e):6d} starts, this simulator {med:.2f} m "
                             f"(75th pct {q75:.2f}), standing still {still_med:.2f} m")  # fmt: skip
    return "\n".join(lines)


def commands(rec, overrides=None) -> str:
    sc, params = simulator(rec, overrides)
    unum, p = int(rec["unum"]), sc.num_players
    advance = jax.jit(lambda state, cmd: simulate(state, cmd, jax.random.key(0), params))
    rows: dict[int, list] = {DASH: [], TURN: [], KICK: []}
    for w0, w1, t in pairs(rec, sc, params):
        kind = HFO_KINDS.get(int(rec["command"][t]))
        if kind is None:
            continue
        state, me = bridge.lane_state(w0, unum, sc, params)
        args = rec["params"][t]
        k, power, direction = np.zeros(p, np.int32), np.zeros(p, np.float32), np.zeros(p, np.float32)
        k[me] = kind
        if kind == TURN:  # HFO's angle back into this simulator's moment
            power[me] = math.radians(args[0]) * (1.0 + params.inertia_moment * float(np.hypot(*w0.self_vel)))
        else:
            power[me], direction[me] = args[0], math.radians(args[1])
        nxt = advance(state, Command(jnp.asarray(k), jnp.asarray(power), jnp.asarray(direction)))
        body = abs(math.remainder(float(nxt.player_body[me]) - w1.self_body, 2 * math.pi))
        rows[kind].append((np.linalg.norm(np.asarray(nxt.player_pos[me]) - w1.self_pos),
                           np.linalg.norm(np.asarray(nxt.player_vel[me]) - w1.self_vel), body,
                           np.linalg.norm(np.asarray(nxt.ball_pos) - w1.ball_pos),
                           np.linalg.norm(w1.self_pos - w0.self_pos)))  # fmt: skip
    out = []
    for kind, name in ((DASH, "DASH"), (TURN, "TURN"), (KICK, "KICK")):
        if rows[kind]:
            m = np.median(np.array(rows[kind]), axis=0)
            out.append(f"{name} x{len(rows[kind])}: position {m[0]:.3f} m, velocity {m[1]:.3f} m/cycle, body "
                       f"{m[2]:.3f} rad, ball {m[3]:.3f} m (medians; the attacker moved {m[4]:.3f} m)")  # fmt: skip
    return "\n".join(out)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="one cycle of HFO recordings against this simulator")
    p.add_argument("recordings", nargs="*", help="fullstate recordings: the defenders' check")
    p.add_argument("--commands", nargs="*", default=[], help="recordings of --actions simulator --fullstate yes")
    p.add_argument("--horizon", nargs="+", type=int, default=None, metavar="K",
                   help="the defenders over K cycles instead of one (HFO's attackers and ball replayed)")  # fmt: skip
    p.add_argument("--env", nargs="+", default=[], metavar="KEY=VALUE",
                   help="EnvParams overrides (JSON values) of this simulator, e.g. mark_radius=0")  # fmt: skip
    args = p.parse_args(argv)
    overrides = {}
    for pair in args.env:
        k, sep, v = pair.partition("=")
        if not sep:
            p.error(f"--env {pair}: expected KEY=VALUE")
        try:
            overrides[k] = json.loads(v)
        except json.JSONDecodeError:
            p.error(f"--env {pair}: the value is not JSON")
    if args.horizon and min(args.horizon) < 1:
        p.error("--horizon: cycles must be >= 1")
    for path in args.recordings + args.commands:
        rec = np.load(path)
        if not bool(rec["fullstate"]):
            p.error(f"{path} was recorded without --fullstate: its features are the agent's estimates")
    for path in args.recordings:
        rec = np.load(path)
        print(drift(rec, sorted(set(args.horizon)), overrides) if args.horizon else defenders(rec, overrides))
    for path in args.commands:
        print(commands(np.load(path), overrides))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
