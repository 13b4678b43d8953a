"""The behaviour-cloning baseline: cross-entropy on the demonstrations only.

The rollout still runs (with the current policy) so that training reports a goal rate, but the
update reads only the demonstration batch.
"""

from __future__ import annotations

import jax

from dcdac_jax.learn import losses as L
from dcdac_jax.learn.networks import apply_agents
from dcdac_jax.learn.optim import apply_gradients
from dcdac_jax.learn.state import LearnBatch

__all__ = ["make_step"]


def make_step(cfg, net, optimizer):
    """The learner step ``(params, opt_state, batch: LearnBatch, key) -> (params, opt_state,
    metrics)``: one cross-entropy step on ``batch.demo = (obs, action, ret)``."""
    del cfg

    def step(params, opt_state, batch: LearnBatch, key):
        del key

        def loss_fn(p):
            d_obs, d_act, _ = batch.demo
            logits_d, _ = apply_agents(net, p, d_obs)
            ce = L.bc_loss(logits_d, d_act)
            return ce, ce

        grads, ce = jax.grad(loss_fn, has_aux=True)(params)
        params, opt_state, gnorm = apply_gradients(optimizer, params, opt_state, grads)
        return params, opt_state, dict(loss_total=ce, loss_demo=ce, grad_norm=gnorm)

    return step
