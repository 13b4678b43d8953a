"""Hyperparameters as values: the numbers of a :class:`TrainConfig` that a compiled update reads
as arguments instead of constants.

Two configurations that differ only in these fields (and the seed) have the same compiled
program, so ``jax.vmap`` over a stacked :class:`Hyper` (with stacked states) trains all of them
at once (``dcdac sweep --vmap``). Every other field (sizes, schedules, the algorithm) shapes the
program and is static.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

__all__ = [
    "BETA_VALUE_FIELDS",
    "VALUE_FIELDS",
    "VALUE_KEYS",
    "Hyper",
    "WithValues",
    "hyper_of",
    "stack_hyper",
    "static_key",
]

VALUE_FIELDS = ("lr", "max_grad_norm", "gamma", "c_v", "c_e", "rho_bar", "c_bar", "ppo_clip", "gae_lambda")
"""``TrainConfig`` fields read from :class:`Hyper` (float32 values)."""
BETA_VALUE_FIELDS = ("beta0", "patience", "min_delta", "decay_rate", "floor", "horizon")
"""``BetaConfig`` fields read from :class:`Hyper` (``patience`` and ``horizon`` int32)."""
VALUE_KEYS = ("seed", *VALUE_FIELDS, *(f"beta.{f}" for f in BETA_VALUE_FIELDS))
"""Dotted ``--set`` / ``--grid`` keys whose values a vmapped sweep may vary (the seed too)."""


@struct.dataclass
class Hyper:
    """Scalars (a leading run axis when stacked): the :data:`VALUE_FIELDS` and the beta
    controller's :data:`BETA_VALUE_FIELDS` (the controller of the run's algorithm: for IMPALA,
    IPPO and BC the fixed 0 or 1)."""

    lr: jax.Array
    max_grad_norm: jax.Array
    gamma: jax.Array
    c_v: jax.Array
    c_e: jax.Array
    rho_bar: jax.Array
    c_bar: jax.Array
    ppo_clip: jax.Array
    gae_lambda: jax.Array
    beta0: jax.Array
    patience: jax.Array
    min_delta: jax.Array
    decay_rate: jax.Array
    floor: jax.Array
    horizon: jax.Array


def hyper_of(cfg, beta_config) -> Hyper:
    """The :class:`Hyper` of a configuration and its beta controller (``controller_config``)."""
    vals: dict[str, np.number] = {f: np.float32(getattr(cfg, f)) for f in VALUE_FIELDS}
    for f in BETA_VALUE_FIELDS:
        v = getattr(beta_config, f)
        vals[f] = np.int32(v) if f in ("patience", "horizon") else np.float32(v)
    return Hyper(**{k: jnp.asarray(v) for k, v in vals.items()})


def stack_hyper(hypers) -> Hyper:
    """``[Hyper]`` -> one :class:`Hyper` with a leading run axis."""
    return jax.tree.map(lambda *xs: jnp.stack(xs), *hypers)


def static_key(cfg) -> dict:
    """``cfg.to_dict()`` without the value fields and the seed: equal for configurations that
    share one compiled program."""
    d = cfg.to_dict()
    for f in ("seed", "env_steps", *VALUE_FIELDS):
        d.pop(f, None)
    beta = dict(d.get("beta", {}))
    for f in BETA_VALUE_FIELDS:
        beta.pop(f, None)
    d["beta"] = beta
    return d


class WithValues:
    """A read-only view of a configuration (``TrainConfig`` or ``BetaConfig``) whose value fields
    read from a :class:`Hyper` (tracers inside a compiled update) and the rest from the config;
    what the learners and the beta controller are given inside ``update_chunk``."""

    def __init__(self, config, hyper: Hyper, fields):
        self._config, self._hyper, self._fields = config, hyper, frozenset(fields)

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self._hyper, name) if name in self._fields else getattr(self._config, name)
