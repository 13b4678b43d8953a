"""``dcdac train`` and ``dcdac sweep``: a run's configuration from its flags, and the two commands."""

from __future__ import annotations

import sys
from pathlib import Path

from dcdac_jax.cli.common import SIM_HELP, WANDB_HELP, sim_pairs
from dcdac_jax.jax_setup import start_jax

__all__ = ["RUN_FLAGS", "add_sweep", "add_train", "cmd_sweep", "cmd_train", "config_from_args"]


RUN_FLAGS = (  # (argument, flag, TrainConfig field or None)
    ("scenario", "--scenario", "scenario"),
    ("algo", "--algo", "algo"),
    ("seed", "--seed", "seed"),
    ("lanes", "--lanes", "num_lanes"),
    ("workers", "--workers", "num_workers"),
    ("policy_lag", "--policy-lag", "policy_lag"),
    ("demo_mode", "--demo-mode", "demo_mode"),
    ("beta", "--beta", None),
    ("beta0", "--beta0", None),
    ("sim", "--sim", None),
    ("set", "--set", None),
    ("out", "--out", None),
)
"""``dcdac train`` flags that define a run: refused with ``--resume`` (the run's are in its config.json)."""


def config_from_args(args):
    """TrainConfig, run directory and resume flag from ``dcdac train`` arguments.

    With ``--resume DIR`` the configuration is the run's own; ``--env-steps`` may extend it (saved
    in its config.json once the resumed start-up succeeds) and the flags of :data:`RUN_FLAGS`
    are refused.
    """
    import dataclasses

    from dcdac_jax.learn.config import TrainConfig
    from dcdac_jax.learn.overrides import apply_overrides
    from dcdac_jax.run_dir import RUN_FILE, read_run

    if args.resume:
        out = Path(args.resume)
        given = [flag for name, flag, _ in RUN_FLAGS if getattr(args, name, None) not in (None, [])]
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
    fields = [(arg, field) for arg, _, field in RUN_FLAGS if field is not None] + [("env_steps", "env_steps")]
    kw = {field: getattr(args, arg) for arg, field in fields if getattr(args, arg, None) is not None}
    config = TrainConfig.for_scenario(**kw)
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
    config = apply_overrides(config, sim_pairs(getattr(args, "sim", None)) + (getattr(args, "set", None) or []))
    config.validate()
    out = Path(args.out) if args.out else Path("runs") / f"{config.scenario}-{config.algo}-s{config.seed}"
    return config, out, False


def cmd_train(args):
    import time

    from dcdac_jax.evaluate import final_evaluation, format_comparison
    from dcdac_jax.run_dir import record_phases, seconds_since_process_start
    from dcdac_jax.train import run_training

    startup = seconds_since_process_start()  # the interpreter and the imports so far
    t0 = time.perf_counter()
    config, out_dir, resume = config_from_args(args)  # checked before JAX starts
    if not isinstance(args.eval_episodes, int) or args.eval_episodes < 0:
        raise ValueError(f"--eval-episodes must be an integer >= 0, got {args.eval_episodes!r}")
    start_jax(args)
    run_training(
        config,
        out_dir,
        resume=resume,
        demo_path=args.demos,
        progress=not args.quiet,
        devices=args.devices,
        tensorboard=args.tensorboard,
        wandb=args.wandb,
        checkpoint_every=args.checkpoint_every,
    )
    import jax

    if args.eval_episodes and jax.process_index() == 0:
        sys.stderr.write(f"evaluating the trained team and the demonstrator on {args.eval_episodes} episodes each\n")
        t_eval = time.perf_counter()
        results = final_evaluation(out_dir, args.eval_episodes, tensorboard=args.tensorboard, wandb=args.wandb)
        print(format_comparison(results))
        record_phases(out_dir, evaluation_s=time.perf_counter() - t_eval)
    if jax.process_index() == 0:
        phases = record_phases(out_dir, startup_s=startup or 0.0, total_s=(startup or 0.0) + time.perf_counter() - t0)
        print(phase_text(phases))
        files = "metrics.csv, curves.png, " + ("eval.json, " if args.eval_episodes else "") + "phases.json, checkpoints"
        print(f"run directory: {out_dir} ({files})")


PHASES = (("startup_s", "start-up"), ("demonstrations_s", "demonstrations"), ("setup_s", "set-up"),
          ("compile_s", "compilation"), ("training_s", "training loop"), ("evaluation_s", "evaluation"))  # fmt: skip


def phase_text(phases: dict) -> str:
    """``phases.json`` as one line: each phase's seconds, what is not the training loop, the total.
    The compilation is the first chunk's excess over a later one, inside the training loop."""
    parts = [f"{label} {phases[key]:.1f} s" for key, label in PHASES if key in phases]
    loop = phases.get("training_s", 0.0) - phases.get("compile_s", 0.0)
    overhead = phases.get("total_s", 0.0) - loop
    return f"phases: {', '.join(parts)}; overhead {overhead:.1f} s, total {phases.get('total_s', 0.0):.1f} s"


