"""How far an HFO attacker's own picture of the defenders is from where they are.

    python experiments/hfo/perception.py REC.npz --hfo-log LOG_DIR/2v2-noisy [--json OUT.json]

``REC.npz`` is an agent's recording (``transfer.py --record N --record-out REC.npz``: its HFO
features cycle by cycle) and ``LOG_DIR`` the same run's server logs (``transfer.py --log-dir``):
the ``.rcg`` holds every player's true position. Each recorded cycle is decoded (the bridge's
:func:`~dcdac_jax.adapters.hfo.decode`) and matched to the server cycle where the agent and the
ball were nearest the decoded ones (within ``--window`` cycles of the recording's index, at
most 1.5 m off in all); then every defender the features list is compared with the server's
position of that defender. Without ``--fullstate`` the features come from the agent's world model
(seen objects with rcssserver's noise, unseen ones remembered); with it they are exact. Prints
the median and 90th-percentile errors for the goalie and the field defenders, over all cycles
and over those with the ball within 20 m of the goal.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from endings import read_shows  # noqa: E402

MATCH_TOL = 1.5  # m: the agent's and the ball's decoded positions together, from the server's


def match_cycles(self_pos, ball_pos, true_self, true_ball, window: int = 200) -> np.ndarray:
    """Index [N] into the server's cycles for each recorded cycle, -1 where none matches.

    ``self_pos``, ``ball_pos`` [N, 2]: decoded per recorded cycle; ``true_self``, ``true_ball``
    [M, 2]: the server's per cycle. Recorded cycle ``i`` looks at server cycles ``i - window / 2``
    to ``i + window`` (the recording starts with the server's first cycles and runs beside them)
    and takes the one with the least sum of the two distances, if under ``MATCH_TOL``.
    """
    out = np.full(len(self_pos), -1, np.int64)
    for i in range(len(self_pos)):
        lo, hi = max(0, i - window // 2), min(len(true_self), i + window)
        if lo >= hi:
            continue
        cost = np.linalg.norm(true_self[lo:hi] - self_pos[i], axis=1) + np.linalg.norm(
            true_ball[lo:hi] - ball_pos[i], axis=1
        )
        k = int(np.argmin(cost))
        if cost[k] <= MATCH_TOL:
            out[i] = lo + k
    return out


def summarise(rows) -> dict:
    """``rows``: ``(is_goalie, distance from the agent, error, ball near goal)`` per sighting ->
    medians and 90th percentiles (metres) for the goalie and the field defenders."""
    a = np.asarray(rows, np.float64).reshape(-1, 4)
    out = {}
    for name, who in (("goalie", a[:, 0] == 1), ("field", a[:, 0] == 0)):
        for where, sel in (("all", who), ("ball within 20 m of goal", who & (a[:, 3] == 1))):
            x = a[sel]
            if len(x):
                out[f"{name}, {where}"] = {
                    "sightings": len(x),
                    "distance_median_m": float(np.median(x[:, 1])),
                    "error_median_m": float(np.median(x[:, 2])),
                    "error_p90_m": float(np.percentile(x[:, 2], 90)),
                    "error_per_metre_median": float(np.median(x[:, 2] / np.maximum(x[:, 1], 1.0))),
                }
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("recording", type=Path, help="transfer.py --record-out of one agent")
    p.add_argument("--hfo-log", type=Path, required=True, help="the same run's log folder (.rcg)")
    p.add_argument("--window", type=int, default=200)
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    from dcdac_jax.adapters import hfo as bridge
    from dcdac_jax.soccer import make_env

    rec = np.load(args.recording)
    env = make_env(str(rec["scenario"]))
    me = int(rec["unum"])
    rcg = sorted(args.hfo_log.glob("*.rcg"))
    if not rcg:
        p.error(f"{args.hfo_log}: no .rcg (keep it with transfer.py --log-dir)")
    shows = [v for _, v in sorted(read_shows(rcg[0]).items()) if ("l", me) in v[1]]
    true_self = np.array([pl[("l", me)] for _, pl in shows])
    true_ball = np.array([b[:2] for b, _ in shows])
    worlds = [bridge.decode(f, env.scenario, env.default_params) for f in rec["features"]]
    idx = match_cycles(
        np.array([w.self_pos for w in worlds]),
        np.array([w.ball_pos for w in worlds]),
        true_self,
        true_ball,
        args.window,
    )
    rows, self_err, ball_err = [], [], []
    for w, k in zip(worlds, idx):
        if k < 0:
            continue
        ball, players = shows[k]
        self_err.append(np.linalg.norm(true_self[k] - w.self_pos))
        ball_err.append(np.linalg.norm(true_ball[k] - w.ball_pos))
        near_goal = 52.5 - ball[0] < 20.0 and abs(ball[1]) < 20.0
        o = w.opps
        for pos, unum, valid in zip(o["pos"], o["unum"], o["valid"]):
            if valid and ("r", int(unum)) in players:
                true = np.array(players[("r", int(unum))])
                rows.append(
                    (int(unum) == 1, np.linalg.norm(true - true_self[k]), np.linalg.norm(pos - true), near_goal)
                )
    median = lambda x: float(np.median(x)) if x else float("nan")
    doc = {"recording": args.recording.name, "fullstate": bool(rec["fullstate"]), "cycles": len(worlds),
           "matched": int((idx >= 0).sum()), "self_error_median_m": median(self_err),
           "ball_error_median_m": median(ball_err), "defenders": summarise(rows)}  # fmt: skip
    print(f"{args.recording} (fullstate {doc['fullstate']}): {doc['matched']} of {doc['cycles']} cycles matched; "
          f"self {doc['self_error_median_m']:.2f} m, ball {doc['ball_error_median_m']:.2f} m off (median)")  # fmt: skip
    for k, v in doc["defenders"].items():
        print(f"  {k:32s} {v['sightings']:5d} sightings at {v['distance_median_m']:4.1f} m: "
              f"{v['error_median_m']:.2f} m off (median), {v['error_p90_m']:.2f} m (90%)")  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps(doc, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
