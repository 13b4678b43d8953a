"""Collect demonstration datasets from the scripted demonstrator (``dcdac demo``)."""

from __future__ import annotations

import dataclasses
import time

import jax
import numpy as np

import dcdac_jax
from dcdac_jax.demo.dataset import save_dataset
from dcdac_jax.evaluate import make_rollout_chunk, reset_lanes, scripted_policy
from dcdac_jax.soccer import Env


def collect_demos(env: Env, episodes: int, key, *, lanes: int = 256, chunk_steps: int = 64, params=None,
                  progress=None):
    """Run the demonstrator on ``lanes`` lanes, ``chunk_steps`` at a time (one compiled chunk),
    until at least ``episodes`` episodes have ended.

    Returns (arrays dict in the ``dcdac-demo`` layout [T, L, ...], meta dict, stats dict with
    ``compile_s`` and ``run_s`` apart).
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    params = env.default_params if params is None else params
    chunk = make_rollout_chunk(env, scripted_policy(env, params), lanes, chunk_steps, params)
    carry = reset_lanes(env, jax.random.fold_in(key, 0), lanes, params)
    t0 = time.perf_counter()
    compiled = chunk.lower(jax.random.fold_in(key, 1), carry).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    parts, ended, i = [], 0, 0
    while ended < episodes:
        carry, out = compiled(jax.random.fold_in(key, 2 + i), carry)
        out = jax.device_get(out)
        parts.append(out)
        ended += int(np.asarray(out["outcome"] > 0).sum())
        i += 1
        if progress is not None:
            progress(min(ended, episodes), episodes)
    run_s = time.perf_counter() - t0
    keys = ("obs", "action", "reward", "terminated", "truncated", "outcome")
    arrays = {k: np.concatenate([np.asarray(p[k]) for p in parts], axis=0) for k in keys}
    env_params = {f.name: np.asarray(getattr(params, f.name)).item() for f in dataclasses.fields(params)}
    meta = dict(scenario=env.name, num_agents=env.num_agents, obs_dim=env.obs_dim, num_actions=env.num_actions,
                env_params=env_params, code_version=dcdac_jax.__version__)
    stats = dict(steps=int(arrays["obs"].shape[0]), lanes=lanes, episodes=ended,
                 goals=int((arrays["outcome"] == 1).sum()), compile_s=compile_s, run_s=run_s,
                 env_steps=int(arrays["obs"].shape[0]) * lanes)
    return arrays, meta, stats


def collect_to_file(env: Env, episodes: int, path, key, *, lanes: int = 256, progress=None):
    arrays, meta, stats = collect_demos(env, episodes, key, lanes=lanes, progress=progress)
    path = save_dataset(path, arrays, meta)
    return path, stats
