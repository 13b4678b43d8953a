"""dcdac-jax: DCDAC (Deep RL with Fuse Adaptive Weighted Demonstration Data) in JAX."""

__version__ = "0.1.0"
