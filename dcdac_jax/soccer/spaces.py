"""Observation and action spaces of the simulator (jittable, gymnax-style, no dependencies).

Every attacker sees a ``Box`` of ``obs_dim`` features in [-1, 1] (HFO's low-level features) and
chooses one of the 12 high-level actions, a ``Discrete(12)``. The adapters translate these into
their libraries' own space types.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["Box", "Discrete"]


@dataclasses.dataclass(frozen=True)
class Discrete:
    """``{0, ..., n - 1}``."""

    n: int
    dtype: type = jnp.int32

    @property
    def shape(self) -> tuple[int, ...]:
        return ()

    def sample(self, key) -> jax.Array:
        return jax.random.randint(key, (), 0, self.n, dtype=self.dtype)

    def contains(self, x) -> jax.Array:
        x = jnp.asarray(x)
        return jnp.logical_and(jnp.issubdtype(x.dtype, jnp.integer), jnp.all((x >= 0) & (x < self.n)))


@dataclasses.dataclass(frozen=True)
class Box:
    """A box ``[low, high]^shape`` of floats."""

    low: float
    high: float
    shape: tuple[int, ...]
    dtype: type = jnp.float32

    def sample(self, key) -> jax.Array:
        return jax.random.uniform(key, self.shape, self.dtype, self.low, self.high)

    def contains(self, x) -> jax.Array:
        x = jnp.asarray(x)
        ok_shape = x.shape == tuple(self.shape)
        return jnp.logical_and(ok_shape, jnp.all((x >= self.low) & (x <= self.high)))

    @property
    def low_array(self) -> np.ndarray:
        return np.full(self.shape, self.low, np.float32)

    @property
    def high_array(self) -> np.ndarray:
        return np.full(self.shape, self.high, np.float32)
