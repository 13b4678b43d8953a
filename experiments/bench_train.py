"""Training throughput of the full loop (rollout + learner + policy lag + beta), compile apart.

For each scenario and device count, prints env-steps/s of the jitted ``update_chunk``, the network's
FLOPs per env step (acting forward + learner forward/backward + demonstration batch, analytic
from the layer sizes), the achieved network GFLOP/s and its fraction of a measured f32 matmul
peak (a 2048 x 2048 ``jnp.dot``) on the same machine, and XLA's own FLOP estimate of the whole
compiled chunk; beside them, in the same run, the IPPO of ``examples/jaxmarl_ippo.py`` (JaxMARL's
baseline construction) on JaxMARL's MPE simple_spread with the same lanes, rollout length and
updates per call, and each row's ratio to it. Each device count runs in its own process
(``--host-devices`` splits the CPU into one device per core before JAX starts). JSON to ``--out``.

    python experiments/bench_train.py                # the default learner; 2v2 and 4v5, 1 and 2 host devices
    python experiments/bench_train.py --scenarios 2v2 --devices 1 2 4 --algo dcdac
    python experiments/bench_train.py --devices 1 --algo dcdac-appo dcdac-ppo dcdac   # side by side
    python experiments/bench_train.py --devices 1 --sim server calibrated             # the simulators

Each learner trains in ``--sim`` (default ``server``, the ``dcdac`` commands' default).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

from dcdac_jax.bench import add_step_argument, with_host_devices, write_results


def network_flops_per_env_step(cfg, obs_dim: int, num_agents: int) -> float:
    """Multiply-adds x 2 of the MLP per env step: acting (1 forward per agent-step), learning
    (forward + backward ~ 3 forwards on the T+1 observations; for IPPO / DCDAC-PPO one
    bootstrap forward and ``ppo_epochs`` forward + backward passes over the T observations),
    demonstrations (3 forwards on ``demo_batch`` rows per learner step, ``demo_draws`` steps per
    update, for the algorithms with demonstrations). The rare truncation forward is left out."""
    from dcdac_jax.learn.config import PPO_ALGOS  # jax stays unimported until the devices are set

    sizes = [obs_dim, *cfg.hidden]
    fwd = sum(2 * a * b for a, b in zip(sizes[:-1], sizes[1:])) + 2 * sizes[-1] * (12 + 1)
    if cfg.algo == "dcdac-appo":  # the V-trace forward on the T+1 observations, then the passes
        learn = 3 * cfg.ppo_epochs + (cfg.rollout_len + 1) / cfg.rollout_len
    elif cfg.algo in PPO_ALGOS:
        learn = 3 * cfg.ppo_epochs + 1 / cfg.rollout_len
    else:
        learn = 3 * (cfg.rollout_len + 1) / cfg.rollout_len
    per_agent_step = fwd * (1 + learn)
    demo = 3 * fwd * cfg.demo_batch * cfg.demo_draws / cfg.steps_per_update if cfg.uses_demo else 0.0
    return num_agents * (per_agent_step + demo)


def matmul_peak_gflops(n: int = 2048, repeats: int = 5) -> float:
    import jax
    import jax.numpy as jnp

    a = jax.random.normal(jax.random.key(0), (n, n), jnp.float32)
    f = jax.jit(lambda x: x @ x)
    f(a).block_until_ready()
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        f(a).block_until_ready()
        best = min(best, time.perf_counter() - t)
    return 2 * n**3 / best / 1e9


def small_demo_buffer(env, gamma: float, episodes: int = 200):
    """A demonstration buffer from ``episodes`` scripted episodes, built in memory the way
    training builds it from a file (``make_demo_buffer``: discounted returns, unfinished trailing
    episodes dropped)."""
    import jax

    from dcdac_jax.demo.collect import collect_demos
    from dcdac_jax.learn.demo_buffer import make_demo_buffer

    transitions, _, _ = collect_demos(env, episodes, jax.random.key(0), lanes=64)
    return make_demo_buffer(transitions, gamma)


def worker(scenario: str, algo: str, devices: int, chunks: int, step: str = "step_lanes", sim: str = "server") -> dict:
    import dataclasses

    import jax

    from dcdac_jax.bench import reference_env
    from dcdac_jax.cli.common import sim_pairs
    from dcdac_jax.learn import TrainConfig, make_train
    from dcdac_jax.learn.overrides import apply_overrides
    from dcdac_jax.learn.sharding import init_on_mesh, jit_update_chunk, make_mesh

    cfg = apply_overrides(TrainConfig.for_scenario(scenario, algo=algo), sim_pairs(sim))  # as `dcdac train --sim`
    env = cfg.make_env()
    demo = small_demo_buffer(env, cfg.gamma) if cfg.uses_demo else None
    mesh = make_mesh(devices) if devices > 1 else None
    learner = make_train(cfg, demo)
    if step == "vmap(step)":  # the env step before Env.step_lanes, for the same-run comparison
        learner = dataclasses.replace(learner, env=reference_env(learner.env))
    state = learner.init(jax.random.key(0)) if mesh is None else init_on_mesh(learner, jax.random.key(0), mesh)
    chunk = jit_update_chunk(learner, mesh, state)
    t0 = time.perf_counter()
    state, m = chunk(state, learner.inputs)
    jax.block_until_ready(m)
    first = time.perf_counter() - t0
    xla_flops = float("nan")
    try:
        cost = chunk.lower(state, learner.inputs).compile().cost_analysis()
        cost = cost[0] if isinstance(cost, (list, tuple)) else cost
        xla_flops = float(cost.get("flops", float("nan")))
    except Exception:  # cost analysis is best effort
        pass
    t0 = time.perf_counter()
    for _ in range(chunks):
        state, m = chunk(state, learner.inputs)
    jax.block_until_ready(m)
    run = time.perf_counter() - t0
    steps = chunks * cfg.steps_per_update * cfg.updates_per_chunk
    sps = steps / run
    flops = network_flops_per_env_step(cfg, env.obs_dim, env.num_agents)
    peak = matmul_peak_gflops()
    cpu = jax.devices()[0].platform == "cpu"
    return dict(
        scenario=scenario,
        sim=sim,
        algo=algo,
        step=step,
        devices=devices,
        lanes=cfg.num_lanes,
        rollout_len=cfg.rollout_len,
        hidden=list(cfg.hidden),
        first_chunk_incl_compile_s=round(first, 2),
        run_s=round(run, 3),
        env_steps=steps,
        env_steps_per_s=round(sps),
        net_flops_per_env_step=round(flops),
        net_gflops_per_s=round(flops * sps / 1e9, 3),
        matmul_peak_gflops_per_device=round(peak, 1),
        # host devices share the CPU's cores (and the matmul below already uses all of them):
        # the peak is the machine's; accelerators each have their own
        net_fraction_of_peak=round(flops * sps / 1e9 / (peak * (1 if cpu else devices)), 4),
        xla_flops_per_env_step=round(xla_flops / (steps / chunks)) if xla_flops == xla_flops else None,
        device=str(jax.devices()[0].platform),
    )


ANCHOR_ENV = "MPE_simple_spread_v3"


def anchor_worker(lanes: int, rollout_len: int, updates: int, chunks: int) -> dict:
    """Env-steps/s of ``examples/jaxmarl_ippo.py``'s IPPO (JaxMARL's baseline construction:
    LogWrapper, one shared 64x64 actor-critic, 4 epochs x 4 minibatches) on JaxMARL's MPE
    simple_spread, ``lanes`` environments x ``rollout_len`` steps per update, ``updates``
    updates per jitted call; the first call (compile) apart."""
    import importlib.util
    from pathlib import Path

    import jax

    path = Path(__file__).resolve().parents[1] / "examples" / "jaxmarl_ippo.py"
    spec = importlib.util.spec_from_file_location("jaxmarl_ippo", path)
    assert spec is not None and spec.loader is not None
    example = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = example  # its flax modules are dataclasses, which look their module up
    spec.loader.exec_module(example)
    train = jax.jit(example.make_train(ANCHOR_ENV, num_envs=lanes, num_steps=rollout_len, updates=updates))
    t0 = time.perf_counter()
    jax.block_until_ready(train(jax.random.key(0)))
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    for i in range(chunks):
        out = train(jax.random.key(i + 1))
    jax.block_until_ready(out)
    run = time.perf_counter() - t0
    steps = chunks * updates * lanes * rollout_len
    return dict(
        scenario=ANCHOR_ENV,
        algo="ippo (examples/jaxmarl_ippo.py)",
        step="jaxmarl",
        devices=1,
        lanes=lanes,
        rollout_len=rollout_len,
        hidden=[64, 64],
        first_chunk_incl_compile_s=round(first, 2),
        run_s=round(run, 3),
        env_steps=steps,
        env_steps_per_s=round(steps / run),
        device=str(jax.devices()[0].platform),
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", nargs="+", default=["2v2", "4v5"])
    ap.add_argument("--devices", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--algo", nargs="+", default=None,
                    help="learners, timed one after another in this run (default: the training default)")  # fmt: skip
    ap.add_argument("--chunks", type=int, default=3)
    ap.add_argument("--sim", nargs="+", default=["server"],
                    help="simulators (dcdac --sim names), one after another (default: server, dcdac's)")  # fmt: skip
    add_step_argument(ap)
    ap.add_argument("--out", default="experiments/results/benchmarks/bench_train.json")
    ap.add_argument(
        "--no-anchor",
        action="store_true",
        help=f"skip the IPPO of examples/jaxmarl_ippo.py on JaxMARL's {ANCHOR_ENV} (one device, same run)",
    )
    ap.add_argument("--worker", nargs=5, metavar=("SCENARIO", "ALGO", "DEVICES", "STEP", "SIM"), help=argparse.SUPPRESS)
    ap.add_argument("--anchor-worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        w = args.worker
        print("RESULT" + json.dumps(worker(w[0], w[1], int(w[2]), args.chunks, w[3], w[4])))
        return
    if args.anchor_worker:
        from dcdac_jax.learn.config import TrainConfig

        d = TrainConfig()  # the same lanes, rollout length and updates per call as the learners
        print("RESULT" + json.dumps(anchor_worker(d.num_lanes, d.rollout_len, d.updates_per_chunk, args.chunks)))
        return
    if args.algo is None:
        from dcdac_jax.learn.config import TrainConfig

        args.algo = [TrainConfig().algo]
    rows = []
    anchor = None
    if not args.no_anchor:
        r = subprocess.run(
            [sys.executable, __file__, "--anchor-worker", "--chunks", str(args.chunks)],
            capture_output=True,
            text=True,
            env=with_host_devices(dict(os.environ), 1),
        )
        if r.returncode != 0:
            print(r.stderr[-2000:], file=sys.stderr)
            sys.exit(f"bench_train: the {ANCHOR_ENV} yardstick failed (needs the jaxmarl extra; or pass --no-anchor)")
        anchor = json.loads(r.stdout.split("RESULT", 1)[1])
        rows.append(anchor)
        print(f"{ANCHOR_ENV} ippo (examples/jaxmarl_ippo.py) devices=1: {anchor['env_steps_per_s']:>8,d} env-steps/s "
              f"(first call incl. compile {anchor['first_chunk_incl_compile_s']:.1f} s)", flush=True)  # fmt: skip
    cases = [(s, a, n, step, sim) for s in args.scenarios for sim in args.sim for a in args.algo for n in args.devices
             for step in args.step]  # fmt: skip
    for scenario, algo, n, step, sim in cases:
        env = with_host_devices(dict(os.environ), n)
        r = subprocess.run(
            [sys.executable, __file__, "--worker", scenario, algo, str(n), step, sim, "--chunks", str(args.chunks)],
            capture_output=True,
            text=True,
            env=env,
        )
        if r.returncode != 0:
            print(r.stderr[-2000:], file=sys.stderr)
            continue
        row = json.loads(r.stdout.split("RESULT", 1)[1])
        if anchor is not None:
            row["vs_anchor"] = round(row["env_steps_per_s"] / anchor["env_steps_per_s"], 3)
        rows.append(row)
        print(
            f"{scenario} {sim} {algo} {step:10s} devices={n}: {row['env_steps_per_s']:>8,d} env-steps/s "
            f"(first chunk incl. compile {row['first_chunk_incl_compile_s']:.1f} s); network "
            f"{row['net_flops_per_env_step'] / 1e6:.2f} MFLOP/env-step = {row['net_gflops_per_s']:.2f} GFLOP/s, "
            f"{100 * row['net_fraction_of_peak']:.1f}% of the {row['matmul_peak_gflops_per_device']:.0f} GFLOP/s "
            f"matmul peak ({'whole CPU' if row['device'] == 'cpu' else 'per device'})"
            + (f"; {row['vs_anchor']:.2f}x the {ANCHOR_ENV} IPPO" if anchor is not None else ""),
            flush=True,
        )
    write_results(args.out, rows, anchor=None if anchor is None else f"{ANCHOR_ENV} ippo (examples/jaxmarl_ippo.py)")


if __name__ == "__main__":
    main()
