"""Ring buffer of the last K parameter snapshots (policy lag).

The learner pushes its parameters after every update; worker ``w`` acts with the snapshot
``lag_w`` updates old and records its behaviour log-probabilities, so the V-trace ratio
``pi / mu`` corrects for a real lag. ``K = 1`` is synchronous (every lag gives the newest).

Before ``K - 1`` pushes have happened, the older slots still hold the initial parameters (all
slots are filled by :func:`lag_init`), so a large lag early in training returns the initial
parameters.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

Params = Any


@struct.dataclass
class PolicyLag:
    """Attributes:
    snapshots: params pytree, every leaf with a leading slot axis ``[K, ...]``.
    head: int32 scalar, slot index of the newest snapshot.
    """

    snapshots: Params
    head: jax.Array

    @property
    def size(self) -> int:
        """Number of slots ``K`` (static)."""
        return int(jax.tree_util.tree_leaves(self.snapshots)[0].shape[0])


def lag_init(params: Params, K: int) -> PolicyLag:
    """A buffer of ``K`` slots, all holding ``params``; ``head = 0``."""
    if int(K) != K or K < 1:
        raise ValueError(f"policy-lag buffer size K must be an integer >= 1, got {K}")
    snaps = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(jnp.asarray(x)[None], (K, *jnp.shape(x))), params)
    return PolicyLag(snapshots=snaps, head=jnp.zeros((), jnp.int32))


def lag_push(buf: PolicyLag, params: Params) -> PolicyLag:
    """Store ``params`` as the newest snapshot, overwriting the oldest."""
    K = buf.size
    head = ((buf.head + 1) % K).astype(jnp.int32)
    snaps = jax.tree_util.tree_map(
        lambda s, p: jax.lax.dynamic_update_index_in_dim(s, jnp.asarray(p, s.dtype), head, 0),
        buf.snapshots,
        params,
    )
    return PolicyLag(snapshots=snaps, head=head)


def _slot(buf: PolicyLag, lag: jax.Array | int) -> jax.Array:
    K = buf.size
    lag = jnp.clip(jnp.asarray(lag, jnp.int32), 0, K - 1)
    return ((buf.head - lag) % K).astype(jnp.int32)


def lag_get(buf: PolicyLag, lag: jax.Array | int) -> Params:
    """The snapshot ``lag`` updates old (0 = newest); ``lag`` is clipped to ``[0, K-1]``.

    ``lag`` may be a traced int.
    """
    idx = _slot(buf, lag)
    return jax.tree_util.tree_map(lambda s: jax.lax.dynamic_index_in_dim(s, idx, 0, keepdims=False), buf.snapshots)


def worker_params(buf: PolicyLag, lags: jax.Array) -> Params:
    """Stacked params ``[W, ...]`` for ``W`` workers, worker ``w`` getting ``lag_get(buf, lags[w])``."""
    lags = jnp.asarray(lags, jnp.int32)
    if lags.ndim != 1:
        raise ValueError(f"worker_params: lags must be [W], got shape {lags.shape}")
    idx = _slot(buf, lags)
    return jax.tree_util.tree_map(lambda s: jnp.take(s, idx, axis=0), buf.snapshots)
