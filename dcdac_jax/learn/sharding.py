"""Data parallelism over devices (and hosts): a 1-D mesh over lanes, state shardings, jitted entry points.

The lane axis of the environment lanes, their observations and running returns is split over
the mesh's ``data`` axis; parameters, optimiser, policy-lag buffer, beta controller, RNG and
counters are replicated. XLA's SPMD partitioner then averages the gradients across devices (the
losses are means over lanes), so no hand-written all-reduce is needed. After
``jax.distributed.initialize`` the mesh spans every process's devices and every process runs
the same program.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from dcdac_jax.learn.config import TrainConfig
from dcdac_jax.learn.state import TrainState
from dcdac_jax.learn.trainer import Learner, to_key_data

__all__ = ["check_fits_devices", "init_on_mesh", "jit_update_chunk", "make_mesh", "state_shardings"]


def check_fits_devices(cfg: TrainConfig, n: int) -> None:
    """``ValueError`` unless the lanes (and workers) of ``cfg`` split evenly over ``n`` devices."""
    if cfg.num_lanes % n or cfg.num_workers % n and n % cfg.num_workers:
        raise ValueError(
            f"num_lanes={cfg.num_lanes} must be divisible by the {n} devices of the mesh "
            f"(and num_workers={cfg.num_workers} by the devices or the devices by the workers)"
        )


def make_mesh(num_devices: int | None = None) -> Mesh:
    """A 1-D ``Mesh`` with axis ``data`` over the first ``num_devices`` devices (all by default,
    across every process after ``jax.distributed.initialize``)."""
    devices = jax.devices()
    n = len(devices) if num_devices is None else int(num_devices)
    if not 1 <= n <= len(devices):
        raise ValueError(f"asked for {n} devices, {len(devices)} available ({devices[0].platform})")
    return Mesh(np.array(devices[:n]), ("data",))


def state_shardings(state: TrainState, mesh: Mesh) -> TrainState:
    """A :class:`TrainState` of ``NamedSharding``: lanes split over ``data``, the rest replicated
    (``state`` may be concrete or abstract)."""
    lane = NamedSharding(mesh, PartitionSpec("data"))
    rep = NamedSharding(mesh, PartitionSpec())
    sh = jax.tree.map(lambda _: rep, state)
    return sh.replace(env_state=jax.tree.map(lambda _: lane, state.env_state), obs=lane, ep_return=lane)


def init_on_mesh(learner: Learner, key, mesh: Mesh) -> TrainState:
    """The state of ``learner.init(key)``, built directly on the mesh (host inputs are identical
    replicas in every process)."""
    key, k_par = jax.random.split(to_key_data(key))
    params = jax.tree.map(np.asarray, learner.init_params(k_par))
    env_params = learner.inputs.env_params
    abstract = jax.eval_shape(learner.init_state, key, params, env_params)
    init = jax.jit(learner.init_state, out_shardings=state_shardings(abstract, mesh))
    return init(np.asarray(key), params, env_params)


def jit_update_chunk(learner: Learner, mesh: Mesh | None = None, state: TrainState | None = None, donate: bool = False):
    """``jax.jit(learner.update_chunk)``; on a mesh with the shardings of ``state`` (required then).
    ``donate`` donates the input state's buffers (the passed-in state is invalid afterwards)."""
    donate_argnums = (0,) if donate else ()
    if mesh is None:
        return jax.jit(learner.update_chunk, donate_argnums=donate_argnums)
    learner = dataclasses.replace(learner, mesh=mesh)  # each device steps its own lanes
    if state is None:
        raise ValueError("jit_update_chunk on a mesh needs a state (concrete or abstract) for its shardings")
    sh = state_shardings(state, mesh)
    rep = NamedSharding(mesh, PartitionSpec())
    return jax.jit(learner.update_chunk, in_shardings=(sh, rep), out_shardings=(sh, rep), donate_argnums=donate_argnums)
