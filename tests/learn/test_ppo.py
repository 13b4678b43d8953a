"""The IPPO learner (dcdac_jax/learn/ppo.py) on a hand-made trajectory."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from learnhelpers import tiny

from dcdac_jax.learn import ppo
from dcdac_jax.learn.networks import ActorCritic, apply_agents, log_prob_entropy
from dcdac_jax.learn.optim import make_optimizer
from dcdac_jax.rollout import Transition

T, L, A, D = 4, 8, 2, 5


def _setup():
    cfg = tiny(algo="ippo", num_lanes=L, num_workers=2, ppo_epochs=2, ppo_minibatches=2)
    net = ActorCritic(hidden=(16,), num_actions=12)
    k = jax.random.split(jax.random.key(4), 6)
    params = jax.vmap(lambda kk: net.init(kk, jnp.zeros((1, D))))(jax.random.split(k[0], A))
    obs = jax.random.uniform(k[1], (T, L, A, D), minval=-1, maxval=1)
    last = jax.random.uniform(k[2], (L, A, D), minval=-1, maxval=1)
    action = jax.random.randint(k[3], (T, L, A), 0, 12)
    logits, values = apply_agents(net, params, obs)
    logp, _ = log_prob_entropy(logits, action)  # behaviour = current parameters
    traj = Transition(
        obs=obs,
        action=action,
        reward=jax.random.normal(k[4], (T, L, A)),
        terminated=jnp.zeros((T, L), bool).at[2, 1].set(True),
        truncated=jnp.zeros((T, L), bool),
        outcome=jnp.zeros((T, L), jnp.int32),
        final_obs=obs,
        logp=logp,
        value=values,
    )
    return cfg, net, params, traj, last


def test_ppo_update_metrics_and_on_policy_start():
    cfg, net, params, traj, last = _setup()
    opt = make_optimizer(1e-3, 40.0)
    new, _, aux = jax.jit(lambda p, o, k: ppo.update(cfg, net, opt, p, o, traj, last, None, None, k))(
        params, opt.init(params), jax.random.key(0)
    )
    assert set(aux) == {
        "loss_total",
        "loss_pg",
        "loss_value",
        "entropy",
        "grad_norm",
        "mean_abs_log_rho",
        "max_abs_log_rho",
        "mean_rho",
    }
    # 4 minibatch steps (2 epochs x 2): the ratio starts at 1 and drifts only by the small steps
    assert 0.0 < float(aux["mean_abs_log_rho"]) < 0.05 and float(aux["max_abs_log_rho"]) < 0.2
    assert abs(float(aux["mean_rho"]) - 1.0) < 0.05
    entropy = float(jnp.mean(log_prob_entropy(apply_agents(net, params, traj.obs)[0], traj.action)[1]))
    np.testing.assert_allclose(float(aux["entropy"]), entropy, rtol=0.05)  # near the initial policy's
    moved = max(float(jnp.max(jnp.abs(a - b))) for a, b in zip(jax.tree.leaves(new), jax.tree.leaves(params)))
    assert 0 < moved <= 4 * 1e-3 * 3.2  # Adam moves a weight by at most ~(1 - b1) / sqrt(1 - b2) lr per step
