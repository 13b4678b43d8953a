"""``dcdac demo`` and ``dcdac bench``: a demonstration dataset, the simulator's throughput."""

from __future__ import annotations

from dcdac_jax.cli.common import SIM_HELP, positive, sim_pairs
from dcdac_jax.files import writable_output
from dcdac_jax.logs import progress_printer

__all__ = ["add_bench", "add_demo", "cmd_bench", "cmd_demo"]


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


def cmd_bench(args):
    from dcdac_jax.bench import bench_env_main

    argv = ["--scenarios", *args.scenarios, "--lanes", *map(str, args.lanes), "--steps", str(args.steps),
            "--perception", *args.perception]  # fmt: skip
    bench_env_main([*argv, "--out", args.out])


def add_demo(sub) -> None:
    """``dcdac demo``: its arguments, run by :func:`cmd_demo`."""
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
    d.add_argument("--sim", default=None, help=SIM_HELP)
    d.set_defaults(fn=cmd_demo)


def add_bench(sub) -> None:
    """``dcdac bench``: its arguments, run by :func:`cmd_bench`."""
    b = sub.add_parser("bench", help="environment throughput benchmark")
    b.add_argument("--scenarios", nargs="+", default=["2v2", "4v5"])
    b.add_argument("--lanes", nargs="+", type=int, default=[1, 64, 1024, 4096])
    b.add_argument("--steps", type=int, default=100)
    b.add_argument("--perception", nargs="+", choices=("exact", "hfo"), default=["exact"],
                   help="the attackers' perception(s) to time, in the same run (EnvParams.perception)")  # fmt: skip
    b.add_argument("--out", default="bench_env.json")
    b.set_defaults(fn=cmd_bench)
