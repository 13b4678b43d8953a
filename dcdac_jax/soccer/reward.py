"""Hausknecht & Stone's shaped HFO reward (dqn-hfo ``HFOGameState``), per attacker.

Computed in the low-level features' normalised units (distances x 2 / 85.91) as the original:
  r_move = d(ball proximity)            if nobody holds the ball or I hold it
         + 1 the first time in the episode my kickable flag goes -1 -> +1
  r_kick = 3 * (-d(ball-goal distance)) if I am the holder;
           3 * (-0.2 d(ball-goal))      if a teammate holds it and I already got the kickable bonus
  r_goal = 5 to the last holder, 1 to each teammate, on GOAL
Deltas are taken against the previous cycle (the reset state for the first cycle) and forced
to 0 on the terminal cycle. ``params.sparse_reward`` switches to 1 for a GOAL, else 0.
"""

from __future__ import annotations

import jax.numpy as jnp

from dcdac_jax.soccer.params import EnvParams, Scenario
from dcdac_jax.soccer.physics import length
from dcdac_jax.soccer.referee import GOAL


def shaping_features(state, params: EnvParams, sc: Scenario):
    """(ball proximity [A], kickable +-1 [A], normalised ball-to-goal distance [])."""
    a = sc.num_offense
    d_ball = length(state.player_pos[:a] - state.ball_pos)
    prox = 1.0 - 2.0 * jnp.minimum(d_ball / params.max_hfo_dist, 1.0)
    kickable = jnp.where(d_ball <= params.kickable_area, jnp.float32(1.0), jnp.float32(-1.0))
    goal = jnp.array([params.pitch_half_length, 0.0])
    ball_goal = 2.0 * length(state.ball_pos - goal) / params.max_hfo_dist
    return prox, kickable, ball_goal


def shaped_reward(state, outcome, done, params: EnvParams, sc: Scenario):
    """Reward [A] float32 for the cycle that led to ``state`` (after the referee).

    Reads the shaping memory of the previous cycle from ``state.prev_*`` and returns the state
    with the memory and the kickable-bonus flags updated.
    """
    a = sc.num_offense
    prox, kickable, ball_goal = shaping_features(state, params, sc)
    live = ~done
    d_prox = jnp.where(live, prox - state.prev_ball_prox, 0.0)
    d_kick = jnp.where(live, kickable - state.prev_kickable, 0.0)
    d_bg = jnp.where(live, ball_goal - state.prev_ball_goal, 0.0)
    me = jnp.arange(a)
    holder = state.holder
    i_hold = holder == me
    mate_holds = (holder >= 0) & (holder < a) & ~i_hold
    r_move = jnp.where((holder < 0) | i_hold, d_prox, 0.0)
    bonus = (~state.got_kick_bonus) & (d_kick >= 1.0)
    r_move = r_move + jnp.where(bonus, params.reward_kickable_bonus, 0.0)
    r_kick = params.reward_ball_goal * jnp.where(
        i_hold, -d_bg, jnp.where(mate_holds & state.got_kick_bonus, -0.2 * d_bg, 0.0)
    )
    goal = outcome == GOAL
    r_goal = jnp.where(goal, jnp.where(i_hold, params.reward_goal_scorer, params.reward_goal_teammate), 0.0)
    shaped = r_move + r_kick + r_goal
    sparse = jnp.where(goal, 1.0, 0.0) * jnp.ones((a,))
    reward = jnp.where(params.sparse_reward, sparse, shaped).astype(jnp.float32)
    state = state.replace(
        prev_ball_prox=prox,
        prev_kickable=kickable,
        prev_ball_goal=ball_goal,
        got_kick_bonus=state.got_kick_bonus | bonus,
    )
    return reward, state
