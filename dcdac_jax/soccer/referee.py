"""HFO referee (``HFORef::analyse``), evaluated once per cycle after movement.

Checks, in order, on the state after the cycle: GOAL (the segment prev -> ball crosses
x = 52.5 + ball_size with |y| <= goal_half_width + goal_post_radius); OUT_OF_BOUNDS (the
*previous* ball position outside 0 <= x <= 52.5, |y| <= 34, HFO's one-cycle lag);
CAPTURED_BY_DEFENSE (the turnover counter reached ``turnover_cycles``); OUT_OF_TIME (ball
untouched for more than ``max_untouched_time`` cycles). Then possession is updated, and the
goalkeeper having the ball (within kickable_area, or within catch_dist inside its penalty box,
agent2d's catch) is an immediate CAPTURED_BY_DEFENSE. Finally the clock: an episode that
reaches ``max_trial_time`` cycles without another outcome is OUT_OF_TIME and *truncated*;
every other end is a *termination*.
"""

from __future__ import annotations

import jax.numpy as jnp

from dcdac_jax.soccer.params import EnvParams, Scenario
from dcdac_jax.soccer.physics import length

IN_PLAY, GOAL, CAPTURED_BY_DEFENSE, OUT_OF_BOUNDS, OUT_OF_TIME = 0, 1, 2, 3, 4
OUTCOME_NAMES = ("IN_PLAY", "GOAL", "CAPTURED_BY_DEFENSE", "OUT_OF_BOUNDS", "OUT_OF_TIME")
NUM_OUTCOMES = len(OUTCOME_NAMES)


def crossed_goal(prev, ball, params: EnvParams):
    """``Referee::crossGoalLine`` for the attacked goal: bool []."""
    line = params.pitch_half_length + params.ball_size
    dx = ball[0] - prev[0]
    crossed = (prev[0] <= line) & (ball[0] > line)
    frac = (line - prev[0]) / jnp.where(jnp.abs(dx) > 1e-9, dx, 1e-9)
    y = prev[1] + frac * (ball[1] - prev[1])
    return crossed & (jnp.abs(y) <= params.goal_half_width + params.goal_post_radius)


def in_hfo_area(p, params: EnvParams):
    return (p[0] >= 0.0) & (p[0] <= params.pitch_half_length) & (jnp.abs(p[1]) <= params.pitch_half_width)


def analyse(state, params: EnvParams, sc: Scenario):
    """Referee after a cycle (state.time already advanced).

    Returns (state with possession counters updated, outcome int32, terminated, truncated).
    """
    a, d = sc.num_offense, sc.num_defense
    ball, prev = state.ball_pos, state.prev_ball_pos
    goal = crossed_goal(prev, ball, params)
    oob = ~in_hfo_area(prev, params)
    captured = state.turnover >= params.turnover_cycles
    untouched_out = state.untouched > params.max_untouched_time

    dist = length(state.player_pos - ball)  # [P]
    near = dist <= params.kickable_area
    off_near = jnp.any(near[:a])
    def_near = jnp.any(near[a:]) if d > 0 else jnp.bool_(False)
    if sc.has_goalie:
        in_box = (ball[0] >= params.penalty_area_x + 1.0) & (jnp.abs(ball[1]) <= params.penalty_area_half_width - 1.0)
        goalie_has = near[a] | (in_box & (dist[a] <= params.catch_dist))
    else:
        goalie_has = jnp.bool_(False)
    untouched = jnp.where(off_near | def_near, 0, state.untouched + 1)
    turnover = jnp.where(off_near, 0, jnp.where(def_near, state.turnover + 1, state.turnover))
    # holder: nearest attacker within reach if any, else the nearest defender within reach
    off_idx = jnp.argmin(jnp.where(near[:a], dist[:a], jnp.inf))
    def_idx = a + jnp.argmin(jnp.where(near[a:], dist[a:], jnp.inf)) if d > 0 else jnp.int32(-1)
    holder = jnp.where(off_near, off_idx, jnp.where(def_near, def_idx, state.holder)).astype(jnp.int32)

    outcome = jnp.select(
        [goal, oob, captured, untouched_out, goalie_has],
        [GOAL, OUT_OF_BOUNDS, CAPTURED_BY_DEFENSE, OUT_OF_TIME, CAPTURED_BY_DEFENSE],
        IN_PLAY,
    ).astype(jnp.int32)
    clock = state.time >= params.max_trial_time
    truncated = (outcome == IN_PLAY) & clock
    outcome = jnp.where(truncated, OUT_OF_TIME, outcome)
    terminated = (outcome != IN_PLAY) & ~truncated
    state = state.replace(
        untouched=untouched.astype(jnp.int32), turnover=turnover.astype(jnp.int32), holder=holder, prev_ball_pos=ball
    )
    return state, outcome, terminated, truncated
