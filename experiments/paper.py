"""The paper's experiments as sweeps: Fig. 5 (2v2), Fig. 6 (4v5), Fig. 7 (2v5 beta ablation)
and Table 2 (demonstrator vs DCDAC), each over seeds.

    python experiments/paper.py fig5 --quick            # minutes on 2 CPU cores
    python experiments/paper.py fig5                    # paper size: 2,000 iterations (6M steps), 3 seeds
    python experiments/paper.py fig6 [--quick]          # 4v5, paper size 5,000 iterations
    python experiments/paper.py fig7 [--quick]          # 2v5, beta in {0, .1, .2, .5}, plateau, smooth, sample
    python experiments/paper.py table2                  # from the fig5 / fig6 results present

Each figure is one ``dcdac sweep`` (:mod:`dcdac_jax.sweep`) over the figure's named methods and
seeds 0..N-1, in ``--out`` (default ``experiments/results/figures/<exp>[-quick]``) with the sweep's
layout: ``runs/<method>-s<seed>/`` (each a ``dcdac train`` run directory that collects its own
demonstrations, as ``dcdac train`` does for its seed), ``results.md`` / ``results.csv`` /
``results.json``, ``demonstrator.json`` and the curves as ``<exp>.png``; ``results.md`` ends with
the paper's numbers. Running the command again continues a killed sweep (finished runs are kept);
runs go seed-major, so a partial sweep already compares every method.

Every method is a set of overrides on the scenario's defaults with ``algo=dcdac`` (the V-trace
learner, one gradient step per batch), beta kept at 0.1, one constant learning rate throughout and
V-trace's lambda 1 (:data:`BASE`). Fig. 5 / 6 methods: ``dcdac-appo-adaptive`` (the ``dcdac
train`` defaults of the figure's scenario, :func:`defaults`: V-trace (lambda 0.95) against lagged
workers with several clipped passes per batch, the adaptive beta judged above the demonstrator,
the scenario's learning rate once beta is 0), ``dcdac-ppo-adaptive`` (DCDAC-PPO's on-policy
update with the adaptive beta and a quarter of the rate once beta is 0, :data:`PPO_ADAPTIVE`)
and ``dcdac-ppo`` (beta kept at 0.1); ``dcdac`` (the single-pass V-trace learner, beta kept),
``impala``, ``bc``, ``ippo`` (all on the defaults' team goal reward), plus two V-trace variants
that locate the gap to the paper: ``dcdac-paper`` (the paper's lr 6e-4, A = G - V, plateau
patience 10, HFO's reward) and ``dcdac-adaptive``. Fig. 7 (the paper's beta ablation) varies beta
on the single-pass V-trace learner and has the three DCDAC-APPO / DCDAC-PPO methods beside.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from dcdac_jax.cli import enable_compilation_cache
from dcdac_jax.learn.config import TrainConfig
from dcdac_jax.learn.overrides import apply_overrides, override_pairs
from dcdac_jax.logs import STEPS_PER_ITERATION
from dcdac_jax.sweep import Sweep, mean_std, plan, run_sweep

PAPER = {  # what the paper reports (Table 2, Figs. 5-7)
    "fig5": dict(scenario="2v2", iterations=2000, demonstrator=0.52, dcdac=0.63),
    "fig6": dict(scenario="4v5", iterations=5000, demonstrator=0.205, dcdac=0.35),
    "fig7": dict(scenario="2v5", iterations=2000),
}
QUICK_ITERATIONS = {"fig5": 150, "fig6": 150, "fig7": 150}
FIGURES = Path("experiments/results/figures")
"""Where the figures' sweeps and ``table2.md`` live (relative to the repository root)."""
PAPER_SETTINGS = ["lr=6e-4", "lr_off=null", "lr_schedule=constant", "vtrace_lambda=1.0",
                  "demo_advantage=return_minus_value", "beta.schedule=plateau", "beta.beta0=0.1",
                  "beta.patience=10", "beta.gate=none", "share_params=false", "c_e=0.01",
                  "env_overrides={}"]  # fmt: skip
