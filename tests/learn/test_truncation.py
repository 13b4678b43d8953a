"""Truncated steps bootstrap from V(final_obs) (dcdac_jax/learn/truncation.py), terminal ones do not."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from learnhelpers import tiny

from dcdac_jax.learn import dcdac
from dcdac_jax.learn.networks import ActorCritic, apply_agents, log_prob_entropy
from dcdac_jax.learn.truncation import bootstrapped_rewards, final_values
from dcdac_jax.rollout import Transition

T, L, A, D = 3, 2, 2, 7


def _setup():
    cfg = tiny(algo="impala")
    net = ActorCritic(hidden=(16,), num_actions=12)
    k = jax.random.split(jax.random.PRNGKey(5), 4)
    params = jax.jit(jax.vmap(lambda kk: net.init(kk, jnp.zeros((1, D)))))(jax.random.split(k[0], A))
    obs = jax.random.normal(k[1], (T, L, A, D))
    final = jax.random.normal(k[2], (T, L, A, D))
    last = jax.random.normal(k[3], (L, A, D))
    return cfg, net, params, obs, final, last


def _targets(cfg, net, params, traj, last):
    rewards, discounts = bootstrapped_rewards(traj, final_values(net, params, traj), cfg.gamma)
    obs_all = jnp.concatenate([traj.obs, last[None]], axis=0)
    return dcdac.rl_terms(cfg, net, params, obs_all, traj, rewards, discounts).vtrace.vs


def test_bootstrapped_rewards_hand_worked():
    reward = jnp.ones((2, 1, 1))
    traj = Transition(
        obs=None,
        action=None,
        reward=reward,
        terminated=jnp.array([[False], [True]]),
        truncated=jnp.array([[True], [True]]),
        outcome=None,
    )
    r, d = bootstrapped_rewards(traj, jnp.full((2, 1, 1), 2.0), 0.5)
    # step 0 truncated: 1 + 0.5 * 2, discount 0; step 1 terminated (and truncated): no bootstrap
    np.testing.assert_allclose(np.asarray(r)[:, 0, 0], [2.0, 1.0])
    np.testing.assert_allclose(np.asarray(d)[:, 0, 0], [0.0, 0.0])


def test_truncation_bootstraps_final_obs():
    cfg, net, params, obs, final, last = _setup()
    trunc = jnp.zeros((T, L), bool).at[1, 0].set(True)
    term = jnp.zeros((T, L), bool).at[1, 1].set(True)
    action = jnp.zeros((T, L, A), jnp.int32)

    @jax.jit
    def run(params):
        logits, _ = apply_agents(net, params, obs)
        logp, _ = log_prob_entropy(logits, action)  # pi == mu: rho = 1, vs = n-step return
        traj = Transition(
            obs=obs,
            action=action,
            reward=jnp.zeros((T, L, A)),
            terminated=term,
            truncated=trunc,
            outcome=jnp.zeros((T, L), jnp.int32),
            final_obs=final,
            logp=logp,
        )
        return _targets(cfg, net, params, traj, last), apply_agents(net, params, final)[1]

    vs, v_final = run(params)
    np.testing.assert_allclose(np.asarray(vs[1, 0]), np.asarray(cfg.gamma * v_final[1, 0]), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(vs[1, 1]), 0.0, atol=1e-6)
    np.testing.assert_allclose(np.asarray(vs[0, 0]), np.asarray(cfg.gamma**2 * v_final[1, 0]), rtol=1e-5, atol=1e-6)


def test_final_obs_only_read_at_truncated_steps():
    cfg, net, params, obs, final, last = _setup()
    term = jnp.zeros((T, L), bool).at[1, 1].set(True)

    def targets(final_obs):
        traj = Transition(
            obs=obs,
            action=jnp.zeros((T, L, A), jnp.int32),
            reward=jnp.ones((T, L, A)),
            terminated=term,
            truncated=jnp.zeros((T, L), bool),
            outcome=jnp.zeros((T, L), jnp.int32),
            final_obs=final_obs,
            logp=jnp.zeros((T, L, A)),
        )
        return _targets(cfg, net, params, traj, last)

    vs_nan = jax.jit(targets)(jnp.full_like(final, jnp.nan))
    assert np.all(np.isfinite(np.asarray(vs_nan)))
    np.testing.assert_array_equal(np.asarray(vs_nan), np.asarray(jax.jit(targets)(final)))
