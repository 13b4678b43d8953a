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

import jax
import numpy as np

from dcdac_jax.checkpoint import Checkpoints
from dcdac_jax.learn.config import TrainConfig, apply_overrides
from dcdac_jax.learn.demo_buffer import make_demo_buffer
from dcdac_jax.learn.sharding import check_fits_devices, init_on_mesh, jit_update_chunk, make_mesh
from dcdac_jax.learn.trainer import first_nonfinite, make_train
from dcdac_jax.run_dir import RUN_FILE, check_new_run_dir, continues_run, read_run, write_run
from dcdac_jax.soccer.params import EnvParams

STEPS_PER_ITERATION = 3000  # env steps per iteration, the paper's unit of training time
CSV_FIRST = ["env_steps", "iteration", "goal_rate", "beta", "episodes", "sps"]
DEMO_EPISODES = 1000  # episodes collected when no --demos file is given


def steps_per_chunk(config) -> int:
    return config.steps_per_update * config.updates_per_chunk


def check_checkpoint_every(every) -> None:
    """``ValueError`` unless ``every`` (chunks between checkpoints) is an integer >= 1."""
    if not (isinstance(every, int) and every >= 1):
        raise ValueError(f"--checkpoint-every must be an integer >= 1, got {every!r}")


def checkpoint_due(chunks_done: int, total: int, every: int) -> bool:
    """Whether the loop saves after ``chunks_done`` of ``total`` chunks: every ``every``-th, and the last."""
    return chunks_done % every == 0 or chunks_done == total


CONFIG_FLAGS = (
    ("scenario", "--scenario"),
    ("algo", "--algo"),
    ("seed", "--seed"),
    ("lanes", "--lanes"),
    ("workers", "--workers"),
    ("policy_lag", "--policy-lag"),
    ("beta", "--beta"),
    ("beta0", "--beta0"),
    ("demo_mode", "--demo-mode"),
    ("set", "--set"),
    ("out", "--out"),
)
"""``dcdac train`` flags that define a run: refused with ``--resume`` (the run's are in its config.json)."""


def config_from_args(args):
    """TrainConfig, run directory and resume flag from ``dcdac train`` arguments.

    With ``--resume DIR`` the configuration is the run's own; ``--env-steps`` may extend it (saved
    in its config.json once the resumed start-up succeeds) and the flags of :data:`CONFIG_FLAGS`
    are refused.
    """
    if args.resume:
        out = Path(args.resume)
        given = [flag for name, flag in CONFIG_FLAGS if getattr(args, name, None) not in (None, [])]
        if given:
            raise ValueError(
                f"--resume {out}: {', '.join(given)} cannot be changed on an existing run (its settings are in "
                f"{out / RUN_FILE}); only --env-steps can extend it. Start a new run with --out for other settings"
            )
        config, _ = read_run(out)
        if args.env_steps is not None:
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
        try:
            beta = dataclasses.replace(
                beta,
                **({"schedule": args.beta} if args.beta else {}),
                **({"beta0": args.beta0} if args.beta0 is not None else {}),
            )
        except ValueError as e:
            raise ValueError(f"TrainConfig.beta: {e}") from None
        config = dataclasses.replace(config, beta=beta)
    config = apply_overrides(config, getattr(args, "set", None) or [])
    config.validate()
    out = Path(args.out) if args.out else Path("runs") / f"{config.scenario}-{config.algo}-s{config.seed}"
    return config, out, False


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


def prepare_demos(config, out_dir: Path, demo_path=None, record=None, log=print, resume: bool = False):
    """The demonstration buffer and its record ``{"path", "sha256"}`` for ``config.json``.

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
        demo_path = Path(record["path"]) if i == 0 else own_copy
        if not demo_path.exists():
            raise ValueError(
                f"--resume {out_dir}: the run's demonstration dataset {demo_path} is gone; pass the same data "
                "with --demos FILE"
            )
    if demo_path is None:
        from dcdac_jax.demo.collect import collect_to_file

        demo_path = own_copy
        log(f"collecting {DEMO_EPISODES} demonstration episodes of {config.scenario} -> {demo_path}")
        _, st = collect_to_file(env, DEMO_EPISODES, demo_path, jax.random.key(10_000 + config.seed))
        log(
            f"  {st['episodes']} episodes, demonstrator goal rate {st['goals'] / max(st['episodes'], 1):.3f}, "
            f"collect {st['run_s']:.1f} s (+ compile {st['compile_s']:.1f} s)"
        )
    ds = load_dataset(demo_path, scenario=config.scenario, obs_dim=env.obs_dim, num_agents=env.num_agents)
    check_dataset_reward(demo_path, ds.meta, env)
    digest = content_hash(ds.transitions)
    if record is not None and digest != record["sha256"]:
        raise ValueError(
            f"--resume {out_dir}: the demonstration dataset {demo_path} is not the one the run trained on "
            f"(sha256 {digest[:12]}... against {str(record['sha256'])[:12]}... in {out_dir / RUN_FILE})"
        )
    return make_demo_buffer(ds.transitions, config.gamma), {"path": str(Path(demo_path).resolve()), "sha256": digest}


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


def chunk_row(metrics, chunk: int, per_chunk: int, dt: float, wall_s: float) -> dict:
    """The ``metrics.csv`` row of chunk ``chunk`` (0-based): the scalar metrics (small arrays
    spread over ``_0``, ``_1``, ... columns), ``env_steps``, ``iteration``, ``sps`` over the
    chunk's ``dt`` seconds and ``wall_s`` since the loop started."""
    row = _scalar_metrics(metrics)
    env_steps = int(row.get("env_steps", (chunk + 1) * per_chunk))
    row.update(env_steps=env_steps, iteration=env_steps / STEPS_PER_ITERATION, sps=per_chunk / dt, wall_s=wall_s)
    return row


