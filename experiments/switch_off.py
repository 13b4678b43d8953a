"""What happens when the adaptive rule switches the demonstrations off: one figure, one table.

    python experiments/switch_off.py [--out experiments/results/figures/switch-off]

For DCDAC-PPO's runs with the adaptive rule (the defaults, Figs. 5-7's ``dcdac-ppo-adaptive``)
and the variants measured against them (one learning rate throughout, ``lr_off=null``,
a smaller ``lr_off``, ``c_e_off=0`` and the smooth schedule, both with one learning rate; same seeds and datasets),
aligns every run at the update where beta reached 0 and draws, per scenario, the training goal
rate and the policy entropy (0.5M-step windows) against env steps since then.
Writes ``OUT/switch_off.png`` and ``OUT/switch_off.md`` (per run: where beta reached 0, the
training goal rate over the 1M steps before and after, the lowest 0.5M-step window after, the
evaluated goal rate). Reads ``metrics.csv`` and ``eval.json`` of committed run directories.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
SCENARIOS = {"2v2": "fig5", "2v5": "fig7", "4v5": "fig6"}
GROUPS = {  # label -> run directories per scenario, relative to RESULTS ({fig}, {s}: scenario)
    "defaults (lr_off=5e-4)": "figures/{fig}/runs/dcdac-ppo-adaptive-s{seed}",
    "lr_off=null (lr 2e-3 after)": "ablations/{s}-ppo-lr_off-null/runs/base-s{seed}",
    "lr_off=2.5e-4": "ablations/{s}-ppo-lr_off-2.5e-4/runs/base-s{seed}",
    "c_e_off=0 (lr 2e-3 after)": "ablations/{s}-ppo-lr_off-null-c_e_off-0/runs/base-s{seed}",
    "smooth schedule (lr 2e-3)": "ablations/{s}-ppo-lr_off-null-smooth0.9/runs/base-s{seed}",
}
WINDOW = 500_000


def load(run: Path) -> dict | None:
    """A finished (evaluated) run's columns and evaluation; ``None`` if it is not there, not
    finished or never switched."""
    if not (run / "eval.json").exists():
        return None
    with (run / "metrics.csv").open() as f:
        rows = list(csv.DictReader(f))
    col = {k: np.array([float(r[k]) for r in rows]) for k in ("env_steps", "beta", "goals", "episodes", "entropy")}
    if not (col["beta"] == 0).any():
        return None
    ev = json.loads((run / "eval.json").read_text())
    off = col["env_steps"][np.argmax(col["beta"] == 0)]
    return dict(col, off=off, eval=ev)


def rate(r: dict, lo: float, hi: float) -> float:
    """Training goal rate (goals / episodes) of the chunks ending in ``(lo, hi]`` env steps."""
    w = (r["env_steps"] > lo) & (r["env_steps"] <= hi)
    return float(r["goals"][w].sum() / max(r["episodes"][w].sum(), 1.0))


def windows(r: dict, key: str | None) -> tuple[np.ndarray, np.ndarray]:
    """``(steps since the switch, value)`` per 0.5M-step window: goal rate (``key=None``) or a column's mean."""
    starts = np.arange(r["off"] - 2e6, r["env_steps"][-1] - WINDOW + 1, WINDOW)
    vals = []
    for a in starts:
        w = (r["env_steps"] > a) & (r["env_steps"] <= a + WINDOW)
        vals.append(rate(r, a, a + WINDOW) if key is None else float(r[key][w].mean()))
    return (starts + WINDOW / 2 - r["off"]) / 1e6, np.array(vals)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=RESULTS / "figures" / "switch-off")
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(SCENARIOS), 2, figsize=(11, 3.2 * len(SCENARIOS)), squeeze=False)
    lines = ["| scenario | runs | seed | beta 0 at | 1M before | 1M after | lowest 0.5M after | evaluated |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    for row, (s, fig_name) in enumerate(SCENARIOS.items()):
        for i, (label, pattern) in enumerate(GROUPS.items()):
            for seed in range(3):
                r = load(RESULTS / pattern.format(fig=fig_name, s=s, seed=seed))
                if r is None:
                    continue
                curves = [windows(r, key) for key in (None, "entropy")]  # goal rate, entropy
                x, y = curves[0]
                after = y[x > 0]  # the windows that start at or after the switch (centres > 0)
                off, ev = r["off"], r["eval"]
                cells = [s, label, seed, f"{off / 1e6:.2f}M", f"{rate(r, off - 1e6, off):.3f}",
                         f"{rate(r, off, off + 1e6):.3f}", f"{after.min():.3f}",
                         f"{ev['goal_rate']:.3f} ({ev['episodes']} episodes)"]  # fmt: skip
                lines.append("| " + " | ".join(map(str, cells)) + " |")
                for col, (x, y) in enumerate(curves):
                    axes[row, col].plot(x, y, color=f"C{i}", alpha=0.8, label=label if seed == 0 else None)
        for col, name in enumerate(("training goal rate", "policy entropy (nats)")):
            ax = axes[row, col]
            ax.axvline(0.0, color="k", lw=0.8, ls=":")
            ax.set_title(f"{s}: {name}")
            ax.set_xlabel("env steps since beta reached 0 (M)")
        axes[row, 0].legend(fontsize=7)
    fig.tight_layout()
    args.out.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out / "switch_off.png", dpi=110)
    (args.out / "switch_off.md").write_text(
        "# The adaptive rule's switch on DCDAC-PPO\n\nWritten by `python experiments/switch_off.py`. "
        "Training goal rates over the chunks of each span; evaluated over the sweep's episodes.\n\n"
        + "\n".join(lines)
        + "\n"
    )
    print("\n".join(lines))
    print(f"wrote {args.out / 'switch_off.png'}, {args.out / 'switch_off.md'}")


if __name__ == "__main__":
    main()
