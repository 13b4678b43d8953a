"""The DCDAC / IMPALA learner (dcdac_jax/learn/dcdac.py) on hand-made lagged trajectories.

The reference is an independent float64 numpy loop of V-trace (eq. 1) and eqs. 2, 5, 6, 7 with
the importance ratio ``pi / mu`` of the learner's policy ``pi`` over the behaviour ``mu``; the
code under test is the production loss that ``update`` differentiates.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from learnhelpers import tiny

from dcdac_jax.learn import dcdac
from dcdac_jax.learn.networks import ActorCritic, apply_agents
from dcdac_jax.learn.optim import make_optimizer
from dcdac_jax.learn.state import LearnBatch
from dcdac_jax.rollout import Transition

T, L, A, D = 4, 3, 2, 5
GAMMA = 0.9


def _log_softmax(x):
    x = x - x.max(-1, keepdims=True)
    return x - np.log(np.exp(x).sum(-1, keepdims=True))


def reference(logits, values, boot, action, logp_mu, reward, term, rho_bar, c_bar, beta, l_d, c_v, c_e):
    """float64: eq. 1 backward, eq. 2, eq. 5, eq. 6 and eq. 7 (no truncated steps)."""
    lsm = _log_softmax(logits)
    logp = np.take_along_axis(lsm, action[..., None], -1)[..., 0]
    ent = -(np.exp(lsm) * lsm).sum(-1)
    ratio = np.exp(logp - logp_mu)  # pi / mu
    rho, c = np.minimum(rho_bar, ratio), np.minimum(c_bar, ratio)
    disc = GAMMA * (1.0 - term[..., None].astype(np.float64)) * np.ones_like(reward)
    v_next = np.concatenate([values[1:], boot[None]], 0)
    vs = np.zeros_like(values)
    acc = np.zeros_like(boot)
    for t in range(T - 1, -1, -1):
        delta = rho[t] * (reward[t] + disc[t] * v_next[t] - values[t])
        acc = delta + disc[t] * c[t] * acc
        vs[t] = values[t] + acc
    vs_next = np.concatenate([vs[1:], boot[None]], 0)
    pg_adv = rho * (reward + disc * vs_next - values)
    l_pg = -np.mean(logp * pg_adv)
    l_v = np.mean(0.5 * (vs - values) ** 2)
    h = np.mean(ent)
    total = beta * l_d + (1 - beta) * (l_pg + c_v * l_v - c_e * h)
    return dict(loss_pg=l_pg, loss_value=l_v, entropy=h, loss_total=total, mean_rho=np.mean(ratio))


@pytest.fixture(scope="module")
def lagged():
    """A trajectory acted by a stale behaviour policy: ``log mu`` differs from the learner's
    ``log pi`` by up to +-1.5 per step, so some ratios are clipped at 1 and some are well below."""
    cfg = tiny(algo="impala", gamma=GAMMA, rho_bar=1.0, c_bar=1.0)
    net = ActorCritic(hidden=(8,), num_actions=12)
    k = jax.random.split(jax.random.key(7), 8)
    params = jax.jit(jax.vmap(lambda kk: net.init(kk, jnp.zeros((1, D)))))(jax.random.split(k[0], A))
    obs = jax.random.uniform(k[1], (T, L, A, D), minval=-1, maxval=1)
    last = jax.random.uniform(k[2], (L, A, D), minval=-1, maxval=1)
    action = jax.random.randint(k[3], (T, L, A), 0, 12)
    reward = jax.random.normal(k[4], (T, L, A))
    term = jnp.zeros((T, L), bool).at[1, 2].set(True)
    logits, values = apply_agents(net, params, obs)
    logp = jnp.take_along_axis(jax.nn.log_softmax(logits), action[..., None], -1)[..., 0]
    logp_mu = logp + jax.random.uniform(k[5], (T, L, A), minval=-1.5, maxval=1.5)
    traj = Transition(
        obs=obs,
        action=action,
        reward=reward,
        terminated=term,
        truncated=jnp.zeros((T, L), bool),
        outcome=jnp.zeros((T, L), jnp.int32),
        final_obs=obs,
        logp=logp_mu,
    )
    _, boot = apply_agents(net, params, last)
    f64 = lambda x: np.asarray(x, np.float64)  # noqa: E731
    inputs = dict(
        logits=f64(logits),
        values=f64(values),
        boot=f64(boot),
        action=np.asarray(action),
        logp_mu=f64(logp_mu),
        reward=f64(reward),
        term=np.asarray(term),
    )
    return cfg, net, params, traj, last, inputs


def _production_loss(cfg, net, params, traj, last, demo=None, beta=0.0):
    from dcdac_jax.learn.truncation import bootstrapped_rewards, final_values

    rewards, discounts = bootstrapped_rewards(traj, final_values(net, params, traj), cfg.gamma)
    obs_all = jnp.concatenate([traj.obs, last[None]], axis=0)
    return jax.jit(lambda p: dcdac.loss(cfg, net, p, traj, obs_all, rewards, discounts, demo, jnp.float32(beta)))(
        params
    )


def test_loss_matches_float64_vtrace_on_lagged_trajectory(lagged):
    cfg, net, params, traj, last, inputs = lagged
    total, aux = _production_loss(cfg, net, params, traj, last)
    ref = reference(**inputs, rho_bar=cfg.rho_bar, c_bar=cfg.c_bar, beta=0.0, l_d=0.0, c_v=cfg.c_v, c_e=cfg.c_e)
    lsm = _log_softmax(inputs["logits"])
    ratio = np.exp(np.take_along_axis(lsm, inputs["action"][..., None], -1)[..., 0] - inputs["logp_mu"])
    assert (ratio > 1.2).mean() > 0.2 and (ratio < 0.8).mean() > 0.2  # really lagged: clipped and not
    for k in ("loss_pg", "loss_value", "entropy", "loss_total", "mean_rho"):
        np.testing.assert_allclose(float(aux[k]), ref[k], rtol=2e-5, atol=1e-6, err_msg=k)
    assert float(total) == float(aux["loss_total"])
    assert "loss_demo" not in aux  # IMPALA: no demonstration term, no placeholder


def test_inverted_importance_ratio_would_be_caught(lagged):
    """The reference with mu / pi instead of pi / mu is far from the production loss: the test
    above can tell the two apart."""
    cfg, net, params, traj, last, inputs = lagged
    _, aux = _production_loss(cfg, net, params, traj, last)
    lsm = _log_softmax(inputs["logits"])
    logp = np.take_along_axis(lsm, inputs["action"][..., None], -1)[..., 0]
    inverted = dict(inputs, logp_mu=2 * logp - inputs["logp_mu"])  # log mu' - log pi = log pi - log mu
    wrong = reference(**inverted, rho_bar=1.0, c_bar=1.0, beta=0.0, l_d=0.0, c_v=cfg.c_v, c_e=cfg.c_e)
    assert abs(float(aux["loss_pg"]) - wrong["loss_pg"]) > 1e-3
    assert abs(float(aux["loss_value"]) - wrong["loss_value"]) > 1e-4


def test_eq7_fuses_the_demo_loss_with_beta(lagged):
    cfg, net, params, traj, last, inputs = lagged
    cfg = tiny(algo="dcdac", gamma=GAMMA, demo_advantage="return_minus_value")
    k = jax.random.split(jax.random.key(3), 3)
    d_obs = jax.random.uniform(k[0], (6, A, D), minval=-1, maxval=1)
    d_act = jax.random.randint(k[1], (6, A), 0, 12)
    d_ret = jax.random.normal(k[2], (6, A))
    beta = 0.25
    _, aux = _production_loss(cfg, net, params, traj, last, demo=(d_obs, d_act, d_ret), beta=beta)
    logits_d, values_d = apply_agents(net, params, d_obs)
    lsm = _log_softmax(np.asarray(logits_d, np.float64))
    logp_d = np.take_along_axis(lsm, np.asarray(d_act)[..., None], -1)[..., 0]
    l_d = -np.mean(logp_d * (np.asarray(d_ret, np.float64) - np.asarray(values_d, np.float64)))  # eq. 4
    ref = reference(**inputs, rho_bar=1.0, c_bar=1.0, beta=beta, l_d=l_d, c_v=cfg.c_v, c_e=cfg.c_e)
    np.testing.assert_allclose(float(aux["loss_demo"]), l_d, rtol=2e-5, atol=1e-6)
    np.testing.assert_allclose(float(aux["loss_total"]), ref["loss_total"], rtol=2e-5, atol=1e-6)


def test_update_is_one_clipped_adam_step_down_the_loss_gradient(lagged):
    """Adam's first step moves every weight by ~lr against the sign of its gradient; the reported
    gradient norm is the global norm of the loss gradient."""
    cfg, net, params, traj, last, _ = lagged
    lr = 1e-3
    opt = make_optimizer(lr, 40.0)
    new, _, aux = jax.jit(
        lambda p, o: dcdac.make_step(cfg, net, opt)(p, o, LearnBatch(traj, last, None, jnp.float32(0.0)), None)
    )(params, opt.init(params))
    from dcdac_jax.learn.truncation import bootstrapped_rewards, final_values

    rewards, discounts = bootstrapped_rewards(traj, final_values(net, params, traj), cfg.gamma)
    obs_all = jnp.concatenate([traj.obs, last[None]], axis=0)
    grads = jax.grad(lambda p: dcdac.loss(cfg, net, p, traj, obs_all, rewards, discounts, None, 0.0)[0])(params)
    g = np.concatenate([np.ravel(x) for x in jax.tree.leaves(grads)])
    step = np.concatenate([np.ravel(a - b) for a, b in zip(jax.tree.leaves(new), jax.tree.leaves(params))])
    np.testing.assert_allclose(float(aux["grad_norm"]), np.linalg.norm(g), rtol=1e-4)
    big = np.abs(g) > 1e-4
    assert big.mean() > 0.5
    np.testing.assert_allclose(step[big], -lr * np.sign(g[big]), rtol=1e-2)
    assert float(aux["beta_weight"]) == 0.0
