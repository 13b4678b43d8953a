"""The optimiser of every learner: global-norm clipping, then Adam, with the learning rate and
the clipping norm as hyperparameters held in the optimiser state (``optax.inject_hyperparams``),
so one optimiser serves a run whose learning rate changes (``lr_schedule``, ``lr_off``) and a
vmapped group whose runs have their own."""

from __future__ import annotations

import numpy as np
import optax

__all__ = ["apply_gradients", "make_optimizer", "set_hyperparams"]


def _clipped_adam(learning_rate, max_grad_norm) -> optax.GradientTransformation:
    return optax.chain(optax.clip_by_global_norm(max_grad_norm), optax.adam(learning_rate))


def make_optimizer(lr, max_grad_norm) -> optax.GradientTransformation:
    """``clip_by_global_norm(max_grad_norm)`` then ``adam(lr)``; both float32 hyperparameters in
    the state (:func:`set_hyperparams` changes them)."""
    return optax.inject_hyperparams(_clipped_adam, hyperparam_dtype=np.dtype(np.float32))(
        learning_rate=float(lr), max_grad_norm=float(max_grad_norm)
    )


def set_hyperparams(opt_state, lr, max_grad_norm):
    """``opt_state`` with the learning rate and clipping norm of the next step (scalars, traced or not)."""
    return opt_state._replace(hyperparams={"learning_rate": lr, "max_grad_norm": max_grad_norm})


def apply_gradients(optimizer: optax.GradientTransformation, params, opt_state, grads):
    """One optimiser step -> ``(params, opt_state, global norm of the raw gradients)``."""
    updates, opt_state = optimizer.update(grads, opt_state, params)
    return optax.apply_updates(params, updates), opt_state, optax.tree.norm(grads)
