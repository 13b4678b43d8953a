"""The IPPO and DCDAC-PPO learner (dcdac_jax/learn/ppo.py) on a hand-made trajectory."""

from __future__ import annotations

import dataclasses

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from learnhelpers import tiny

from dcdac_jax.learn import ppo
from dcdac_jax.learn.dcdac import demo_loss_of
from dcdac_jax.learn.networks import ActorCritic, apply_agents, log_prob_entropy
from dcdac_jax.learn.optim import apply_gradients, make_optimizer
from dcdac_jax.learn.state import LearnBatch
from dcdac_jax.rollout import Transition

T, L, A, D = 4, 8, 2, 5


def _setup():
    cfg = tiny(algo="ippo", num_lanes=L, num_workers=2, ppo_epochs=2, ppo_minibatches=2)
    net = ActorCritic(hidden=(16,), num_actions=12)
    k = jax.random.split(jax.random.key(4), 6)
    params = jax.jit(jax.vmap(lambda kk: net.init(kk, jnp.zeros((1, D)))))(jax.random.split(k[0], A))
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
    new, _, aux = jax.jit(lambda p, o, k: ppo.make_step(cfg, net, opt)(p, o, LearnBatch(traj, last), k))(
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


def _demo_batches(steps, batch=6, seed=9):
    k = jax.random.split(jax.random.key(seed), 3)
    obs = jax.random.uniform(k[0], (steps, batch, A, D), minval=-1, maxval=1)
    action = jax.random.randint(k[1], (steps, batch, A), 0, 12)
    ret = jax.random.uniform(k[2], (steps, batch, A), minval=0.0, maxval=3.0)
    return obs, action, ret


@pytest.mark.slow
def test_dcdac_ppo_beta_one_is_one_demonstration_step_per_minibatch():
    # beta = 1: eq. (7) leaves only l_D, so the 4 minibatch steps (2 epochs x 2) must be 4 plain
    # optimiser steps on eq. (4), the s-th on its own demonstration batch demo[s], in order
    cfg, net, params, traj, last = _setup()
    cfg = dataclasses.replace(cfg, algo="dcdac-ppo")
    demo = _demo_batches(cfg.demo_draws)
    opt = make_optimizer(1e-3, 40.0)
    new, _, aux = jax.jit(
        lambda p, o, k: ppo.make_step(cfg, net, opt)(p, o, LearnBatch(traj, last, demo, jnp.float32(1.0)), k)
    )(params, opt.init(params), jax.random.key(0))
    ref, ref_opt, losses = params, opt.init(params), []
    for s in range(cfg.demo_draws):
        batch = jax.tree.map(lambda x: x[s], demo)
        l_d, g = jax.value_and_grad(lambda p: demo_loss_of(cfg, net, p, batch))(ref)
        ref, ref_opt, _ = apply_gradients(opt, ref, ref_opt, g)
        losses.append(float(l_d))
    for a, b in zip(jax.tree.leaves(new), jax.tree.leaves(ref)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(float(aux["loss_demo"]), np.mean(losses), rtol=1e-5)
    assert float(aux["beta_weight"]) == 1.0
    # the batches are used one per step: the same batches in reverse order give other parameters
    rev = jax.tree.map(lambda x: x[::-1], demo)
    step = ppo.make_step(cfg, net, opt)
    other, _, _ = step(params, opt.init(params), LearnBatch(traj, last, rev, jnp.float32(1.0)), jax.random.key(0))
    assert max(float(jnp.max(jnp.abs(a - b))) for a, b in zip(jax.tree.leaves(other), jax.tree.leaves(new))) > 0


def test_dcdac_ppo_beta_zero_is_ippo():
    cfg, net, params, traj, last = _setup()
    opt = make_optimizer(1e-3, 40.0)
    key = jax.random.key(5)
    ippo, _, aux_i = ppo.make_step(cfg, net, opt)(params, opt.init(params), LearnBatch(traj, last), key)
    cfg_d = dataclasses.replace(cfg, algo="dcdac-ppo")
    demo = _demo_batches(cfg_d.demo_draws)
    mixed, _, aux_d = ppo.make_step(cfg_d, net, opt)(
        params, opt.init(params), LearnBatch(traj, last, demo, jnp.float32(0.0)), key
    )
    for a, b in zip(jax.tree.leaves(mixed), jax.tree.leaves(ippo)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(float(aux_d["loss_pg"]), float(aux_i["loss_pg"]), rtol=1e-5, atol=1e-7)
    assert float(aux_d["loss_demo"]) > 0 and "loss_demo" not in aux_i  # computed, weighted 0


def _naive_vtrace(log_rhos, discounts, rewards, values, bootstrap, rho_bar=1.0, c_bar=1.0, lam=1.0):
    """Eq. (1) as written, float64 double loop over one sequence: ``(v_s, pg advantages)``;
    ``lam`` scales the traces (``c = lam min(c_bar, rho)``)."""
    n = len(rewards)
    v_next = np.append(values[1:], bootstrap)
    rho = np.minimum(rho_bar, np.exp(log_rhos))
    c = lam * np.minimum(c_bar, np.exp(log_rhos))
    delta = rho * (rewards + discounts * v_next - values)
    vs = np.empty(n)
    for s in range(n):
        acc, weight = 0.0, 1.0
        for t in range(s, n):
            acc += weight * delta[t]
            weight *= discounts[t] * c[t]
        vs[s] = values[s] + acc
    vs_next = np.append(vs[1:], bootstrap)
    return vs, rho * (rewards + discounts * vs_next - values)


def _lagged_setup(scale=0.5):
    """The PPO setup with a behaviour of other parameters (a lagged snapshot): ``(..., mu_params)``."""
    cfg, net, params, traj, last = _setup()
    noise = jax.random.split(jax.random.key(11), len(jax.tree.leaves(params)))
    leaves = [p + scale * jax.random.normal(k, p.shape) for p, k in zip(jax.tree.leaves(params), noise, strict=True)]
    mu_params = jax.tree.unflatten(jax.tree.structure(params), leaves)
    logp_mu, _ = log_prob_entropy(apply_agents(net, mu_params, traj.obs)[0], traj.action)
    cfg = dataclasses.replace(cfg, algo="dcdac-appo", rho_bar=1.0, c_bar=0.9)
    return cfg, net, params, traj.replace(logp=logp_mu), last


@pytest.mark.parametrize("correction,lam", [(True, 1.0), (False, 1.0), (True, 0.8)])
def test_appo_targets_are_float64_vtrace_against_the_lagged_behaviour(correction, lam):
    cfg, net, params, traj, last = _lagged_setup()
    cfg = dataclasses.replace(cfg, lag_correction=correction, vtrace_lambda=lam)
    discounts = 0.99 * (1.0 - traj.terminated[..., None].astype(jnp.float32)) * jnp.ones((T, L, A))
    adv, vs, logp_old, lag = ppo.vtrace_targets(cfg, net, params, traj, last, traj.reward, discounts)
    chex.assert_shape([adv, vs, logp_old], (T, L, A))
    logits, values = apply_agents(net, params, traj.obs)
    np.testing.assert_allclose(logp_old, log_prob_entropy(logits, traj.action)[0], rtol=1e-6)
    _, v_last = apply_agents(net, params, last)
    log_rhos = np.asarray(logp_old, np.float64) - np.asarray(traj.logp, np.float64)
    assert np.abs(log_rhos).mean() > 0.1  # the behaviour is really another policy
    # the lag is measured whether or not it is corrected
    np.testing.assert_allclose(float(lag["lag_abs_log_rho"]), np.abs(log_rhos).mean(), rtol=1e-5)
    clipped = np.minimum(cfg.rho_bar, np.exp(log_rhos)).mean()
    np.testing.assert_allclose(float(lag["lag_clipped_rho"]), clipped, rtol=1e-5)
    assert clipped < 0.95
    for lane in range(L):
        for a in range(A):
            ref_vs, ref_adv = _naive_vtrace(
                log_rhos[:, lane, a] if correction else np.zeros(T),
                np.asarray(discounts[:, lane, a], np.float64),
                np.asarray(traj.reward[:, lane, a], np.float64),
                np.asarray(values[:, lane, a], np.float64),
                float(v_last[lane, a]),
                cfg.rho_bar,
                cfg.c_bar,
                lam,
            )
            np.testing.assert_allclose(vs[:, lane, a], ref_vs, rtol=1e-5, atol=1e-5)
            np.testing.assert_allclose(adv[:, lane, a], ref_adv, rtol=1e-5, atol=1e-5)


def test_appo_clips_against_the_start_of_the_step_not_the_behaviour():
    # the behaviour is far from the current parameters (log rho ~ 1), yet the passes' ratio
    # pi / pi_old starts at 1 and drifts only by the small steps, as in IPPO
    cfg, net, params, traj, last = _lagged_setup()
    opt = make_optimizer(1e-3, 40.0)
    demo = _demo_batches(cfg.demo_draws)
    new, _, aux = jax.jit(
        lambda p, o, k: ppo.make_step(cfg, net, opt)(p, o, LearnBatch(traj, last, demo, jnp.float32(0.1)), k)
    )(params, opt.init(params), jax.random.key(0))
    assert cfg.demo_draws == cfg.ppo_epochs * cfg.ppo_minibatches == 4
    assert 0.0 < float(aux["mean_abs_log_rho"]) < 0.05 and float(aux["max_abs_log_rho"]) < 0.2
    assert float(aux["loss_demo"]) > 0 and float(aux["beta_weight"]) == pytest.approx(0.1)
    moved = max(float(jnp.max(jnp.abs(a - b))) for a, b in zip(jax.tree.leaves(new), jax.tree.leaves(params)))
    assert 0 < moved <= 4 * 1e-3 * 3.2
