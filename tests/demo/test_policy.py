"""The scripted demonstrator: valid actions, calibrated goal rate, almost no kick faults."""

import chex
import jax
import jax.numpy as jnp
import pytest

from dcdac_jax.demo import scripted_actions
from dcdac_jax.evaluate import evaluate, scripted_policy
from dcdac_jax.soccer import make_env
from dcdac_jax.soccer.actions import AUTOPASS, SHOOT, random_policy


@pytest.fixture(scope="module")
def env2v2():
    return make_env("2v2")


@pytest.fixture(scope="module")
def scripted_batch(env2v2):
    """The demonstrator over a batch of 64 lanes: one compile shared by the tests."""
    return jax.jit(jax.vmap(lambda s: scripted_actions(None, s, env2v2.default_params, env2v2)))


def test_actions_valid_and_batched(env2v2, scripted_batch):
    env = env2v2
    keys = jax.random.split(jax.random.key(0), 64)
    _, states = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, env.default_params)
    acts = scripted_batch(states)
    chex.assert_shape(acts, (64, env.num_agents))
    assert acts.dtype == jnp.int32
    assert bool(jnp.all((acts >= 0) & (acts < env.num_actions)))


def test_kick_actions_only_with_the_ball(env2v2, scripted_batch):
    """AUTOPASS / SHOOT are chosen only when the attacker can kick (the rule checks kickable)."""
    env = env2v2
    p = env.default_params
    keys = jax.random.split(jax.random.key(1), 64)
    _, s = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, p)
    # put the ball at attacker 0's feet in every lane, 12 m from goal: it must shoot or pass
    s = s.replace(ball_pos=s.player_pos[:, 0] + jnp.array([0.5, 0.0]))
    s = s.replace(
        player_pos=s.player_pos.at[:, 0].set(jnp.array([40.0, 0.0])),
        ball_pos=jnp.broadcast_to(jnp.array([40.5, 0.0]), (64, 2)),
    )
    acts = scripted_batch(s)
    assert bool(jnp.all((acts[:, 0] == SHOOT) | (acts[:, 0] == AUTOPASS)))


@pytest.mark.slow
def test_goal_rate_calibrated_and_beats_random(env2v2):
    """A few hundred episodes: inside a band a broken policy fails; random almost never scores.

    Calibration target (paper Table 2): 52% in 2v2, +-8 points; the band here is wider only by
    the sampling error of 400 episodes (95% half-width ~5 points).
    """
    env = env2v2
    res = evaluate(env, scripted_policy(env, env.default_params), 400, jax.random.key(7), lanes=128)
    lo, hi = res.ci95
    assert 0.36 <= res.goal_rate <= 0.68, res
    assert hi >= 0.44 and lo <= 0.60, res  # the interval overlaps the paper's band
    assert res.kick_fault_rate <= 0.01, res  # stated bound: < 1% of agent-steps
    rnd = evaluate(env, random_policy(env.num_agents), 200, jax.random.key(8), lanes=128)
    assert rnd.goal_rate < 0.05, rnd
    assert res.goal_rate > rnd.goal_rate + 0.3
