"""The V-trace learner's runs side by side: policy lag, passes per batch and the lag correction
against how fast and how far each run learns.

    python experiments/lag_table.py experiments/results/ablations/2v2-appo-lag ...   # run folders, or folders of them

Each run directory is a ``dcdac train`` run (``config.json``, ``metrics.csv`` and the
``eval.json`` of ``--eval-episodes``). One markdown row per run: the workers' lags, the passes per
batch (``ppo_epochs x ppo_minibatches``), the correction (V-trace's importance ratios, or 1), the
env steps until the 5-chunk training goal rate first passes the scripted demonstrator's
calibrated rate (``experiments/results/calibration/scripted-<scenario>.json``), that windowed rate
at 0.5M and 1M steps and at the end, where beta reached 0, how far the workers' behaviour ``mu``
was from the policy the learner corrected against (the mean of ``|log pi / mu|`` over the first
1M steps and over the whole run, and the mean of ``min(1, pi / mu)``: ``lag_abs_log_rho`` /
``lag_clipped_rho`` of DCDAC-APPO, ``mean_abs_log_rho`` of the single-step learners; ``-`` where
a run did not log it), and the evaluation with its 95% interval. ``--out FILE`` also writes the
table there.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from dcdac_jax.files import read_csv
from dcdac_jax.learn.algos import ON_POLICY_ALGOS, PPO_ALGOS
from dcdac_jax.logs import trailing_mean
from dcdac_jax.run_dir import read_run

CALIBRATION = Path(__file__).parent / "results" / "calibration"
WINDOW = 5
"""Chunks in the training goal rate's window."""


def demonstrator_rate(scenario: str) -> float:
    """The scripted demonstrator's calibrated goal rate in ``scenario`` (2,000 episodes)."""
    return json.loads((CALIBRATION / f"scripted-{scenario}.json").read_text())["goal_rate"]


def run_dirs(paths) -> list[Path]:
    """The run directories named, or found one level below the folders named, sorted by path."""
    out = []
    for p in map(Path, paths):
        if (p / "config.json").is_file():
            out.append(p)
        else:
            out += sorted(q.parent for q in p.glob("*/config.json"))
    if not out:
        raise SystemExit(f"no run directory (a folder with config.json) in {', '.join(map(str, paths))}")
    return out


def _mean(x: np.ndarray) -> float | None:
    """The mean of ``x``, ``None`` where it is empty or holds a NaN (a metric the run did not log)."""
    return float(np.mean(x)) if x.size and np.isfinite(x).all() else None


def summarise(run: Path) -> dict:
    """One run's row as a dict of numbers (NaN / None where a run has no such point)."""
    cfg, _ = read_run(run)
    rows, _ = read_csv(run / "metrics.csv")
    steps = np.array([float(r["env_steps"]) for r in rows])
    goal = trailing_mean(np.array([float(r["goal_rate"]) for r in rows]), WINDOW)
    beta = np.array([float(r["beta"]) for r in rows])
    key = "lag_abs_log_rho" if cfg.algo in PPO_ALGOS else "mean_abs_log_rho"
    log_rho = np.array([float(r.get(key) or "nan") for r in rows])
    clipped = np.array([float(r.get("lag_clipped_rho") or "nan") for r in rows])
    demo = demonstrator_rate(cfg.scenario)
    passed = np.flatnonzero(goal > demo)
    off = np.flatnonzero(beta <= 0.0)

    def at(s):
        i = np.searchsorted(steps, s, side="right") - 1
        return float(goal[i]) if i >= 0 else float("nan")

    ev_path = run / "eval.json"
    ev = json.loads(ev_path.read_text()) if ev_path.is_file() else None
    passes = cfg.ppo_epochs * cfg.ppo_minibatches if cfg.algo in PPO_ALGOS else 1
    return dict(
        run=str(run), scenario=cfg.scenario, algo=cfg.algo, seed=cfg.seed, lags=cfg.worker_lags,
        passes=f"{cfg.ppo_epochs} x {cfg.ppo_minibatches}" if passes > 1 else "1",
        correction=("- (on-policy)" if cfg.algo in ON_POLICY_ALGOS
                    else "V-trace" if (cfg.lag_correction or cfg.algo != "dcdac-appo") else "none (rho = 1)"),
        demonstrator=demo, passed_at=float(steps[passed[0]]) if passed.size else None,
        at_05M=at(0.5e6), at_1M=at(1e6), end=float(goal[-1]), env_steps=float(steps[-1]),
        beta_off=float(steps[off[0]]) if off.size else None,
        log_rho_1M=_mean(log_rho[steps <= 1e6]), log_rho=_mean(log_rho), clipped_rho=_mean(clipped),
        eval=None if ev is None else (ev["goal_rate"], ev["ci95_low"], ev["ci95_high"], ev["episodes"]),
        demo_eval=None if ev is None or "demonstrator" not in ev else ev["demonstrator"]["goal_rate"],
    )  # fmt: skip


def _m(x) -> str:
    return "-" if x is None else f"{x / 1e6:.2f}M"


def _f(x) -> str:
    return "-" if x is None else f"{x:.3f}"


def table(summaries) -> list[str]:
    lines = [
        "| run | scenario | algo | seed | workers' lags | passes | correction | passes the demonstrator | "
        "at 0.5M | at 1M | at the end | beta 0 at | mean abs log rho (first 1M, all) | mean min(1, rho) | "
        "evaluation (95% CI) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for s in summaries:
        ev = "-" if s["eval"] is None else f"{s['eval'][0]:.3f} ({s['eval'][1]:.3f}-{s['eval'][2]:.3f})"
        lines.append(
            f"| {Path(s['run']).name} | {s['scenario']} | {s['algo']} | {s['seed']} "
            f"| {', '.join(map(str, s['lags']))} | {s['passes']} | {s['correction']} "
            f"| {_m(s['passed_at'])} (of {s['demonstrator']:.3f}) | {s['at_05M']:.3f} | {s['at_1M']:.3f} "
            f"| {s['end']:.3f} ({_m(s['env_steps'])}) | {_m(s['beta_off'])} "
            f"| {_f(s['log_rho_1M'])}, {_f(s['log_rho'])} | {_f(s['clipped_rho'])} | {ev} |"
        )
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("paths", nargs="+", help="run directories, or folders holding run directories")
    ap.add_argument("--out", default=None, help="also write the markdown table to this file")
    args = ap.parse_args(argv)
    lines = table([summarise(r) for r in run_dirs(args.paths)])
    if args.out:
        Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
