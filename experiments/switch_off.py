"""What happens when the adaptive rule switches the demonstrations off: one figure, one table.

    python experiments/switch_off.py [--out experiments/results/figures/switch-off]

For DCDAC-PPO's runs with the adaptive rule (Figs. 5-7's ``dcdac-ppo-adaptive``, ``lr_off=5e-4``)
and the variants measured against them (one learning rate throughout, ``lr_off=null``,
a smaller ``lr_off``, ``c_e_off=0`` and the smooth schedule, both with one learning rate; the same
seeds; the variants' runs are of the code before the simulator's speed work, so their datasets
and float rounding differ from the figures' runs on the final code), aligns every run at the
update where beta reached 0 and draws, per scenario, the training goal rate and the policy
entropy (0.5M-step windows) against env steps since then.
Writes ``OUT/switch_off.png`` and ``OUT/switch_off.md`` (per run: where beta reached 0, the
training goal rate over the 1M steps before and after, the lowest 0.5M-step window after, the
evaluated goal rate). Reads ``metrics.csv`` and ``eval.json`` of committed run directories.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from dcdac_jax.files import read_csv
from dcdac_jax.logs import trailing_mean, window_chunks

RESULTS = Path(__file__).resolve().parent / "results"
SCENARIOS = {"2v2": "fig5", "2v5": "fig7", "4v5": "fig6"}
GROUPS = {  # label -> run directories per scenario, relative to RESULTS ({fig}, {s}: scenario)
    "dcdac-ppo-adaptive (lr_off=5e-4)": "figures/{fig}/runs/dcdac-ppo-adaptive-s{seed}",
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
    rows, _ = read_csv(run / "metrics.csv")
    col = {k: np.array([float(r[k]) for r in rows]) for k in ("env_steps", "beta", "goal_rate", "entropy")}
    if not (col["beta"] == 0).any():
        return None
    ev = json.loads((run / "eval.json").read_text())
    off = col["env_steps"][np.argmax(col["beta"] == 0)]
    return dict(col, off=off, eval=ev)


def windowed(r: dict, key: str, width: float, ends) -> np.ndarray:
    """The trailing mean of column ``key`` over ``width`` env steps (``logs.trailing_mean``), read
    at the last chunk ending at or before each of ``ends`` (env steps)."""
    series = trailing_mean(r[key], window_chunks(r["env_steps"], width))
    idx = np.searchsorted(r["env_steps"], np.asarray(ends, float), side="right") - 1
    return series[np.clip(idx, 0, len(series) - 1)]


def windows(r: dict, key: str) -> tuple[np.ndarray, np.ndarray]:
    """``(steps since the switch (M), value)`` per 0.5M-step window of column ``key``, from 2M
    steps before the switch to the end of the run."""
    ends = np.arange(r["off"] - 2e6 + WINDOW, r["env_steps"][-1] + 1, WINDOW)
    return (ends - WINDOW / 2 - r["off"]) / 1e6, windowed(r, key, WINDOW, ends)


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
                curves = [windows(r, key) for key in ("goal_rate", "entropy")]  # goal rate, entropy
                x, y = curves[0]
                after = y[x > 0]  # the windows that start at or after the switch (centres > 0)
                off, ev = r["off"], r["eval"]
                before, after_1m = windowed(r, "goal_rate", 1e6, [off, off + 1e6])
                cells = [s, label, seed, f"{off / 1e6:.2f}M", f"{before:.3f}", f"{after_1m:.3f}", f"{after.min():.3f}",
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
        "Training goal rates: the mean of the chunks' rates over each span (`logs.trailing_mean`); "
        "evaluated over the sweep's episodes. The `dcdac-ppo-adaptive` rows are the figures' runs on "
        "the final code; the other rows' runs were trained before the simulator's speed work changed "
        "float rounding (the same seeds, datasets of that code).\n\n" + "\n".join(lines) + "\n"
    )
    print("\n".join(lines))
    print(f"wrote {args.out / 'switch_off.png'}, {args.out / 'switch_off.md'}")


if __name__ == "__main__":
    main()
