"""DCDAC learner (paper section 3): configuration, networks, losses, beta, policy lag, the
demonstration buffer, one module per algorithm, and ``make_train``.

Modules (each imports only the ones above it and ``soccer`` / ``rollout`` / ``vtrace``):
    config       -- ``TrainConfig`` (static, JSON round trip) and ``--set`` overrides.
    networks     -- per-attacker actor-critic network, stacked on a leading agent axis.
    losses       -- policy gradient (eq. 2), demonstration (eq. 4), value (eq. 5), entropy
                    (eq. 6), the fused DCDAC loss (eq. 7), behaviour cloning, PPO-clip, GAE.
    beta         -- the adaptive demonstration weight beta (jittable controller).
    policy_lag   -- ring buffer of the last K parameter snapshots for stale workers.
    demo_buffer  -- demonstration returns, device-side buffer and sampling.
    truncation   -- bootstrapping time-limit truncations from the final observation.
    optim        -- clipped Adam.
    state        -- ``TrainState`` and the per-chunk episode counters.
    dcdac, bc, ppo -- one learner step each (IMPALA is ``dcdac`` with beta = 0).
    trainer      -- ``make_train``: init and update_chunk, pure functions.
    sharding     -- meshes, state shardings, jitted entry points over devices and hosts.
"""

from dcdac_jax.learn.config import TrainConfig
from dcdac_jax.learn.trainer import make_train

__all__ = ["TrainConfig", "make_train"]
