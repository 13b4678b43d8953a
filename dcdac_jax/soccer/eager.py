"""Eager calls as one compiled program, traced calls as one reused trace: ``compiled_when_eager``.

Called outside any trace (a Python loop, a notebook, a test), a JAX function runs op by op: every
primitive is compiled and dispatched on its own, hundreds of them for one environment step.
Wrapped here, such a call runs as one jitted program instead (compiled once per static
arguments and shapes). Called inside ``jit``, ``vmap`` or ``scan``, it is traced as it is, or,
with ``reuse_trace``, as a nested jitted call: traced once per static arguments and shapes and
reused by every program built from it (an environment step traced once for training, the
evaluations and the demonstrations of one process). XLA inlines the nested call, so the
compiled programs compute the same thing.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence

import jax
import numpy as np
from jax.core import Tracer

__all__ = ["compiled_when_eager"]


def _traced(args, kwargs) -> bool:
    return any(isinstance(x, Tracer) for x in jax.tree.leaves((args, kwargs)))


def _python_valued(x) -> bool:
    """Whether ``x`` holds no array (Python numbers, ``None``, an ``EnvParams`` of floats): traced
    inline, its arithmetic is done in Python before anything is staged out."""
    return not any(isinstance(leaf, (jax.Array, np.ndarray, np.generic)) for leaf in jax.tree.leaves(x))


def compiled_when_eager(
    static_argnums: Sequence[int] = (0,), host_prepare: Callable | None = None, reuse_trace: bool = False
):
    """Decorator: the function, jitted with ``static_argnums`` when none of its arguments is a
    tracer; as it is otherwise (or when a static argument cannot be hashed), or with
    ``reuse_trace`` as the same jitted function nested in the enclosing trace. The nested call
    takes every Python-valued argument (:func:`_python_valued`) as static, so it computes what the
    inline trace computes; the static arguments must hold no tracer of an enclosing trace (an
    environment, not a closure).

    ``host_prepare(args, kwargs) -> (args, kwargs)`` runs on the host first on the eager path
    (e.g. clipping 64-bit integer actions before jit would cast them to int32).
    """

    def wrap(fn: Callable) -> Callable:
        jitted = jax.jit(fn, static_argnums=tuple(static_argnums))
        nested: dict[tuple, Callable] = {}  # (static positions, static names) -> jitted fn

        def nested_variant(args, kwargs) -> Callable | None:
            """The jitted function with this call's Python-valued arguments static; None when one
            cannot be hashed."""
            pos = tuple(sorted({*static_argnums, *(i for i, a in enumerate(args) if _python_valued(a))}))
            names = tuple(sorted(k for k, v in kwargs.items() if _python_valued(v)))
            try:
                for v in [args[i] for i in pos] + [kwargs[k] for k in names]:
                    hash(v)
            except (TypeError, IndexError):
                return None
            if (pos, names) not in nested:
                nested[pos, names] = jax.jit(fn, static_argnums=pos, static_argnames=names)
            return nested[pos, names]

        @functools.wraps(fn)
        def call(*args, **kwargs):
            if _traced(args, kwargs):
                variant = nested_variant(args, kwargs) if reuse_trace else None
                return fn(*args, **kwargs) if variant is None else variant(*args, **kwargs)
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
