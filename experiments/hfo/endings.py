"""How trials end, in the real HFO server and in this simulator, classified the same way.

    python experiments/hfo/endings.py --hfo-log LOG_DIR --scenario 2v2        # HFO's .rcg / .rcl
    python experiments/hfo/endings.py --policy pretrained:2v2 --episodes 1000  # this simulator
    python experiments/hfo/endings.py --policy RUN_DIR --episodes 1000 --set env_overrides.mark_radius=0

``LOG_DIR`` holds one HFO run's game log (``.rcg``) and command log (``.rcl``), as
``transfer.py --log-dir`` or ``yardstick.py --log-dir`` keep them; the simulator's episodes are
played by ``--policy`` (any ``dcdac eval --policy``) with ``--set`` simulator parameters.
Each trial's end is one of GOAL, TIME, OUT (of bounds, by the line the ball crossed: beside the
goal, a touch line or the halfway line) or CAPTURED by the goalie or by a field defender
(whoever is nearer the ball at the end); OUT and CAPTURED split by how the ball got there: ``kick``
(it moved faster than 1.2 m/cycle in the last 5 cycles: a shot or pass stopped), ``dribble``
(an attacker within 2 m of it 5 cycles before the end), else ``loose``. Beside the mix: every
shot (the last attacker kick of a trial heading inside the posts + 1 m), by distance from the
goal, with the share that scored and that the goalie captured, and the speeds of every attacker
kick (the dribble's among them). Prints a table and writes ``--json``.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections import Counter
from pathlib import Path

import numpy as np

GOAL_X = 52.5
HALF_WIDTH = 34.0
SHOT_BINS = (0.0, 10.0, 15.0, 20.0, 25.0, 40.0)
SPEED_BINS = (0.0, 0.3, 0.5, 0.7, 0.9, 1.1, 1.3, 1.6, 2.0, 2.5, 3.1)
OUTCOME = {"GOAL": "GOAL", "CAPTURED_BY_DEFENSE": "CAPTURED", "OUT_OF_BOUNDS": "OUT", "OUT_OF_TIME": "TIME"}


def out_line(ball_pos) -> str:
    """The line a ball at ``ball_pos`` [2] (out of HFO's half field) crossed: ``goal-line``
    (x > 52.5, beside the goal), ``touch`` (|y| > 34) or ``halfway`` (x < 0)."""
    x, y = float(ball_pos[0]), float(ball_pos[1])
    over = {"goal-line": x - GOAL_X, "touch": abs(y) - HALF_WIDTH, "halfway": -x}
    return max(over, key=over.__getitem__)


def classify(ball, ball_vel, offense, defense, outcome: str) -> str:
    """A trial's end: ``ball`` / ``ball_vel`` [T, 2], ``offense`` [T, A, 2], ``defense`` [T, D, 2]
    (goalie first), ``outcome`` GOAL / CAPTURED / OUT / TIME. CAPTURED splits by who took the
    ball and OUT by the line it crossed (:func:`out_line`), each then by how the ball got
    there (``kick``, ``dribble`` or ``loose``)."""
    if outcome not in ("CAPTURED", "OUT"):
        return outcome
    k = max(0, len(ball) - 6)
    speed = np.linalg.norm(ball_vel[k : len(ball) - 1], axis=-1).max() if len(ball) > 1 else 0.0
    near = np.nanmin(np.linalg.norm(offense[k] - ball[k], axis=-1))
    how = "kick" if speed > 1.2 else ("dribble" if near < 2.0 else "loose")
    if outcome == "OUT":
        return f"OUT-{out_line(ball[-1])}-{how}"
    d_goalie = np.linalg.norm(defense[-1, 0] - ball[-1])
    d_field = np.linalg.norm(defense[-1, 1:] - ball[-1], axis=-1).min() if defense.shape[1] > 1 else np.inf
    who = "goalie" if d_goalie < d_field else "field"
    return f"CAPTURED-{who}-{how}"


def attacker_kicks(ball, ball_vel, offense):
    """``[(t, speed after)]`` of every cycle whose ball velocity changed by more than free motion
    allows (0.15 m/cycle) with an attacker within 1.1 m of the ball the cycle before."""
    out = []
    for t in range(1, len(ball)):
        sp, sp0 = np.linalg.norm(ball_vel[t]), np.linalg.norm(ball_vel[t - 1])
        if abs(sp - 0.94 * sp0) > 0.15 and np.nanmin(np.linalg.norm(offense[t - 1] - ball[t - 1], axis=-1)) < 1.1:
            out.append((t, float(sp)))
    return out


def last_shot(ball, ball_vel, offense):
    """Distance from the goal centre of the trial's last attacker kick if it heads inside the
    posts + 1 m (a shot), else None."""
    kicks = [(t, s) for t, s in attacker_kicks(ball, ball_vel, offense) if s > 0.9]
    if not kicks:
        return None
    t = kicks[-1][0]
    p, v = ball[t], ball_vel[t]
    if v[0] <= 0.3 or abs(p[1] + v[1] / v[0] * (GOAL_X - p[0])) > 8.0:
        return None
    q = ball[t - 1]
    return float(np.hypot(GOAL_X - q[0], q[1]))


def summarise(trials) -> dict:
    """``trials``: ``[(ball, ball_vel, offense, defense, outcome)]`` -> the mix, shots and kicks."""
    labels = [classify(*tr) for tr in trials]
    n = len(labels)
    mix = {k: v / n for k, v in sorted(Counter(labels).items())}
    shots = []
    for tr, lab in zip(trials, labels):
        d = last_shot(tr[0], tr[1], tr[2])
        if d is not None:
            shots.append((d, lab == "GOAL", lab.startswith("CAPTURED-goalie")))
    by_dist = []
    for lo, hi in zip(SHOT_BINS[:-1], SHOT_BINS[1:]):
        rows = [(g, c) for d, g, c in shots if lo <= d < hi]
        if rows:
            by_dist.append({"from_m": lo, "to_m": hi, "shots": len(rows), "goal": float(np.mean([g for g, _ in rows])),
                            "goalie": float(np.mean([c for _, c in rows]))})  # fmt: skip
    speeds = [s for tr in trials for _, s in attacker_kicks(tr[0], tr[1], tr[2])]
    hist = np.histogram(speeds, bins=SPEED_BINS)[0] / max(len(speeds), 1)
    return {
        "trials": n,
        "mean_length": float(np.mean([len(tr[0]) for tr in trials])) if trials else 0.0,
        "endings": mix,
        "shots": by_dist,
        "shot_median_m": float(np.median([d for d, _, _ in shots])) if shots else None,
        "kick_speed_bins": list(SPEED_BINS),
        "kick_speed_shares": [float(h) for h in hist],
    }


BALL_RE = re.compile(r"\(\(b\) (\S+) (\S+) (\S+) (\S+)\)")
PLAYER_RE = re.compile(r"\(\((l|r) (\d+)\) \S+ (\S+) (\S+) (\S+)")


def read_shows(rcg: Path) -> dict:
    """The server's true world in an ``.rcg``: ``{cycle: (ball [x, y, vx, vy], {(side, unum): (x, y)})}``
    (players on the field only)."""
    shows = {}
    for line in rcg.open():
        if line.startswith("(show "):
            t = int(line.split()[1])
            b = [float(v) for v in BALL_RE.search(line).groups()]  # type: ignore[union-attr]
            players = {(s, int(u)): (float(x), float(y)) for s, u, st, x, y in PLAYER_RE.findall(line) if int(st, 16)}
            shows[t] = (b, players)
    return shows


def hfo_trials(log_dir: Path, num_offense: int, num_defense: int):
    """The trials of one HFO run's logs: positions from the ``.rcg`` shows, trial starts and
    outcomes from the referee lines of the ``.rcl``."""
    rcg, rcl = sorted(log_dir.glob("*.rcg")), sorted(log_dir.glob("*.rcl"))
    if not rcg or not rcl:
        raise SystemExit(f"{log_dir}: no .rcg / .rcl (keep them with transfer.py --log-dir)")
    shows = read_shows(rcg[0])
    starts, ends = [], []
    for line in rcl[0].open():
        m = re.match(r"(\d+),\d+\t\(referee (\w+)", line)
        if m and m.group(2) == "play_on":
            starts.append(int(m.group(1)))
        elif m and m.group(2) in OUTCOME:
            ends.append((int(m.group(1)), OUTCOME[m.group(2)]))
    trials = []
    for start, (end, outcome) in zip(starts, ends):
        ts = [t for t in range(start + 1, end + 1) if t in shows]
        if len(ts) < 2:
            continue
        keys = sorted(shows[ts[0]][1])
        off = [k for k in keys if k[0] == "l"]
        dfn = sorted((k for k in keys if k[0] == "r"), key=lambda k: k[1])  # the goalie (1) first
        if len(off) != num_offense or len(dfn) != num_defense:
            continue
        nan = (np.nan, np.nan)
        trials.append((
            np.array([shows[t][0][:2] for t in ts]), np.array([shows[t][0][2:] for t in ts]),
            np.array([[shows[t][1].get(k, nan) for k in off] for t in ts]),
            np.array([[shows[t][1].get(k, nan) for k in dfn] for t in ts]), outcome,
        ))  # fmt: skip
    return trials


def simulator_trials(spec: str, scenario: str | None, episodes: int, overrides: dict, seed: int):
    """``episodes`` episodes of ``spec`` in this simulator, all lanes at once (frames after each cycle)."""
    import jax

    from dcdac_jax import evaluate as ev
    from dcdac_jax.soccer import make_env
    from dcdac_jax.soccer.episode import MAX_RENDER_STEPS, episodes_program
    from dcdac_jax.soccer.referee import OUTCOME_NAMES

    env = make_env(scenario or ev.policy_spec_scenario(spec) or "2v2", **overrides)
    policy, _ = ev.policy_from_spec(env, spec)
    keys = jax.random.split(jax.random.key(seed), episodes)
    program = episodes_program(env, policy)
    length, frames, _, _, outcome = jax.device_get(program(keys, env.default_params, MAX_RENDER_STEPS))
    a = env.scenario.num_offense
    trials = []
    for i in range(episodes):
        t = int(length[i])
        players = frames["players"][i, 1 : t + 1]
        name = OUTCOME_NAMES[int(outcome[i])]
        trials.append((frames["ball"][i, 1 : t + 1], frames["ball_vel"][i, 1 : t + 1], players[:, :a], players[:, a:],
                       OUTCOME.get(name, "TIME")))  # fmt: skip
    return env.name, trials


def table(name: str, s: dict) -> str:
    lines = [f"{name}: {s['trials']} trials, mean length {s['mean_length']:.1f} cycles",
             "  endings: " + ", ".join(f"{k} {v:.3f}" for k, v in s["endings"].items()),
             f"  shots (median {s['shot_median_m'] or 0.0:.1f} m from the goal):"]  # fmt: skip
    lines += [f"    {r['from_m']:.0f}-{r['to_m']:.0f} m: {r['shots']} shots, goal {r['goal']:.2f}, "
              f"goalie {r['goalie']:.2f}" for r in s["shots"]]  # fmt: skip
    bins = s["kick_speed_bins"]
    lines.append("  attacker kick speeds (m/cycle): " + ", ".join(
        f"{lo:g}-{hi:g} {v:.2f}" for lo, hi, v in zip(bins[:-1], bins[1:], s["kick_speed_shares"])))  # fmt: skip
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--hfo-log", type=Path, help="an HFO run's log folder (.rcg and .rcl)")
    p.add_argument("--policy", help="a dcdac eval --policy to play in this simulator")
    p.add_argument("--scenario", help="<offense>v<defense> (default: the policy's)")
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--set", action="append", default=[], metavar="env_overrides.FIELD=VALUE")
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    if bool(args.hfo_log) == bool(args.policy):
        p.error("give one of --hfo-log (HFO's logs) or --policy (this simulator)")
    if args.hfo_log:
        if not args.scenario:
            p.error("--hfo-log needs --scenario")
        a, d = (int(x) for x in args.scenario.lower().split("v"))
        name, trials = f"HFO LOG_DIR/{Path(args.hfo_log).name}", hfo_trials(args.hfo_log, a, d)
    else:
        from dcdac_jax.learn.overrides import env_overrides

        try:
            overrides = env_overrides(args.set, "endings.py")
        except ValueError as e:
            p.error(str(e))
        name, trials = simulator_trials(args.policy, args.scenario, args.episodes, overrides, args.seed)
        name = f"simulator {name} {args.policy} {overrides or ''}"
    if not trials:
        p.error("no complete trials found")
    s = summarise(trials)
    print(table(name, s))
    if args.json:
        args.json.write_text(json.dumps({"source": name, **s}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
