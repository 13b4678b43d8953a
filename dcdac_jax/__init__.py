"""dcdac-jax: DCDAC (Deep RL with Fuse Adaptive Weighted Demonstration Data) in JAX.

``dcdac_jax.make("HFO-2v2-v0")`` builds an environment, ``dcdac_jax.load_policy(run_dir)`` a
trained policy; both are imported on first use. Importing the package adds XLA's CPU flags
for the simulator to ``XLA_FLAGS`` (:func:`dcdac_jax.jax_setup.use_cpu_flags`;
``DCDAC_CPU_FLAGS=0`` leaves ``XLA_FLAGS`` alone).
"""

from typing import Any

from dcdac_jax.jax_setup import use_cpu_flags

use_cpu_flags()

__version__ = "0.4.0"

__all__ = ["__version__", "load_policy", "make"]  # pyright: ignore[reportUnsupportedDunderAll]  (lazy, below)


def __getattr__(name: str) -> Any:
    if name == "make":
        from dcdac_jax.soccer.registry import make

        return make
    if name == "load_policy":
        from dcdac_jax.policies import load_policy

        return load_policy
    raise AttributeError(f"module 'dcdac_jax' has no attribute {name!r}")
