"""The IPPO baseline: independent PPO per attacker on the trainer's rollout.

The behaviour is the current parameters (no policy lag). Advantages by GAE(``gae_lambda``) with
truncated steps bootstrapped (:mod:`.truncation`), then ``ppo_epochs`` passes over
``ppo_minibatches`` minibatches of lanes, each normalising its advantages, with the clipped
surrogate, the value loss and the entropy bonus.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from dcdac_jax.learn import losses as L
from dcdac_jax.learn.networks import apply_agents, log_prob_entropy
from dcdac_jax.learn.optim import apply_gradients
from dcdac_jax.learn.truncation import bootstrapped_rewards, final_values

sg = jax.lax.stop_gradient

__all__ = ["update"]


def update(cfg, net, optimizer, params, opt_state, traj, last_obs, demo, beta_weight, key):
    """``ppo_epochs x ppo_minibatches`` steps -> ``(params, opt_state, metrics)`` (means over the
    steps; ``max_abs_log_rho`` the max)."""
    del demo, beta_weight
    _, v_last = apply_agents(net, params, last_obs)
    rewards, discounts = bootstrapped_rewards(traj, final_values(net, params, traj), cfg.gamma)
    adv, ret = L.gae(rewards, traj.value, v_last, discounts, cfg.gae_lambda)
    M = cfg.ppo_minibatches
    Lm = cfg.num_lanes // M
    data = (traj.obs, traj.action, traj.logp, adv, ret)

    def mb_step(carry, idx):
        params, opt_state = carry
        obs, act, logp_old, a, r = jax.tree.map(lambda x: jnp.take(x, idx, axis=1), data)
        a = (a - a.mean()) / (a.std() + 1e-8)

        def loss_fn(p):
            logits, values = apply_agents(net, p, obs)
            logp, ent = log_prob_entropy(logits, act)
            l_pg = L.ppo_clip_loss(logp, logp_old, a, cfg.ppo_clip)
            l_v = L.value_loss(r, values)
            h = L.entropy_bonus(ent)
            total = l_pg + cfg.c_v * l_v - cfg.c_e * h
            lr_ = sg(logp - logp_old)
            return total, dict(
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
    (params, opt_state), aux = jax.lax.scan(mb_step, (params, opt_state), idxs)
    aux = {k: (jnp.max(v) if k == "max_abs_log_rho" else jnp.mean(v)) for k, v in aux.items()}
    return params, opt_state, aux
