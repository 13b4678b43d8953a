"""The DCDAC learner (paper eqs. 1-7); IMPALA is the same learner with beta = 0 and no demos.

One update on a behaviour trajectory ``traj [T, L]`` (and, for DCDAC, a batch of demonstration
rows):

* logits and values ``V`` of the *current* parameters on every observation and on the one after
  the last step (the bootstrap); ``log_rhos = log pi - log mu`` with ``mu`` the behaviour policy
  that acted (a policy-lag snapshot);
* per-step rewards and discounts with truncated steps bootstrapped (:mod:`.truncation`);
* V-trace (eq. 1) per attacker with ``rho_bar``, ``c_bar`` (``pg_rho_bar = rho_bar``) and ``vtrace_lambda``;
* ``l_pg`` (eq. 2), ``l_v`` (eq. 5), entropy ``H`` (eq. 6) and, with demonstrations, ``l_D``
  (eq. 4) with ``A = G^D - V(s^D)`` of the same network (stop-gradient), fused by eq. (7);
* one optimiser step.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from dcdac_jax.learn import losses as L
from dcdac_jax.learn.networks import apply_agents, log_prob_entropy
from dcdac_jax.learn.optim import apply_gradients
from dcdac_jax.learn.state import LearnBatch
from dcdac_jax.learn.truncation import bootstrapped_rewards, final_values
from dcdac_jax.vtrace import VTraceOutput, vtrace

sg = jax.lax.stop_gradient

__all__ = ["RLTerms", "demo_loss_of", "loss", "make_step", "rl_terms", "vtrace_of"]


class RLTerms(NamedTuple):
    """The current policy on a behaviour trajectory, ``[T, L, A]`` each."""

    logp: jax.Array  # log pi(a_t | s_t), with gradient
    entropy: jax.Array  # H(pi(. | s_t)), with gradient
    values: jax.Array  # V(s_t), with gradient
    log_rhos: jax.Array  # log pi - log mu, stop-gradient
    vtrace: VTraceOutput  # eq. 1 targets and policy-gradient advantages, stop-gradient


def vtrace_of(cfg, log_rhos, discounts, rewards, values, bootstrap_value) -> VTraceOutput:
    """:func:`~dcdac_jax.vtrace.vtrace` (eq. 1) with ``cfg``'s truncations (``pg_rho_bar =
    rho_bar``) and ``vtrace_lambda``: the targets of every V-trace learner."""
    return vtrace(
        log_rhos, discounts, rewards, values, bootstrap_value, cfg.rho_bar, cfg.c_bar, cfg.rho_bar, cfg.vtrace_lambda
    )


def rl_terms(cfg, net, params, obs_all, traj, rewards, discounts) -> RLTerms:
    """Forward pass on ``obs_all [T + 1, L, A, D]`` (the trajectory's observations, then the one
    after its last step) and V-trace against the behaviour log-probabilities ``traj.logp``."""
    logits_all, values_all = apply_agents(net, params, obs_all)
    logits, values = logits_all[:-1], values_all[:-1]
    logp, ent = log_prob_entropy(logits, traj.action)
    log_rhos = sg(logp) - traj.logp
    vt = vtrace_of(cfg, log_rhos, discounts, rewards, sg(values), sg(values_all[-1]))
    return RLTerms(logp, ent, values, log_rhos, vt)


def demo_loss_of(cfg, net, params, demo) -> jax.Array:
    """Eq. (4) on a demonstration batch ``(obs [B, A, D], action [B, A], ret [B, A])``."""
    d_obs, d_act, d_ret = demo
    logits_d, values_d = apply_agents(net, params, d_obs)
    logp_d, _ = log_prob_entropy(logits_d, d_act)
    return L.demo_loss(logp_d, d_ret, values_d, advantage=cfg.demo_advantage)


def loss(cfg, net, params, traj, obs_all, rewards, discounts, demo, beta_weight):
    """Eq. (7) ``beta l_D + (1 - beta)(l_pg + c_v l_v - c_e H)`` -> ``(loss, metrics)``;
    ``demo=None`` (IMPALA) drops ``l_D``."""
    t = rl_terms(cfg, net, params, obs_all, traj, rewards, discounts)
    l_pg = L.policy_gradient_loss(t.logp, t.vtrace.pg_advantages)
    l_v = L.value_loss(t.vtrace.vs, t.values)
    h = L.entropy_bonus(t.entropy)
    l_d = demo_loss_of(cfg, net, params, demo) if demo is not None else jnp.zeros((), jnp.float32)
    total = L.dcdac_loss(beta_weight, l_d, l_pg, l_v, h, cfg.c_v, cfg.c_e)
    aux = dict(
        loss_total=total,
        loss_pg=l_pg,
        loss_value=l_v,
        entropy=h,
        mean_abs_log_rho=jnp.mean(jnp.abs(t.log_rhos)),
        max_abs_log_rho=jnp.max(jnp.abs(t.log_rhos)),
        mean_rho=jnp.mean(jnp.exp(t.log_rhos)),
    )
    if demo is not None:
        aux["loss_demo"] = l_d
    return total, aux


def make_step(cfg, net, optimizer):
    """The learner step ``(params, opt_state, batch: LearnBatch, key) -> (params, opt_state,
    metrics)`` of ``cfg`` (one gradient step of eq. 7; ``key`` unused)."""

    def step(params, opt_state, batch: LearnBatch, key):
        del key
        traj = batch.traj
        rewards, discounts = bootstrapped_rewards(traj, final_values(net, params, traj), cfg.gamma)
        obs_all = jnp.concatenate([traj.obs, batch.last_obs[None]], axis=0)
        grads, aux = jax.grad(
            lambda p: loss(cfg, net, p, traj, obs_all, rewards, discounts, batch.demo, batch.beta_weight),
            has_aux=True,
        )(params)
        params, opt_state, gnorm = apply_gradients(optimizer, params, opt_state, grads)
        aux["grad_norm"] = gnorm
        aux["beta_weight"] = batch.beta_weight
        return params, opt_state, aux

    return step
