"""The optimiser (dcdac_jax/learn/optim.py): global-norm clipping, then Adam."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from dcdac_jax.learn.optim import apply_gradients, make_optimizer


def test_first_step_is_lr_times_sign_and_norm_is_of_the_raw_gradient():
    params = {"w": jnp.array([1.0, -2.0, 3.0]), "b": jnp.array([0.5])}
    grads = {"w": jnp.array([3.0, -4.0, 0.0]), "b": jnp.array([12.0])}  # global norm 13
    opt = make_optimizer(0.1, 1.0)  # clipped to norm 1 first: Adam's first step is still lr * sign
    new, _, gnorm = apply_gradients(opt, params, opt.init(params), grads)
    assert float(gnorm) == 13.0
    np.testing.assert_allclose(new["w"], [1.0 - 0.1, -2.0 + 0.1, 3.0], rtol=1e-5)
    np.testing.assert_allclose(new["b"], [0.5 - 0.1], rtol=1e-5)
