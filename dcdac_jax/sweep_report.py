"""A sweep's report: its results table (CSV, JSON, Markdown with mean +- std over seeds and each
seed's interval) and its plot (training curves by variant, seed bands, the demonstrator's line)."""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from dcdac_jax.files import atomic_file, read_csv, write_csv, write_json, write_text
from dcdac_jax.logs import trailing_mean

if TYPE_CHECKING:
    from dcdac_jax.sweep import Sweep

__all__ = ["SMOOTH_POINTS", "mean_std", "write_results"]


def mean_std(x) -> str:
    """``mean +- sample std`` (ddof 1) of goal rates over seeds, the value alone for one, ``-`` for none."""
    x = np.asarray(x, float)
    if len(x) == 0:
        return "-"
    if len(x) == 1:
        return f"{x[0]:.3f}"
    return f"{x.mean():.3f} +- {x.std(ddof=1):.3f}"


def write_results(out: Path, sweep: Sweep, results: dict) -> None:
    """A sweep's ``results.csv``, ``results.json``, ``results.md`` and ``results.png`` in ``out``
    from :func:`dcdac_jax.sweep.run_sweep`'s ``results`` (``runs``, ``demonstrator``, ``left_alone``,
    optional ``pending``)."""
    from dcdac_jax.evaluate import interval_text

    ci = lambda row: interval_text(row["ci95_low"], row["ci95_high"])  # noqa: E731
    rows = results["runs"]
    keys = list(sweep.grid)
    fields = ["variant", "seed", *keys, "goal_rate", "ci95_low", "ci95_high", "episodes", "env_steps", "wall_s",
              "run_dir"]  # fmt: skip
    write_csv(out / "results.csv", rows, fields)
    write_json(out / "results.json", results)
    d = results["demonstrator"]
    lines = [
        f"# Sweep: {sweep.base.scenario} {sweep.base.algo}, {sweep.seeds} seed(s), "
        f"{sweep.base.env_steps:,} env steps per run",
        "",
        f"Fixed: {', '.join(sweep.sets) or 'the defaults'}; grid: "
        + (", ".join(f"{k} in {v}" for k, v in sweep.grid.items()) or "none")
        + f". Evaluated goal rate over {d['episodes']} episodes per final policy (95% Wilson intervals); "
        "mean +- sample std (ddof 1) over seeds.",
        "",
        *(
            ["Variants: " + "; ".join(f"{k} ({', '.join(v) or 'the defaults'})" for k, v in sweep.named.items()), ""]
            if sweep.named
            else []
        ),
        "| variant | goal rate | per seed (95% CI) | env steps | wall s |",
        "| --- | --- | --- | --- | --- |",
    ]
    for name, _, _ in sweep.variants:
        rs = [r for r in rows if r["variant"] == name]
        per = "; ".join(f"s{r['seed']} {r['goal_rate']:.3f} ({ci(r)})" for r in rs)
        steps = ", ".join(sorted({f"{r['env_steps']:,}" for r in rs}))
        walls = ", ".join(f"{r['wall_s']:.0f}" for r in rs if not math.isnan(r["wall_s"]))
        lines.append(f"| {name} | {mean_std([r['goal_rate'] for r in rs])} | {per or 'not run'} | {steps} | {walls} |")
    lines += ["", f"Demonstrator (scripted): {d['goal_rate']:.3f} ({ci(d)}).", ""]
    if results["left_alone"]:
        lines += ["Left alone (another configuration in the directory): " + ", ".join(results["left_alone"]), ""]
    if results.get("pending"):
        lines += [f"Not trained yet ({len(results['pending'])} runs; the same command without `--only` trains "
                  "them): " + ", ".join(Path(p).name for p in results["pending"]), ""]  # fmt: skip
    write_text(out / "results.md", "\n".join(lines))
    _plot(out, sweep, rows, d)


SMOOTH_POINTS = 40
"""The plotted curves are trailing means over ``len // SMOOTH_POINTS`` chunks (at least 1)."""


def _plot(out: Path, sweep: Sweep, rows, demonstrator) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    window = 1
    for k, (name, _, _) in enumerate(sweep.variants):
        curves = []
        for r in (r for r in rows if r["variant"] == name):
            m = read_csv(Path(r["run_dir"]) / "metrics.csv")[0]
            x = np.array([float(v["env_steps"]) for v in m])
            g = np.array([float(v["goal_rate"]) if v["goal_rate"] not in ("", "nan") else np.nan for v in m])
            curves.append((x, g))
        if not curves:
            continue
        n = min(len(c[0]) for c in curves)
        x = curves[0][0][:n]
        window = max(1, n // SMOOTH_POINTS)
        g = np.stack([trailing_mean(c[1][:n], window) for c in curves])
        with warnings.catch_warnings():  # chunks where no seed ended an episode stay NaN (gaps)
            warnings.simplefilter("ignore", RuntimeWarning)
            mean, low, high = np.nanmean(g, axis=0), np.nanmin(g, axis=0), np.nanmax(g, axis=0)
        colour = plt.get_cmap("tab10")(k % 10)
        ax.plot(x, mean, color=colour, label=f"{name} ({len(curves)} seed{'s' if len(curves) > 1 else ''})")
        if len(curves) > 1:
            ax.fill_between(x, low, high, color=colour, alpha=0.15, lw=0)
    rate = demonstrator["goal_rate"]
    ax.axhline(rate, color="black", ls="--", lw=1, label=f"demonstrator {rate:.3f}")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("goal rate (training)")
    smooth = f", trailing mean of {window} chunks" if window > 1 else ""
    ax.set_title(f"{sweep.base.scenario}: mean over seeds, band = min-max{smooth}", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    with atomic_file(out / "results.png", "wb") as f:
        fig.savefig(f, dpi=110, format="png")
    plt.close(fig)
