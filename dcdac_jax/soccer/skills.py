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
