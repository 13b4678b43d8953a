"""The demonstration dataset of a run: collected or read, checked against the run and its record.

A new run collects :data:`DEMO_EPISODES` scripted episodes into its directory (or trains on a
given file); ``config.json`` records the dataset's path, relative to the run directory, and the
sha256 of its arrays, so a resumed run trains on the same data or refuses, wherever the run
directory has moved.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax

from dcdac_jax.files import recorded_path, resolve_recorded
from dcdac_jax.learn.demo_buffer import make_demo_buffer, pad_demo_rows
from dcdac_jax.run_dir import RUN_FILE
from dcdac_jax.soccer.params import EnvParams

__all__ = [
    "DEMO_EPISODES",
    "DEMO_KEY_OFFSET",
    "SHAPED_REWARD_FIELDS",
    "check_dataset_reward",
    "collect_new_dataset",
    "prepare_demos",
]

DEMO_EPISODES = 1000  # episodes collected when no --demos file is given

DEMO_KEY_OFFSET = 10_000
"""A run of seed ``s`` collects its dataset on ``jax.random.key(DEMO_KEY_OFFSET + s)``."""

SHAPED_REWARD_FIELDS = tuple(f.name for f in dataclasses.fields(EnvParams) if f.name.startswith("reward_"))
"""The ``EnvParams`` coefficients of HFO's shaped reward (with ``sparse_reward``, what defines the
reward; a dataset's returns are sums of it)."""


def check_dataset_reward(path, meta, env) -> None:
    """``ValueError`` unless the dataset's rewards are the run's (the demonstration returns of
    eq. 4 are sums of them): the same ``sparse_reward`` and, for the shaped reward, every
    :data:`SHAPED_REWARD_FIELDS` value the dataset records (a field it does not record is not
    checked)."""
    recorded = meta.get("env_params", {})
    params = env.default_params
    sparse = recorded.get("sparse_reward")
    wanted = bool(params.sparse_reward)
    name = {True: "the goal-only reward (sparse_reward=true)", False: "HFO's shaped reward (sparse_reward=false)"}
    if sparse is not None and bool(sparse) != wanted:
        raise ValueError(
            f"demonstration dataset {path}: collected with {name[bool(sparse)]}, but this run trains on "
            f"{name[wanted]}; collect one with the run's reward (leave --demos out) or set "
            f"env_overrides.sparse_reward={str(bool(sparse)).lower()}"
        )
    if wanted:
        return  # the goal-only reward ignores the shaped reward's coefficients
    for field in SHAPED_REWARD_FIELDS:
        if field in recorded and float(recorded[field]) != float(getattr(params, field)):
            raise ValueError(
                f"demonstration dataset {path}: collected with {field}={recorded[field]}, but this run trains "
                f"with {field}={float(getattr(params, field))}; collect one with the run's reward (leave --demos "
                f"out) or set env_overrides.{field}={recorded[field]}"
            )


def collect_new_dataset(env, seed: int, path: Path, log=print) -> bool:
    """Write a run's dataset to ``path``: :data:`DEMO_EPISODES` scripted episodes of ``env`` on
    the key ``DEMO_KEY_OFFSET + seed``, or their copy from the result cache
    (:mod:`dcdac_jax.result_cache`) when the same code collected them before. Returns whether it
    was a copy."""
    from dcdac_jax.demo.collect import COLLECT_LANES, collect_to_file
    from dcdac_jax.result_cache import cached_file, env_settings

    def collect(target: Path) -> dict:
        log(f"collecting {DEMO_EPISODES} demonstration episodes of {env.name} -> {target}")
        _, st = collect_to_file(env, DEMO_EPISODES, target, jax.random.key(DEMO_KEY_OFFSET + seed), lanes=COLLECT_LANES)
        log(
            f"  {st['episodes']} episodes, demonstrator goal rate {st['goals'] / max(st['episodes'], 1):.3f}, "
            f"collect {st['run_s']:.1f} s (+ compile {st['compile_s']:.1f} s)"
        )
        return {"episodes": st["episodes"], "goals": st["goals"]}

    def settings() -> dict:  # TypeError for parameters that are not plain scalars: not cached
        return {**env_settings(env, env.default_params), "episodes": DEMO_EPISODES, "lanes": COLLECT_LANES,
                "seed": DEMO_KEY_OFFSET + seed}  # fmt: skip

    facts, hit = cached_file("demos", settings, path, collect, suffix=".npz")
    if hit:
        log(
            f"demonstrations: {facts['episodes']} episodes of {env.name} (demonstrator goal rate "
            f"{facts['goals'] / max(facts['episodes'], 1):.3f}) copied from the result cache, collected "
            f"before by the same code and settings -> {path}"
        )
    return hit


def prepare_demos(config, out_dir: Path, demo_path=None, record=None, log=print, resume: bool = False):
    """The demonstration buffer and its record ``{"path", "sha256"}`` for ``config.json`` (the path
    relative to ``out_dir``).

    ``demo_path`` given: that file. Otherwise a resumed run (``record`` given) reads the dataset it
    recorded, and a new run collects :data:`DEMO_EPISODES` episodes into ``out_dir/demos.npz``. A
    resumed run refuses a dataset whose arrays differ from the recorded ones. In a multi-process run
    every process other than 0 collects (or reads) its own identical copy ``demos.p<process>.npz``.
    """
    from dcdac_jax.demo.dataset import content_hash, load_dataset

    env = config.make_env()
    i = jax.process_index()
    own_copy = out_dir / ("demos.npz" if i == 0 else f"demos.p{i}.npz")
    if demo_path is None and record is None and resume and own_copy.exists():
        demo_path = own_copy  # a run from before config.json recorded its dataset
    if demo_path is None and record is not None:
        demo_path = resolve_recorded(record["path"], out_dir) if i == 0 else own_copy
        if not demo_path.exists():
            raise ValueError(
                f"--resume {out_dir}: the run's demonstration dataset {demo_path} is gone; pass the same data "
                "with --demos FILE"
            )
    if demo_path is None:
        demo_path = own_copy
        collect_new_dataset(env, config.seed, demo_path, log)
    ds = load_dataset(demo_path, scenario=config.scenario, obs_dim=env.obs_dim, num_agents=env.num_agents)
    check_dataset_reward(demo_path, ds.meta, env)
    digest = content_hash(ds.transitions)
    if record is not None and digest != record["sha256"]:
        raise ValueError(
            f"--resume {out_dir}: the demonstration dataset {demo_path} is not the one the run trained on "
            f"(sha256 {digest[:12]}... against {str(record['sha256'])[:12]}... in {out_dir / RUN_FILE})"
        )
    buf = pad_demo_rows(make_demo_buffer(ds.transitions, config.gamma))
    return buf, {"path": recorded_path(demo_path, out_dir), "sha256": digest}
