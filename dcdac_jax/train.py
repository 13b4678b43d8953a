"""The chunked host loop of ``dcdac train`` and ``dcdac sweep``: one loop for a group of runs.

A group is one run, or several runs whose configurations share one compiled program (they
differ only in the seed and the values of ``TrainConfig.values()``), trained in
lockstep as ``jit(vmap(update_chunk))`` over a leading run axis. One run alone is jitted as it
is, and may be sharded over devices. The learner (``dcdac_jax.learn.trainer.make_train``) gives
one chunk = ``updates_per_chunk`` updates as a pure function; this loop runs chunks and, for
every run of the group, shows progress, appends ``metrics.csv``, writes ``config.json``, atomic
orbax checkpoints of the whole ``TrainState`` and ``curves.png``. A killed run continues where
its last checkpoint left it: metrics rows past it are dropped and recomputed, so the resumed CSV
equals an uninterrupted run's on CPU.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

import jax

from dcdac_jax.checkpoint import Checkpoints
from dcdac_jax.files import read_csv, write_csv
from dcdac_jax.learn.beta import beta_init
from dcdac_jax.learn.config import TrainConfig
from dcdac_jax.learn.demo_buffer import pad_demo_buffers
from dcdac_jax.learn.groups import check_vmappable, stack
from dcdac_jax.learn.sharding import check_fits_devices, init_on_mesh, jit_update_chunk, make_mesh
from dcdac_jax.learn.trainer import ChunkInputs, first_nonfinite, make_train
from dcdac_jax.logs import chunk_row, csv_fields, open_logs, plot_curves, run_title, write_progress
from dcdac_jax.progress import Progress
from dcdac_jax.run_demos import prepare_demos
from dcdac_jax.run_dir import (
    RUN_FILE,
    check_new_run_dir,
    continues_run,
    read_run,
    record_machine,
    record_phases,
    write_run,
)

__all__ = ["TrainingStopped", "check_vmappable", "run_group", "run_training", "steps_per_chunk"]


class TrainingStopped(RuntimeError):
    """A run stopped on a non-finite loss, gradient or parameter; its last good checkpoint is kept."""


def steps_per_chunk(config) -> int:
    return config.steps_per_update * config.updates_per_chunk


def check_checkpoint_every(every) -> None:
    """``ValueError`` unless ``every`` (chunks between checkpoints) is an integer >= 1."""
    if not (isinstance(every, int) and every >= 1):
        raise ValueError(f"--checkpoint-every must be an integer >= 1, got {every!r}")


def checkpoint_due(chunks_done: int, total: int, every: int) -> bool:
    """Whether the loop saves after ``chunks_done`` of ``total`` chunks: every ``every``-th, and the last."""
    return chunks_done % every == 0 or chunks_done == total


@dataclasses.dataclass
class _Run:
    """The host side of one run of the group: its directory, files and what the loop knows of it."""

    config: TrainConfig
    out_dir: Path
    resumed: bool
    record: Any = None  # the dataset record of config.json
    demos: Any = None
    ckpt: Any = None
    rows: list = dataclasses.field(default_factory=list)
    fields: Any = None
    saved_at: int = 0
    stopped: str | None = None
    logs: list = dataclasses.field(default_factory=list)  # TensorBoard / W&B

    @property
    def csv_path(self) -> Path:
        return self.out_dir / "metrics.csv"


def _stop_message(run: _Run, chunk: int, env_steps: int, bad: str) -> str:
    kept = f"the last good checkpoint (chunk {run.saved_at}) is kept" if run.saved_at else "no checkpoint was saved"
    return (
        f"chunk {chunk + 1} ({env_steps:,} env steps): {bad} is not finite (NaN or inf), so the run stopped; "
        f"{kept}. Its metrics are the last row of {run.csv_path}. Resuming would repeat it: change the settings "
        "(e.g. a lower lr) in a new run"
    )


def run_training(config: TrainConfig, out_dir, *, resume: bool = False, demo_path=None, **kw):
    """Train one run to ``config.env_steps``; returns (final TrainState, list of metric rows).

    A group of one (:func:`run_group`); ``resume``: continue the run in ``out_dir`` (it must be
    one) instead of starting a new one there; ``demo_path``: the demonstration dataset to train
    on instead of collecting one.
    """
    states, rows = run_group([config], [out_dir], resume=resume, demo_paths=[demo_path], **kw)
    return states[0], rows[0]


def run_group(
    configs,
    out_dirs,
    *,
    resume: bool | None = None,
    demo_paths=None,
    progress: bool = True,
    checkpoint_every: int = 1,
    log=None,
    devices: int | None = None,
    tensorboard: bool = False,
    wandb: bool = False,
    wandb_group: str | None = None,
):
    """Train every ``configs[i]`` into ``out_dirs[i]`` in lockstep -> (final states, metric rows per run).

    ``resume``: True, every directory is a run to continue; False, every one must be new, empty
    or left by a failed start (``run_dir``); None, each directory holding a ``config.json``
    continues (its configuration must be ``configs[i]`` apart from ``env_steps``) and the others
    start. The group continues from the newest checkpoint all its runs have.

    ``checkpoint_every``: checkpoint after every this many chunks and after the last one; a kill
    loses the chunks since the last save. ``tensorboard``: also write TensorBoard event files;
    ``wandb``: also log to Weights & Biases, one W&B run per run directory (``wandb_group``: their
    W&B group).

    ``devices`` (one run only): shard lanes over this many devices (all of them, across every
    process after ``jax.distributed.initialize``, when None; one device means no mesh). Only
    process 0 writes ``config.json``, ``metrics.csv`` and ``curves.png``; every process takes part
    in checkpoints. A group of several runs is one program on one device.

    ``config.json`` is written once start-up has succeeded. A chunk with a non-finite loss,
    gradient or parameter stops its run before it is checkpointed; the others go on, and
    :class:`TrainingStopped` names the stopped runs at the end.
    """
    configs = [c.validate() for c in configs]
    check_checkpoint_every(checkpoint_every)
    out_dirs = [Path(d) for d in out_dirs]
    n = len(configs)
    if len(out_dirs) != n or len(set(out_dirs)) != n:
        raise ValueError("one distinct output directory per configuration is needed")
    check_vmappable(configs)
    demo_paths = list(demo_paths) if demo_paths is not None else [None] * n
    lead = jax.process_index() == 0
    log = log or (lambda *a: print(*a, file=sys.stderr, flush=True))
    if not lead:
        log, progress = (lambda *a: None), False
    mesh = _group_mesh(configs, devices)

    t0 = time.perf_counter()
    runs = _open_runs(configs, out_dirs, resume, lead)
    _prepare_demos(runs, demo_paths, log)
    t_demos = time.perf_counter()
    learner = make_train(configs[0], runs[0].demos)  # a group: the shapes; the values come from the inputs
    fresh = _fresh_states(learner, configs, mesh, log)
    start, fresh = _restore(runs, fresh, log)
    _start_runs(runs, start, lead, tensorboard=tensorboard, wandb=wandb, wandb_group=wandb_group)
    program = _Program.of(learner, runs, fresh, mesh)
    t_start = time.perf_counter()
    try:
        state, compile_s = _train_chunks(program, runs, start, lead, checkpoint_every, progress, log)
    finally:
        for run in runs:
            run.ckpt.wait()  # saves in flight complete, also on an error or Ctrl-C
    t_end = time.perf_counter()
    _finish_runs(runs, lead)
    where = runs[0].out_dir if n == 1 else f"{n} vmapped runs"
    log(f"done: {where} ({t_end - t_start:.1f} s wall, first chunk incl. compile {compile_s or 0:.1f} s)")
    if lead:
        chunks = max(len(runs[0].rows) - start, 1)
        steady = (t_end - t_start - (compile_s or 0.0)) / max(chunks - 1, 1)  # one chunk after the first
        for run in runs:
            record_phases(run.out_dir, replace=True, demonstrations_s=t_demos - t0, setup_s=t_start - t_demos,
                          compile_s=max((compile_s or 0.0) - steady, 0.0), training_s=t_end - t_start,
                          curves_s=time.perf_counter() - t_end)  # fmt: skip
    return [program.run_state(state, i) for i in range(n)], [run.rows for run in runs]


def _group_mesh(configs, devices):
    """The device mesh of a group (None: one device), checked before any collection or compile."""
    n = len(configs)
    if devices is not None and not (isinstance(devices, int) and devices >= 1):
        raise ValueError(f"--devices must be an integer >= 1, got {devices!r}")
    n_dev = 1 if n > 1 else len(jax.devices()) if devices is None else devices
    if n > 1 and devices not in (None, 1):
        raise ValueError(f"--devices {devices}: a group of {n} runs is one program on one device")
    mesh = make_mesh(n_dev) if n_dev > 1 else None
    if mesh is not None:
        check_fits_devices(configs[0], n_dev)
    return mesh


def _open_runs(configs, out_dirs, resume, lead) -> list[_Run]:
    """One :class:`_Run` per directory: a run to continue (its ``config.json`` must be the
    configuration's apart from ``env_steps``) or a new one (the directory checked)."""
    runs = []
    for cfg, d in zip(configs, out_dirs, strict=True):
        resumed = (d / RUN_FILE).exists() if resume is None else resume
        run = _Run(cfg, d, resumed)
        if resumed:
            saved, run.record = read_run(d)
            if not continues_run(saved, cfg):
                raise ValueError(f"--resume {d}: only env_steps may differ from the run's {RUN_FILE}")
        elif lead:
            check_new_run_dir(d)
        else:
            d.mkdir(parents=True, exist_ok=True)
        runs.append(run)
    return runs


def _prepare_demos(runs, demo_paths, log) -> None:
    """Each run's demonstration buffer and its record (collected, read or checked), when the
    algorithm uses demonstrations."""
    for run, demo_path in zip(runs, demo_paths, strict=True):
        if run.config.uses_demo:
            run.demos, run.record = prepare_demos(run.config, run.out_dir, demo_path, run.record, log,
                                                  resume=run.resumed)  # fmt: skip
        elif demo_path is not None:
            log(f"note: --demos is not used by algo={run.config.algo}")


def _fresh_states(learner, configs, mesh, log) -> list:
    """The initial ``TrainState`` of every run (placed on the mesh when there is one)."""
    if len(configs) == 1 and mesh is not None:
        n_dev = mesh.size
        log(
            f"data parallel over {n_dev} devices ({jax.process_count()} process(es)): "
            f"{configs[0].num_lanes // n_dev} lanes per device"
        )
        return [init_on_mesh(learner, jax.random.key(configs[0].seed), mesh)]
    if len(configs) == 1:
        return [learner.init(jax.random.key(configs[0].seed))]
    return [learner.init(jax.random.key(c.seed)).replace(beta=beta_init(c.controller)) for c in configs]


def _restore(runs, fresh, log) -> tuple[int, list]:
    """``(start chunk, states)``: every run's checkpoints opened, and a resumed group restored at
    the newest checkpoint all of its runs have (0 and the fresh states for a new group)."""
    for run in runs:
        run.ckpt = Checkpoints(run.out_dir / "checkpoints", background=True)
    newest = []
    for run, state in zip(runs, fresh, strict=True):
        if not run.resumed and run.ckpt.steps():
            raise ValueError(f"--out {run.out_dir}: holds checkpoints but no {RUN_FILE}; choose a new or empty "
                             "directory")  # fmt: skip
        step, restored = run.ckpt.restore_newest_good(state, log) if run.resumed else (None, None)
        newest.append((step or 0, restored))
    start = min(step for step, _ in newest)
    if start:
        fresh = [restored if step == start else run.ckpt.restore(start, state)
                 for run, state, (step, restored) in zip(runs, fresh, newest, strict=True)]  # fmt: skip
        where = runs[0].out_dir if len(runs) == 1 else f"{len(runs)} vmapped runs"
        log(f"resumed {where} at chunk {start} ({start * steps_per_chunk(runs[0].config):,} env steps)")
    return start, fresh


def _start_runs(runs, start, lead, **log_kw) -> None:
    """Each run's metrics so far (a resumed CSV cut at ``start``), its loggers and, start-up having
    succeeded, its ``config.json``."""
    total = runs[0].config.num_chunks
    for run in runs:
        if run.resumed:
            run.rows, run.fields = read_csv(run.csv_path)
            run.rows = run.rows[:start]
        run.saved_at = start
        if start > total:
            raise ValueError(
                f"--resume {run.out_dir}: the run is at chunk {start}, past the {total} chunks of "
                f"--env-steps {run.config.env_steps:,}"
            )
        if lead:
            run.logs = open_logs(run.out_dir, run.config, start * steps_per_chunk(run.config), **log_kw)
            write_run(run.out_dir, run.config, run.record if run.config.uses_demo else None)
            record_machine(run.out_dir, start)


@dataclasses.dataclass
class _Program:
    """The compiled chunk of a group: its state and inputs, and how to read one run out of them."""

    state: Any
    inputs: Any
    update_chunk: Any
    run_state: Any  # (group state or metrics, run index) -> that run's

    @classmethod
    def of(cls, learner, runs, fresh, mesh) -> _Program:
        """One run jitted as it is (sharded over the mesh, if any); several runs ``jit(vmap)``-ed
        over a leading run axis, their demonstration buffers padded to one shape."""
        if len(runs) == 1:
            state = fresh[0]
            return cls(state, learner.inputs, jit_update_chunk(learner, mesh, state), lambda s, i: s)
        uses_demo = runs[0].config.uses_demo
        inputs = ChunkInputs(
            env_params=learner.inputs.env_params,
            demo=pad_demo_buffers([r.demos for r in runs]) if uses_demo else None,
            values=stack([r.config.values() for r in runs]),
        )
        in_axes = (0, ChunkInputs(env_params=None, demo=0 if uses_demo else None, values=0))  # pyright: ignore[reportArgumentType]
        update_chunk = jax.jit(jax.vmap(learner.update_chunk, in_axes=in_axes))
        return cls(stack(fresh), inputs, update_chunk, lambda s, i: jax.tree.map(lambda x: x[i], s))


def _train_chunks(program: _Program, runs, start, lead, checkpoint_every, progress, log):
    """Chunks ``start..num_chunks`` -> (final group state, seconds of the first chunk, compile
    included): each run's metrics row written and logged, non-finite runs stopped, checkpoints
    saved as due, progress shown (:class:`dcdac_jax.progress.Progress`)."""
    n, cfg = len(runs), runs[0].config
    total, per_chunk = cfg.num_chunks, steps_per_chunk(cfg)
    state = program.state
    t_start = t0 = time.perf_counter()
    compile_s = None
    bar = Progress(total * per_chunk, "env steps", "train", initial=start * per_chunk, enabled=progress)
    try:
        for chunk in range(start, total):
            state, metrics = program.update_chunk(state, program.inputs)
            metrics = jax.device_get(metrics)
            now = time.perf_counter()
            dt, t0 = now - t0, now
            compile_s = dt if compile_s is None else compile_s  # the first call includes compilation
            for i, run in enumerate(runs):
                if run.stopped is not None:
                    continue
                m = program.run_state(metrics, i)
                bad = first_nonfinite(m.pop("finite"))
                row = chunk_row(m, chunk, per_chunk, dt, now - t_start)
                run.rows.append(row)
                run.fields = csv_fields(run.fields, row)
                if lead:
                    write_csv(run.csv_path, run.rows, run.fields)
                for lg in run.logs:
                    lg.row(row)
                if bad is not None:
                    run.stopped = _stop_message(run, chunk, row["env_steps"], bad)
                    if n > 1:
                        log(f"\nstopped {run.out_dir}: {run.stopped}")
                elif checkpoint_due(chunk + 1, total, checkpoint_every):
                    run.ckpt.save(chunk + 1, program.run_state(state, i))
                    run.saved_at = chunk + 1
            if all(run.stopped is not None for run in runs):
                break
            write_progress(bar, per_chunk, _progress_text(runs, metrics))
    finally:
        bar.close()
    return state, compile_s


def _progress_text(runs, metrics) -> str:
    """The status beside the progress count after a chunk: the goal rate (and beta for one run)."""
    n = len(runs)
    if n == 1:
        row = runs[0].rows[-1]
        g, b = row.get("goal_rate", float("nan")), row.get("beta", 0)
        return f"goal {g:5.3f}  beta {b:.3f}"
    g = [float(metrics["goal_rate"][i]) for i in range(n)]
    return f"{n} runs, goal {min(g):.3f}-{max(g):.3f}"


def _finish_runs(runs, lead) -> None:
    """Each run's ``curves.png`` and loggers closed; :class:`TrainingStopped` naming the stopped runs."""
    for run in runs:
        if lead:
            plot_curves(run.csv_path, run.out_dir / "curves.png", run_title(run.config))
        for lg in run.logs:
            lg.image(run.out_dir / "curves.png")
            lg.close()
    stopped = [r for r in runs if r.stopped is not None]
    if stopped:
        n = len(runs)
        raise TrainingStopped(stopped[0].stopped if n == 1 else "; ".join(f"{r.out_dir}: {r.stopped}" for r in stopped))
