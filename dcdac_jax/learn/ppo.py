"""The IPPO baseline, and DCDAC-PPO: PPO's update on the trainer's rollout, with or without
DCDAC's demonstration term.

The behaviour is the current parameters (no policy lag). Advantages by GAE(``gae_lambda``) with
truncated steps bootstrapped (:mod:`.truncation`), then ``ppo_epochs`` passes over
``ppo_minibatches`` minibatches of lanes, each normalising its advantages, with the clipped
surrogate, the value loss and the entropy bonus (IPPO).

DCDAC-PPO (``algo="dcdac-ppo"``, not in the paper): every minibatch step also takes its own
demonstration batch and fuses the two as eq. (7) does, ``beta l_D + (1 - beta)(l_clip + c_v l_v
- c_e H)``, with ``l_D`` of eq. (4) (:func:`.dcdac.demo_loss_of`): the V-trace terms of DCDAC
replaced by PPO's, the demonstration term and the beta controller unchanged.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from dcdac_jax.learn import losses as L
from dcdac_jax.learn.dcdac import demo_loss_of
from dcdac_jax.learn.networks import apply_agents, log_prob_entropy
from dcdac_jax.learn.optim import apply_gradients
from dcdac_jax.learn.state import LearnBatch
from dcdac_jax.learn.truncation import bootstrapped_rewards, final_values

sg = jax.lax.stop_gradient

__all__ = ["make_step"]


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
        _, v_last = apply_agents(net, params, last_obs)
        rewards, discounts = bootstrapped_rewards(traj, final_values(net, params, traj), cfg.gamma)
        adv, ret = L.gae(rewards, traj.value, v_last, discounts, cfg.gae_lambda)
        M = cfg.ppo_minibatches
        Lm = cfg.num_lanes // M
        data = (traj.obs, traj.action, traj.logp, adv, ret)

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
        if demo is not None:
            aux["beta_weight"] = beta_weight
        return params, opt_state, aux

    return step