def cmd_sweep(args):
    from dcdac_jax.sweep import plan, run_sweep

    fixed = sim_pairs(args.sim) + (args.set or [])
    sweep = plan(args.out, args.scenario, args.algo, args.env_steps, args.grid or [], fixed, args.seeds, vmap=args.vmap)
    if not isinstance(args.eval_episodes, int) or args.eval_episodes < 1:
        raise ValueError(f"--eval-episodes must be an integer >= 1, got {args.eval_episodes!r}")
    n = sum(1 for _ in sweep.runs())
    mode = " (one vmapped program)" if args.vmap else ""
    sys.stderr.write(f"sweep: {len(sweep.variants)} variant(s) x {args.seeds} seed(s) = {n} runs{mode} -> {args.out}\n")
    results = run_sweep(
        sweep, eval_episodes=args.eval_episodes, progress=not args.quiet, vmap=args.vmap, wandb=args.wandb
    )
    print((Path(args.out) / "results.md").read_text())
    print(f"wrote {args.out}/results.csv, results.json, results.md, results.png ({len(results['runs'])} runs)")


def add_train(sub) -> None:
    """``dcdac train``: its arguments, run by :func:`cmd_train`."""
    t = sub.add_parser("train", help="train attackers (dcdac-appo, dcdac, dcdac-ppo, impala, bc, ippo)")
    t.add_argument("--scenario", default=None, help="2v2 (default), 4v5, 2v5, 1v0, 1v1")
    t.add_argument(
        "--algo",
        default=None,
        help="dcdac-appo (default: V-trace on lagged workers, several clipped passes per batch), dcdac (the same "
        "with one gradient step per batch), dcdac-ppo (on-policy PPO update), impala, bc, ippo",
    )
    t.add_argument(
        "--env-steps", type=int, default=None, help="total environment steps (default 6,000,000; 4v5: 15,000,000)"
    )
    t.add_argument("--seed", type=int, default=None)
    t.add_argument("--out", default=None, help="run directory (default runs/<scenario>-<algo>-s<seed>)")
    t.add_argument("--resume", default=None, metavar="DIR", help="continue the run in DIR from its last checkpoint")
    t.add_argument("--demos", default=None, help="demonstration dataset (.npz); collected if not given")
    t.add_argument("--lanes", type=int, default=None)
    t.add_argument("--workers", type=int, default=None)
    t.add_argument("--policy-lag", type=int, default=None)
    t.add_argument(
        "--beta",
        default=None,
        help="beta schedule: plateau (default: the adaptive rule), fixed (beta kept at beta0), smooth, linear",
    )
    t.add_argument("--beta0", type=float, default=None)
    t.add_argument("--demo-mode", default=None, help="weight (eq. 7 loss weight) or sample (Algorithm 1 sampling)")
    t.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="any TrainConfig field, JSON value; repeatable (e.g. --set c_e=0.03 --set beta.patience=20)",
    )
    t.add_argument("--sim", default=None, help=SIM_HELP)
    t.add_argument("--quiet", action="store_true")
    t.add_argument(
        "--eval-episodes",
        type=int,
        default=1000,
        help="evaluate the trained team and the demonstrator on N episodes each at the end (0: skip)",
    )
    t.add_argument(
        "--tensorboard", action="store_true", help="also write TensorBoard event files (run_dir/tensorboard)"
    )
    t.add_argument("--wandb", action="store_true", help=WANDB_HELP)
    t.add_argument(
        "--checkpoint-every",
        type=int,
        default=1,
        metavar="N",
        help="checkpoint after every N chunks (default 1; the last chunk always): fewer saves, more lost on a kill",
    )
    t.add_argument("--devices", type=int, default=None, help="shard lanes over N devices (default: all)")
    t.add_argument("--host-devices", type=int, default=None, help="CPU: split the CPU into N devices (one per core)")
    t.add_argument("--coordinator", default=None, help="multi-host: coordinator address host:port (process 0)")
    t.add_argument("--num-processes", type=int, default=None, help="multi-host: number of processes")
    t.add_argument("--process-id", type=int, default=None, help="multi-host: this process's id")
    t.set_defaults(fn=cmd_train)


def add_sweep(sub) -> None:
    """``dcdac sweep``: its arguments, run by :func:`cmd_sweep`."""
    w = sub.add_parser("sweep", help="train and evaluate a grid of configurations over seeds (resumable)")
    w.add_argument("--scenario", default="2v2")
    w.add_argument("--algo", default=None, help="as for train (default dcdac-appo)")
    w.add_argument("--grid", action="append", metavar="KEY=V1,V2,...",
                   help="a TrainConfig field and its values (JSON), repeatable: the cartesian product")  # fmt: skip
    w.add_argument("--set", action="append", metavar="KEY=VALUE", help="fixed TrainConfig fields, as for train")
    w.add_argument("--sim", default=None, help=SIM_HELP)
    w.add_argument("--seeds", type=int, default=3, help="seeds 0..N-1 of every variant")
    w.add_argument("--env-steps", type=int, default=None, help="as for train (the scenario's default)")
    w.add_argument("--eval-episodes", type=int, default=2000, help="episodes per final policy")
    w.add_argument("--out", required=True, help="sweep directory (runs/, results.*)")
    w.add_argument("--vmap", action="store_true",
                   help="train all runs as one jit(vmap) program (grids over seeds and values only)")  # fmt: skip
    w.add_argument("--wandb", action="store_true", help=WANDB_HELP + "; one W&B run per run, grouped by sweep")
    w.add_argument("--quiet", action="store_true")
    w.set_defaults(fn=cmd_sweep)