def csv_fields(fields, row) -> list:
    """``metrics.csv`` columns: ``fields`` as they are, or :data:`CSV_FIRST` then the rest sorted
    when ``row`` brings a column they lack (or there are none yet)."""
    if fields is None or any(k not in fields for k in row):
        return CSV_FIRST + sorted(k for k in row if k not in CSV_FIRST)
    return fields


def run_title(config) -> str:
    """The title of a run's ``curves.png``."""
    return f"{config.scenario} {config.algo} seed {config.seed}"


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


def plot_curves(csv_path: Path, png_path: Path, title: str = "", demonstrator=None):
    """Goal rate (and beta) against env steps, with the paper's iterations on a second axis and,
    when given, the demonstrator's evaluated goal rate ``(rate, (low, high))`` as a line and band."""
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
    if demonstrator is not None:
        rate, (lo, hi) = demonstrator
        ax.axhline(rate, color="tab:green", ls="--", lw=1.2, label=f"demonstrator (evaluated) {rate:.3f}")
        ax.axhspan(lo, hi, color="tab:green", alpha=0.12, lw=0)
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


class TensorBoardLog:
    """TensorBoard event files under ``run_dir/tensorboard`` (``tensorboardX``, the
    ``tensorboard`` extra): every ``metrics.csv`` column as a scalar at ``env_steps``, the
    configuration as text, the final evaluation. ``metrics.csv`` stays the source of truth; a
    resumed run purges the events past its checkpoint, as the CSV drops its rows."""

    def __init__(self, run_dir: Path, config: TrainConfig | None = None, start_env_steps: int = 0):
        try:
            from tensorboardX import SummaryWriter
        except ImportError:
            raise ValueError("--tensorboard needs tensorboardX: pip install 'dcdac-jax[tensorboard]'") from None
        self.writer = SummaryWriter(str(Path(run_dir) / "tensorboard"), purge_step=start_env_steps or None)
        if config is not None:
            self.writer.add_text("config", "```\n" + json.dumps(config.to_dict(), indent=2) + "\n```", 0)

    def row(self, row: dict) -> None:
        step = int(row["env_steps"])
        for k, v in row.items():
            if isinstance(v, (int, float)) and not isinstance(v, bool) and k != "env_steps":
                self.writer.add_scalar(f"train/{k}", float(v), step)
        self.writer.flush()

    def evaluation(self, results: dict, env_steps: int) -> None:
        for who, r in results.items():
            self.writer.add_scalar(f"eval/{who}/goal_rate", r["goal_rate"], env_steps)
            self.writer.add_scalar(f"eval/{who}/ci95_low", r["ci95_low"], env_steps)
            self.writer.add_scalar(f"eval/{who}/ci95_high", r["ci95_high"], env_steps)
        self.writer.add_text("evaluation", json.dumps(results, indent=2), env_steps)
        self.writer.flush()

    def close(self) -> None:
        self.writer.close()


def write_progress(frac: float, text: str) -> None:
    """A progress line on stderr, redrawn in place: a 30-character bar filled to ``frac``, then ``text``."""
    sys.stderr.write(f"\r[{'#' * int(30 * frac):<30s}] {text}")
    sys.stderr.flush()


