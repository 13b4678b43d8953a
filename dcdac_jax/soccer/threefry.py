"""Threefry-2x32 draws written out round by round: the bits of ``jax.random.uniform`` and
``jax.random.split`` for threefry keys, as one elementwise expression.

JAX lowers its threefry primitive on CPU as a rolled loop (five iterations of four rounds,
each iteration its own kernels), which the simulator pays three times a cycle (the lanes'
keys, the physics noise, the resets). Written out here, the 20 rounds are plain integer ops
that XLA fuses into one loop. The counter layout and the bit-to-float conversion are JAX's
(``jax_threefry_partitionable``, its default), so :func:`uniform` and :func:`split` return
exactly what ``jax.random`` returns for the same key; other key implementations go to
``jax.random`` itself.

Threefry-2x32 with 20 rounds: Salmon, Moraes, Dror and Shaw, "Parallel random numbers: as
easy as 1, 2, 3" (SC 2011), the Random123 rotation constants and key schedule.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["split", "threefry2x32", "uniform"]

_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))
_PARITY = np.uint32(0x1BD11BDA)


def _rotl(x, r: int):
    return (x << np.uint32(r)) | (x >> np.uint32(32 - r))


def threefry2x32(k0, k1, x0, x1):
    """Threefry-2x32 (20 rounds) of the counter words ``x0``, ``x1`` under the key words ``k0``,
    ``k1`` (uint32, broadcast together) -> the two output words, uint32."""
    ks = (k0, k1, k0 ^ k1 ^ _PARITY)
    x0, x1 = x0 + ks[0], x1 + ks[1]
    for block in range(5):
        for r in _ROTATIONS[block % 2]:
            x0 = x0 + x1
            x1 = _rotl(x1, r) ^ x0
        x0 = x0 + ks[(block + 1) % 3]
        x1 = x1 + ks[(block + 2) % 3] + np.uint32(block + 1)
    return x0, x1


def _threefry_words(key):
    """The two uint32 key words of a threefry key ``[]`` (typed or raw ``uint32[2]``), or
    ``None`` for another implementation or JAX's other counter layout
    (``jax_threefry_partitionable`` off), which this module does not reproduce."""
    if not jax.config.jax_threefry_partitionable:  # pyright: ignore[reportAttributeAccessIssue]
        return None
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        if jax.random.key_impl(key) != "threefry2x32":  # the spec compares equal to its name
            return None
        key = jax.random.key_data(key)
    return key[..., 0], key[..., 1]


def _counters(shape):
    """The low counter word of JAX's partitionable layout: the flat index (sizes < 2**32)."""
    n = math.prod(shape)
    if n >= 2**32:
        raise ValueError(f"threefry: {n} draws exceed one 32-bit counter word")
    return jnp.arange(n, dtype=jnp.uint32).reshape(shape)


def uniform(key, shape: tuple[int, ...]):
    """``jax.random.uniform(key, shape)`` (float32 in [0, 1)), bit for bit, for one key."""
    words = _threefry_words(key)
    if words is None:
        return jax.random.uniform(key, shape)
    b0, b1 = threefry2x32(words[0], words[1], jnp.uint32(0), _counters(shape))
    mantissa = (b0 ^ b1) >> np.uint32(32 - 23)
    one = jax.lax.bitcast_convert_type(mantissa | np.uint32(0x3F800000), jnp.float32)
    return jnp.maximum(0.0, one - 1.0)


def split(key, num: int = 2):
    """``jax.random.split(key, num)`` (keys ``[num]``), bit for bit, for one key."""
    words = _threefry_words(key)
    if words is None:
        return jax.random.split(key, num)
    b0, b1 = threefry2x32(words[0], words[1], jnp.uint32(0), _counters((num,)))
    data = jnp.stack([b0, b1], axis=-1)
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        return jax.random.wrap_key_data(data, impl=jax.random.key_impl(key))
    return data
