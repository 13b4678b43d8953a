"""HFO low-level features (``LowLevelFeatureExtractor``, reference 4.1) without the final
"last action succeeded" flag: 58 + 9 (T + O) floats per attacker, all in [-1, 1].

Layout (indices for one attacker, its own frame = the offense frame, angles relative to its body):
 0 self position valid, 1 self velocity valid, 2-3 sin/cos(body - velocity direction),
 4 speed over [0, 0.46], 5-6 sin/cos body, 7 stamina over [0, 8000], 8 frozen (always -1),
 9-11 colliding with ball / player / post (post always -1), 12 kickable,
 13-45 landmarks (sin, cos of bearing - body, proximity over 85.91 m): goal centre, posts
 (52.5, -+7.01), penalty box (36, 0), (36, -+20.16), centre (0, 0), corners (0,-34), (52.5,-34),
 (52.5,34), (0,34); 46-49 proximity to the x = 0 line, the goal line (over 57.75 m), the two
 touch lines (over 71.4 m); 50 ball valid, 51-53 ball (sin, cos, proximity), 54 ball velocity
 valid, 55 ball speed over [0, 5], 56-57 sin/cos of the ball's velocity direction;
 then 8 per teammate and 8 per opponent, nearest first (sin, cos of bearing - body, proximity,
 sin/cos of body, speed over [0, 0.75], sin/cos of velocity direction), then T + O uniform
 numbers / 100. A teammate/opponent is listed only if its x > 0; missing slots are zeros
 with uniform number -1 (as HFO). Proximity = 1 - 2 min(d / D, 1); norm(v, lo, hi) =
 2 (v - lo) / (hi - lo) - 1, clipped.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from dcdac_jax.soccer.params import EnvParams, Scenario
from dcdac_jax.soccer.physics import length


def landmarks(params: EnvParams):
    gx, gy = params.pitch_half_length, params.goal_half_width
    px, py, w = params.penalty_area_x, params.penalty_area_half_width, params.pitch_half_width
    return jnp.array([
        [gx, 0.0], [gx, -gy], [gx, gy], [px, 0.0], [px, -py], [px, py], [0.0, 0.0],
        [0.0, -w], [gx, -w], [gx, w], [0.0, w],
    ], jnp.float32)


def _norm(v, lo, hi):
    return jnp.clip(2.0 * (v - lo) / (hi - lo) - 1.0, -1.0, 1.0)


def _prox(d, dmax):
    return jnp.clip(1.0 - 2.0 * jnp.minimum(d / dmax, 1.0), -1.0, 1.0)


def _dir_feats(v):
    """(sin, cos) of a vector's direction; (0, 1) for a zero vector (atan2(0, 0) = 0)."""
    n = length(v)
    ok = n > 1e-6
    u = v / jnp.where(ok, n, 1.0)[..., None]
    return jnp.where(ok, u[..., 1], 0.0), jnp.where(ok, u[..., 0], 1.0)


def _relative(pos, h, targets, dmax):
    """(sin, cos) of bearing - body and proximity of targets [N, 2] seen from pos [2], heading h [2]."""
    rel = targets - pos
    d = length(rel)
    u = rel / jnp.maximum(d, 1e-6)[..., None]
    sin = u[..., 1] * h[0] - u[..., 0] * h[1]
    cos = u[..., 0] * h[0] + u[..., 1] * h[1]
    return sin, cos, _prox(d, dmax)


def _player_blocks(pos, h, others_pos, others_vel, others_body, valid, params):
    """8 features per other player [N, 8], zero where invalid."""
    s, c, p = _relative(pos, h, others_pos, params.max_hfo_dist)
    bs, bc = jnp.sin(others_body), jnp.cos(others_body)
    sp = _norm(length(others_vel), 0.0, 0.75)
    vs, vc = _dir_feats(others_vel)
    block = jnp.stack([s, c, p, bs, bc, sp, vs, vc], axis=-1)
    return jnp.where(valid[:, None], block, 0.0)


def observe(state, params: EnvParams, sc: Scenario):
    """Observations [A, 58 + 9 (T + O)] float32 for every attacker of one lane."""
    a = sc.num_offense
    lm = landmarks(params)
    ball, ball_vel = state.ball_pos, state.ball_vel
    all_unums = jnp.asarray(np.array(sc.offense_unums + sc.defense_unums, np.float32) / 100.0)
    listed = state.player_pos[:, 0] > 0.0  # HFO lists a player only if its x > 0

    def one(i):
        pos, vel, body = state.player_pos[i], state.player_vel[i], state.player_body[i]
        h = jnp.stack([jnp.cos(body), jnp.sin(body)])
        vs, vc = _dir_feats(vel)
        # sin / cos of (body - velocity direction); (0, 0) at rest
        moving = length(vel) > 1e-6
        rel_s = jnp.where(moving, h[1] * vc - h[0] * vs, 0.0)
        rel_c = jnp.where(moving, h[0] * vc + h[1] * vs, 0.0)
        kickable = length(ball - pos) <= params.kickable_area
        pm = lambda b: jnp.where(b, 1.0, -1.0)
        head = jnp.stack([
            1.0, 1.0, rel_s, rel_c, _norm(length(vel), 0.0, 0.46), h[1], h[0],
            _norm(state.stamina[i], 0.0, params.stamina_max), -1.0,
            pm(state.collided_ball[i]), pm(state.collided_player[i]), -1.0, pm(kickable),
        ])
        ls, lc, lp = _relative(pos, h, lm, params.max_hfo_dist)
        lmf = jnp.stack([ls, lc, lp], axis=-1).reshape(-1)
        x, y = pos[0], pos[1]
        lines = jnp.stack([
            _prox(x, 57.75), _prox(params.pitch_half_length - x, 57.75),
            _prox(params.pitch_half_width + y, 71.4), _prox(params.pitch_half_width - y, 71.4),
        ])
        bs, bc, bp = _relative(pos, h, ball[None], params.max_hfo_dist)
        bvs, bvc = _dir_feats(ball_vel)
        ballf = jnp.stack([1.0, bs[0], bc[0], bp[0], 1.0, _norm(length(ball_vel), 0.0, 5.0), bvs, bvc])
        feats = [head, lmf, lines, ballf]
        unums = []
        for group in (np.array([j for j in range(a) if True]), np.arange(a, sc.num_players)):
            if group.size == 0:
                continue
            others = jnp.asarray(group)
            valid = listed[others]
            if group[0] < a:  # teammates: drop self
                valid = valid & (others != i)
            d = length(state.player_pos[others] - pos)
            order = jnp.argsort(jnp.where(valid, d, jnp.inf))
            if group[0] < a:
                order = order[:-1]  # self sorts last (invalid); T = A - 1 slots
            sel = others[order]
            v = valid[order]
            blocks = _player_blocks(pos, h, state.player_pos[sel], state.player_vel[sel], state.player_body[sel], v, params)
            feats.append(blocks.reshape(-1))
            unums.append(jnp.where(v, all_unums[sel], -1.0))
        return jnp.concatenate(feats + unums).astype(jnp.float32)

    return jax.vmap(one)(jnp.arange(a))