class TrainingStopped(RuntimeError):
    """A run stopped on a non-finite loss, gradient or parameter; its last good checkpoint is kept."""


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
    tensorboard: bool = False,
):
    """Train to ``config.env_steps``; returns (final TrainState, list of metric rows).

    ``tensorboard``: also write TensorBoard event files (:class:`TensorBoardLog`).

    ``checkpoint_every``: checkpoint after every this many chunks and after the last one (what a
    save costs the loop: ``experiments/bench_checkpoint.py``); a kill loses the chunks since the
    last save.

    ``devices``: shard lanes over this many devices (all of them, across every process after
    ``jax.distributed.initialize``, when None; one device means no mesh). Only process 0 writes
    ``config.json``, ``metrics.csv`` and ``curves.png``; every process takes part in checkpoints.
    A new run's directory must be new, empty or left by a failed start (``run_dir``); its
    ``config.json`` is written once start-up has succeeded. A chunk with a non-finite loss,
    gradient or parameter stops the run (:class:`TrainingStopped`) before it is checkpointed.
    """
    config.validate()
    check_checkpoint_every(checkpoint_every)
    out_dir = Path(out_dir)
    lead = jax.process_index() == 0
    log = log or (lambda *a: print(*a, file=sys.stderr, flush=True))
    if not lead:
        log, progress = (lambda *a: None), False
    if devices is not None and not (isinstance(devices, int) and devices >= 1):
        raise ValueError(f"--devices must be an integer >= 1, got {devices!r}")
    n_dev = len(jax.devices()) if devices is None else devices
    mesh = make_mesh(n_dev) if n_dev > 1 else None
    if mesh is not None:
        check_fits_devices(config, n_dev)  # before any demonstration collection or compile
    record = None
    if resume:
        saved, record = read_run(out_dir)
        if not continues_run(saved, config):
            raise ValueError(f"--resume {out_dir}: only env_steps may differ from the run's {RUN_FILE}")
    elif lead:
        check_new_run_dir(out_dir)
    else:
        out_dir.mkdir(parents=True, exist_ok=True)

    demos = None
    if config.uses_demo:
        demos, record = prepare_demos(config, out_dir, demo_path, record, log, resume=resume)
    elif demo_path is not None:
        log(f"note: --demos is not used by algo={config.algo}")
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
    ckpt = Checkpoints(out_dir / "checkpoints", background=True)
    csv_path = out_dir / "metrics.csv"
    rows, fields = _read_csv(csv_path) if resume else ([], None)
    start_chunk = 0
    if resume:
        latest, restored = ckpt.restore_newest_good(state, log)  # restored onto the state's shardings
        if latest is not None:
            start_chunk, state = int(latest), restored
            log(f"resumed {out_dir} at chunk {start_chunk} ({start_chunk * steps_per_chunk(config):,} env steps)")
        rows = rows[:start_chunk]
    elif ckpt.steps():
        raise ValueError(f"--out {out_dir}: holds checkpoints but no {RUN_FILE}; choose a new or empty directory")
    if start_chunk > config.num_chunks:
        raise ValueError(
            f"--resume {out_dir}: the run is at chunk {start_chunk}, past the {config.num_chunks} chunks of "
            f"--env-steps {config.env_steps:,}"
        )
    tb = TensorBoardLog(out_dir, config, start_chunk * steps_per_chunk(config)) if tensorboard and lead else None
    if lead:
        write_run(out_dir, config, record if config.uses_demo else None)  # start-up succeeded: now a run
    total = config.num_chunks
    t_start = time.perf_counter()
    t0 = time.perf_counter()
    compile_s = None
    last_saved = start_chunk
    try:
        for chunk in range(start_chunk, total):
            state, metrics = update_chunk(state, learner.inputs)
            metrics = jax.device_get(metrics)
            bad = first_nonfinite(metrics.pop("finite"))
            now = time.perf_counter()
            dt = now - t0
            t0 = now
            if compile_s is None:
                compile_s = dt  # first call includes compilation
            row = chunk_row(metrics, chunk, steps_per_chunk(config), dt, now - t_start)
            env_steps = row["env_steps"]
            rows.append(row)
            fields = csv_fields(fields, row)
            if lead:
                _write_csv(csv_path, rows, fields)
            if tb is not None:
                tb.row(row)
            if bad is not None:
                if progress:
                    sys.stderr.write("\n")
                kept = (
                    f"the last good checkpoint (chunk {last_saved}) is kept"
                    if last_saved
                    else "no checkpoint was saved"
                )
                raise TrainingStopped(
                    f"chunk {chunk + 1} ({env_steps:,} env steps): {bad} is not finite (NaN or inf), so the run "
                    f"stopped; {kept}. Its metrics are the last row of {csv_path}. Resuming would repeat it: "
                    "change the settings (e.g. a lower lr) in a new run"
                )
            if checkpoint_due(chunk + 1, total, checkpoint_every):
                ckpt.save(chunk + 1, state)
                last_saved = chunk + 1
            if progress:
                g, b = row.get("goal_rate", float("nan")), row.get("beta", 0)
                done = f"{env_steps:>11,d}/{config.env_steps:,} steps"
                write_progress(
                    (chunk + 1) / total, f"{done}  {row['sps']:>9,.0f} steps/s  goal {g:5.3f}  beta {b:.3f}  "
                )
    finally:
        ckpt.wait()  # a save in flight completes, also on an error or Ctrl-C
    if progress:
        sys.stderr.write("\n")
    if lead:
        plot_curves(csv_path, out_dir / "curves.png", run_title(config))
    if tb is not None:
        tb.close()
    wall = time.perf_counter() - t_start
    log(f"done: {out_dir} ({wall:.1f} s wall, first chunk incl. compile {compile_s or 0:.1f} s)")
    return state, rows


