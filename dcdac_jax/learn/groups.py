"""Groups of runs that share one compiled program, trained together under ``jax.vmap``.

Two configurations share a program when they differ only in the seed and in values
(``TrainConfig.values()``, :data:`~dcdac_jax.learn.config.VALUE_KEYS`): their states, values
and demonstration buffers are stacked on a leading run axis.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from dcdac_jax.learn.config import VALUE_KEYS

__all__ = ["check_vmappable", "stack"]


def stack(trees):
    """``[pytree]`` -> one pytree whose leaves have a leading run axis."""
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


def check_vmappable(configs) -> None:
    """``ValueError`` naming the first field, other than the seed and the value fields
    (:data:`~dcdac_jax.learn.config.VALUE_KEYS`), in which two configurations differ."""
    if not configs:
        raise ValueError("no configurations to train")
    ref = configs[0].program_key()
    steps = {c.env_steps for c in configs}
    if len(steps) > 1:
        raise ValueError(f"vmapped runs need one env_steps, got {sorted(steps)}")
    for cfg in configs[1:]:
        key = cfg.program_key()
        for name in sorted(set(ref) | set(key)):
            if ref.get(name) != key.get(name):
                if isinstance(ref.get(name), dict) and isinstance(key.get(name), dict):
                    sub = sorted(k for k in set(ref[name]) | set(key[name]) if ref[name].get(k) != key[name].get(k))
                    name = f"{name}.{sub[0]}"
                raise ValueError(
                    f"{name} differs between vmapped runs: it shapes the compiled program; only "
                    f"{', '.join(VALUE_KEYS)} may vary under --vmap"
                )
