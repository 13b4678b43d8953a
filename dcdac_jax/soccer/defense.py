"""Scripted agent2d-like defense: field defenders and the goalkeeper.

Field defenders: with the ball in the kickable area, hold it (a small kick that keeps it at the
feet, facing away from goal: the HFO referee ends the trial after ``turnover_cycles`` cycles of
control); else the defender fastest to the ball intercepts it when it is not more than
``intercept_slack`` cycles slower than the fastest attacker (or reaches it within 3 cycles);
the others mark the attacker nearest their formation point (within ``mark_radius``) or hold
their agent2d formation point. Goalkeeper: chase when its intercept point lies inside the
penalty box (shrunk 1 m) and it is not more than ``goalie_chase_slack`` cycles slower than the
attackers, or when a shot is heading into the goal; otherwise stand on the line x = 49.8 where
the line from (59.5, 0) to the ball crosses it (``Bhv_GoalieBasicMove``), stepping there once it
is more than ``max(0.5, goalie_move_thr_rate x ball distance)`` metres away.

``EnvParams`` switches put agent2d's own rules in place of these (``params.AGENT2D`` sets them
all): ``agent2d_formation`` (home positions from its Delaunay formation at the ball's point when
the first player reaches it), ``agent2d_chase`` (``Bhv_BasicMove``'s interception rule) and
``agent2d_goalie`` (``Bhv_GoalieChaseBall``'s chase rule).
"""

from __future__ import annotations

import jax.numpy as jnp

from dcdac_jax.soccer import skills
from dcdac_jax.soccer.params import EnvParams, Scenario
from dcdac_jax.soccer.physics import KICK, NONE, PI, Command, length


def goalie_position(ball_pos, params: EnvParams):
    """``Bhv_GoalieBasicMove`` target for a ball at ``ball_pos`` [2] (global frame)."""
    gx = params.pitch_half_length
    back_x = gx + 7.0  # virtual point 7 m behind the goal centre
    line_x = params.goalie_line_x
    y = ball_pos[1] * (back_x - line_x) / jnp.maximum(back_x - ball_pos[0], 1.0)
    lim = params.goal_half_width - 0.5
    y = jnp.clip(y, -lim, lim)
    near_line = (ball_pos[0] > gx - 8.0) & (jnp.abs(ball_pos[1]) > params.goal_half_width + 2.0)
    y = jnp.where(near_line, jnp.sign(ball_pos[1]) * (params.goal_half_width - 0.1), y)
    return jnp.stack([jnp.float32(line_x) + 0.0 * y, y])


def shot_on_goal(ball_pos, ball_vel, params: EnvParams):
    """True when the free-rolling ball will cross the goal line inside the mouth (+0.5 m)."""
    gx = params.pitch_half_length
    end_x = ball_pos[0] + ball_vel[0] / (1.0 - params.ball_decay)
    vx = jnp.where(jnp.abs(ball_vel[0]) > 1e-6, ball_vel[0], 1e-6)
    y_cross = ball_pos[1] + ball_vel[1] / vx * (gx - ball_pos[0])
    return (ball_vel[0] > 0.1) & (end_x >= gx) & (jnp.abs(y_cross) <= params.goal_half_width + 0.5)


def field_chasers(def_pos, d_cyc, att_best, ball, params: EnvParams):
    """agent2d's ``Bhv_BasicMove`` interception rule: the field defenders [D] (goalie first,
    never chosen) that intercept: none while a teammate has the ball in its kickable area, else
    each that reaches the ball within 3 cycles, or first of its team (ties included, the goalie
    counted) and less than 3 cycles after the fastest attacker (``att_best``, cycles).

    ``def_pos`` [D, 2], ``d_cyc`` [D] the defenders' intercept cycles, ``ball`` [2]."""
    d = d_cyc.shape[0]
    me = jnp.eye(d, dtype=bool)
    mate_min = jnp.min(jnp.where(me, jnp.inf, d_cyc[None, :]), axis=1)
    kickable = length(ball - def_pos) <= params.kickable_area
    mate_kickable = jnp.any(~me & kickable[None, :], axis=1)
    field = jnp.arange(d) > 0
    return field & ~mate_kickable & ((d_cyc <= 3.0) | ((d_cyc <= mate_min) & (d_cyc < att_best + 3.0)))


def goalie_chases(state, def_pos, g_pt, g_cyc, att_best, params: EnvParams, a: int):
    """agent2d's ``Bhv_GoalieChaseBall::is_ball_chase_situation`` (global frame, goal at +x):
    near the goal (the ball's next position within 8 m of the line, inside the posts + 3 m) chase
    unless a defender has the ball, or when the attackers are more than 3 cycles faster and within
    7; elsewhere chase a shot it reaches first, or an intercept point inside the penalty box (shrunk
    by 1 m + 10% of the ball's distance) that no defender holds, the attackers do not reach 2
    cycles sooner and no attacker stands 2 m nearer to.

    ``def_pos`` [D, 2] (goalie first), ``g_pt`` [2] / ``g_cyc`` [] the goalie's intercept point and
    cycles, ``att_best`` [] the fastest attacker's cycles, ``a`` the number of attackers (the
    first rows of ``state.player_pos``). Returns bool []."""
    ball, ball_vel = state.ball_pos, state.ball_vel
    gx = params.pitch_half_length
    dist_ball = length(ball - def_pos)  # [D]
    mate_kickable = jnp.any(dist_ball[1:] <= params.kickable_area)
    opp_kickable = jnp.any(length(ball - state.player_pos[:a]) <= params.kickable_area)
    nxt = ball + ball_vel
    danger = (nxt[0] > gx - 8.0) & (jnp.abs(nxt[1]) < params.goal_half_width + 3.0)
    very_near = (dist_ball[0] < 3.0) & (g_cyc <= 3.0)
    outrun = (g_cyc > att_best + 3.0) & (att_best < 7.0)
    chase_danger = ~mate_kickable & (very_near | ~outrun)
    shot = shot_on_goal(ball, ball_vel, params) & (g_cyc < att_best)
    thr = 0.1 * dist_ball[0] + 1.0
    inside = (jnp.abs(g_pt[1]) <= params.penalty_area_half_width - thr) & (g_pt[0] >= params.penalty_area_x + thr)
    opp_nearer = jnp.min(length(state.player_pos[:a] - g_pt)) < length(g_pt - def_pos[0]) - 2.0
    general = inside & ~(mate_kickable & ~opp_kickable) & (att_best > g_cyc - 2.0) & ~opp_nearer
    return jnp.where(danger, chase_danger, shot | general)


