"""The simulator behind other libraries' environment APIs, one module per library (each needs its extra).

- ``dcdac_jax.adapters.jaxmarl``: a JaxMARL ``MultiAgentEnv`` (jittable, one lane; vmap it).
- ``dcdac_jax.adapters.pettingzoo``: a PettingZoo ``ParallelEnv`` over one lane (numpy in and out).
- ``dcdac_jax.adapters.gymnasium``: a Gymnasium ``Env`` for one attacker and a ``VectorEnv`` over
  many lanes (numpy in and out), plus ``register_gymnasium()`` for ``gymnasium.make``.

Nothing is imported here: import the module of the library you installed.
"""