"""DCDAC with the paper's settings where our defaults depart from them (``--set`` pairs): its
learning rate (one throughout), V-trace as eq. (1) (lambda 1), eq. (4) as written, the plateau
rule with patience 10 judged on the learner's own curve, one learner per attacker, HFO's reward
(the goal pays 5 to the scorer and 1 to each teammate); the paper gives no entropy cost (0.01,
the common choice)."""


BASE = ["beta.schedule=fixed", "lr_off=null", "lr_schedule=constant", "vtrace_lambda=1.0"]
"""The figures' ``--set`` pairs under every method: beta kept at beta0, one constant learning rate
throughout and V-trace as eq. 1 (lambda 1) (the methods that adapt beta, or change the learning
rate once it is 0, say so), the settings the figures were first run with."""


def defaults(scenario: str) -> list[str]:
    """``dcdac-appo-adaptive``, the ``dcdac train --scenario`` defaults
    (``TrainConfig.for_scenario``), as the ``--set`` pairs that turn :data:`BASE` back into them."""
    base = apply_overrides(TrainConfig.for_scenario(scenario, algo="dcdac"), BASE)
    return override_pairs(TrainConfig.for_scenario(scenario), base, skip=("env_steps",))  # the figure sets the budget


PPO_ADAPTIVE = ["algo=dcdac-ppo", "beta.schedule=plateau", "lr_off=5e-4"]
"""``dcdac-ppo-adaptive``: DCDAC-PPO's on-policy update with the adaptive beta and a quarter of the
learning rate, held, once beta is 0."""


def methods(exp: str) -> dict[str, list[str]]:
    """Method name (a run directory prefix) -> its ``--set`` pairs on top of the defaults."""
    if exp in ("fig5", "fig6"):
        return {
            "dcdac": [],
            "impala": ["algo=impala"],
            "bc": ["algo=bc"],
            "ippo": ["algo=ippo"],
            "dcdac-paper": PAPER_SETTINGS,
            "dcdac-adaptive": ["beta.schedule=plateau"],  # the plateau rule, judged above the demonstrator
            "dcdac-ppo": ["algo=dcdac-ppo"],
            "dcdac-ppo-adaptive": PPO_ADAPTIVE,
            "dcdac-appo-adaptive": defaults(PAPER[exp]["scenario"]),
        }
    fixed = lambda b: ["beta.schedule=fixed", f"beta.beta0={b}"]  # noqa: E731
    return {
        "beta0": ["algo=impala"],
        "beta0.1": fixed(0.1),
        "beta0.2": fixed(0.2),
        "beta0.5": fixed(0.5),
        "adaptive": ["beta.schedule=plateau", "beta.beta0=0.1"],  # ours: plateau judged above the demonstrator
        "plateau": ["beta.schedule=plateau", "beta.beta0=0.1", "beta.gate=none"],
        "smooth": ["beta.schedule=smooth", "beta.beta0=0.1"],
        "plateau-sample": ["beta.schedule=plateau", "beta.beta0=0.1", "beta.gate=none", "demo_mode=sample"],
        "dcdac-ppo": ["algo=dcdac-ppo"] + fixed(0.1),
        "dcdac-ppo-adaptive": PPO_ADAPTIVE,
        "dcdac-appo-adaptive": defaults(PAPER[exp]["scenario"]),
    }


def check_only(exp: str, only) -> None:
    """``SystemExit`` naming a ``--only`` method the figure does not have."""
    unknown = sorted(set(only or ()) - set(methods(exp)))
    if unknown:
        raise SystemExit(f"--only {unknown[0]}: {exp} has no such method; its methods: {', '.join(methods(exp))}")


def paper_sweep(exp: str, out, seeds: int, iterations: int) -> Sweep:
    """The figure's sweep: its methods x ``seeds`` on its scenario, ``iterations`` x 3,000 env steps."""
    return plan(out, PAPER[exp]["scenario"], "dcdac", iterations * STEPS_PER_ITERATION, [], BASE, seeds,
                named=methods(exp), seed_major=True)  # fmt: skip


