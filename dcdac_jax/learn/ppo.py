"""The IPPO baseline, DCDAC-PPO and DCDAC-APPO: a clipped surrogate over several passes of the
trainer's rollout, with or without DCDAC's demonstration term.

IPPO and DCDAC-PPO: the behaviour is the current parameters (no policy lag); advantages by
GAE(``gae_lambda``), value targets ``advantage + V``.

DCDAC-APPO (the construction of IMPACT, Luo et al. 2020, and of APPO): the workers act on lagged
parameter snapshots ``mu`` (``policy_lag``), as DCDAC's do. At the start of the step the current
parameters give ``pi_old`` and ``V`` on the whole batch, and V-trace (eq. 1) against the recorded
behaviour, ``log rho = log pi_old - log mu``, gives the value targets ``v_s`` and the
policy-gradient advantages ``clip(rho, rho_bar) (r + gamma v_{s+1} - V)``; the passes then
clip ``pi / pi_old``. ``lag_correction=False`` sets ``rho`` to 1 (no correction of the lag).

Then, for all three, truncated steps bootstrapped (:mod:`.truncation`), ``ppo_epochs`` passes
over ``ppo_minibatches`` minibatches of lanes, each normalising its advantages, with the clipped
surrogate, the value loss and the entropy bonus.

DCDAC-PPO (``algo="dcdac-ppo"``, not in the paper): every minibatch step also takes its own
demonstration batch and fuses the two as eq. (7) does, ``beta l_D + (1 - beta)(l_clip + c_v l_v
- c_e H)``, with ``l_D`` of eq. (4) (:func:`.dcdac.demo_loss_of`): the V-trace terms of DCDAC
replaced by PPO's, the demonstration term and the beta controller unchanged.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from dcdac_jax.learn import losses as L
from dcdac_jax.learn.dcdac import demo_loss_of, vtrace_of
from dcdac_jax.learn.networks import apply_agents, log_prob_entropy
from dcdac_jax.learn.optim import apply_gradients
from dcdac_jax.learn.state import LearnBatch
from dcdac_jax.learn.truncation import bootstrapped_rewards, final_values

sg = jax.lax.stop_gradient

__all__ = ["make_step"]


def vtrace_targets(cfg, net, params, traj, last_obs, rewards, discounts):
    """DCDAC-APPO's ``(advantages, value targets, log pi_old, lag metrics)``, ``[T, L, A]`` each
    but the metrics: V-trace (eq. 1) of ``params`` (``pi_old``, ``V``) on ``traj.obs`` and
    ``last_obs`` against the behaviour log-probabilities ``traj.logp``, stop-gradient.

    The metrics measure the workers' lag whether or not it is corrected: ``lag_abs_log_rho``,
    the mean of ``|log pi_old - log mu|``, and ``lag_clipped_rho``, the mean of
    ``min(rho_bar, pi_old / mu)`` (1 without lag)."""
    obs_all = jnp.concatenate([traj.obs, last_obs[None]], axis=0)
    logits_all, values_all = apply_agents(net, params, obs_all)
    logp_old, _ = log_prob_entropy(logits_all[:-1], traj.action)
    lag_log_rhos = sg(logp_old - traj.logp)
    log_rhos = lag_log_rhos if cfg.lag_correction else jnp.zeros_like(logp_old)
    vt = vtrace_of(cfg, log_rhos, discounts, rewards, values_all[:-1], values_all[-1])
    lag = dict(
        lag_abs_log_rho=jnp.mean(jnp.abs(lag_log_rhos)),
        lag_clipped_rho=jnp.mean(jnp.minimum(cfg.rho_bar, jnp.exp(lag_log_rhos))),
    )
    return sg(vt.pg_advantages), sg(vt.vs), sg(logp_old), lag


def make_step(cfg, net, optimizer):
    """The learner step ``(params, opt_state, batch: LearnBatch, key) -> (params, opt_state,
    metrics)``: ``ppo_epochs x ppo_minibatches`` gradient steps (metrics are means over the steps;
    ``max_abs_log_rho`` the max).

    ``batch.demo``: ``None`` (IPPO; ``beta_weight`` unused) or, for DCDAC-PPO, one demonstration
    batch per step, ``(obs [S, B, A, D], action [S, B, A], ret [S, B, A])`` with ``S = ppo_epochs *
    ppo_minibatches``, each fused with weight ``batch.beta_weight`` (eq. 7).
    """

    def step(params, opt_state, batch: LearnBatch, key):
        traj, last_obs, demo, beta_weight = batch.traj, batch.last_obs, batch.demo, batch.beta_weight
        rewards, discounts = bootstrapped_rewards(traj, final_values(net, params, traj), cfg.gamma)
        lag = {}
        if cfg.algo == "dcdac-appo":
            adv, ret, logp_old, lag = vtrace_targets(cfg, net, params, traj, last_obs, rewards, discounts)
        else:
            _, v_last = apply_agents(net, params, last_obs)
            adv, ret = L.gae(rewards, traj.value, v_last, discounts, cfg.gae_lambda)
            logp_old = traj.logp
        M = cfg.ppo_minibatches
        Lm = cfg.num_lanes // M
        data = (traj.obs, traj.action, logp_old, adv, ret)

        def mb_step(carry, xs):
            params, opt_state = carry
            idx, demo_s = xs
            obs, act, logp_old, a, r = jax.tree.map(lambda x: jnp.take(x, idx, axis=1), data)
            a = (a - a.mean()) / (a.std() + 1e-8)

            def loss_fn(p):
                logits, values = apply_agents(net, p, obs)
                logp, ent = log_prob_entropy(logits, act)
                l_pg = L.ppo_clip_loss(logp, logp_old, a, cfg.ppo_clip)
                l_v = L.value_loss(r, values)
                h = L.entropy_bonus(ent)
                extra = {}
                if demo_s is None:
                    total = l_pg + cfg.c_v * l_v - cfg.c_e * h
                else:
                    l_d = demo_loss_of(cfg, net, p, demo_s)
                    total = L.dcdac_loss(beta_weight, l_d, l_pg, l_v, h, cfg.c_v, cfg.c_e)
                    extra = dict(loss_demo=l_d)
                lr_ = sg(logp - logp_old)
                return total, dict(
                    **extra,
                    loss_total=total,
                    loss_pg=l_pg,
                    loss_value=l_v,
                    entropy=h,
                    mean_abs_log_rho=jnp.mean(jnp.abs(lr_)),
                    max_abs_log_rho=jnp.max(jnp.abs(lr_)),
                    mean_rho=jnp.mean(jnp.exp(lr_)),
                )

            grads, aux = jax.grad(loss_fn, has_aux=True)(params)
            params, opt_state, gnorm = apply_gradients(optimizer, params, opt_state, grads)
            aux["grad_norm"] = gnorm
            return (params, opt_state), aux

        perms = jax.vmap(lambda k: jax.random.permutation(k, cfg.num_lanes))(jax.random.split(key, cfg.ppo_epochs))
        idxs = perms.reshape(cfg.ppo_epochs * M, Lm)
        (params, opt_state), aux = jax.lax.scan(mb_step, (params, opt_state), (idxs, demo))
        aux = {k: (jnp.max(v) if k == "max_abs_log_rho" else jnp.mean(v)) for k, v in aux.items()}
        aux.update(lag)
        if demo is not None:
            aux["beta_weight"] = beta_weight
        return params, opt_state, aux

    return step
