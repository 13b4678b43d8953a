"""HFO low-level features (``LowLevelFeatureExtractor``) without the final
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
 with uniform number -1 (as HFO). With ``EnvParams.hfo_perception`` the other players'
 bearings, proximities and x > 0 test use the positions each attacker sees
 (``soccer.perception``); with ``EnvParams.perception = "hfo"`` the players and the ball are
 where each attacker remembers them (``soccer.memory``): a forgotten player is not listed, an
 old ball position or velocity is flagged invalid (-1, zeros). Proximity = 1 - 2 min(d / D, 1); norm(v, lo, hi) =
 2 (v - lo) / (hi - lo) - 1, clipped.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from dcdac_jax.soccer import perception
from dcdac_jax.soccer.params import EnvParams, Scenario
from dcdac_jax.soccer.physics import any_axis, sum_axis


def landmarks(params: EnvParams):
    gx, gy = params.pitch_half_length, params.goal_half_width
    px, py, w = params.penalty_area_x, params.penalty_area_half_width, params.pitch_half_width
    return jnp.array(
        [
            [gx, 0.0],
            [gx, -gy],
            [gx, gy],
            [px, 0.0],
            [px, -py],
            [px, py],
            [0.0, 0.0],
            [0.0, -w],
            [gx, -w],
            [gx, w],
            [0.0, w],
        ],
        jnp.float32,
    )


def _norm(v, lo, hi):
    return jnp.clip(2.0 * (v - lo) / (hi - lo) - 1.0, -1.0, 1.0)


def _prox(d, dmax):
    return jnp.clip(1.0 - 2.0 * jnp.minimum(d / dmax, 1.0), -1.0, 1.0)


def _rank_select(key, feats, slots: int):
    """Sort-free "nearest first": rows of ``feats`` [A, N, F] reordered by ``key`` [A, N]
    (ascending, ties by index, +inf = missing) into ``slots`` rows; returns (blocks [A, S, F],
    chosen-valid [A, S], index one-hot [A, S, N]). A rank by pairwise comparison and a one-hot
    contraction replace ``argsort`` (XLA's CPU sort is slow for many tiny rows)."""
    n = key.shape[-1]
    idx = jnp.arange(n)
    less = (key[:, None, :] < key[:, :, None]) | (
        (key[:, None, :] == key[:, :, None]) & (idx[None, None, :] < idx[None, :, None])
    )
    rank = sum_axis(less.astype(jnp.int32), axis=-1)  # [A, N]: how many candidates come before each
    onehot = (rank[:, None, :] == jnp.arange(slots)[None, :, None]) & jnp.isfinite(key)[:, None, :]  # [A, S, N]
    w = onehot.astype(feats.dtype)
    # an elementwise product + sum: a batched dot of tiny matrices is slow on CPU
    return sum_axis(w[..., None] * feats[:, None, :, :], axis=2), any_axis(onehot, axis=-1), w


def _ball_velocity(vx, vy):
    """The ball velocity's 3 features [..., 3] (speed over [0, 5], sin and cos of its direction;
    0 and 1 for a ball at rest) of velocity components ``vx``, ``vy`` of any shape."""
    speed = jnp.sqrt(vx * vx + vy * vy)
    moving = speed > 1e-6
    inv = 1.0 / jnp.where(moving, speed, 1.0)
    return jnp.stack(
        [
            _norm(speed, 0.0, 5.0),
            jnp.clip(jnp.where(moving, vy * inv, 0.0), -1.0, 1.0),
            jnp.clip(jnp.where(moving, vx * inv, 1.0), -1.0, 1.0),
        ],
        axis=-1,
    )


def _remembered_ball(mem, relative, params: EnvParams):
    """The ball's 8 features [A, 8] from each attacker's memory: valid (+1) while its count is
    below ``ball_rpos_count_thr`` (else -1 and zeros, as HFO), its velocity below
    ``ball_vel_count_thr``."""
    bs, bc, bp, _ = relative(mem.ball_pos[:, 0:1], mem.ball_pos[:, 1:2])  # [A, 1] each: its own ball
    a = mem.ball_pos.shape[0]
    pos_ok = (mem.ball_count < params.ball_rpos_count_thr)[:, None]
    vel_ok = (mem.ball_count < params.ball_vel_count_thr)[:, None]
    vel = _ball_velocity(mem.ball_vel[:, 0], mem.ball_vel[:, 1])  # [A, 3]
    flag = lambda ok: jnp.where(ok, 1.0, -1.0) * jnp.ones((a, 1))
    return jnp.concatenate([flag(pos_ok), jnp.where(pos_ok, jnp.concatenate([bs, bc, bp], axis=-1), 0.0),
                            flag(vel_ok), jnp.where(vel_ok, vel, 0.0)], axis=-1)  # fmt: skip


def observe(state, params: EnvParams, sc: Scenario):
    """Observations [A, 58 + 9 (T + O)] float32 for every attacker of one lane.

    Written on x / y components with all attackers at once (no per-attacker vmap, no sort):
    this runs twice per step (the returned and the terminal observation).
    """
    a, p = sc.num_offense, sc.num_players
    dmax = params.max_hfo_dist
    px, py = state.player_pos[:, 0], state.player_pos[:, 1]  # [P]
    vx, vy = state.player_vel[:, 0], state.player_vel[:, 1]
    hx, hy = jnp.cos(state.player_body), jnp.sin(state.player_body)
    speed = jnp.sqrt(vx * vx + vy * vy)
    moving = speed > 1e-6
    inv_s = 1.0 / jnp.where(moving, speed, 1.0)
    vs = jnp.clip(jnp.where(moving, vy * inv_s, 0.0), -1.0, 1.0)  # velocity direction
    vc = jnp.clip(jnp.where(moving, vx * inv_s, 1.0), -1.0, 1.0)
    sx, sy, shx, shy = px[:a], py[:a], hx[:a], hy[:a]  # attackers (self)

    def relative(tx, ty):
        """Targets [..., N] (or [N]) seen from each attacker: (sin, cos, proximity) [A, N]."""
        rx, ry = tx - sx[:, None], ty - sy[:, None]
        d = jnp.sqrt(rx * rx + ry * ry)
        inv = 1.0 / jnp.maximum(d, 1e-6)
        # clipped: float32 rounding can give 1.0000001
        sin = jnp.clip((ry * shx[:, None] - rx * shy[:, None]) * inv, -1.0, 1.0)
        cos = jnp.clip((rx * shx[:, None] + ry * shy[:, None]) * inv, -1.0, 1.0)
        return sin, cos, _prox(d, dmax), d

    pm = lambda b: jnp.where(b, 1.0, -1.0)
    bx, by = state.ball_pos[0], state.ball_pos[1]
    bvx, bvy = state.ball_vel[0], state.ball_vel[1]
    d_ball = jnp.sqrt((bx - sx) ** 2 + (by - sy) ** 2)
    ones, neg = jnp.ones((a,)), -jnp.ones((a,))
    head = jnp.stack(
        [
            ones,
            ones,
            jnp.where(moving[:a], jnp.clip(shy * vc[:a] - shx * vs[:a], -1.0, 1.0), 0.0),
            jnp.where(moving[:a], jnp.clip(shx * vc[:a] + shy * vs[:a], -1.0, 1.0), 0.0),
            _norm(speed[:a], 0.0, 0.46),
            shy,
            shx,
            _norm(state.stamina[:a], 0.0, params.stamina_max),
            neg,
            pm(state.collided_ball[:a]),
            pm(state.collided_player[:a]),
            neg,
            pm(d_ball <= params.kickable_area),
        ],
        axis=-1,
    )  # [A, 13]
    lm = landmarks(params)
    ls, lc, lp, _ = relative(lm[:, 0], lm[:, 1])
    lmf = jnp.stack([ls, lc, lp], axis=-1).reshape(a, -1)  # [A, 33]
    lines = jnp.stack(
        [
            _prox(sx, 57.75),
            _prox(params.pitch_half_length - sx, 57.75),
            _prox(params.pitch_half_width + sy, 71.4),
            _prox(params.pitch_half_width - sy, 71.4),
        ],
        axis=-1,
    )
    mem = state.memory if params.perception == "hfo" else None
    if mem is None:
        bs, bc, bp, _ = relative(bx[None], by[None])
        b_vel = jnp.broadcast_to(_ball_velocity(bvx, bvy), (a, 3))
        ballf = jnp.concatenate([ones[:, None], bs, bc, bp, ones[:, None], b_vel], axis=-1)  # [A, 8]
    else:
        ballf = _remembered_ball(mem, relative, params)

    # other players: 8-feature blocks, nearest first, only those with x > 0
    if mem is not None:  # where each attacker remembers them (soccer.memory): [A, P]
        opx, opy = mem.pos[..., 0], mem.pos[..., 1]
    elif params.hfo_perception:  # where each attacker sees them (soccer.perception): [A, P]
        normals = perception.sight_normals(state, a)
        seen = perception.seen_positions(state.player_pos[:a], state.player_body[:a], state.player_pos, params, normals)
        seen = jnp.where(jnp.eye(a, p, dtype=bool)[..., None], state.player_pos[None], seen)
        opx, opy = seen[..., 0], seen[..., 1]
    else:
        opx, opy = px, py
    os_, oc, op, od = relative(opx, opy)  # [A, P]
    per_player = jnp.broadcast_to(jnp.stack([hy, hx, _norm(speed, 0.0, 0.75), vs, vc], axis=-1), (a, p, 5))
    if mem is not None:  # a velocity seen too long ago is not valid: zeros, as HFO writes them
        vel_ok = (mem.count < params.player_vel_count_thr)[..., None]
        per_player = jnp.concatenate([per_player[..., :2], jnp.where(vel_ok, per_player[..., 2:], 0.0)], axis=-1)
    feats = jnp.concatenate([jnp.stack([os_, oc, op], axis=-1), per_player], axis=-1)
    unums = jnp.asarray(np.array(sc.offense_unums + sc.defense_unums, np.float32) / 100.0)
    feats = jnp.concatenate([feats, jnp.broadcast_to(unums[:, None], (a, p, 1))], axis=-1)  # [A, P, 9]
    listed = jnp.broadcast_to(opx > 0.0, (a, p))
    if mem is not None:  # librcsc forgets a player unseen for player_pos_count_thr cycles
        listed = listed & (mem.count < params.player_pos_count_thr)
    not_self = ~jnp.eye(a, p, dtype=bool)
    key = jnp.where(listed & not_self, od, jnp.inf)  # [A, P]
    out = [head, lmf, lines, ballf]
    unum_out = []
    for lo, hi, slots in ((0, a, a - 1), (a, p, p - a)):
        if slots == 0:
            continue
        blocks, valid, _ = _rank_select(key[:, lo:hi], feats[:, lo:hi], slots)
        out.append(jnp.where(valid[..., None], blocks[..., :8], 0.0).reshape(a, -1))
        unum_out.append(jnp.where(valid, blocks[..., 8], -1.0))
    return jnp.concatenate(out + unum_out, axis=-1).astype(jnp.float32)
