"""agent2d-like skills shared by the defense, the attackers' high-level actions and the demonstrator.

Each skill is written once here: go to a point (``Body_GoToPoint``), the intercept point on the
decaying ball path (``Body_Intercept``), kicking the ball to a wanted velocity (one cycle of
``Body_SmartKick``), the shot course (``ShootGenerator``), the pass course
(``Bhv_ForcePass``, 5.2), the dribble kick (5.3) and the agent2d formation point (6.3).
Shapes are per lane; functions broadcast over leading player axes where noted.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from dcdac_jax.soccer import formation
from dcdac_jax.soccer.params import EnvParams, unit
from dcdac_jax.soccer.physics import DASH, KICK, NONE, TURN, angle_of, dot, kick_efficiency, length, norm_angle

PI = math.pi
INTERCEPT_HORIZON = 30  # cycles of the ball path searched by ``intercept`` (0.94**30 = 0.16)
PATH_SAMPLES = 6  # points sampled on a shot/pass course by ``course_margin``
SHOT_TARGETS = 7  # candidate targets on the goal mouth (agent2d: 25)
NEVER = 1e3  # "cycles" for a point the ball never reaches
COS_30 = math.cos(math.pi / 6)


# ----------------------------------------------------------------------------- moving
def go_to_point(pos, vel, body, effort, target, dist_thr, max_power, params: EnvParams):
    """``Body_GoToPoint``: turn toward the target, else dash forward with the power needed.

    Shapes: pos, vel, target [..., 2]; body, effort, dist_thr, max_power [...] (broadcast).
    Uses the player's inertia end point pos + vel / (1 - player_decay). Within dist_thr: no-op.
    Returns (kind, power, direction) arrays [...].
    """
    inertia = pos + vel / (1.0 - params.player_decay)
    rel = target - inertia
    dist = length(rel)
    diff = norm_angle(angle_of(rel) - body)
    angle_thr = jnp.maximum(15.0 * PI / 180.0, jnp.arcsin(jnp.clip(dist_thr / jnp.maximum(dist, 1e-6), 0.0, 1.0)))
    need_turn = jnp.abs(diff) > angle_thr
    speed = length(vel)
    moment = jnp.clip(diff * (1.0 + params.inertia_moment * speed), -PI, PI)
    forward = dot(vel, unit(body))
    want_accel = jnp.clip(jnp.minimum(dist, params.player_speed_max) - forward, 0.0, params.player_accel_max)
    power = jnp.minimum(max_power, want_accel / (jnp.maximum(effort, 1e-3) * params.dash_power_rate))
    arrived = dist < dist_thr
    kind = jnp.where(arrived, NONE, jnp.where(need_turn, TURN, DASH)).astype(jnp.int32)
    power = jnp.where(need_turn, moment, power)
    return kind, jnp.where(arrived, 0.0, power), jnp.zeros_like(power)


def face_point(pos, body, target):
    """Turn toward a point: (kind, power=moment, direction) for a player at rest-ish."""
    diff = norm_angle(angle_of(target - pos) - body)
    kind = jnp.where(jnp.abs(diff) > 10.0 * PI / 180.0, TURN, NONE).astype(jnp.int32)
    return kind, diff, jnp.zeros_like(diff)


def path_travel(t, params: EnvParams):
    """Distance travelled after ``t`` cycles of free motion, in units of the ball's velocity:
    ``(1 - decay^t) / (1 - decay)`` [...] for cycles ``t`` [...] (float)."""
    return (1.0 - params.ball_decay**t) / (1.0 - params.ball_decay)


def ball_path(ball_pos, ball_vel, params: EnvParams, horizon: int = INTERCEPT_HORIZON):
    """Ball positions after 1..horizon cycles of free motion: [horizon, 2]."""
    t = jnp.arange(1, horizon + 1, dtype=jnp.float32)
    return ball_pos + path_travel(t, params)[:, None] * ball_vel


def reach_cycles(pos, vel, body, points, radius, params: EnvParams):
    """Cycles a player needs to get within ``radius`` of each point (agent2d-style estimate).

    pos, vel [2], body [], points [N, 2], radius [] or [N]. One turn cycle is added when the
    point lies more than 30 degrees off the body; running speed is 1.0 m/cycle (full dash).
    Trigonometry-free (a dot product against the heading) because this runs for every player
    and every point of the ball path each cycle.
    """
    rel = points - (pos + vel)
    d = length(rel)
    dist = jnp.maximum(0.0, d - radius)
    heading = unit(body)
    off = dot(rel, heading) < COS_30 * d
    run_speed = params.dash_power_rate * params.max_power / (1.0 - params.player_decay)  # 1.0 m/cycle
    return dist / run_speed + jnp.where(off & (dist > 0), 1.0, 0.0)


def intercept(pos, vel, body, ball_pos, ball_vel, params: EnvParams):
    """``Body_Intercept``: the first point of the ball's decaying path the player can reach.

    Per player: pos, vel [2], body []. Returns (point [2], cycles []), where cycles is the ball
    time of that point (or the last searched point's reach time when none is reachable in time).
    """
    path = ball_path(ball_pos, ball_vel, params)
    need = reach_cycles(pos, vel, body, path, params.kickable_area * 0.8, params)
    t = jnp.arange(1, INTERCEPT_HORIZON + 1, dtype=jnp.float32)
    # the first reachable ball time as a min (an argmax is a slow two-value reduction on CPU),
    # its point from the path's closed form rather than a gather
    first = jnp.min(jnp.where(need <= t, t, jnp.inf))
    any_ok = jnp.isfinite(first)
    first = jnp.where(any_ok, first, float(INTERCEPT_HORIZON))
    point = ball_pos + path_travel(first, params) * ball_vel
    cycles = jnp.where(any_ok, first, need[-1])
    kickable_now = length(ball_pos - pos) <= params.kickable_area
    point = jnp.where(kickable_now, ball_pos, point)
    cycles = jnp.where(kickable_now, 0.0, cycles)
    return point, cycles


def intercept_all(state, params: EnvParams):
    """``intercept`` for every player of a lane: (points [P, 2], cycles [P])."""
    return jax.vmap(intercept, in_axes=(0, 0, 0, None, None, None))(
        state.player_pos, state.player_vel, state.player_body, state.ball_pos, state.ball_vel, params
    )


# ----------------------------------------------------------------------------- kicking
def kick_to_velocity(player_pos, body, ball_pos, ball_vel, want_vel, params: EnvParams):
    """One cycle of ``Body_SmartKick``: power/direction that best turn ball_vel into want_vel.

    Returns (power [], direction []) for a KICK; the power is capped at max_power, so a wanted
    change larger than one kick can give is approached in its direction (repeat next cycle).
    """
    _, eff, _, _ = kick_efficiency(player_pos, body, ball_pos, params)
    need = want_vel - ball_vel
    power = jnp.minimum(params.max_power, length(need) / jnp.maximum(eff, 1e-6))
    return power, norm_angle(angle_of(need) - body)


def ball_travel_cycles(dist, speed, params: EnvParams):
    """Cycles for a ball kicked at ``speed`` to cover ``dist`` (NEVER when it stops short)."""
    frac = 1.0 - dist * (1.0 - params.ball_decay) / jnp.maximum(speed, 1e-6)
    cycles = jnp.log(jnp.maximum(frac, 1e-6)) / jnp.log(params.ball_decay)
    return jnp.where(frac > 1e-6, cycles, NEVER)


def course_margin(start, targets, speeds, opp_pos, opp_vel, opp_radius, opp_valid, params: EnvParams):
    """Safety of kick courses: min over opponents and path samples of (opponent time - ball time).

    start [2]; targets [K, 2]; speeds [K]; opp_pos, opp_vel [O, 2]; opp_radius, opp_valid [O].
    Returns [K]; positive = no opponent reaches the ball on the way (the opponent check of agent2d's
    ``ShootGenerator`` / ``StrictCheckPassGenerator``).
    Written on x / y components with an explicit [K, S, O] layout (fast on CPU).
    """
    frac = jnp.arange(1, PATH_SAMPLES + 1, dtype=jnp.float32) / PATH_SAMPLES  # [S]
    dx, dy = targets[:, 0] - start[0], targets[:, 1] - start[1]  # [K]
    px = start[0] + frac[None, :] * dx[:, None]  # [K, S]
    py = start[1] + frac[None, :] * dy[:, None]
    t_ball = ball_travel_cycles(frac[None, :] * jnp.sqrt(dx * dx + dy * dy)[:, None], speeds[:, None], params)
    run_speed = params.dash_power_rate * params.max_power / (1.0 - params.player_decay)
    ox = opp_pos[:, 0] + opp_vel[:, 0]  # [O]
    oy = opp_pos[:, 1] + opp_vel[:, 1]
    ex, ey = px[..., None] - ox, py[..., None] - oy  # [K, S, O]
    t_opp = jnp.maximum(0.0, jnp.sqrt(ex * ex + ey * ey) - opp_radius) / run_speed + 1.0
    margin = jnp.where(opp_valid, t_opp - t_ball[..., None], NEVER)
    return jnp.min(margin, axis=(1, 2), initial=NEVER)


def opponent_radius(opp_pos, is_goalie, params: EnvParams):
    """Control radius used against a course: goalie catch reach inside its box, else kickable."""
    in_box = (opp_pos[:, 0] >= params.penalty_area_x) & (jnp.abs(opp_pos[:, 1]) <= params.penalty_area_half_width)
    return jnp.where(is_goalie & in_box, params.catch_dist + 0.05, params.kickable_area)


def shot_target(ball_pos, opp_pos, opp_vel, opp_valid, is_goalie, params: EnvParams):
    """Best shot course on the goal mouth (agent2d ``ShootGenerator``, simplified to one speed, 3.0).

    Returns (target [2], margin [], score []): margin > 0 means no defender reaches the ball first.
    Score prefers safe courses, then the side far from the goalie, then central targets.
    """
    gx = params.pitch_half_length
    post_dist = length(ball_pos - jnp.array([gx, params.goal_half_width]))
    post_dist = jnp.minimum(post_dist, length(ball_pos - jnp.array([gx, -params.goal_half_width])))
    m = jnp.minimum(1.5, 0.6 + 0.042 * post_dist)
    ys = jnp.linspace(-1.0, 1.0, SHOT_TARGETS) * (params.goal_half_width - m)
    targets = jnp.stack([jnp.full_like(ys, gx), ys], axis=-1)  # [K, 2]
    radius = opponent_radius(opp_pos, is_goalie, params)
    speeds = jnp.full((SHOT_TARGETS,), params.ball_speed_max)
    margins = course_margin(ball_pos, targets, speeds, opp_pos, opp_vel, radius, opp_valid, params)
    # angle between course and the goalie direction (goalie_rate of 5.1, sigma^2 = 100 deg^2);
    # dtheta^2 from 2 (1 - cos dtheta), exact to second order and free of atan2
    g_dir = jnp.sum(jnp.where((is_goalie & opp_valid)[:, None], opp_pos, 0.0), axis=0) - ball_pos
    has_goalie = jnp.any(is_goalie & opp_valid)
    t_dir = targets - ball_pos
    cos_t = dot(t_dir, g_dir) / jnp.maximum(length(t_dir) * length(g_dir), 1e-6)
    dtheta2 = 2.0 * (1.0 - cos_t) * (180.0 / PI) ** 2
    goalie_rate = jnp.where(has_goalie, 1.0 - jnp.exp(-dtheta2 / 200.0), 1.0)
    y_rate = jnp.exp(-(jnp.maximum(0.0, jnp.abs(ys) - 4.0) ** 2) / (2 * 5.51**2))
    score = jnp.where(margins > 0, 100.0, 0.0) + jnp.clip(margins, -10, 10) + goalie_rate * y_rate
    best = jnp.argmax(score)
    return targets[best], margins[best], score[best]


def pass_speed(dist, params: EnvParams, end_speed: float = 1.5):
    """First speed so the ball arrives with ``end_speed`` (Bhv_ForcePass, 5.2), capped."""
    return jnp.clip(end_speed + dist * (1.0 - params.ball_decay), 0.5, params.ball_speed_max)


def pass_target(ball_pos, mate_pos, mate_vel, mate_valid, opp_pos, opp_vel, opp_valid, is_goalie, params: EnvParams):
    """Best direct pass (agent2d ``StrictCheckPassGenerator``, direct receive points only).

    mate_* [T, ...] candidate receivers (self excluded by ``mate_valid``). Returns
    (receiver index [], point [2], speed [], margin [], score []). With no safe lane the best
    scored receiver still gets a forced pass (HFO's behaviour); with no receiver, score = -inf.
    """
    points = mate_pos + mate_vel
    dist = length(points - ball_pos)
    speed = pass_speed(dist, params)
    radius = opponent_radius(opp_pos, is_goalie, params)
    margins = course_margin(ball_pos, points, speed, opp_pos, opp_vel, radius, opp_valid, params)
    opp_d = jnp.min(jnp.where(opp_valid[None, :], length(points[:, None] - opp_pos[None]), 60.0), axis=1, initial=60.0)
    gain = points[:, 0] - ball_pos[0]
    score = (
        jnp.where(margins > 0, 1000.0, 0.0)
        + 100.0 * (0.99 ** jnp.maximum(0.0, 30.0 - opp_d)) * (0.98 ** jnp.maximum(0.0, 30.0 - gain))
        + jnp.clip(margins, -10, 10)
    )
    ok = mate_valid & (dist >= 3.0) & (dist <= 40.0)
    score = jnp.where(ok, score, -jnp.inf)
    best = jnp.argmax(score)
    return best, points[best], speed[best], margins[best], score[best]


def dribble_velocity(player_pos, player_vel, ball_pos, direction, params: EnvParams, speed: float = 1.0):
    """Wanted ball velocity [..., 2] for a short dribble kick along ``direction`` (radians, 5.3).

    The ball rolls along the line through the player at ``speed`` m/cycle (a full-dash player
    keeps up for ~8 cycles), its sideways offset from that line is removed over 3 cycles, and
    it lands at least 0.8 m ahead of the player's next position (no collision).
    """
    u = unit(direction)
    rel = ball_pos - player_pos
    ahead = dot(rel, u)
    lateral = rel - ahead[..., None] * u
    lead = dot(player_vel, u)
    along = jnp.maximum(speed, 0.8 + lead - ahead)
    return along[..., None] * u - lateral / 3.0


def dribble_rolling(player_pos, ball_pos, ball_vel, direction, min_speed=0.5):
    """True when a dribbled ball already rolls ahead along ``direction`` at ``min_speed`` m/cycle
    or more: chase, don't kick."""
    u = unit(direction)
    ahead = dot((ball_pos - player_pos), u)
    return (ahead > 0.3) & (dot(ball_vel, u) >= min_speed)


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


def kick_command(player_pos, body, ball_pos, ball_vel, want_vel, params: EnvParams):
    """(kind, power, direction) of a KICK toward a wanted ball velocity."""
    power, direction = kick_to_velocity(player_pos, body, ball_pos, ball_vel, want_vel, params)
    return jnp.int32(KICK), power, direction


# ----------------------------------------------------------------------------- formation
# Linear fits of agent2d's normal-formation.conf, team frame (own goal at -52.5).
# FORMATION[unum, half, coord] = (const, coef_bx, coef_by); half 0: ball x <= 0, 1: ball x > 0.
_F = np.zeros((12, 2, 2, 3), np.float32)
_F[1] = [[[-50.0, 0, 0], [0, 0, 0]], [[-50.0, 0, 0], [0, 0, 0]]]
_F[2] = [[[-12.3, 0.73, 0.0], [-6.45, -0.07, 0.35]], [[-13.2, 0.31, 0.05], [-6.9, 0.0, 0.30]]]
_F[4] = [[[-10.7, 0.78, 0.02], [-18.45, -0.20, 0.32]], [[-7.1, 0.32, 0.12], [-18.0, 0.0, 0.30]]]
_F[6] = [[[-6.9, 0.74, 0.0], [-0.2, 0.0, 0.44]], [[-5.3, 0.63, 0.0], [-0.2, 0.0, 0.50]]]
_F[7] = [[[-1.8, 0.77, 0.05], [-12.5, -0.07, 0.36]], [[-0.2, 0.78, 0.15], [-12.7, 0.12, 0.45]]]
_F[9] = [[[7.1, 0.58, -0.06], [-26.2, -0.09, 0.21]], [[10.0, 0.75, 0.0], [-27.4, 0.32, 0.29]]]
_F[11] = [[[8.8, 0.67, 0.0], [-0.3, 0.0, 0.33]], [[14.7, 0.61, 0.0], [-0.25, 0.0, 0.56]]]
for _a, _b in ((2, 3), (4, 5), (7, 8), (9, 10)):  # mirror pairs: f_b(bx, by) = M f_a(bx, -by)
    _F[_b] = _F[_a] * np.array([[1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]], np.float32)
FORMATION = _F


def formation_point(unum, ball_pos, offense: bool, params: EnvParams):
    """agent2d formation point (global frame) of player ``unum`` [...] for the ball position [2]:
    agent2d's Delaunay formation with ``params.agent2d_formation``, else the linear fit.

    ``offense``: the left team (team frame = global); else the right team (team frame = -global).
    """
    sign = 1.0 if offense else -1.0
    b = sign * ball_pos
    half = (b[0] > 0).astype(jnp.int32)
    coef = jnp.asarray(FORMATION)[unum, half]  # [..., 2, 3]
    feats = jnp.stack([jnp.ones_like(b[0]), b[0], b[1]])
    p = jnp.sum(coef * feats, axis=-1)  # [..., 2]
    p = jnp.where(params.agent2d_formation, formation.home_position(unum, b), p)
    lim = jnp.array([params.pitch_half_length, params.pitch_half_width])
    return sign * jnp.clip(p, -lim, lim)


def offside_line(def_pos, def_valid, params: EnvParams):
    """x of the second-deepest defender (the offside line; 52.5 with fewer than two)."""
    xs = jnp.where(def_valid, def_pos[:, 0], -jnp.inf)
    if xs.shape[0] < 2:
        return jnp.float32(params.pitch_half_length)
    second = jnp.max(xs.at[jnp.argmax(xs)].set(-jnp.inf))  # two maxima: no sort (lax.top_k sorts)
    return jnp.where(jnp.isfinite(second), second, params.pitch_half_length)
