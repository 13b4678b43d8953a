"""The chunked host loop of ``dcdac train``.

The learner (``dcdac_jax.learn.trainer.make_train``) gives one chunk = ``updates_per_chunk``
updates (rollout + learner + policy-lag push + beta controller) as a pure function; this module
jits it (sharded over devices when there are several), runs chunks, shows progress, appends
``metrics.csv``, writes ``config.json``, atomic orbax
checkpoints of the whole ``TrainState`` (params, optimizer, beta controller, RNG, policy-lag
buffer, env lanes) and ``curves.png``. A killed run continues with ``--resume DIR``: metrics
rows past the last checkpoint are dropped and recomputed, so the resumed CSV equals an
uninterrupted run's on CPU.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import jax
import numpy as np

from dcdac_jax.learn.config import TrainConfig, apply_overrides
from dcdac_jax.learn.demo_buffer import make_demo_buffer
from dcdac_jax.learn.networks import ActorCritic
from dcdac_jax.learn.sharding import check_fits_devices, init_on_mesh, jit_update_chunk, make_mesh
from dcdac_jax.learn.trainer import abstract_state, make_train

STEPS_PER_ITERATION = 3000  # env steps per iteration, the paper's unit of training time
CSV_FIRST = ["env_steps", "iteration", "goal_rate", "beta", "episodes", "sps"]
DEMO_EPISODES = 1000  # episodes collected when no --demos file is given


def steps_per_chunk(config) -> int:
    return config.steps_per_update * config.updates_per_chunk


def config_from_args(args):
    """TrainConfig, run directory and resume flag from ``dcdac train`` arguments."""
    if args.resume:
        out = Path(args.resume)
        cfg_path = out / "config.json"
        if not cfg_path.exists():
            raise FileNotFoundError(f"--resume {out}: no config.json there (not a training run directory)")
        config = TrainConfig.from_dict(json.loads(cfg_path.read_text()))
        if args.env_steps is not None:  # allow extending a finished run
            config = dataclasses.replace(config, env_steps=args.env_steps)
        config.validate()
        return config, out, True
    kw = {}
    for arg, field in (
        ("scenario", "scenario"),
        ("algo", "algo"),
        ("env_steps", "env_steps"),
        ("seed", "seed"),
        ("lanes", "num_lanes"),
        ("workers", "num_workers"),
        ("policy_lag", "policy_lag"),
        ("demo_mode", "demo_mode"),
    ):
        v = getattr(args, arg, None)
        if v is not None:
            kw[field] = v
    config = TrainConfig(**kw)
    if args.beta is not None or args.beta0 is not None:
        beta = config.beta
        beta = dataclasses.replace(
            beta,
            **({"schedule": args.beta} if args.beta else {}),
            **({"beta0": args.beta0} if args.beta0 is not None else {}),
        )
        config = dataclasses.replace(config, beta=beta)
    config = apply_overrides(config, getattr(args, "set", None) or [])
    config.validate()
    out = Path(args.out) if args.out else Path("runs") / f"{config.scenario}-{config.algo}-s{config.seed}"
    return config, out, False


def prepare_demos(config, out_dir: Path, demo_path=None, log=print):
    """Load (or collect once into ``out_dir/demos.npz``) the dataset and build the device buffer.

    In a multi-process run every process other than 0 collects its own identical copy (same key)
    into ``out_dir/demos.p<process>.npz``, so no process reads a file another is writing.
    """
    from dcdac_jax.demo.dataset import load_dataset

    env = config.make_env()
    if demo_path is None:
        i = jax.process_index()
        demo_path = out_dir / ("demos.npz" if i == 0 else f"demos.p{i}.npz")
        if not demo_path.exists():
            from dcdac_jax.demo.collect import collect_to_file

            log(f"collecting {DEMO_EPISODES} demonstration episodes of {config.scenario} -> {demo_path}")
            _, st = collect_to_file(env, DEMO_EPISODES, demo_path, jax.random.key(10_000 + config.seed))
            log(
                f"  {st['episodes']} episodes, demonstrator goal rate {st['goals'] / max(st['episodes'], 1):.3f}, "
                f"collect {st['run_s']:.1f} s (+ compile {st['compile_s']:.1f} s)"
            )
    ds = load_dataset(demo_path, scenario=config.scenario, obs_dim=env.obs_dim, num_agents=env.num_agents)
    return make_demo_buffer(ds.transitions, config.gamma)


class _Checkpoints:
    """orbax CheckpointManager over the TrainState pytree (atomic: written to a temp dir, renamed)."""

    def __init__(self, directory: Path, keep: int = 2):
        import orbax.checkpoint as ocp

        self._ocp = ocp
        self.mgr = ocp.CheckpointManager(directory.resolve(), options=ocp.CheckpointManagerOptions(max_to_keep=keep))

    def latest(self):
        return self.mgr.latest_step()

    def save(self, step: int, state):
        self.mgr.save(step, args=self._ocp.args.StandardSave(state))
        self.mgr.wait_until_finished()

    def restore(self, step: int, like) -> Any:
        """The checkpoint of ``step`` restored into the shapes, dtypes and shardings of ``like``
        (arrays or ``ShapeDtypeStruct``; no sharding means the first local device)."""
        device = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])

        def target(x):
            sharding = getattr(x, "sharding", None) or device
            return jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=sharding)

        abstract = jax.tree.map(target, like)
        return self.mgr.restore(step, args=self._ocp.args.StandardRestore(abstract))


def _scalar_metrics(metrics) -> dict:
    row = {}
    for k, v in metrics.items():
        a = np.asarray(v)
        if a.ndim == 0:
            row[k] = a.item()
        elif a.size <= 8:
            for i, x in enumerate(a.reshape(-1)):
                row[f"{k}_{i}"] = x.item()
    return row


def final_goal_rate(rows, frac: float = 0.1) -> float:
    """Mean training goal rate over the last ``frac`` of a run's metric rows (CSV strings or
    floats; chunks with no ended episode, NaN, are skipped); NaN when there is none."""
    g = [float(r["goal_rate"]) for r in rows if str(r.get("goal_rate", "")) not in ("", "nan")]
    if not g:
        return float("nan")
    k = max(1, int(len(g) * frac))
    return sum(g[-k:]) / k


def _read_csv(path: Path):
    if not path.exists():
        return [], None
    with path.open() as f:
        r = csv.DictReader(f)
        return list(r), r.fieldnames


def _write_csv(path: Path, rows, fields):
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def plot_curves(csv_path: Path, png_path: Path, title: str = ""):
    """Goal rate (and beta) against env steps, with the paper's iterations on a second axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows, _ = _read_csv(csv_path)
    if not rows:
        return
    x = np.array([float(r["env_steps"]) for r in rows])
    g = np.array([float(r["goal_rate"]) if r["goal_rate"] not in ("", "nan") else np.nan for r in rows])
    b = np.array([float(r["beta"]) for r in rows])
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(x, g, color="tab:blue", label="goal rate (training)")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("goal rate")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax2 = ax.twinx()
    ax2.plot(x, b, color="tab:orange", alpha=0.7, label="beta")
    ax2.set_ylabel("beta")
    ax2.set_ylim(0, max(0.2, float(np.nanmax(b)) * 1.2 if len(b) else 1))
    top = ax.secondary_xaxis(
        "top", functions=(lambda s: np.asarray(s) / STEPS_PER_ITERATION, lambda i: np.asarray(i) * STEPS_PER_ITERATION)
    )
    top.set_xlabel("iterations (3,000 env steps)")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper left")
    ax.set_title(title)
    fig.tight_layout()
    tmp = png_path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, png_path)


