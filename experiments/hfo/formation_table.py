"""Write agent2d's Delaunay-triangulation formation as the simulator's table.

    python experiments/hfo/formation_table.py --hfo HFO_SRC [--out dcdac_jax/soccer/data/agent2d_formation.npz]

Reads ``bin/teams/base/config/formations-dt/normal-formation.conf`` of an HFO source tree (HFO's
agent2d team: its defense, normal and offense formations are the same file), the formation
agent2d's ``Strategy`` evaluates at the ball's position: a set of sample ball positions, each with
the 11 players' positions, interpolated linearly inside the Delaunay triangle of samples that holds
the ball (librcsc ``FormationDT``). Writes the samples and their Delaunay triangles (scipy's
Qhull) to the ``.npz`` that :mod:`dcdac_jax.soccer.formation` reads.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.spatial import Delaunay

CONF = "bin/teams/base/config/formations-dt/normal-formation.conf"


def parse(text: str) -> tuple[np.ndarray, np.ndarray]:
    """``(ball [S, 2], positions [S, 11, 2])`` of a librcsc ``Formation DelaunayTriangulation 2`` file."""
    lines = [line.split() for line in text.splitlines()]
    balls, positions = [], []
    for i, words in enumerate(lines):
        if words[:1] == ["Ball"]:
            balls.append([float(words[1]), float(words[2])])
            rows = lines[i + 1 : i + 12]
            if [int(r[0]) for r in rows] != list(range(1, 12)):
                raise ValueError(f"sample {len(balls) - 1}: expected players 1..11 after its Ball line")
            positions.append([[float(r[1]), float(r[2])] for r in rows])
    if not balls:
        raise ValueError("no 'Ball' samples: not a Delaunay-triangulation formation file")
    return np.array(balls), np.array(positions)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hfo", type=Path, required=True, help="HFO source tree (github.com/LARG/HFO)")
    ap.add_argument("--out", type=Path, default=Path("dcdac_jax/soccer/data/agent2d_formation.npz"))
    args = ap.parse_args(argv)
    ball, positions = parse((args.hfo / CONF).read_text())
    triangles = Delaunay(ball).simplices.astype(np.int32)
    np.savez_compressed(args.out, ball=ball.astype(np.float32), positions=positions.astype(np.float32),
                        triangles=triangles)  # fmt: skip
    print(f"{args.out}: {len(ball)} samples, {len(triangles)} triangles")


if __name__ == "__main__":
    main()
