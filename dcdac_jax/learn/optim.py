"""The optimiser of every learner: global-norm clipping, then Adam."""

from __future__ import annotations

import optax

__all__ = ["apply_gradients", "make_optimizer"]


def make_optimizer(lr, max_grad_norm) -> optax.GradientTransformation:
    """``optax.chain(clip_by_global_norm(max_grad_norm), adam(lr))``; ``lr`` and ``max_grad_norm``
    floats or (traced) scalars: the state's structure does not depend on them."""
    return optax.chain(optax.clip_by_global_norm(max_grad_norm), optax.adam(lr))


def apply_gradients(optimizer: optax.GradientTransformation, params, opt_state, grads):
    """One optimiser step -> ``(params, opt_state, global norm of the raw gradients)``."""
    updates, opt_state = optimizer.update(grads, opt_state, params)
    return optax.apply_updates(params, updates), opt_state, optax.tree.norm(grads)
