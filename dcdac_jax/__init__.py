"""dcdac-jax: DCDAC (Deep RL with Fuse Adaptive Weighted Demonstration Data) in JAX.

``dcdac_jax.make("HFO-2v2-v0")`` builds an environment, ``dcdac_jax.load_policy(run_dir)`` a
trained policy; both are imported on first use.
"""

from typing import Any

__version__ = "0.1.0"

__all__ = ["__version__", "load_policy", "make"]  # pyright: ignore[reportUnsupportedDunderAll]  (lazy, below)


def __getattr__(name: str) -> Any:
    if name == "make":
        from dcdac_jax.soccer.registry import make

        return make
    if name == "load_policy":
        from dcdac_jax.policies import load_policy

        return load_policy
    raise AttributeError(f"module 'dcdac_jax' has no attribute {name!r}")