def paper_line(exp: str) -> str:
    p = PAPER[exp]
    if "demonstrator" not in p:
        return ""
    return f"Paper (Table 2): demonstrator {p['demonstrator']:.3f}, DCDAC {p['dcdac']:.3f}."


def table2(results_dir: Path = FIGURES) -> list[str]:
    """Table 2 rows from the fig5 / fig6 sweeps' ``results.json`` found under ``results_dir``, and
    2v5 (not in the paper's table) from Fig. 7: the defaults (``dcdac-appo-adaptive``), DCDAC-PPO
    with the same adaptive beta (``dcdac-ppo-adaptive``) and with beta kept at 0.1
    (``dcdac-ppo``), and the single-pass V-trace learner with beta kept (``-`` where a figure has
    none)."""
    lines = [
        "| scenario | demonstrator (ours) | DCDAC-APPO (ours, defaults: V-trace, lagged workers, adaptive beta), "
        "mean +- std | seeds | DCDAC-PPO, adaptive beta | seeds | DCDAC-PPO, beta kept at 0.1 | seeds "
        "| DCDAC with single-pass V-trace, beta kept at 0.1 | seeds | demonstrator (paper) | DCDAC (paper) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for exp, vtrace in (("fig5", "dcdac"), ("fig7", "beta0.1"), ("fig6", "dcdac")):  # beta0.1: Fig. 7's V-trace
        for suffix in ("", "-quick"):
            path = results_dir / f"{exp}{suffix}" / "results.json"
            if not path.exists():
                continue
            r = json.loads(path.read_text())
            rates = lambda v: [x["goal_rate"] for x in r["runs"] if x["variant"] == v]  # noqa: E731
            cols = [rates("dcdac-appo-adaptive"), rates("dcdac-ppo-adaptive"), rates("dcdac-ppo"), rates(vtrace)]
            p = PAPER[exp]
            paper_demo, paper_dcdac = (f"{p[k]:.3f}" if k in p else "-" for k in ("demonstrator", "dcdac"))
            cells = " | ".join(f"{mean_std(c) if c else '-'} | {len(c)}" for c in cols)
            lines.append(
                f"| {p['scenario']}{' (quick)' if suffix else ''} | {r['demonstrator']['goal_rate']:.3f} "
                f"| {cells} | {paper_demo} | {paper_dcdac} |"
            )
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("exp", choices=["fig5", "fig6", "fig7", "table2"])
    ap.add_argument(
        "--quick", action="store_true", help=f"{QUICK_ITERATIONS['fig5']} iterations, 2 seeds, 300 eval episodes"
    )
    ap.add_argument("--seeds", type=int, default=None)
    ap.add_argument("--only", nargs="+", default=None, metavar="METHOD",
                    help="train only these methods (the report covers every finished run on disk)")  # fmt: skip
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--eval-episodes", type=int, default=None)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    enable_compilation_cache()  # as the dcdac command: later runs of a shape load its programs
    if args.exp == "table2":
        lines = table2()
        (FIGURES / "table2.md").write_text("\n".join(lines) + "\n")
        print("\n".join(lines))
        return
    iterations = args.iterations or (QUICK_ITERATIONS[args.exp] if args.quick else PAPER[args.exp]["iterations"])
    out = Path(args.out or FIGURES / f"{args.exp}{'-quick' if args.quick else ''}")
    check_only(args.exp, args.only)
    sweep = paper_sweep(args.exp, out, args.seeds or (2 if args.quick else 3), iterations)
    run_sweep(sweep, eval_episodes=args.eval_episodes or (300 if args.quick else 2000), progress=sys.stderr.isatty(),
              only=args.only)  # fmt: skip
    os.replace(out / "results.png", out / f"{args.exp}.png")
    md = (out / "results.md").read_text()
    reproduce = f"Reproduce: `python experiments/paper.py {args.exp}{' --quick' if args.quick else ''}`."
    (out / "results.md").write_text(md + "\n".join(x for x in (paper_line(args.exp), reproduce) if x) + "\n")
    print((out / "results.md").read_text())


if __name__ == "__main__":
    main()
