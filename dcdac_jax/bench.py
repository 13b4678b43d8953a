"""Environment throughput: random attacker actions + scripted defense, jit(vmap(step)) in lax.scan.

Prints compile time and steady-state env-steps/s (lane-steps per second) for each scenario and
lane count, and writes them to JSON.

    python experiments/bench_env.py                       # 2v2 and 4v5 at 1, 64, 1024, 4096 lanes
    python experiments/bench_env.py --scenarios 2v2 --lanes 4096 --steps 200
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import jax
import jax.numpy as jnp

from dcdac_jax.soccer import make_env


def make_runner(env, lanes: int, steps: int):
    params = env.default_params
    vstep = jax.vmap(env.step, in_axes=(0, 0, 0, None))

    def run(key, state):
        def body(state, k):
            ka, ks = jax.random.split(k)
            actions = jax.random.randint(ka, (lanes, env.num_agents), 0, env.num_actions)
            _, state, reward, term, trunc, _ = vstep(jax.random.split(ks, lanes), state, actions, params)
            return state, jnp.sum(term | trunc)
        state, ends = jax.lax.scan(body, state, jax.random.split(key, steps))
        return state, jnp.sum(ends)

    return jax.jit(run)


def bench(name: str, lanes: int, steps: int, repeats: int = 3) -> dict:
    env = make_env(name)
    _, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(jax.random.key(0), lanes), env.default_params)
    run = make_runner(env, lanes, steps)
    t0 = time.perf_counter()
    compiled = run.lower(jax.random.key(1), state).compile()
    compile_s = time.perf_counter() - t0
    state, ends = compiled(jax.random.key(2), state)  # warm-up
    jax.block_until_ready(state)
    best = float("inf")
    for r in range(repeats):
        t0 = time.perf_counter()
        state, ends = compiled(jax.random.key(3 + r), state)
        jax.block_until_ready(state)
        best = min(best, time.perf_counter() - t0)
    sps = lanes * steps / best
    return dict(scenario=name, lanes=lanes, steps=steps, compile_s=round(compile_s, 3), run_s=round(best, 4),
                env_steps_per_s=round(sps), episodes_ended=int(ends))


def bench_env_main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", nargs="+", default=["2v2", "4v5"])
    ap.add_argument("--lanes", nargs="+", type=int, default=[1, 64, 1024, 4096])
    ap.add_argument("--steps", type=int, default=100, help="scan length per timed call")
    ap.add_argument("--out", default="experiments/results/bench_env.json")
    args = ap.parse_args(argv)
    rows = []
    for name in args.scenarios:
        for lanes in args.lanes:
            steps = args.steps if lanes > 1 else max(args.steps, 1000)
            row = bench(name, lanes, steps)
            rows.append(row)
            print(f"{name:4s} lanes={lanes:5d}  compile {row['compile_s']:6.2f} s  run {row['run_s']:7.3f} s  "
                  f"{row['env_steps_per_s']:>10,d} env-steps/s", flush=True)
    out = dict(device=str(jax.devices()[0]), backend=jax.default_backend(), jax=jax.__version__,
               cpu_count=__import__("os").cpu_count(), machine=platform.machine(), results=rows)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=2))
    print(f"wrote {args.out}")
    return out


if __name__ == "__main__":
    bench_env_main()
