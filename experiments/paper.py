"""The paper's experiments: Fig. 5 (2v2), Fig. 6 (4v5), Fig. 7 (2v5 beta ablation)
and Table 2 (demonstrator vs DCDAC), each with several seeds.

    python experiments/paper.py fig5 --quick            # minutes on 2 CPU cores
    python experiments/paper.py fig5                    # paper size: 2,000 iterations (6M steps)
    python experiments/paper.py fig6 [--quick]          # 4v5, paper size 5,000 iterations
    python experiments/paper.py fig7 [--quick]          # 2v5, beta in {0, .1, .2, .5}, plateau, smooth, sample
    python experiments/paper.py table2                  # from the fig5 / fig6 results present
    python experiments/paper.py fig5 --only dcdac ippo --seeds 1   # a subset: methods, seeds 0..N-1
    python experiments/paper.py fig5 --report-only      # tables and plot from the finished runs

Fig. 5 / 6 methods: ``dcdac`` (our defaults), ``impala``, ``bc``, ``ippo``, plus two DCDAC
variants that locate the gap to the paper: ``dcdac-paper`` (the paper's lr 6e-4, A = G - V,
plateau patience 10) and ``dcdac-fixed`` (beta = 0.1 for good).

Writes under ``--out`` (default ``experiments/results/<exp>[-quick]``): ``runs/<method>-s<seed>/``
(each a normal ``dcdac train`` run directory, resumable: re-running the command continues
unfinished runs), ``metrics.csv`` (every finished run, with ``method`` and ``seed`` columns),
``<exp>.png`` (training goal rate against iterations, 5-chunk trailing mean, mean with a min-max
band over seeds, the demonstrator as a horizontal line), ``results.md`` (final goal rates, mean
+- sample std over seeds, each seed's evaluation over ``--eval-episodes`` with its 95% interval;
methods with no finished run listed as "not run") and ``results.json``. The reports cover every
finished run under ``runs/`` whose ``config.json`` is what this script would train now (others are
named and left out), whatever ``--only`` / ``--seeds`` trained this time; ``--report-only``
trains nothing (it evaluates the demonstrator only if ``demonstrator.json`` is missing).

Seeds run one after another: on 2 CPU cores one run already keeps both cores busy with its 256
lanes, and vmapping seeds into one program does not pay (``experiments/bench_seeds.py``: 2 / 4
vmapped 2v2 seeds give 0.94 / 0.96 of the sequential env-steps/s); on an accelerator it would.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import re
import sys
import time
from pathlib import Path

import jax
import numpy as np

from dcdac_jax.learn.beta import DEFAULT_PATIENCE, BetaConfig
from dcdac_jax.learn.config import TrainConfig
from dcdac_jax.run_dir import read_run
from dcdac_jax.train import DEMO_EPISODES, STEPS_PER_ITERATION, _read_csv, final_goal_rate, run_training

PAPER = {  # what the paper reports (Table 2, Figs. 5-7)
    "fig5": dict(scenario="2v2", iterations=2000, demonstrator=0.52, dcdac=0.63),
    "fig6": dict(scenario="4v5", iterations=5000, demonstrator=0.205, dcdac=0.35),
    "fig7": dict(scenario="2v5", iterations=2000),
}
QUICK_ITERATIONS = {"fig5": 150, "fig6": 150, "fig7": 150}
# DCDAC with the paper's settings where our defaults depart from them (lr 6e-4, A = G - V on the
# demonstrations, plateau patience 10 chunks); ``dcdac-fixed`` keeps beta = 0.1 for good.
PAPER_HYPERPARAMETERS = dict(
    algo="dcdac",
    lr=6e-4,
    demo_advantage="return_minus_value",
    beta=BetaConfig(schedule="plateau", beta0=0.1, patience=10),
)


def methods(exp: str) -> dict[str, dict]:
    """method name -> TrainConfig overrides."""
    if exp in ("fig5", "fig6"):
        return {
            "dcdac": dict(algo="dcdac"),
            "impala": dict(algo="impala"),
            "bc": dict(algo="bc"),
            "ippo": dict(algo="ippo"),
            "dcdac-paper": PAPER_HYPERPARAMETERS,
            "dcdac-fixed": dict(algo="dcdac", beta=BetaConfig(schedule="fixed", beta0=0.1)),
        }
    fixed = lambda b: dict(algo="dcdac", beta=BetaConfig(schedule="fixed", beta0=b))  # noqa: E731
    return {
        "beta=0": dict(algo="impala"),
        "beta=0.1": fixed(0.1),
        "beta=0.2": fixed(0.2),
        "beta=0.5": fixed(0.5),
        "adaptive (plateau)": dict(
            algo="dcdac", beta=BetaConfig(schedule="plateau", beta0=0.1, patience=DEFAULT_PATIENCE)
        ),
        "smooth": dict(algo="dcdac", beta=BetaConfig(schedule="smooth", beta0=0.1, patience=DEFAULT_PATIENCE)),
        "plateau, sample": dict(
            algo="dcdac", demo_mode="sample", beta=BetaConfig(schedule="plateau", beta0=0.1, patience=DEFAULT_PATIENCE)
        ),
    }


def slug(name: str) -> str:
    return "".join(c if c.isalnum() or c in "=.-" else "_" for c in name).strip("_")


def run_all(exp, out: Path, seeds, iterations, eval_episodes, only=None, report_only=False, log=print):
    from dcdac_jax.demo.collect import collect_to_file
    from dcdac_jax.soccer import make_env
    from dcdac_jax.train import evaluate_demonstrator, evaluate_run

    spec = PAPER[exp]
    env = make_env(spec["scenario"])
    out.mkdir(parents=True, exist_ok=True)
    demos = out / "demos.npz"
    if not demos.exists() and not report_only:
        log(f"collecting demonstrations for {spec['scenario']} -> {demos}")
        collect_to_file(env, DEMO_EPISODES, demos, jax.random.key(12345))
    results = {"demonstrator": evaluate_demonstrator(env, eval_episodes, out / "demonstrator.json")}
    # seed-major: every method's seed 0 first, so a partial sweep still compares all methods
    for seed in [] if report_only else seeds:
        for name in methods(exp):
            if only and name not in only:
                continue
            run_dir = out / "runs" / f"{slug(name)}-s{seed}"
            cfg = run_config(exp, name, seed, iterations)
            done_marker = run_dir / "eval.json"
            if not done_marker.exists():
                if (run_dir / "config.json").exists() and (diff := config_diff(run_dir, cfg)):
                    raise SystemExit(
                        f"{run_dir} was started with another configuration ({diff}); remove it or pass another --out"
                    )
                t0 = time.perf_counter()
                log(f"[{exp}] {name} seed {seed}: {cfg.env_steps:,} env steps -> {run_dir}")
                run_training(
                    cfg,
                    run_dir,
                    resume=(run_dir / "config.json").exists(),
                    demo_path=demos if cfg.uses_demo else None,
                    progress=sys.stderr.isatty(),
                )
                wall = time.perf_counter() - t0
                evaluate_run(
                    run_dir, eval_episodes, jax.random.key(1000 + seed), f"{name} s{seed}", {"train_wall_s": wall}
                )
    # the report covers every finished run on disk (all methods and seeds, whatever --only / --seeds
    # trained this time) whose config.json is the one this script would train now
    for name in methods(exp):
        found = []
        for run_dir in (out / "runs").glob(f"{slug(name)}-s*"):
            m = re.fullmatch(re.escape(slug(name)) + r"-s(\d+)", run_dir.name)
            if not m or not (run_dir / "eval.json").exists():
                continue
            if diff := config_diff(run_dir, run_config(exp, name, int(m.group(1)), iterations)):
                log(f"left out of the report: {run_dir} (trained with another configuration: {diff})")
                continue
            found.append((int(m.group(1)), run_dir))
        for seed, run_dir in sorted(found):
            results.setdefault(name, []).append(
                json.loads((run_dir / "eval.json").read_text()) | {"run_dir": str(run_dir), "seed": seed}
            )
    return results


def run_config(exp: str, name: str, seed: int, iterations: int) -> TrainConfig:
    """The TrainConfig of one run: the method's overrides on the experiment's scenario, the
    budget rounded up to whole chunks (at least ``iterations`` x 3,000 env steps)."""
    env_steps = iterations * STEPS_PER_ITERATION
    cfg = dataclasses.replace(
        TrainConfig(scenario=PAPER[exp]["scenario"], seed=seed, env_steps=env_steps), **methods(exp)[name]
    )
    chunk = cfg.steps_per_update * cfg.updates_per_chunk
    return dataclasses.replace(cfg, env_steps=-(-env_steps // chunk) * chunk).validate()


def config_diff(run_dir: Path, expected: TrainConfig) -> str:
    """Fields in which ``run_dir/config.json`` differs from ``expected`` ("" when none)."""
    saved, _ = read_run(run_dir)
    return ", ".join(
        f"{f.name}={getattr(saved, f.name)!r}, expected {getattr(expected, f.name)!r}"
        for f in dataclasses.fields(TrainConfig)
        if getattr(saved, f.name) != getattr(expected, f.name)
    )


SMOOTH_CHUNKS = 5  # the plotted curves: trailing mean over this many chunks (40,960 env steps each)


def smooth(x: np.ndarray, k: int) -> np.ndarray:
    """Trailing mean over the last ``k`` entries (fewer at the start); NaNs are skipped."""
    out = np.empty_like(x, dtype=float)
    for i in range(len(x)):
        w = x[max(0, i - k + 1) : i + 1]
        out[i] = np.nanmean(w) if np.any(~np.isnan(w)) else np.nan
    return out


def collect_metrics(results) -> tuple[dict[str, list[dict]], list[dict], list[str]]:
    """Every finished run's metric rows: per run directory, and all of them tagged with
    ``method`` and ``seed`` with the union of the runs' fields (algorithms log different
    metrics), ``method`` and ``seed`` first."""
    per_run, rows, fields = {}, [], {"method": None, "seed": None}
    for name, runs in results.items():
        if name == "demonstrator":
            continue
        for res in runs:
            r, f = _read_csv(Path(res["run_dir"]) / "metrics.csv")
            per_run[res["run_dir"]] = r
            rows += [x | {"method": name, "seed": res["seed"]} for x in r]
            fields.update(dict.fromkeys(f or []))
    return per_run, rows, list(fields)


def mean_std(x) -> str:
    """``"mean +- sample std"`` over seeds, or the value alone for one seed."""
    x = np.asarray(x, float)
    return f"{x.mean():.3f} +- {std(x):.3f}" if len(x) > 1 else f"{x.mean():.3f}"


def std(x) -> float:
    """Sample standard deviation over seeds (ddof = 1); 0 for a single seed."""
    x = np.asarray(x, float)
    return float(x.std(ddof=1)) if len(x) > 1 else 0.0


def write_outputs(exp, out: Path, results, iterations, quick: bool = False):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not any(k != "demonstrator" for k in results):
        raise SystemExit(f"{out}: no finished runs to report (train them first: python experiments/paper.py {exp})")
    per_run, rows, fields = collect_metrics(results)
    if rows:
        with (out / "metrics.csv").open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    table, top, seed_counts = [], 0.0, set()
    for name in [m for m in methods(exp) if m in results]:
        curves = []
        for res in results[name]:
            r = per_run[res["run_dir"]]
            it = np.array([float(x["iteration"]) for x in r])
            g = np.array([float(x["goal_rate"]) if x["goal_rate"] not in ("", "nan") else np.nan for x in r])
            curves.append((it, g, final_goal_rate(r)))
        n = min(len(c[0]) for c in curves)
        it = curves[0][0][:n]
        G = np.stack([smooth(c[1][:n], SMOOTH_CHUNKS) for c in curves])
        mean = np.nanmean(G, axis=0)
        seed_counts.add(len(curves))
        (line,) = ax.plot(it, mean, label=f"{name} ({len(curves)} seeds)" if len(curves) > 1 else name)
        if len(curves) > 1:
            ax.fill_between(it, np.nanmin(G, axis=0), np.nanmax(G, axis=0), color=line.get_color(), alpha=0.2)
        top = max(top, float(np.nanmax(G)))
        ev = np.array([r["goal_rate"] for r in results[name]])
        tr = np.array([c[2] for c in curves])
        per_seed = ", ".join(
            f"{r['goal_rate']:.3f}" + (f" ({r['ci95_low']:.3f}-{r['ci95_high']:.3f})" if "ci95_low" in r else "")
            for r in results[name]
        )
        table.append(
            (name, len(ev), mean_std(tr), mean_std(ev), int(np.mean([r["episodes"] for r in results[name]])), per_seed)
        )
    demo = results["demonstrator"]
    ax.axhline(demo["goal_rate"], color="k", ls="--", label=f"demonstrator ({demo['goal_rate']:.2f})")
    ax.set_xlabel("iterations (3,000 env steps)")
    ax.set_ylabel(f"goal rate (training, mean of {SMOOTH_CHUNKS} chunks)")
    top = max(top, demo["goal_rate"])
    ax.set_ylim(0, min(1.0, max(0.2, np.ceil(top * 1.15 * 10) / 10)))  # rates of 2v5 / 4v5 are small
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    lo_n, hi_n = min(seed_counts), max(seed_counts)
    seeds = f"{lo_n} seed{'s' * (lo_n > 1)}" if lo_n == hi_n else f"{lo_n}-{hi_n} seeds"
    band = "; band: min-max over seeds of the smoothed curves" if hi_n > 1 else ""
    ax.set_title(f"{exp}: {PAPER[exp]['scenario']} ({seeds}{band}){' quick' if quick else ''}", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / f"{exp}.png", dpi=120)
    plt.close(fig)
    first_run = next(Path(r["run_dir"]) for k, v in results.items() if k != "demonstrator" for r in v)
    steps_run = json.loads((first_run / "config.json").read_text())["env_steps"]  # whole chunks
    lines = [
        f"# {exp}: {PAPER[exp]['scenario']}, {iterations} iterations requested, "
        f"{steps_run:,} env steps run per seed ({steps_run / STEPS_PER_ITERATION:.0f} iterations, whole chunks)",
        "",
        f"Reproduce: `python experiments/paper.py {exp}{' --quick' if quick else ''}` "
        "(trains whatever is missing, then rewrites this table, the figure and metrics.csv; "
        "`--only METHOD ... --seeds N` for a subset, `--report-only` to train nothing).",
        "",
        "Mean +- sample std (ddof 1) over seeds; training goal rate: the last 10% of chunks; "
        "evaluated: the final policy (actions sampled from it) over fresh episodes.",
        "",
        "| method | seeds | training goal rate (last 10%) | evaluated goal rate | eval episodes/seed "
        "| evaluated, per seed (95% CI) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for name, n, train_rate, eval_rate, ne, per_seed in table:
        lines.append(f"| {name} | {n} | {train_rate} | {eval_rate} | {ne} | {per_seed} |")
    for name in [m for m in methods(exp) if m not in results]:
        lines.append(f"| {name} | 0 | not run | not run | - | - |")
    lo, hi = demo["ci95_low"], demo["ci95_high"]
    lines.append(
        f"| demonstrator (scripted) | - | - | {demo['goal_rate']:.3f} (95% CI {lo:.3f}-{hi:.3f}) "
        f"| {demo['episodes']} | - |"
    )
    if "demonstrator" in PAPER[exp]:
        lines += [
            "",
            f"Paper (Table 2): demonstrator {PAPER[exp]['demonstrator']:.3f}, DCDAC {PAPER[exp]['dcdac']:.3f}.",
        ]
    (out / "results.md").write_text("\n".join(lines) + "\n")
    (out / "results.json").write_text(json.dumps(results, indent=2, default=str))
    print("\n".join(lines))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("exp", choices=["fig5", "fig6", "fig7", "table2"])
    ap.add_argument(
        "--quick", action="store_true", help=f"{QUICK_ITERATIONS['fig5']} iterations, 2 seeds, 300 eval episodes"
    )
    ap.add_argument("--seeds", type=int, default=None)
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--eval-episodes", type=int, default=None)
    ap.add_argument("--only", nargs="*", default=None, help="run only these methods")
    ap.add_argument("--out", default=None)
    ap.add_argument(
        "--report-only", action="store_true", help="write the outputs from the finished runs; train nothing"
    )
    args = ap.parse_args(argv)
    if args.exp == "table2":
        lines = [
            "| scenario | demonstrator (ours) | DCDAC (ours), mean +- std | seeds | demonstrator (paper) "
            "| DCDAC (paper) |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
        for exp in ("fig5", "fig6"):
            for suffix in ("", "-quick"):
                p = Path("experiments/results") / f"{exp}{suffix}" / "results.json"
                if p.exists():
                    r = json.loads(p.read_text())
                    d = np.array([x["goal_rate"] for x in r.get("dcdac", [])])
                    lines.append(
                        f"| {PAPER[exp]['scenario']}{' (quick)' if suffix else ''} "
                        f"| {r['demonstrator']['goal_rate']:.3f} | "
                        f"{mean_std(d)} | {len(d)} | {PAPER[exp]['demonstrator']:.3f} | {PAPER[exp]['dcdac']:.3f} |"
                    )
        Path("experiments/results/table2.md").write_text("\n".join(lines) + "\n")
        print("\n".join(lines))
        return
    iterations = args.iterations or (QUICK_ITERATIONS[args.exp] if args.quick else PAPER[args.exp]["iterations"])
    seeds = range(args.seeds or (2 if args.quick else 3))
    eval_episodes = args.eval_episodes or (300 if args.quick else 2000)
    out = Path(args.out or f"experiments/results/{args.exp}{'-quick' if args.quick else ''}")
    results = run_all(args.exp, out, seeds, iterations, eval_episodes, only=args.only, report_only=args.report_only)
    write_outputs(args.exp, out, results, iterations, quick=args.quick)


if __name__ == "__main__":
    main()
