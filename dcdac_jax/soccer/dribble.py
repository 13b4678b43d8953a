"""agent2d's dribble with defenders about (librcsc's ``Body_Dribble2008``), as the DRIBBLE actions
use it: whether a defender is in the way and the direction that avoids it, the turn before the
kick, whether a dash keeps the ball, and the kick that keeps it at the dribbler's feet for the
most dashes. Shapes are per lane, attackers on a leading axis ``[A]`` where noted.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from dcdac_jax.soccer.params import EnvParams, unit
from dcdac_jax.soccer.physics import angle_of, kick_efficiency, length, norm_angle

PI = math.pi
DEG = PI / 180.0
DODGE_DIVISIONS = 10  # Body_Dribble2008::getAvoidAngle's search: 10 directions 36 degrees apart
DODGE_RADIUS = 4.4  # its sub-target distance along a candidate direction (m)
# its least-crowded fallback: (x step from the first column, y offset) of a 17 x 17 grid, 1 m apart
DODGE_GRID = np.stack(np.meshgrid(np.arange(17.0), np.arange(-8.0, 9.0), indexing="ij"), -1).reshape(-1, 2)


def dodge_situation(pos, direction, opp_pos, opp_valid, params: EnvParams):
    """``Body_Dribble2008::isDodgeSituation`` (two dashes): bool [A], a defender in the way.

    Shapes: pos [A, 2], direction [A] (radians), opp_pos [O, 2], opp_valid [O]. A defender is in
    the way inside the 40-degree sector 0.6 m to two dashes ahead, or within 1 m, or within 1.5 m
    and 120 degrees of the direction, or within 3.15 m (1.5 x two dashes of ``player_speed_max``)
    and 60 degrees (+30 / distance degrees beyond 3 m).
    """
    rel = opp_pos[None] - pos[:, None]  # [A, O, 2]
    dist = length(rel)
    diff = jnp.abs(norm_angle(angle_of(rel) - direction[:, None]))
    speed = jnp.minimum(
        params.player_speed_max, params.dash_power_rate * params.max_power / (1.0 - params.player_decay)
    )
    in_sector = (dist >= 0.6) & (dist <= 2.0 * speed) & (diff <= 20.0 * DEG)
    consider = jnp.minimum(10.0, params.player_speed_max * 2 * 1.5)
    buf = jnp.where((dist < consider) & (dist > 3.0), 30.0 / jnp.maximum(dist, 1e-6), 0.0) * DEG
    close = (dist < 1.0) | ((dist < 1.5) & (diff < 120.0 * DEG)) | ((dist < consider) & (diff < 60.0 * DEG + buf))
    return jnp.any((in_sector | close) & opp_valid[None], axis=-1)


def dodge_direction(pos, body, direction, opp_pos, opp_valid, params: EnvParams):
    """``Body_Dribble2008::getAvoidAngle``: the direction [A] (radians) to dribble instead.

    With a defender within 3 m, the body line first (forward, then backward: 4.4 m ahead inside
    the pitch less 1.8 m, no defender within 5 m and 30 degrees of it nor within 3 m of that
    point); else the first of the directions +-36, +-72, ... degrees from ``direction`` (toward
    the pitch's centre line first) whose point 4.4 m ahead is inside the pitch, not 2 m behind the
    player short of x = 30, and clear (no defender within 5 m and 60 degrees of it nor 4.4 m of
    the point); else toward the least crowded point of the 1 m grid 8 m around the player (its columns from
    the player's x back to x = 30, at most 8 m back), crowding the sum of 1 / d^2 over defenders within 15 m.
    Shapes as :func:`dodge_situation`; defenders beyond 20 m are ignored.
    """
    hl, hw = params.pitch_half_length, params.pitch_half_width
    rel = opp_pos[None] - pos[:, None]  # [A, O, 2]
    dist = length(rel)
    opp_dir = angle_of(rel)
    seen = opp_valid[None] & (dist <= 20.0)

    def clear(cand, near_deg, space, margin):
        """bool [A, C] for candidate directions [A, C]."""
        sub = pos[:, None] + DODGE_RADIUS * unit(cand)  # [A, C, 2]
        inside = (jnp.abs(sub[..., 0]) <= hl - margin) & (jnp.abs(sub[..., 1]) <= hw - margin)
        diff = jnp.abs(norm_angle(opp_dir[:, None] - cand[..., None]))  # [A, C, O]
        blocked = (dist[:, None] < 5.0) & (diff < near_deg * DEG)
        crowded = length(opp_pos[None, None] - sub[:, :, None]) < space
        ok = ~jnp.any((blocked | crowded) & seen[:, None], axis=-1)
        return inside & ok, sub

    body_cand = body[:, None] + jnp.array([0.0, PI])  # [A, 2]
    body_ok, _ = clear(body_cand, 30.0, 3.0, 1.8)
    nearest = jnp.min(jnp.where(opp_valid[None], dist, jnp.inf), axis=-1, initial=jnp.inf)
    body_ok = body_ok & (nearest < 3.0)[:, None]

    i = np.arange(1, DODGE_DIVISIONS)
    alt = np.where(i % 2 == 1, 1.0, -1.0) * (360.0 / DODGE_DIVISIONS) * ((i + 1) // 2) * DEG  # +36, -36, +72, ...
    sign = jnp.where(pos[:, 1] < 0.0, -1.0, 1.0)
    div_cand = direction[:, None] + sign[:, None] * alt  # [A, 9]
    near_deg = 60.0 + jnp.minimum(120.0, 5.8 / jnp.maximum(dist, 1e-6))[:, None]  # [A, 1, O]
    div_ok, div_sub = clear(div_cand, near_deg, DODGE_RADIUS, params.kickable_area + 0.2)
    div_ok = div_ok & ~((div_sub[..., 0] < 30.0) & (div_sub[..., 0] < pos[:, None, 0] - 2.0))

    x_from = jnp.clip(30.0 - pos[:, 0], -8.0, 0.0)
    offset = jnp.asarray(DODGE_GRID, pos.dtype) + jnp.stack([x_from, jnp.zeros_like(x_from)], -1)[:, None]
    grid = pos[:, None] + offset  # [A, G, 2]
    g_ok = (offset[..., 0] < 8.5) & (jnp.abs(grid[..., 0]) <= hl - 2.0)
    g_ok = g_ok & (jnp.abs(grid[..., 1]) <= hw - 2.0)
    d2 = jnp.sum(jnp.square(grid[:, :, None] - opp_pos[None, None]), axis=-1)  # [A, G, O]
    crowd = jnp.sum(jnp.where(opp_valid[None, None] & (d2 <= 225.0), 1.0 / jnp.maximum(d2, 1e-6), 0.0), axis=-1)
    best = jnp.argmin(jnp.where(g_ok, crowd, jnp.inf), axis=-1)
    best_pt = jnp.take_along_axis(grid, best[:, None, None], axis=1)[:, 0]
    least = jnp.where(jnp.any(g_ok, axis=-1), angle_of(best_pt - pos), direction)

    cands = jnp.concatenate([body_cand, div_cand], axis=-1)
    oks = jnp.concatenate([body_ok, div_ok], axis=-1)
    first = jnp.argmax(oks, axis=-1)
    pick = jnp.take_along_axis(cands, first[:, None], axis=-1)[:, 0]
    return norm_angle(jnp.where(jnp.any(oks, axis=-1), pick, least))


def dribble_turn(
    pos, vel, body, ball_pos, ball_vel, direction, opp_pos, opp_vel, opp_body, opp_reach, params: EnvParams
):
    """``Body_Dribble2008::doTurn``: a dribbler not facing its direction turns before it kicks.

    Shapes: pos, vel [A, 2], body, direction [A] (radians), ball_pos, ball_vel [2], opp_pos,
    opp_vel [O, 2], opp_body [O], opp_reach [] (the defenders' fewest cycles to the ball).
    Returns (turn [A]: the body is 15 degrees or more off the direction, turn_only [A]: it may
    turn and leave the ball, moment [A], hold_vel [A, 2]). It turns only (``doTurnOnly``) when the
    ball stays kickable next cycle (and the one after, when librcsc's check asks for two turns) by
    a margin of 0.15 m and the noise, no defender reaches the ball next cycle and the defender
    nearest the ball is not heading through its next position (its body line within 1.1 m of
    it, 2 m); otherwise it kicks the ball at ``hold_vel`` to the point 0.5 m along the
    direction from where its own motion takes it in 2 cycles (in place of ``doKickTurnsDash``).
    """
    diff = norm_angle(direction - body)
    turn = jnp.abs(diff) >= 15.0 * DEG
    speed = length(vel)
    ball_speed = length(ball_vel)
    margin = params.kickable_area - ball_speed * params.ball_rand - speed * params.player_rand - 0.15
    me1, ball1 = pos + vel, ball_pos + ball_vel
    me2 = pos + vel * (1.0 + params.player_decay)
    ball2 = ball_pos + ball_vel * (1.0 + params.ball_decay)
    kept1 = length(ball1 - me1) <= margin
    two_turns = diff <= (PI / (1.0 + params.inertia_moment * speed))  # librcsc compares the signed angle
    kept2 = ~two_turns | (length(ball2 - me2) <= margin)
    cut = jnp.zeros((), bool)
    if opp_pos.shape[0]:
        near = jnp.argmin(length(opp_pos - ball_pos))
        opp_next = opp_pos[near] + opp_vel[near]
        heading = unit(opp_body[near])
        rel = ball1 - opp_next
        line_dist = jnp.abs(heading[0] * rel[..., 1] - heading[1] * rel[..., 0])
        cut = (line_dist < 1.1) & (length(ball1 - opp_pos[near]) < 2.0)
    turn_only = turn & kept1 & kept2 & (opp_reach > 1.0) & ~cut
    moment = jnp.clip(diff * (1.0 + params.inertia_moment * speed), -PI, PI)
    hold_vel = (me2 + 0.5 * unit(direction) - ball_pos) / (1.0 + params.ball_decay)
    return turn, turn_only, moment, hold_vel


KEEP_DASHES = 12  # Body_Dribble2008::doKickDashesWithBall plans the kick for up to 12 dashes
KEEP_DISTS = np.linspace(0.535, 1.285, 6)  # the ball's next distance: collide + 0.15 to kickable + 0.2 m
KEEP_ANGLES = np.arange(-120.0, 121.0, 10.0) * (math.pi / 180.0)  # its direction from the body


def _dash_path(pos, vel, body, effort, dashes: int, params: EnvParams):
    """Positions [A, dashes + 1, 2] of players that coast one cycle (the kick) and then dash at
    full power along their bodies (``createSelfCache``; stamina kept as it is)."""
    u = unit(body)
    p, v = pos + vel, vel * params.player_decay
    out = [p]
    for _ in range(dashes):
        v = v + (params.max_power * params.dash_power_rate * effort)[:, None] * u
        speed = length(v)
        v = v * jnp.minimum(1.0, params.player_speed_max / jnp.maximum(speed, 1e-6))[:, None]
        p = p + v
        out.append(p)
        v = v * params.player_decay
    return jnp.stack(out, axis=1)


def keep_dribble(pos, vel, body, effort, ball_pos, ball_vel, opp_pos, opp_valid, params: EnvParams):
    """``Body_Dribble2008::doKickDashesWithBall``: the kick that keeps the ball at the feet of a
    player dashing along its body for the most cycles -> (found [A], ball velocity [A, 2]).

    Candidates put the ball next cycle 0.535-1.285 m from the player (6 distances; librcsc: 10)
    at 10-degree steps (librcsc: 0.1 m of arc) within 120 degrees of the body (80 beyond 0.985
    m), reachable by one kick (speed, acceleration and the kick's efficiency) and inside the
    pitch less 0.2 m. Each is followed
    over 12 dashes (``simulateKickDashes``): the ball stays ahead of the collision distance and
    inside the kickable area less a margin that grows with the distances travelled, and no
    defender gets within its kickable area + 0.2 m of it. The most dashes wins; among equals the
    one farthest from defenders, or the longest forward travel once both are 5 m clear.
    Shapes: pos, vel [A, 2], body, effort [A], ball_pos, ball_vel [2], opp_pos [O, 2], opp_valid [O].
    """
    a = pos.shape[0]
    me = _dash_path(pos, vel, body, effort, KEEP_DASHES, params)  # [A, K + 1, 2]
    dist = jnp.asarray(KEEP_DISTS, pos.dtype)[:, None]
    ang = jnp.asarray(KEEP_ANGLES, pos.dtype)[None, :]
    grid = (len(KEEP_DISTS), len(KEEP_ANGLES))
    dist, ang = jnp.broadcast_to(dist, grid).ravel(), jnp.broadcast_to(ang, grid).ravel()
    forward_only = (dist >= params.kickable_area - 0.1) & (jnp.abs(ang) > 80.0 * DEG)  # [C]
    first = me[:, :1] + dist[None, :, None] * unit(body[:, None] + ang[None])  # [A, C, 2]
    first_vel = first - ball_pos
    _, eff, _, _ = kick_efficiency(pos, body, ball_pos, params)
    accel = length(first_vel - ball_vel)
    hl, hw = params.pitch_half_length - 0.2, params.pitch_half_width - 0.2
    in_pitch = lambda q: (jnp.abs(q[..., 0]) <= hl) & (jnp.abs(q[..., 1]) <= hw)
    opp_d = lambda q: jnp.min(
        jnp.where(opp_valid, length(q[..., None, :] - opp_pos), jnp.inf), axis=-1, initial=jnp.inf
    )
    first_opp = opp_d(first)
    reach = params.kickable_area + 0.2
    valid = (~forward_only[None]) & in_pitch(first) & (length(first_vel) <= params.ball_speed_max)
    valid = valid & (accel <= params.ball_accel_max) & (accel <= eff[:, None] * params.max_power) & (first_opp >= reach)

    k = jnp.arange(1, KEEP_DASHES + 1, dtype=pos.dtype)
    travelled = (params.ball_decay * (1.0 - params.ball_decay**k) / (1.0 - params.ball_decay))[None, None, :, None]
    ball_k = first[:, :, None] + travelled * first_vel[:, :, None]  # [A, C, K, 2]: the ball after dash k
    rel = ball_k - me[:, None, 1:]
    c, s_ = jnp.cos(body)[:, None, None], jnp.sin(body)[:, None, None]
    rx, ry = c * rel[..., 0] + s_ * rel[..., 1], -s_ * rel[..., 0] + c * rel[..., 1]
    d = length(rel)
    ball_travel = length(ball_k - ball_pos)
    my_travel = length(me[:, None, 1:] - pos[:, None, None])
    collide = params.player_size + params.ball_size
    kick_area = params.kickable_area
    step_opp = opp_d(ball_k)
    ok = in_pitch(ball_k) & (d >= collide - jnp.minimum(0.02 * ball_travel + 0.03 * my_travel, 0.1) + 0.2)
    ok = ok & ~((k == 2.0) & (rx > 0.0) & (d > kick_area - 0.25)) & (d <= kick_area - 0.2)
    ok = ok & (rx <= kick_area - jnp.minimum(0.02 * ball_travel + 0.04 * my_travel, 0.2) - 0.2)
    ok = ok & (jnp.abs(ry) <= kick_area - jnp.minimum(0.02 * ball_travel + 0.055 + my_travel, 0.35) - 0.15)
    ok = ok & (step_opp >= reach)
    kept = jnp.cumprod(ok.astype(jnp.int32), axis=-1)  # [A, C, K]: 1 while every dash so far kept it
    count = jnp.sum(kept, axis=-1)
    last = jnp.maximum(count - 1, 0)
    last_ball = jnp.take_along_axis(ball_k, last[..., None, None], axis=2)[:, :, 0]
    forward = jnp.sum((last_ball - ball_pos) * unit(body)[:, None], axis=-1)
    seen_opp = jnp.minimum(first_opp, jnp.min(jnp.where(kept > 0, step_opp, jnp.inf), axis=-1))
    good = valid & (count > 0)
    key = count * 1e4 + jnp.where(seen_opp > 5.0, 1e3 + forward, seen_opp)
    best = jnp.argmax(jnp.where(good, key, -jnp.inf), axis=-1)
    want = jnp.take_along_axis(first_vel, best[:, None, None], axis=1)[:, 0]
    return jnp.any(good, axis=-1), want.reshape(a, 2)


def dash_keeps_ball(
    pos, vel, body, effort, ball_pos, ball_vel, opp_pos, opp_vel, opp_valid, opp_reach, params: EnvParams
):
    """``Body_Dribble2008::canKickAfterDash``: bool [A], a full dash along the body leaves the
    ball kickable next cycle (0.2 m and half the noise inside the kickable area, outside the
    collision distance, within 150 degrees of the body), no defender reaches the ball next cycle
    and none is within its kickable area + 0.1 m plus one full dash of the ball's next position
    (in place of librcsc's tackle and control-area checks). Shapes as :func:`keep_dribble`."""
    ball1 = ball_pos + ball_vel
    in_pitch = (jnp.abs(ball1[0]) <= params.pitch_half_length - 0.2) & (
        jnp.abs(ball1[1]) <= params.pitch_half_width - 0.2
    )
    u = unit(body)
    v = vel + (params.max_power * params.dash_power_rate * effort)[:, None] * u
    v = v * jnp.minimum(1.0, params.player_speed_max / jnp.maximum(length(v), 1e-6))[:, None]
    me1 = pos + v
    rel = ball1 - me1
    d = length(rel)
    noise = 0.5 * (length(v) * params.player_rand + length(ball_vel) * params.ball_rand)
    ahead = jnp.abs(norm_angle(angle_of(rel) - body)) < 150.0 * DEG
    kept = ahead & (d < params.kickable_area - noise - 0.2) & (d - noise > params.player_size + params.ball_size)
    one_dash = params.max_power * params.dash_power_rate
    near = jnp.any(opp_valid & (length(opp_pos + opp_vel - ball1) < params.kickable_area + 0.1 + one_dash))
    return kept & in_pitch & (opp_reach > 1.0) & ~near