def run_training(
    config: TrainConfig,
    out_dir,
    *,
    resume: bool = False,
    demo_path=None,
    progress: bool = True,
    checkpoint_every: int = 1,
    log=None,
    devices: int | None = None,
):
    """Train to ``config.env_steps``; returns (final TrainState, list of metric rows).

    ``devices``: shard lanes over this many devices (all of them, across every process after
    ``jax.distributed.initialize``, when None; one device means no mesh). Only process 0 writes
    ``config.json``, ``metrics.csv`` and ``curves.png``; every process takes part in checkpoints.
    """
    config.validate()
    out_dir = Path(out_dir)
    lead = jax.process_index() == 0
    log = log or (lambda *a: print(*a, file=sys.stderr, flush=True))
    if not lead:
        log, progress = (lambda *a: None), False
    n_dev = len(jax.devices()) if devices is None else devices
    mesh = make_mesh(n_dev) if n_dev > 1 else None
    if mesh is not None:
        check_fits_devices(config, n_dev)  # before any demonstration collection or compile
    cfg_path = out_dir / "config.json"
    if not resume and cfg_path.exists():
        raise ValueError(f"{out_dir} already holds a run (config.json); use --resume {out_dir} or another --out")
    out_dir.mkdir(parents=True, exist_ok=True)
    if not resume and lead:
        tmp = cfg_path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(config.to_dict(), indent=2))
        os.replace(tmp, cfg_path)

    demos = prepare_demos(config, out_dir, demo_path, log) if config.uses_demo else None
    learner = make_train(config, demos)
    if mesh is not None:
        log(
            f"data parallel over {n_dev} devices ({jax.process_count()} process(es)): "
            f"{config.num_lanes // n_dev} lanes per device"
        )
        state = init_on_mesh(learner, jax.random.key(config.seed), mesh)
    else:
        state = learner.init(jax.random.key(config.seed))
    update_chunk = jit_update_chunk(learner, mesh, state)
    ckpt = _Checkpoints(out_dir / "checkpoints")
    csv_path = out_dir / "metrics.csv"
    rows, fields = _read_csv(csv_path)
    start_chunk = 0
    latest = ckpt.latest() if resume else None
    if latest is not None:
        start_chunk = int(latest)
        state = ckpt.restore(start_chunk, state)  # any device count: restored onto the state's shardings
        rows = rows[:start_chunk]
        log(f"resumed {out_dir} at chunk {start_chunk} ({start_chunk * steps_per_chunk(config):,} env steps)")
    elif resume:
        rows = []
    total = config.num_chunks
    t_start = time.perf_counter()
    t0 = time.perf_counter()
    compile_s = None
    for chunk in range(start_chunk, total):
        state, metrics = update_chunk(state, learner.inputs)
        metrics = jax.device_get(metrics)
        now = time.perf_counter()
        dt = now - t0
        t0 = now
        if compile_s is None:
            compile_s = dt  # first call includes compilation
        row = _scalar_metrics(metrics)
        env_steps = int(row.get("env_steps", (chunk + 1) * steps_per_chunk(config)))
        row["env_steps"] = env_steps
        row["iteration"] = env_steps / STEPS_PER_ITERATION
        row["sps"] = steps_per_chunk(config) / dt
        row["wall_s"] = now - t_start
        rows.append(row)
        if fields is None or any(k not in fields for k in row):
            fields = CSV_FIRST + sorted(k for k in row if k not in CSV_FIRST)
        if lead:
            _write_csv(csv_path, rows, fields)
        if (chunk + 1) % checkpoint_every == 0 or chunk + 1 == total:
            ckpt.save(chunk + 1, state)
        if progress:
            frac = (chunk + 1) / total
            g = row.get("goal_rate", float("nan"))
            sys.stderr.write(
                f"\r[{'#' * int(30 * frac):<30s}] {env_steps:>11,d}/{config.env_steps:,} steps  "
                f"{row['sps']:>9,.0f} steps/s  goal {g:5.3f}  beta {row.get('beta', 0):.3f}  "
            )
            sys.stderr.flush()
    if progress:
        sys.stderr.write("\n")
    if lead:
        plot_curves(csv_path, out_dir / "curves.png", f"{config.scenario} {config.algo} seed {config.seed}")
    wall = time.perf_counter() - t_start
    log(f"done: {out_dir} ({wall:.1f} s wall, first chunk incl. compile {compile_s or 0:.1f} s)")
    return state, rows


def load_policy(run_dir: Path, env, greedy: bool = False):
    """One-lane policy ``(key, state, obs) -> actions`` from a run's latest checkpoint."""
    from dcdac_jax.evaluate import network_policy

    config = TrainConfig.from_dict(json.loads((Path(run_dir) / "config.json").read_text()))
    if config.scenario != env.name:
        raise ValueError(f"run {run_dir} trained on {config.scenario}, not {env.name}")
    ckpt = _Checkpoints(Path(run_dir) / "checkpoints")
    step = ckpt.latest()
    if step is None:
        raise FileNotFoundError(f"run {run_dir} has no checkpoint yet")
    like = abstract_state(config)  # the TrainState layout does not depend on the demonstrations
    state = ckpt.restore(step, like)
    net = ActorCritic(hidden=tuple(config.hidden), num_actions=env.num_actions)
    return network_policy(net, state.params, greedy=greedy)
