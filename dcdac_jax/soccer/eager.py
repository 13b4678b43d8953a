"""Eager calls as one compiled program: ``compiled_when_eager``.

Called outside any trace (a Python loop, a notebook, a test), a JAX function runs op by op: every
primitive is compiled and dispatched on its own, hundreds of them for one environment step.
Wrapped here, such a call runs as one jitted program instead (compiled once per static
arguments and shapes); called inside ``jit``, ``vmap`` or ``scan`` the function is traced as it
is, so the programs built from it do not change.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence

import jax
from jax.core import Tracer

__all__ = ["compiled_when_eager"]


def _traced(args, kwargs) -> bool:
    return any(isinstance(x, Tracer) for x in jax.tree.leaves((args, kwargs)))


def compiled_when_eager(static_argnums: Sequence[int] = (0,), host_prepare: Callable | None = None):
    """Decorator: the function, jitted with ``static_argnums`` when none of its arguments is a
    tracer; as it is otherwise (or when a static argument cannot be hashed).

    ``host_prepare(args, kwargs) -> (args, kwargs)`` runs on the host first on the eager path
    (e.g. clipping 64-bit integer actions before jit would cast them to int32).
    """

    def wrap(fn: Callable) -> Callable:
        jitted = jax.jit(fn, static_argnums=tuple(static_argnums))

        @functools.wraps(fn)
        def call(*args, **kwargs):
            if _traced(args, kwargs):
                return fn(*args, **kwargs)
            try:
                for i in static_argnums:
                    hash(args[i])
            except (TypeError, IndexError):
                return fn(*args, **kwargs)
            if host_prepare is not None:
                args, kwargs = host_prepare(args, kwargs)
            return jitted(*args, **kwargs)

        return call

    return wrap
