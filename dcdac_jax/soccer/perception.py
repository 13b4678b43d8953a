"""What an HFO agent sees without ``--fullstate``: rcssserver's quantised sight.

rcssserver's visual sensor (``VisualSenderPlayer``) reports a movable object at distance
``d`` and direction ``a`` (relative to the viewer's face, degrees) as

    d_seen = Quantize(exp(Quantize(log(d + EPS), quantize_step)), 0.1)
    a_seen = rint(a)

with ``quantize_step`` 0.1 (``SRV:src/serverparam.cpp``): the distance is rounded on a log scale,
so its error grows with the distance (up to about 5%: 0.6 m at 12 m), and the direction to the
nearest degree. librcsc's world model places a seen player at the viewer's position plus that
polar vector. This module computes those seen positions, and optionally adds a Gaussian error
growing with the distance (``EnvParams.sight_noise``: the standard deviation per axis, metres per
metre) for what the world model adds on top of the quantisation (players outside the view cone
kept where they were last seen, one cycle's delay); the view cone itself is not modelled. The
error is drawn from the state (:func:`sight_normals`), so every reader of one cycle (the
observation, the shot and pass search, the demonstrator) sees the same picture.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from dcdac_jax.soccer import threefry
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


def sight_normals(state, num_viewers: int):
    """Standard normal draws [V, P, 2] for the sight error of ``num_viewers`` viewers looking at
    every player of ``state``: a function of the state alone (Threefry-2x32 keyed by the ball's
    position bits and the episode count, counted by the cycle and the draw index), new each cycle."""
    n = num_viewers * state.player_pos.shape[0]
    bits = jax.lax.bitcast_convert_type(state.ball_pos.astype(jnp.float32), jnp.uint32)
    k1 = bits[1] ^ (state.episode.astype(jnp.uint32) * np.uint32(0x9E3779B9))
    counter = jnp.arange(n, dtype=jnp.uint32)
    w0, w1 = threefry.threefry2x32(bits[0], k1, jnp.broadcast_to(state.time.astype(jnp.uint32), (n,)), counter)
    # 23 mantissa bits each -> u in [0, 1); Box-Muller on (1 - u1, u2)
    to_unit = lambda w: jax.lax.bitcast_convert_type((w >> np.uint32(9)) | np.uint32(0x3F800000), jnp.float32) - 1.0
    u1, u2 = to_unit(w0), to_unit(w1)
    r = jnp.sqrt(-2.0 * jnp.log(1.0 - u1))
    z = jnp.stack([r * jnp.cos(2.0 * jnp.pi * u2), r * jnp.sin(2.0 * jnp.pi * u2)], axis=-1)
    return z.reshape(num_viewers, -1, 2)


def seen_positions(viewer_pos, viewer_dir, target_pos, params: EnvParams, normals=None):
    """Where each viewer sees each target: [V, N, 2] (m).

    viewer_pos [V, 2], viewer_dir [V] (radians, the direction the viewer faces: its body here, no
    neck), target_pos [N, 2]. The distance is quantised by :func:`seen_distance` and the direction
    relative to ``viewer_dir`` rounded to a whole degree; a target at the viewer's own position
    stays there. ``normals`` [V, N, 2] (standard normal, :func:`sight_normals`) add the error
    ``params.sight_noise * distance * normals``.
    """
    rel = target_pos[None, :, :] - viewer_pos[:, None, :]  # [V, N, 2]
    d = jnp.sqrt(rel[..., 0] ** 2 + rel[..., 1] ** 2)
    rel_dir = atan2(rel[..., 1], rel[..., 0]) - viewer_dir[:, None]
    seen_dir = viewer_dir[:, None] + jnp.round(rel_dir / DEG) * DEG
    seen_d = jnp.where(d > 0.0, seen_distance(d, params), 0.0)
    seen = viewer_pos[:, None, :] + seen_d[..., None] * jnp.stack([jnp.cos(seen_dir), jnp.sin(seen_dir)], axis=-1)
    if normals is not None:
        seen = seen + (params.sight_noise * d)[..., None] * normals
    return seen
