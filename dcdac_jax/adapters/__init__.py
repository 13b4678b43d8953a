"""The simulator behind other libraries' environment APIs, one module per library (each needs its extra).

- ``dcdac_jax.adapters.jaxmarl``: a JaxMARL ``MultiAgentEnv`` (jittable, one lane; vmap it).
- ``dcdac_jax.adapters.pettingzoo``: a PettingZoo ``ParallelEnv`` over one lane (numpy in and out).
- ``dcdac_jax.adapters.gymnasium``: a Gymnasium ``Env`` for one attacker and a ``VectorEnv`` over
  many lanes (numpy in and out), plus ``register_gymnasium()`` for ``gymnasium.make``.
- ``dcdac_jax.adapters.hfo``: the real HFO server's low-level features and actions mapped to this
  simulator's observation and 12 actions (no extra; ``experiments/hfo/`` runs the server).

Nothing is imported here: import the module of the library you installed. Importing one without
its library raises ``ModuleNotFoundError`` naming the extra to install.
"""

from __future__ import annotations


def missing_extra(module: str, extra: str, err: ModuleNotFoundError) -> ModuleNotFoundError:
    """The error for adapter ``module`` whose library failed to import with ``err``: it names the
    missing top-level package and the package extra that installs it."""
    missing = err.name.split(".")[0] if err.name else None
    return ModuleNotFoundError(
        f"{module} needs the {extra!r} extra ({missing or str(err)!r} is not installed): "
        f"pip install 'dcdac-jax[{extra}]'",
        name=missing,
    )
