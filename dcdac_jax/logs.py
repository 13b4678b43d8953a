"""What a run logs: its ``metrics.csv`` rows, ``curves.png``, TensorBoard events and the progress line.

``metrics.csv`` is the record of a run (one row per chunk, written whole after every chunk);
TensorBoard and Weights & Biases receive the same rows as scalars at ``env_steps``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dcdac_jax.files import atomic_file, read_csv

__all__ = [
    "CSV_FIRST",
    "STEPS_PER_ITERATION",
    "TensorBoardLog",
    "chunk_row",
    "csv_fields",
    "final_goal_rate",
    "open_logs",
    "plot_curves",
    "progress_printer",
    "run_title",
    "trailing_mean",
    "window_chunks",
    "write_progress",
]

STEPS_PER_ITERATION = 3000  # env steps per iteration, the paper's unit of training time
CSV_FIRST = ["env_steps", "iteration", "goal_rate", "beta", "episodes", "sps"]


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


def trailing_mean(x: np.ndarray, k: int) -> np.ndarray:
    """Mean of the last ``k`` entries at each position (fewer at the start), NaNs skipped (NaN
    where the whole window is NaN): the windowed training goal rate of curves and reports."""
    x = np.asarray(x, float)
    out = np.full(len(x), np.nan)
    for i in range(len(x)):
        w = x[max(0, i - k + 1) : i + 1]
        if np.any(~np.isnan(w)):
            out[i] = np.nanmean(w)
    return out


def window_chunks(env_steps, width: float) -> int:
    """How many chunks of a run span ``width`` env steps (at least 1): the ``k`` of
    :func:`trailing_mean` for a window given in env steps (``env_steps`` [chunks], the
    ``metrics.csv`` column; chunks are of equal size)."""
    steps = np.asarray(env_steps, float)
    per_chunk = steps[0] if len(steps) < 2 else float(np.median(np.diff(steps)))
    return max(1, int(round(width / per_chunk)))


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


def plot_curves(csv_path: Path, png_path: Path, title: str = "", demonstrator=None):
    """Goal rate (and beta) against env steps, with the paper's iterations on a second axis and,
    when given, the demonstrator's evaluated goal rate ``(rate, (low, high))`` as a line and band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows, _ = read_csv(csv_path)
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
    with atomic_file(png_path, "wb") as f:
        fig.savefig(f, dpi=110, format="png")
    plt.close(fig)


class TensorBoardLog:
    """TensorBoard event files under ``run_dir/tensorboard`` (``tensorboardX``, the
    ``tensorboard`` extra): every ``metrics.csv`` column as a scalar at ``env_steps``, the
    configuration as text, the final evaluation. ``metrics.csv`` stays the source of truth; a
    resumed run purges the events past its checkpoint, as the CSV drops its rows."""

    def __init__(self, run_dir: Path, config=None, start_env_steps: int = 0):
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

    def image(self, path, name: str = "curves") -> None:
        """The PNG ``path`` (``curves.png``) as image ``name``; nothing if there is no such file."""
        from PIL import Image

        path = Path(path)
        if path.is_file():
            with Image.open(path) as im:
                self.writer.add_image(name, np.asarray(im.convert("RGB")), dataformats="HWC")
            self.writer.flush()

    def close(self) -> None:
        self.writer.close()


def open_logs(run_dir, config=None, start_env_steps: int = 0, *, tensorboard=False, wandb=False, wandb_group=None):
    """The loggers a run writes besides ``metrics.csv``: a :class:`TensorBoardLog` and / or a
    ``dcdac_jax.wandb_log.WandbLog`` (each with ``row``, ``evaluation``, ``image``, ``close``)."""
    logs: list = []
    if tensorboard:
        logs.append(TensorBoardLog(run_dir, config, start_env_steps))
    if wandb:
        from dcdac_jax.wandb_log import WandbLog

        logs.append(WandbLog(run_dir, config, start_env_steps, group=wandb_group))
    return logs


def write_progress(bar, steps: int, text: str) -> None:
    """``steps`` more env steps on the progress ``bar`` (:class:`dcdac_jax.progress.Progress`),
    ``text`` beside its count, rate and time left."""
    bar.update(steps, text)


def progress_printer(label: str, every_s: float = 30.0):
    """``show(done, total)``: progress of ``label`` on stderr (:class:`dcdac_jax.progress.Progress`:
    a bar on a terminal, a line every ``every_s`` seconds elsewhere), closed when ``done`` reaches
    ``total``."""
    from dcdac_jax.progress import Progress

    bar: list[Progress] = []

    def show(done, total):
        if not bar:
            bar.append(Progress(total, "episodes", label, every_s=every_s))
        bar[0].update(done - bar[0].done)
        if done >= total:
            bar[0].close()

    return show
