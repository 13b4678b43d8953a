"""Work for some lanes only: a batched map evaluated on the lanes a mask selects.

Under ``vmap`` every branch of a ``cond`` runs for every lane, so a per-lane function that only
matters for a few lanes (a reset for the lanes whose episode ended, the kick search for the
lanes where an attacker can kick) costs as much as one that matters for all. :func:`where_map`
gathers the selected lanes into a smaller batch, maps over that, and scatters the results back.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp

__all__ = ["MIN_EXTRA_TIER", "MIN_GATHER_LANES", "capacity_tiers", "where_map"]


MIN_GATHER_LANES = 128
"""Below this many lanes (per device) gathering costs more than it saves (measured: 64 lanes)."""


MIN_EXTRA_TIER = 64
"""A gather size below the largest one is kept only from this many lanes on: each size is one
more branch to compile, which a gather of a few lanes does not repay."""


def capacity_tiers(
    lanes: int, fractions: Sequence[float], min_lanes: int = MIN_GATHER_LANES, min_extra: int = MIN_EXTRA_TIER
) -> tuple[int, ...]:
    """Gather sizes for :func:`where_map`: ``ceil(f * lanes)`` for each fraction, ascending,
    below ``lanes / 2`` and deduplicated, the smaller ones only from ``min_extra`` lanes on;
    empty (no gathering) below ``min_lanes`` lanes."""
    if lanes < min_lanes:
        return ()
    sizes = sorted({max(1, math.ceil(f * lanes)) for f in fractions})
    sizes = [s for s in sizes if s < lanes // 2]
    return tuple(s for s in sizes[:-1] if s >= min_extra) + tuple(sizes[-1:])


def where_map(fn: Callable, mask: jax.Array, args: tuple, into, tiers: Sequence[int] = ()):
    """``where(mask, vmap(fn)(*args), into)``, with ``fn`` evaluated on the selected lanes only.

    ``mask`` bool [L]; ``args`` a tuple of pytrees with leading axis L; ``into`` a pytree shaped
    like ``fn``'s output with leading axis L (the values kept where ``mask`` is False). The
    number of selected lanes picks the smallest gather size in ``tiers`` that holds them (a
    ``lax.switch``); when none does, ``fn`` runs on all L lanes. Every selected lane's result is
    exactly ``fn`` of its own arguments in every branch. Pure; under an outer ``vmap`` (a
    batched mask) all branches run and the result is the same.
    """
    lanes = mask.shape[0]

    def full(_):
        out = jax.vmap(fn)(*args)
        return jax.tree.map(lambda o, i: jnp.where(mask.reshape(mask.shape + (1,) * (o.ndim - 1)), o, i), out, into)

    def gathered(size):
        def branch(_):
            idx = jnp.nonzero(mask, size=size, fill_value=lanes)[0]
            safe = jnp.minimum(idx, lanes - 1)
            out = jax.vmap(fn)(*jax.tree.map(lambda x: x[safe], args))
            return jax.tree.map(lambda i, o: i.at[idx].set(o, mode="drop"), into, out)

        return branch

    tiers = tuple(t for t in sorted(set(tiers)) if 0 < t < lanes)
    if not tiers:
        return full(None)
    count = jnp.sum(mask.astype(jnp.int32))
    branch = jnp.searchsorted(jnp.asarray(tiers, jnp.int32), count, side="left")  # len(tiers) = none fits
    return jax.lax.switch(branch, [gathered(t) for t in tiers] + [full], None)
