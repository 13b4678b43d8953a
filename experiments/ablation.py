"""The departure runs (where the defaults leave the paper): one table and one figure from their run directories.

    python experiments/ablation.py [DIR]      # default experiments/results/departures

Each subdirectory of DIR is a ``dcdac train`` run (``config.json``, ``metrics.csv`` and, for the
runs that finished, ``eval.json``; checkpoints and datasets are not kept). Writes
``DIR/summary.md`` (settings, evaluated goal rate with its 95% interval, where beta went to 0,
the training goal rate and entropy just before and 1.5M steps after it) and ``DIR/switch_off.png``
(training goal rate, mean shaped return per attacker and policy entropy of the 4v5 runs).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from dcdac_jax.files import read_csv
from dcdac_jax.learn.config import TrainConfig
from dcdac_jax.logs import final_goal_rate, trailing_mean, window_chunks
from dcdac_jax.run_dir import read_run

SHOWN = ("scenario", "env_steps", "share_params", "lr", "lr_schedule", "c_e", "beta", "env_overrides")


def _settings(cfg: TrainConfig) -> str:
    """The settings that differ between the ablation runs, as ``--set`` pairs."""
    b = cfg.beta
    beta = f"{b.schedule} {b.beta0}" + (f" gate={b.gate}" if b.schedule != "fixed" else "")
    if b.schedule == "smooth":
        beta += f" decay={b.decay_rate} floor={b.floor}"
    reward = "goal-only" if cfg.env_overrides.get("sparse_reward") else "HFO shaped"
    return (f"shared={str(cfg.share_params).lower()} lr={cfg.lr:g}{' linear' if cfg.lr_schedule == 'linear' else ''} "
            f"c_e={cfg.c_e:g} beta={beta} reward={reward}")  # fmt: skip


def _column(rows, key) -> np.ndarray:
    return np.array([float(r[key]) for r in rows])


def summarise(run: Path) -> dict:
    cfg, _ = read_run(run)
    rows, _ = read_csv(run / "metrics.csv")
    steps, goal, beta, ent = (_column(rows, k) for k in ("env_steps", "goal_rate", "beta", "entropy"))
    off = np.flatnonzero(beta <= 0.0)
    out = dict(name=run.name, scenario=cfg.scenario, settings=_settings(cfg), steps=steps[-1], off=None,
               last=final_goal_rate(rows))  # fmt: skip
    if off.size:
        i = off[0]
        j = np.searchsorted(steps, steps[i] + 1.5e6, side="right") - 1  # the last chunk 1.5M steps on
        before = (steps > steps[i] - 1.5e6) & (steps <= steps[i])
        after = (steps > steps[i]) & (steps <= steps[i] + 1.5e6)
        k = window_chunks(steps, 1.5e6)  # a run that ends sooner: the chunks after the switch only
        g_after = trailing_mean(goal, min(k, j - i))[j] if j > i else np.nan
        out.update(off=steps[i], g_before=trailing_mean(goal, k)[i], g_after=g_after,
                   h_before=np.mean(ent[before]), h_after=np.max(ent[after]))  # fmt: skip
    ev = run / "eval.json"
    out["eval"] = json.loads(ev.read_text()) if ev.exists() else None
    return out


def table(runs: list[dict]) -> list[str]:
    lines = [
        "| run | scenario | settings | env steps | evaluated goal rate (95% CI) | training rate, last 10% "
        "| beta -> 0 at | goal rate 1.5M steps before / after | entropy before / max after |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in runs:
        e = r["eval"]
        ev = "no evaluation (stopped by hand)"
        if e:
            ev = f"{e['goal_rate']:.3f} ({e['ci95_low']:.3f}-{e['ci95_high']:.3f})"
        if r["off"] is None:
            sw = "- | - | -"
        else:
            sw = (f"{r['off'] / 1e6:.1f}M | {r['g_before']:.3f} / {r['g_after']:.3f} "
                  f"| {r['h_before']:.2f} / {r['h_after']:.2f}")  # fmt: skip
        lines.append(f"| {r['name']} | {r['scenario']} | {r['settings']} | {r['steps'] / 1e6:.1f}M | {ev} "
                     f"| {r['last']:.3f} | {sw} |")  # fmt: skip
    return lines


def plot(root: Path, names: list[str], png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(16, 4.5))
    k = 8  # trailing mean over 8 chunks (0.33M steps)
    for name in names:
        rows, _ = read_csv(root / name / "metrics.csv")
        steps = _column(rows, "env_steps") / 1e6
        a = int(read_run(root / name)[0].make_env().num_agents)
        ret = np.mean([_column(rows, f"episode_return_{i}") for i in range(a)], axis=0)
        for ax, y in zip(axes, (_column(rows, "goal_rate"), ret, _column(rows, "entropy"))):
            ax.plot(steps, trailing_mean(y, k), label=name, lw=1.2)
        beta = _column(rows, "beta")
        if (beta <= 0).any():
            for ax in axes:
                ax.axvline(steps[np.flatnonzero(beta <= 0)[0]], ls=":", lw=0.8, color=axes[0].lines[-1].get_color())
    titles = ("training goal rate", "return per attacker (goal-only runs: goals)", "policy entropy (nats)")
    for ax, title in zip(axes, titles):
        ax.set_title(title)
        ax.set_xlabel("env steps (M); dotted: beta -> 0")
        ax.grid(alpha=0.3)
    axes[1].set_ylim(bottom=0)
    axes[0].legend(fontsize=7)
    fig.suptitle("4v5, seed 0: what happens when the demonstrations are switched off (8-chunk trailing means)")
    fig.tight_layout()
    fig.savefig(png, dpi=110)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir", nargs="?", default="experiments/results/departures")
    args = ap.parse_args(argv)
    root = Path(args.dir)
    runs = sorted((d for d in root.iterdir() if (d / "metrics.csv").exists()), key=lambda d: d.name)
    if not runs:
        sys.exit(f"{root}: no run directories")
    rows = [summarise(r) for r in runs]
    lines = ["# Departure runs (seed 0 each; 2,000 evaluation episodes)", "",
             "Made by `dcdac train --seed 0 --set ...` (settings below), summarised by "
             "`python experiments/ablation.py`.", "", *table(rows), ""]  # fmt: skip
    (root / "summary.md").write_text("\n".join(lines))
    four = [r["name"] for r in rows if r["scenario"] == "4v5"]
    if four:
        plot(root, four, root / "switch_off.png")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
