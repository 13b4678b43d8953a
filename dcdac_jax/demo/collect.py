"""Collect demonstration datasets from the scripted demonstrator (``dcdac demo``)."""

from __future__ import annotations

import dataclasses
import time

import jax
import numpy as np

import dcdac_jax
from dcdac_jax.demo.dataset import FIELDS, save_dataset
from dcdac_jax.demo.policy import scripted_actions
from dcdac_jax.rollout import Transition, check_lane_memory, lane_policy, reset_lanes, rollout
from dcdac_jax.soccer import GOAL, Env

COLLECT_LANES = 256
"""Lanes a collection runs at once unless told (with the key, what fixes a dataset's episodes)."""


def collect_demos(
    env: Env, episodes: int, key, *, lanes: int = COLLECT_LANES, chunk_steps: int = 64, params=None, progress=None
):
    """Run the demonstrator on ``lanes`` lanes, ``chunk_steps`` cycles per compiled call, until at
    least ``episodes`` episodes have ended.

    Returns ``(transitions, meta, stats)``: a host ``Transition`` ``[T, L, ...]`` of the dataset
    fields, the dataset meta, and counts with ``compile_s`` and ``run_s`` apart.
    """
    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    check_lane_memory(env, lanes, chunk_steps, "--lanes")
    params = env.default_params if params is None else params
    policy = lane_policy(lambda k, s, o: scripted_actions(k, s, params, env), lanes)

    def chunk(key, carry):  # the parameters are compile-time constants here
        (env_state, obs), tr = rollout(env, policy, params, carry[1], carry[0], key, chunk_steps)
        return (obs, env_state), {name: getattr(tr, name) for name in FIELDS}

    carry = jax.jit(lambda k, p: reset_lanes(env, k, lanes, p))(jax.random.fold_in(key, 0), params)
    t0 = time.perf_counter()
    compiled = jax.jit(chunk).lower(jax.random.fold_in(key, 1), carry).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    parts, ended, i = [], 0, 0
    while ended < episodes:
        carry, out = compiled(jax.random.fold_in(key, 2 + i), carry)
        out = jax.device_get(out)
        parts.append(out)
        ended += int(np.count_nonzero(out["outcome"] > 0))
        i += 1
        if progress is not None:
            progress(min(ended, episodes), episodes)
    run_s = time.perf_counter() - t0
    tr = Transition(**{k: np.concatenate([p[k] for p in parts], axis=0) for k in FIELDS})
    env_params = {f.name: np.asarray(getattr(params, f.name)).item() for f in dataclasses.fields(params)}
    meta = dict(
        scenario=env.name,
        num_agents=env.num_agents,
        obs_dim=env.obs_dim,
        num_actions=env.num_actions,
        env_params=env_params,
        code_version=dcdac_jax.__version__,
    )
    steps = int(tr.obs.shape[0])
    stats = dict(
        steps=steps,
        lanes=lanes,
        episodes=ended,
        goals=int(np.count_nonzero(tr.outcome == GOAL)),
        compile_s=compile_s,
        run_s=run_s,
        env_steps=steps * lanes,
    )
    return tr, meta, stats


def collect_to_file(env: Env, episodes: int, path, key, *, lanes: int = COLLECT_LANES, progress=None):
    """:func:`collect_demos` then :func:`save_dataset` -> ``(path, stats)``."""
    tr, meta, stats = collect_demos(env, episodes, key, lanes=lanes, progress=progress)
    return save_dataset(path, tr, meta), stats