def defense_commands(state, icpt_pts, icpt_cyc, params: EnvParams, sc: Scenario) -> Command:
    """Commands for the defense players (goalie first) [D] of one lane.

    ``icpt_pts`` [P, 2] / ``icpt_cyc`` [P]: every player's intercept point and time
    (``skills.intercept_all``), shared with the attackers' actions.
    """
    a, d = sc.num_offense, sc.num_defense
    if d == 0:
        return Command.noop(0)
    pos, vel = state.player_pos[a:], state.player_vel[a:]
    body, effort = state.player_body[a:], state.effort[a:]
    ball = state.ball_pos
    idx = jnp.arange(d)
    field = idx > 0
    att_best = jnp.min(icpt_cyc[:a])
    d_cyc = icpt_cyc[a:]

    # --- field defenders: the fastest one intercepts
    fastest = jnp.argmin(jnp.where(field, d_cyc, jnp.inf))
    chase = field & (idx == fastest) & ((d_cyc <= att_best + params.intercept_slack) | (d_cyc <= 3.0))
    chase = jnp.where(params.agent2d_chase, field_chasers(pos, d_cyc, att_best, ball, params), chase)

    # --- marking / formation for the rest
    lead = jnp.min(icpt_cyc)  # agent2d's Strategy: the ball where the first player reaches it
    ball_then = ball + skills.path_travel(lead, params) * state.ball_vel
    ball_form = jnp.where(params.agent2d_formation, ball_then, ball)
    form = skills.formation_point(jnp.asarray(sc.defense_unums), ball_form, False, params)  # [D, 2]
    att_pos = state.player_pos[:a]
    carrier = jnp.argmin(icpt_cyc[:a])
    markable = jnp.arange(a) != carrier
    dist_fa = length(form[:, None, :] - att_pos[None, :, :])  # [D, A]
    dist_fa = jnp.where(markable[None, :], dist_fa, jnp.inf)
    mark_i = jnp.argmin(dist_fa, axis=1)
    do_mark = jnp.min(dist_fa, axis=1) <= params.mark_radius
    marked = att_pos[mark_i]
    mark_pt = marked + 0.1 * (ball - marked)
    hold_pt = jnp.where(do_mark[:, None], mark_pt, form)

    # --- goalkeeper
    g_pt = icpt_pts[a]
    in_box = (g_pt[0] >= params.penalty_area_x + 1.0) & (jnp.abs(g_pt[1]) <= params.penalty_area_half_width - 1.0)
    g_chase = (in_box & (d_cyc[0] <= att_best + params.goalie_chase_slack)) | shot_on_goal(ball, state.ball_vel, params)
    g_chase = jnp.where(params.agent2d_goalie, goalie_chases(state, pos, g_pt, d_cyc[0], att_best, params, a), g_chase)
    g_home = goalie_position(skills.ball_path(ball, state.ball_vel, params, 3)[-1], params)

    target = jnp.where(chase[:, None], icpt_pts[a:], hold_pt)
    target = target.at[0].set(jnp.where(g_chase, g_pt, g_home))
    chasing = chase.at[0].set(g_chase)
    dist_ball = length(ball - pos)
    thr = jnp.where(chasing, 0.3, jnp.maximum(1.0, 0.1 * dist_ball))
    g_thr = jnp.maximum(0.5, params.goalie_move_thr_rate * dist_ball[0])
    thr = thr.at[0].set(jnp.where(g_chase, 0.3, g_thr))
    kind, power, direction = skills.go_to_point(pos, vel, body, effort, target, thr, params.defense_dash_power, params)
    # arrived: face the ball
    fk, fp, fd = skills.face_point(pos, body, ball)
    arrived = kind == NONE
    kind, power, direction = (
        jnp.where(arrived, fk, kind),
        jnp.where(arrived, fp, power),
        jnp.where(arrived, fd, direction),
    )

    # --- with the ball: hold it at the feet, on the side away from the goal
    side = jnp.sign(pos[:, 1] + 1e-3)
    away = jnp.where(side == 0, PI, side * (3 * PI / 4))  # arctan2(side, -1)
    want = skills.dribble_velocity(pos, vel, ball, away, params, speed=0.0)
    kp, kd = skills.kick_to_velocity(pos, body, ball, state.ball_vel, want, params)
    kickable = dist_ball <= params.kickable_area
    kind = jnp.where(kickable, KICK, kind).astype(jnp.int32)
    power = jnp.where(kickable, kp, power)
    direction = jnp.where(kickable, kd, direction)
    return Command(kind, power, direction)
