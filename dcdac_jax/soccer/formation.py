"""agent2d's formation: players' home positions as a function of the ball, by Delaunay triangulation.

agent2d's ``Strategy`` places each player at the point its formation file gives for the ball's
position (librcsc ``FormationDT``): the file holds sample ball positions, each with the 11 players'
positions; the ball's position is located in the Delaunay triangle of samples that contains it,
and each player's position is the barycentric mix of that player's positions at the triangle's
three samples. HFO's agent2d team plays one such file in open play (its normal, defense and offense
formations are the same), whose samples span the rectangle |x| <= 54.5, |y| <= 36 (team frame,
own goal at x = -52.5), so every ball on the pitch lies in a triangle.

The table (``data/agent2d_formation.npz``: 115 samples, 220 triangles) is written from an HFO
source tree by ``experiments/hfo/formation_table.py``.
"""

from __future__ import annotations

from pathlib import Path

import jax.numpy as jnp
import numpy as np

TABLE = Path(__file__).with_name("data") / "agent2d_formation.npz"


def _load():
    """``(tri_positions [T, 3, 12, 2], to_bary [T, 2, 2], origin [T, 2], extent [2])`` as numpy
    float32: each triangle's three samples' player positions (row 0 unused: unums 1..11), the map
    of a ball point relative to the triangle's third vertex to its first two barycentric weights,
    and the half-sizes of the sampled rectangle."""
    with np.load(TABLE) as f:
        ball, positions, triangles = f["ball"].astype(np.float64), f["positions"], f["triangles"]
    corners = ball[triangles]  # [T, 3, 2]
    edges = np.stack([corners[:, 0] - corners[:, 2], corners[:, 1] - corners[:, 2]], axis=-1)  # [T, 2, 2]
    to_bary = np.linalg.inv(edges)
    pos = np.concatenate([np.zeros_like(positions[:, :1]), positions], axis=1)[triangles]  # [T, 3, 12, 2]
    extent = np.abs(ball).max(axis=0)
    f32 = np.float32
    return pos.astype(f32), to_bary.astype(f32), corners[:, 2].astype(f32), extent.astype(f32)


TRI_POSITIONS, TO_BARY, ORIGIN, EXTENT = _load()


def weights(ball):
    """``(triangle [], w [3])``: the triangle of the team-frame ball point ``ball`` [2] (clipped to
    the sampled rectangle) and its barycentric weights (non-negative, sum 1 up to rounding).

    The triangle is the one whose smallest weight is largest: the containing one (all weights
    >= 0), which also stays defined on a shared edge or vertex."""
    b = jnp.clip(ball, -EXTENT, EXTENT)
    rel = b - jnp.asarray(ORIGIN)  # [T, 2]
    m = jnp.asarray(TO_BARY)
    w0 = m[:, 0, 0] * rel[:, 0] + m[:, 0, 1] * rel[:, 1]
    w1 = m[:, 1, 0] * rel[:, 0] + m[:, 1, 1] * rel[:, 1]
    w2 = 1.0 - w0 - w1
    tri = jnp.argmax(jnp.minimum(jnp.minimum(w0, w1), w2))
    w = jnp.clip(jnp.stack([w0[tri], w1[tri], w2[tri]]), 0.0, 1.0)
    return tri, w / jnp.sum(w)


def home_position(unum, ball):
    """Team-frame home position [..., 2] of players ``unum`` [...] (1..11) for the team-frame ball
    point ``ball`` [2]."""
    tri, w = weights(ball)
    corners = jnp.asarray(TRI_POSITIONS)[tri][:, unum]  # [3, ..., 2]
    w = w.reshape((3,) + (1,) * (corners.ndim - 1))
    return w[0] * corners[0] + w[1] * corners[1] + w[2] * corners[2]