def load_policy(run_dir, env, greedy: bool = False):
    """One-lane policy ``(key, state, obs) -> actions`` of a run's newest good checkpoint (or an
    exported policy file, or ``"pretrained:<scenario>"``) for ``env``; ``ValueError`` when its
    parameters are not finite or it was trained on another scenario."""
    from dcdac_jax.policies import load_policy as load

    policy = load(run_dir)
    if policy.scenario != env.name:
        raise ValueError(f"{run_dir}: trained on {policy.scenario}, not {env.name}")
    return policy.lane_policy(greedy)


def _write_json(path: Path, obj) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=2))
    os.replace(tmp, path)


def evaluate_run(run_dir, episodes: int, key, name: str, extra: dict | None = None) -> dict:
    """Evaluate a run's newest good checkpoint on ``episodes`` fresh episodes and write its
    ``eval.json``: the ``EvalResult.as_row()`` of the policy, plus ``extra``. Returns the row."""
    from dcdac_jax.evaluate import evaluate

    run_dir = Path(run_dir)
    env = read_run(run_dir)[0].make_env()
    row = evaluate(env, load_policy(run_dir, env), episodes, key, name=name).as_row() | (extra or {})
    _write_json(run_dir / "eval.json", row)
    return row


def evaluate_demonstrator(env, episodes: int, path) -> dict:
    """The scripted demonstrator's ``EvalResult.as_row()`` on ``env`` (key 999), computed once and
    kept in ``path`` (a sweep's or experiment's ``demonstrator.json``)."""
    from dcdac_jax.evaluate import evaluate, scripted_policy

    path = Path(path)
    if not path.exists():
        res = evaluate(env, scripted_policy(env, env.default_params), episodes, jax.random.key(999), name="scripted")
        _write_json(path, res.as_row())
    return json.loads(path.read_text())


def final_evaluation(run_dir, episodes: int = 1000, *, seed: int = 0, log=None, tensorboard: bool = False) -> dict:
    """Evaluate a finished run's policy and the scripted demonstrator on ``episodes`` fresh
    episodes each; write ``eval.json`` (the policy's row with the demonstrator's under
    ``"demonstrator"``) and redraw ``curves.png`` with the demonstrator's line. Returns that row."""
    from dcdac_jax.evaluate import evaluate, scripted_policy

    run_dir = Path(run_dir)
    config, _ = read_run(run_dir)
    env = config.make_env()
    k_pol, k_demo = jax.random.split(jax.random.key(seed))
    demo = evaluate(env, scripted_policy(env, env.default_params), episodes, k_demo, name="scripted")
    row = evaluate_run(run_dir, episodes, k_pol, f"trained:{run_dir}", {"demonstrator": demo.as_row()})
    plot_curves(run_dir / "metrics.csv", run_dir / "curves.png", run_title(config),
                demonstrator=(demo.goal_rate, demo.ci95))  # fmt: skip
    if tensorboard:
        rows, _ = _read_csv(run_dir / "metrics.csv")
        tb = TensorBoardLog(run_dir)
        policy = {k: v for k, v in row.items() if k != "demonstrator"}
        tb.evaluation({"policy": policy, "demonstrator": row["demonstrator"]},
                      int(float(rows[-1]["env_steps"])) if rows else 0)  # fmt: skip
        tb.close()
    return row


def format_comparison(row: dict) -> str:
    """One line: the trained team's goal rate and interval beside the demonstrator's (a
    :func:`final_evaluation` row)."""
    p, d = row, row["demonstrator"]
    verdict = ("above" if p["ci95_low"] > d["ci95_high"] else "below" if p["ci95_high"] < d["ci95_low"]
               else "level with")  # fmt: skip
    return (
        f"{p['scenario']}: trained team goal rate {p['goal_rate']:.3f} "
        f"(95% CI {p['ci95_low']:.3f}-{p['ci95_high']:.3f}), "
        f"demonstrator {d['goal_rate']:.3f} ({d['ci95_low']:.3f}-{d['ci95_high']:.3f}), over {p['episodes']} episodes "
        f"each: {verdict} the demonstrator"
    )
