"""The behaviour-cloning baseline: cross-entropy on the demonstrations only.

The rollout still runs (with the current policy) so that training reports a goal rate, but the
update reads only the demonstration batch.
"""

from __future__ import annotations

import jax

from dcdac_jax.learn import losses as L
from dcdac_jax.learn.networks import apply_agents
from dcdac_jax.learn.optim import apply_gradients

__all__ = ["update"]


def update(cfg, net, optimizer, params, opt_state, traj, last_obs, demo, beta_weight, key):
    """One cross-entropy step on ``demo = (obs, action, ret)`` -> ``(params, opt_state, metrics)``."""
    del cfg, traj, last_obs, beta_weight, key

    def loss_fn(p):
        d_obs, d_act, _ = demo
        logits_d, _ = apply_agents(net, p, d_obs)
        ce = L.bc_loss(logits_d, d_act)
        return ce, ce

    grads, ce = jax.grad(loss_fn, has_aux=True)(params)
    params, opt_state, gnorm = apply_gradients(optimizer, params, opt_state, grads)
    return params, opt_state, dict(loss_total=ce, loss_demo=ce, grad_norm=gnorm)
