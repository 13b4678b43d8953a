"""Shared helpers of the simulator tests: one jitted step/reset for every test file (one compile
per scenario), and building a state with a given placement."""

import jax
import jax.numpy as jnp

from dcdac_jax.soccer import Env
from dcdac_jax.soccer.reward import shaping_features

_STEP = jax.jit(Env.step, static_argnums=0)
RESET = jax.jit(Env.reset, static_argnums=0)


def canon(tree):
    """Leaves as plain (not weakly typed) arrays: one compile per scenario, whatever built the state."""
    return jax.tree.map(lambda x: jnp.array(x, dtype=jnp.asarray(x).dtype), tree)


def STEP(env, key, state, actions, params):
    return _STEP(env, key, canon(state), actions, params)


def place(env, params, ball, ball_vel=(0.0, 0.0), players=None, vel=None, body=None, **fields):
    """A state with the given placement; referee and reward memory made consistent with it."""
    _, s = RESET(env, jax.random.PRNGKey(0), params)
    n = env.num_players
    ball = jnp.asarray(ball, jnp.float32)
    s = s.replace(
        ball_pos=ball,
        prev_ball_pos=ball,
        ball_vel=jnp.asarray(ball_vel, jnp.float32),
        player_pos=jnp.asarray(players, jnp.float32) if players is not None else s.player_pos,
        player_vel=jnp.asarray(vel, jnp.float32) if vel is not None else jnp.zeros((n, 2)),
        player_body=jnp.asarray(body, jnp.float32) if body is not None else jnp.zeros((n,)),
        **fields,
    )
    prox, kick, bg = shaping_features(s, params, env.scenario)
    return s.replace(prev_ball_prox=prox, prev_kickable=kick, prev_ball_goal=bg)
