"""The behaviour-cloning learner (dcdac_jax/learn/bc.py): cross-entropy on the demonstrations."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from dcdac_jax.learn import bc
from dcdac_jax.learn.networks import ActorCritic, apply_agents
from dcdac_jax.learn.optim import make_optimizer
from dcdac_jax.learn.state import LearnBatch

A, D, B = 2, 6, 32


def test_bc_steps_reduce_the_cross_entropy_and_report_it():
    net = ActorCritic(hidden=(16,), num_actions=12)
    params = jax.jit(jax.vmap(lambda k: net.init(k, jnp.zeros((1, D)))))(jax.random.split(jax.random.key(0), A))
    k1, k2 = jax.random.split(jax.random.key(1))
    demo = (
        jax.random.uniform(k1, (B, A, D), minval=-1, maxval=1),
        jax.random.randint(k2, (B, A), 0, 12),
        jnp.zeros((B, A)),
    )
    opt = make_optimizer(1e-2, 40.0)

    def ce(p):  # float64 reference of -mean log softmax(logits)[a]
        logits = np.asarray(apply_agents(net, p, demo[0])[0], np.float64)
        logits = logits - logits.max(-1, keepdims=True)
        lsm = logits - np.log(np.exp(logits).sum(-1, keepdims=True))
        return -np.mean(np.take_along_axis(lsm, np.asarray(demo[1])[..., None], -1))

    step = jax.jit(lambda p, o: bc.make_step(None, net, opt)(p, o, LearnBatch(None, None, demo), None))
    o = opt.init(params)
    first = None
    for _ in range(30):
        before = ce(params)
        params, o, aux = step(params, o)
        np.testing.assert_allclose(float(aux["loss_total"]), before, rtol=1e-5)  # the loss before the step
        assert float(aux["loss_demo"]) == float(aux["loss_total"]) and float(aux["grad_norm"]) > 0
        assert set(aux) == {"loss_total", "loss_demo", "grad_norm"}  # nothing it does not compute
        first = before if first is None else first
    assert ce(params) < 0.8 * first  # 30 Adam steps on 32 rows: well below log(12) = 2.48
