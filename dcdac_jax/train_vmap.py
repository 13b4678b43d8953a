"""Several training runs as one compiled program: ``jit(vmap(update_chunk))`` over runs.

Runs whose configurations differ only in the seed and the hyperparameter values of
:mod:`dcdac_jax.learn.hyper` (learning rate, entropy cost, beta0, ...) share one program: their
states are stacked on a leading run axis, each with its own :class:`~dcdac_jax.learn.hyper.Hyper`
and its own demonstration buffer (padded to a common size, each sampled from its own rows), and
every chunk advances them all. Each run writes the run directory :func:`dcdac_jax.train.run_training`
writes (``config.json`` with its dataset record, ``metrics.csv``, checkpoints, ``curves.png``),
so a vmapped run can be resumed, evaluated or continued on its own like any other. On one device.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp

from dcdac_jax.checkpoint import Checkpoints
from dcdac_jax.learn.beta import beta_init
from dcdac_jax.learn.demo_buffer import pad_demo_buffers
from dcdac_jax.learn.hyper import VALUE_KEYS, hyper_of, stack_hyper, static_key
from dcdac_jax.learn.trainer import ChunkInputs, controller_config, first_nonfinite, make_train
from dcdac_jax.run_dir import RUN_FILE, check_new_run_dir, continues_run, read_run, write_run
from dcdac_jax.train import (
    TrainingStopped,
    _read_csv,
    _write_csv,
    check_checkpoint_every,
    checkpoint_due,
    chunk_row,
    csv_fields,
    plot_curves,
    prepare_demos,
    run_title,
    steps_per_chunk,
    write_progress,
)

__all__ = ["check_vmappable", "run_training_vmapped"]


def check_vmappable(configs) -> None:
    """``ValueError`` naming the first field, other than the seed and the value fields
    (:data:`dcdac_jax.learn.hyper.VALUE_KEYS`), in which two configurations differ."""
    if not configs:
        raise ValueError("no configurations to train")
    ref = static_key(configs[0])
    steps = {c.env_steps for c in configs}
    if len(steps) > 1:
        raise ValueError(f"vmapped runs need one env_steps, got {sorted(steps)}")
    for cfg in configs[1:]:
        key = static_key(cfg)
        for name in sorted(set(ref) | set(key)):
            if ref.get(name) != key.get(name):
                if isinstance(ref.get(name), dict) and isinstance(key.get(name), dict):
                    sub = sorted(k for k in set(ref[name]) | set(key[name]) if ref[name].get(k) != key[name].get(k))
                    name = f"{name}.{sub[0]}"
                raise ValueError(
                    f"{name} differs between vmapped runs: it shapes the compiled program; only "
                    f"{', '.join(VALUE_KEYS)} may vary under --vmap"
                )


def run_training_vmapped(
    configs,
    out_dirs,
    *,
    progress: bool = True,
    checkpoint_every: int = 1,
    log=None,
):
    """Train every ``configs[i]`` into ``out_dirs[i]`` in lockstep -> list of each run's metric rows.

    A directory with a ``config.json`` resumes (its configuration must be ``configs[i]`` apart
    from ``env_steps``; every run continues from the newest checkpoint all of them have); any
    other must be new or empty. A run whose chunk is not finite stops there, as
    :func:`dcdac_jax.train.run_training` does (its last good checkpoint kept); the others go on,
    and :class:`~dcdac_jax.train.TrainingStopped` names the stopped runs at the end.
    """
    configs = [c.validate() for c in configs]
    check_checkpoint_every(checkpoint_every)
    out_dirs = [Path(d) for d in out_dirs]
    if len(configs) != len(out_dirs) or len(set(out_dirs)) != len(out_dirs):
        raise ValueError("one distinct output directory per configuration is needed")
    check_vmappable(configs)
    log = log or (lambda *a: print(*a, file=sys.stderr, flush=True))
    n = len(configs)
    resumed = [(d / RUN_FILE).exists() for d in out_dirs]
    records: list[Any] = [None] * n
    for i, (cfg, d) in enumerate(zip(configs, out_dirs, strict=True)):
        if resumed[i]:
            saved, records[i] = read_run(d)
            if not continues_run(saved, cfg):
                raise ValueError(f"{d}: only env_steps may differ from the run's {RUN_FILE}")
        else:
            check_new_run_dir(d)
    demos: list[Any] = [None] * n
    if configs[0].uses_demo:
        for i, (cfg, d) in enumerate(zip(configs, out_dirs, strict=True)):
            demos[i], records[i] = prepare_demos(cfg, d, None, records[i], log, resume=resumed[i])
    learner = make_train(configs[0], demos[0])  # validates the shapes; the values come from inputs
    inputs = ChunkInputs(
        env_params=learner.inputs.env_params,
        demo=pad_demo_buffers(demos) if configs[0].uses_demo else None,
        hyper=stack_hyper([hyper_of(c, controller_config(c)) for c in configs]),
    )
    fresh = [learner.init(jax.random.key(c.seed)).replace(beta=beta_init(controller_config(c))) for c in configs]
    ckpts = [Checkpoints(d / "checkpoints", background=True) for d in out_dirs]
    start = 0
    if any(resumed):
        newest = []
        for i, ck in enumerate(ckpts):
            if not resumed[i] and ck.steps():
                raise ValueError(f"--out {out_dirs[i]}: holds checkpoints but no {RUN_FILE}")
            step, _ = ck.restore_newest_good(fresh[i], log) if resumed[i] else (None, None)
            newest.append(step or 0)
        start = min(newest)
        if start:
            fresh = [ck.restore(start, s) for ck, s in zip(ckpts, fresh, strict=True)]
            log(f"resumed {n} vmapped runs at chunk {start} ({start * steps_per_chunk(configs[0]):,} env steps)")
    state = jax.tree.map(lambda *xs: jnp.stack(xs), *fresh)
    in_axes = (0, ChunkInputs(env_params=None, demo=0 if inputs.demo is not None else None, hyper=0))  # pyright: ignore[reportArgumentType]
    update_chunk = jax.jit(jax.vmap(learner.update_chunk, in_axes=in_axes))
    rows, fields = [], []
    for i, d in enumerate(out_dirs):
        r, f = _read_csv(d / "metrics.csv") if resumed[i] else ([], None)
        rows.append(r[:start])
        fields.append(f)
        write_run(d, configs[i], records[i] if configs[0].uses_demo else None)
    total = configs[0].num_chunks
    per_chunk = steps_per_chunk(configs[0])
    stopped: dict[int, str] = {}
    saved_at = [start] * n
    t_start = t0 = time.perf_counter()
    try:
        for chunk in range(start, total):
            state, metrics = update_chunk(state, inputs)
            metrics = jax.device_get(metrics)
            now = time.perf_counter()
            dt, t0 = now - t0, now
            for i in range(n):
                if i in stopped:
                    continue
                m = jax.tree.map(lambda x, i=i: x[i], metrics)
                bad = first_nonfinite(m.pop("finite"))
                row = chunk_row(m, chunk, per_chunk, dt, now - t_start)
                env_steps = row["env_steps"]
                rows[i].append(row)
                fields[i] = csv_fields(fields[i], row)
                _write_csv(out_dirs[i] / "metrics.csv", rows[i], fields[i])
                if bad is not None:
                    stopped[i] = (
                        f"{out_dirs[i]}: chunk {chunk + 1} ({env_steps:,} env steps): {bad} is not finite; "
                        f"the last good checkpoint (chunk {saved_at[i]}) is kept"
                    )
                    log(f"\nstopped {stopped[i]}")
                elif checkpoint_due(chunk + 1, total, checkpoint_every):
                    ckpts[i].save(chunk + 1, jax.tree.map(lambda x, i=i: x[i], state))
                    saved_at[i] = chunk + 1
            if progress:
                g = [float(metrics["goal_rate"][i]) for i in range(n)]
                done = f"{(chunk + 1) * per_chunk:>11,d}/{configs[0].env_steps:,} steps x {n} runs"
                rate = f"{n * per_chunk / dt:>9,.0f} steps/s  goal {min(g):.3f}-{max(g):.3f}  "
                write_progress((chunk + 1) / total, f"{done}  {rate}")
    finally:
        for ck in ckpts:
            ck.wait()  # saves in flight complete, also on an error or Ctrl-C

    if progress:
        sys.stderr.write("\n")
    for cfg, d in zip(configs, out_dirs, strict=True):
        plot_curves(d / "metrics.csv", d / "curves.png", run_title(cfg))
    log(f"done: {n} vmapped runs ({time.perf_counter() - t_start:.1f} s wall)")
    if stopped:
        raise TrainingStopped("; ".join(stopped.values()))
    return rows
