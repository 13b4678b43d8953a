"""What an HFO agent sees without ``--fullstate``: rcssserver's quantised sight.

rcssserver's visual sensor (``VisualSenderPlayer``) reports a movable object at distance
``d`` and direction ``a`` (relative to the viewer's face, degrees) as

    d_seen = Quantize(exp(Quantize(log(d + EPS), quantize_step)), 0.1)
    a_seen = rint(a)

with ``quantize_step`` 0.1 (``SRV:src/serverparam.cpp``): the distance is rounded on a log scale,
so its error grows with the distance (up to about 5%: 0.6 m at 12 m), and the direction to the
nearest degree. librcsc's world model places a seen player at the viewer's position plus that
polar vector. This module computes those seen positions; the viewer's own position and the
view cone (objects outside it kept from memory) are not modelled.
"""

from __future__ import annotations

import jax.numpy as jnp

from dcdac_jax.soccer.params import EnvParams
from dcdac_jax.soccer.physics import atan2

EPS = 1e-10  # rcssserver's EPS (SRV:src/utility.h)
DEG = jnp.pi / 180.0


def quantize(v, q):
    """rcssserver's ``Quantize``: ``v`` rounded to the nearest multiple of ``q`` (halves to even)."""
    return jnp.round(v / q) * q


def seen_distance(d, params: EnvParams):
    """rcssserver's ``calcQuantDist`` for a movable object at distance ``d`` (m, any shape)."""
    return quantize(jnp.exp(quantize(jnp.log(d + EPS), params.dist_quantize_step)), 0.1)


def seen_positions(viewer_pos, viewer_dir, target_pos, params: EnvParams):
    """Where each viewer sees each target: [V, N, 2] (m).

    viewer_pos [V, 2], viewer_dir [V] (radians, the direction the viewer faces: its body here, no
    neck), target_pos [N, 2]. The distance is quantised by :func:`seen_distance` and the direction
    relative to ``viewer_dir`` rounded to a whole degree; a target at the viewer's own position
    stays there.
    """
    rel = target_pos[None, :, :] - viewer_pos[:, None, :]  # [V, N, 2]
    d = jnp.sqrt(rel[..., 0] ** 2 + rel[..., 1] ** 2)
    rel_dir = atan2(rel[..., 1], rel[..., 0]) - viewer_dir[:, None]
    seen_dir = viewer_dir[:, None] + jnp.round(rel_dir / DEG) * DEG
    seen_d = jnp.where(d > 0.0, seen_distance(d, params), 0.0)
    return viewer_pos[:, None, :] + seen_d[..., None] * jnp.stack([jnp.cos(seen_dir), jnp.sin(seen_dir)], axis=-1)
