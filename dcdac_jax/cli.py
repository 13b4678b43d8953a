"""``dcdac`` console script: train, eval, demo, render, bench.

dcdac train --scenario 2v2 --algo dcdac --env-steps 6000000 --seed 0 --out runs/2v2
dcdac train --resume runs/2v2
dcdac eval --policy scripted --scenario 2v2 --episodes 2000
dcdac eval --policy runs/2v2 --episodes 2000          # a trained run's latest checkpoint
dcdac demo --scenario 2v2 --episodes 1000 --out demos/2v2.npz
dcdac render --scenario 2v2 --policy scripted --out episode.png [--gif episode.gif]
dcdac bench [--scenarios 2v2 4v5] [--lanes 1 64 1024 4096]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from dcdac_jax.files import writable_output
from dcdac_jax.jax_setup import enable_compilation_cache, start_jax, use_compilation_cache
from dcdac_jax.logs import progress_printer

__all__ = ["build_parser", "config_from_args", "enable_compilation_cache", "main", "use_compilation_cache"]


def positive(name: str, value) -> None:
    """``ValueError`` unless ``value`` is an integer >= 1 (``--lanes``, ``--episodes``, ...)."""
    if not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


WANDB_HELP = "also log to Weights & Biases (the wandb extra; WANDB_MODE=offline works without a network)"
POLICY_HELP = "scripted, random, pretrained:<name> (a committed team), a training run directory or an exported .npz"
SIM_HELP = (
    "the simulator: calibrated (its defense fitted to the paper's demonstrator rates) or agent2d (closest to "
    "real HFO against agent2d's NPCs); applied before any --set"
)


def sim_pairs(name) -> list[str]:
    """``--sim NAME`` as the ``--set env_overrides.FIELD=VALUE`` pairs it stands for ([] for None)."""
    from dcdac_jax.soccer.params import simulator_overrides

    if name is None:
        return []
    return [f"env_overrides.{k}={json.dumps(v)}" for k, v in simulator_overrides(name).items()]


def cmd_eval(args):
    import jax

    from dcdac_jax import evaluate as ev
    from dcdac_jax.evaluate import evaluate, format_result
    from dcdac_jax.rollout import check_lane_memory
    from dcdac_jax.soccer import make_env

    positive("--episodes", args.episodes)
    positive("--lanes", args.lanes)
    if args.json:
        writable_output(args.json, "--json", suffixes=(".json",))
    if args.rcg:
        positive("--rcg-episodes", args.rcg_episodes)
        writable_output(args.rcg, "--rcg", suffixes=(".rcg",))
    if args.greedy and not ev.is_trained_spec(args.policy):
        raise ValueError(f"--greedy: only a trained --policy has action probabilities, not {args.policy!r}")
    from dcdac_jax.learn.overrides import env_overrides

    scenario = args.scenario or ev.policy_spec_scenario(args.policy)
    sim = args.sim or ev.policy_spec_simulator(args.policy)
    if args.sim is None and sim not in (None, "calibrated"):
        sys.stderr.write(f"simulator: {sim}, the one {args.policy} was trained in (--sim for another)\n")
    env = make_env(scenario or "2v2", **env_overrides(sim_pairs(sim) + (args.set or []), "dcdac eval"))
    check_lane_memory(env, args.lanes, int(env.default_params.max_trial_time), "eval --lanes")
    policy, name = ev.policy_from_spec(env, args.policy, args.greedy)
    res = evaluate(
        env,
        policy,
        args.episodes,
        jax.random.key(args.seed),
        name=name,
        lanes=args.lanes,
        progress=progress_printer(f"eval {env.name}"),
    )
    print(format_result(res))
    if args.json:
        Path(args.json).write_text(json.dumps(res.as_row(), indent=2))
    if args.rcg:  # replays of a few fresh episodes of the same policy (a key apart from the evaluation's)
        from dcdac_jax.soccer import rcg, render

        keys = jax.random.split(jax.random.fold_in(jax.random.key(args.seed), 1), args.rcg_episodes)
        episodes = [render.rollout_episode(env, policy, k) for k in keys]
        rcg.write_rcg(args.rcg, episodes, params=env.default_params)
        print(f"wrote {args.rcg}: {env.name} {name}, {rcg.describe(episodes)}")
    return res


def cmd_demo(args):
    import jax

    from dcdac_jax.demo.collect import collect_to_file
    from dcdac_jax.learn.config import TrainConfig
    from dcdac_jax.learn.overrides import apply_overrides

    positive("--episodes", args.episodes)
    positive("--lanes", args.lanes)
    for pair in args.set or []:
        if not pair.startswith("env_overrides"):
            raise ValueError(f"--set {pair!r}: dcdac demo takes only env_overrides (the simulator's parameters)")
    # the training defaults' simulator (their reward included), so that `dcdac train --demos` accepts the file
    config = apply_overrides(TrainConfig.for_scenario(args.scenario), sim_pairs(args.sim) + (args.set or [])).validate()
    writable_output(args.out, "--out", suffixes=(".npz",), overwrite=args.force)
    env = config.make_env()
    path, st = collect_to_file(
        env,
        args.episodes,
        args.out,
        jax.random.key(args.seed),
        lanes=args.lanes,
        progress=progress_printer(f"demo {env.name}"),
    )
    print(
        f"wrote {path}: {st['episodes']} episodes ({st['goals']} goals, goal rate "
        f"{st['goals'] / max(st['episodes'], 1):.3f}), {st['env_steps']} env steps; compile {st['compile_s']:.1f} s, "
        f"collect {st['run_s']:.2f} s"
    )


def cmd_render(args):
    import jax

    from dcdac_jax import evaluate as ev
    from dcdac_jax.soccer import make_env, rcg, render

    png = args.out if args.out is not None or args.rcg else "episode.png"  # --rcg alone draws no picture
    if png:
        writable_output(png, "--out", suffixes=(".png",))
    if args.gif:
        writable_output(args.gif, "--gif", suffixes=(".gif",))
    if args.rcg:
        writable_output(args.rcg, "--rcg", suffixes=(".rcg",))
    from dcdac_jax.soccer.params import simulator_overrides

    sim = args.sim or ev.policy_spec_simulator(args.policy) or "calibrated"
    env = make_env(args.scenario or ev.policy_spec_scenario(args.policy) or "2v2", **simulator_overrides(sim))
    policy, _ = ev.policy_from_spec(env, args.policy)
    ep = render.rollout_episode(env, policy, jax.random.key(args.seed))
    if png:
        render.plot_episode(ep, png)
        print(f"wrote {png}: {env.name} {args.policy}, {ep.outcome_name} after {ep.length} cycles")
    if args.gif:
        render.animate_episode(ep, args.gif)
        print(f"wrote {args.gif}")
    if args.rcg:
        rcg.write_rcg(args.rcg, [ep], params=env.default_params)
        print(f"wrote {args.rcg}: {env.name} {args.policy}, {rcg.describe([ep])}")


def cmd_bench(args):
    from dcdac_jax.bench import bench_env_main

    argv = ["--scenarios", *args.scenarios, "--lanes", *map(str, args.lanes), "--steps", str(args.steps)]
    bench_env_main([*argv, "--out", args.out])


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
    from dcdac_jax.evaluate import final_evaluation, format_comparison
    from dcdac_jax.train import run_training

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
        results = final_evaluation(out_dir, args.eval_episodes, tensorboard=args.tensorboard, wandb=args.wandb)
        print(format_comparison(results))
        print(f"run directory: {out_dir} (metrics.csv, curves.png, eval.json, checkpoints)")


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


def version_string() -> str:
    """``dcdac-jax X (simulator vN: HFO-<n>v<m>-vN ids)``."""
    from dcdac_jax import __version__
    from dcdac_jax.soccer.registry import SIM_VERSION

    return f"dcdac-jax {__version__} (simulator v{SIM_VERSION}: environment ids HFO-<offense>v<defense>-v{SIM_VERSION})"


def build_parser():
    ap = argparse.ArgumentParser(prog="dcdac", description="DCDAC soccer agents in JAX")
    ap.add_argument("--version", action="version", version=version_string())
    sub = ap.add_subparsers(dest="cmd", required=True)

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
    t.add_argument("--sim", default=None, help=SIM_HELP + "; default: calibrated")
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

    w = sub.add_parser("sweep", help="train and evaluate a grid of configurations over seeds (resumable)")
    w.add_argument("--scenario", default="2v2")
    w.add_argument("--algo", default=None, help="as for train (default dcdac-appo)")
    w.add_argument("--grid", action="append", metavar="KEY=V1,V2,...",
                   help="a TrainConfig field and its values (JSON), repeatable: the cartesian product")  # fmt: skip
    w.add_argument("--set", action="append", metavar="KEY=VALUE", help="fixed TrainConfig fields, as for train")
    w.add_argument("--sim", default=None, help=SIM_HELP + "; default: calibrated")
    w.add_argument("--seeds", type=int, default=3, help="seeds 0..N-1 of every variant")
    w.add_argument("--env-steps", type=int, default=None, help="as for train (the scenario's default)")
    w.add_argument("--eval-episodes", type=int, default=2000, help="episodes per final policy")
    w.add_argument("--out", required=True, help="sweep directory (runs/, results.*)")
    w.add_argument("--vmap", action="store_true",
                   help="train all runs as one jit(vmap) program (grids over seeds and values only)")  # fmt: skip
    w.add_argument("--wandb", action="store_true", help=WANDB_HELP + "; one W&B run per run, grouped by sweep")
    w.add_argument("--quiet", action="store_true")
    w.set_defaults(fn=cmd_sweep)

    e = sub.add_parser("eval", help="evaluate a policy over N episodes")
    e.add_argument("--policy", default="scripted", help=POLICY_HELP)
    e.add_argument("--greedy", action="store_true", help="a trained policy's most likely actions instead of samples")
    e.add_argument("--scenario", default=None)
    e.add_argument("--episodes", type=int, default=2000)
    e.add_argument("--lanes", type=int, default=256)
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--json", default=None, help="also write the result as JSON here")
    e.add_argument("--rcg", default=None, help="also write replays of the policy here (RoboCup game log .rcg, ULG5)")
    e.add_argument("--rcg-episodes", type=int, default=3, help="episodes in the --rcg replay file (default 3)")
    e.add_argument("--set", action="append", metavar="env_overrides.FIELD=VALUE",
                   help="a simulator parameter (EnvParams field, JSON value); repeatable")  # fmt: skip
    e.add_argument("--sim", default=None,
                   help=SIM_HELP + "; default: a pretrained team's own, else calibrated")  # fmt: skip
    e.set_defaults(fn=cmd_eval)

    d = sub.add_parser("demo", help="collect a demonstration dataset from the scripted demonstrator")
    d.add_argument("--scenario", default="2v2")
    d.add_argument("--episodes", type=int, default=1000)
    d.add_argument("--lanes", type=int, default=256)
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--out", required=True, help="the dataset file (.npz)")
    d.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    d.add_argument("--set", action="append", metavar="env_overrides.FIELD=VALUE",
                   help="a simulator parameter, as for dcdac train (default: the training defaults' "
                        "env_overrides, the team goal reward; other ones need a dataset of their own)")  # fmt: skip
    d.add_argument("--sim", default=None, help=SIM_HELP + "; default: calibrated")
    d.set_defaults(fn=cmd_demo)

    r = sub.add_parser("render", help="draw one episode (PNG, optional GIF, optional .rcg replay)")
    r.add_argument("--scenario", default=None, help="default: the trained policy's, else 2v2")
    r.add_argument("--policy", default="scripted", help=POLICY_HELP)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--out", default=None, help="PNG picture (default episode.png, none when only --rcg is given)")
    r.add_argument("--gif", default=None)
    r.add_argument("--rcg", default=None, help="RoboCup game log (.rcg, ULG5) for soccerwindow2 / rcssmonitor")
    r.add_argument("--sim", default=None, help=SIM_HELP.split("; ")[0] + "; default: a pretrained team's own")
    r.set_defaults(fn=cmd_render)

    b = sub.add_parser("bench", help="environment throughput benchmark")
    b.add_argument("--scenarios", nargs="+", default=["2v2", "4v5"])
    b.add_argument("--lanes", nargs="+", type=int, default=[1, 64, 1024, 4096])
    b.add_argument("--steps", type=int, default=100)
    b.add_argument("--out", default="bench_env.json")
    b.set_defaults(fn=cmd_bench)
    return ap


def main(argv=None):
    use_compilation_cache()  # before anything imports JAX (the parser's --version does)
    args = build_parser().parse_args(argv)
    try:
        args.fn(args)
    except Exception as err:  # bad config / input, or a run that stopped: a message, not a traceback
        from dcdac_jax.train import TrainingStopped

        if isinstance(err, (ValueError, FileNotFoundError, TrainingStopped)):
            raise SystemExit(f"dcdac {args.cmd}: error: {err}") from None
        raise
    return 0


if __name__ == "__main__":
    sys.exit(main())
