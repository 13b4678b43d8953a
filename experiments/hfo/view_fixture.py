"""A small fixture of real HFO cycles: where each offense agent looked (body, neck, view width) beside
the true world, read from the server's game log of a run without ``--fullstate``.

    dcdac hfo eval --policy scripted --trials 30 --log-dir LOG --out /tmp/e.json
    python experiments/hfo/view_fixture.py LOG/2v2-noisy --out tests/fixtures/views/view_2v2.npz

The ``.rcg`` records every player's body and neck angle and view width each cycle (the
``(v h W)`` of a show line). Keeps the in-play cycles of the left team's agents: the agent's
position and velocity, body, neck (degrees, relative to the body), view width (degrees), the
ball's position and velocity, and every defender's position. ``tests/soccer/test_memory.py``
compares ``soccer.memory``'s neck and view-width rules with them.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np

SHOW = re.compile(r"^\(show (\d+) ")
BALL = re.compile(r"\(\(b\) (\S+) (\S+) (\S+) (\S+)\)")
PLAYER = re.compile(r"\(\((l|r) (\d+)\) \S+ (\S+) (\S+) (\S+) (\S+) (\S+) (\S+) (\S+) \(v \w (\S+)\)")


def read(rcg: Path, offense: int, defense: int, max_cycles: int) -> dict:
    """The agents' looks and the true world per cycle (players on the field only)."""
    rows: dict[str, list] = {k: [] for k in ("cycle", "unum", "pos", "vel", "body", "neck", "view", "ball",
                                             "ball_vel", "defenders")}  # fmt: skip
    for line in rcg.open():
        m = SHOW.match(line)
        if not m:
            continue
        b = [float(v) for v in BALL.search(line).groups()]  # type: ignore[union-attr]
        players = {(s, int(u)): (int(st, 16), *map(float, rest)) for s, u, st, *rest in PLAYER.findall(line)}
        on = {k: v for k, v in players.items() if v[0] & 0x1}
        off = sorted(k for k in on if k[0] == "l")
        dfn = sorted((k for k in on if k[0] == "r"), key=lambda k: k[1])
        if len(off) != offense or len(dfn) != defense or b[0] < 0:
            continue
        for k in off:
            _, x, y, vx, vy, body, neck, view = on[k]
            rows["cycle"].append(int(m.group(1)))
            rows["unum"].append(k[1])
            rows["pos"].append((x, y))
            rows["vel"].append((vx, vy))
            rows["body"].append(body)
            rows["neck"].append(neck)
            rows["view"].append(view)
            rows["ball"].append(b[:2])
            rows["ball_vel"].append(b[2:])
            rows["defenders"].append([on[d][1:3] for d in dfn])
        if len(rows["cycle"]) >= max_cycles:
            break
    return {k: np.asarray(v, np.int32 if k in ("cycle", "unum") else np.float32) for k, v in rows.items()}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("log_dir", type=Path, help="the run's log folder (dcdac hfo eval --log-dir LOG: LOG/2v2-noisy)")
    p.add_argument("--offense", type=int, default=2)
    p.add_argument("--defense", type=int, default=2)
    p.add_argument("--max-cycles", type=int, default=3000, help="agent-cycles kept")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    rcg = sorted(args.log_dir.glob("*.rcg"))
    if not rcg:
        raise SystemExit(f"{args.log_dir}: no .rcg (keep one with dcdac hfo eval --log-dir)")
    data = read(rcg[0], args.offense, args.defense, args.max_cycles)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out, **data, source=np.str_(rcg[0].name))
    views, counts = np.unique(data["view"], return_counts=True)
    print(f"wrote {args.out}: {len(data['cycle'])} agent-cycles; view widths {dict(zip(views, counts, strict=True))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
