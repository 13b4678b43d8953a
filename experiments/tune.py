"""Hyper-parameter variants of one training run, each trained and evaluated the same way.

    python experiments/tune.py NAME [--set KEY=VALUE ...] [--scenario 2v2] [--env-steps 6000000]

Trains ``TrainConfig(scenario, env_steps, **overrides)`` (``--set`` as in ``dcdac train``) into
``experiments/results/tune/<scenario>/<NAME>/`` with the shared demonstration file of that
directory, evaluates the final policy over ``--eval-episodes`` (2,000) episodes, writes
``eval.json`` there and appends a line to ``experiments/results/tune/<scenario>/summary.md``
(variant, overrides, evaluated goal rate with its 95 % interval, training goal rate of the last
10 % of chunks, wall time). Re-running a NAME whose run is unfinished resumes it.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax

from dcdac_jax.learn.config import TrainConfig, apply_overrides
from dcdac_jax.train import DEMO_EPISODES, final_goal_rate, run_training


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("name")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--scenario", default="2v2")
    ap.add_argument("--env-steps", type=int, default=6_000_000)
    ap.add_argument("--eval-episodes", type=int, default=2000)
    ap.add_argument("--root", default="experiments/results/tune")
    args = ap.parse_args(argv)

    from dcdac_jax.demo.collect import collect_to_file
    from dcdac_jax.train import evaluate_run

    root = Path(args.root) / args.scenario
    run_dir = root / args.name
    cfg = apply_overrides(TrainConfig(scenario=args.scenario, env_steps=args.env_steps), args.set).validate()
    env = cfg.make_env()
    demos = root / "demos.npz"
    if cfg.uses_demo and not demos.exists():
        root.mkdir(parents=True, exist_ok=True)
        collect_to_file(env, DEMO_EPISODES, demos, jax.random.key(12345))
    t0 = time.perf_counter()
    _, rows = run_training(
        cfg,
        run_dir,
        resume=(run_dir / "config.json").exists(),
        demo_path=demos if cfg.uses_demo else None,
        progress=sys.stderr.isatty(),
    )
    wall = time.perf_counter() - t0
    row = evaluate_run(
        run_dir,
        args.eval_episodes,
        jax.random.key(1000 + cfg.seed),
        args.name,
        {"train_wall_s": wall, "overrides": args.set},
    )
    train_final = final_goal_rate(rows)
    line = (
        f"| {args.name} | `{' '.join(args.set) or '(defaults)'}` | {row['goal_rate']:.3f} "
        f"({row['ci95_low']:.3f}-{row['ci95_high']:.3f}) | {train_final:.3f} | {wall:.0f} s |\n"
    )
    summary = root / "summary.md"
    if not summary.exists():
        summary.write_text(
            f"# {args.scenario} variants ({args.env_steps:,} env steps, eval {args.eval_episodes} episodes)\n\n"
            "| variant | overrides | eval goal rate (95 % CI) | training goal rate, last 10 % | wall |\n"
            "|---|---|---|---|---|\n"
        )
    with summary.open("a") as f:
        f.write(line)
    print(line, end="")


if __name__ == "__main__":
    main()
