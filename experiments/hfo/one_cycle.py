"""One cycle of the real server against this simulator's physics and defense, from recorded HFO runs.

    python experiments/hfo/one_cycle.py tests/fixtures/hfo/2v2_fullstate.npz tests/fixtures/hfo/4v5_fullstate.npz
    python experiments/hfo/one_cycle.py --commands REC.npz   # a recording of --actions simulator

Reads recordings of ``experiments/hfo/transfer.py --record N --record-out REC.npz --fullstate yes``
(agent 0's HFO features and commands, cycle by cycle). For each pair of consecutive cycles of one
trial, it decodes the first, advances it one cycle with this simulator (noise off), and compares
with HFO's next cycle:

- the defenders: this simulator's defense commands against agent2d's real moves (median error
  per defender and cycle, beside coasting with no command and the distance they moved);
- ``--commands``: the recording's attacker sent this simulator's own DASH / TURN / KICK
  (``--actions simulator``); its next position, velocity and body, and the ball, as this
  simulator predicts them, per command kind.
"""

from __future__ import annotations

import argparse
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


def pairs(rec, sc, params):
    """(decoded cycle t, decoded cycle t + 1, t) within one trial (a jump of > 3 m is a new one)."""
    worlds = [bridge.decode(f, sc, params) for f in rec["features"]]
    for t, (w0, w1) in enumerate(zip(worlds[:-1], worlds[1:])):
        if np.linalg.norm(w1.self_pos - w0.self_pos) <= 3.0:
            yield w0, w1, t


def defenders(rec) -> str:
    env = make_env(str(rec["scenario"]), deterministic_mode=True)
    sc, params = env.scenario, env.default_params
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
    return (f"{sc.name}: {len(err)} defender-cycles; this simulator's defense misses agent2d's next position by "
            f"{np.median(err):.3f} m (median; mean {np.mean(err):.3f}), coasting by {np.median(coast):.3f} m; "
            f"they moved {np.median(dist):.3f} m")  # fmt: skip


def commands(rec) -> str:
    env = make_env(str(rec["scenario"]), deterministic_mode=True)
    sc, params = env.scenario, env.default_params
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
    args = p.parse_args(argv)
    for path in args.recordings + args.commands:
        rec = np.load(path)
        if not bool(rec["fullstate"]):
            p.error(f"{path} was recorded without --fullstate: its features are the agent's estimates")
    for path in args.recordings:
        print(defenders(np.load(path)))
    for path in args.commands:
        print(commands(np.load(path)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
