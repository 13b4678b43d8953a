"""Environment throughput: random attacker actions + scripted defense, jit(vmap(step)) in lax.scan.

Prints compile time and steady-state env-steps/s (lane-steps per second) for each scenario and
lane count, and writes them to JSON. Lanes are sharded over all local devices with a
``jax.sharding.Mesh`` (data axis over lanes). On CPU, XLA runs one program on one core, so by
default the CPU is split into one host device per core (``--host-devices``, set before JAX
starts): on 2 cores that is ~1.7x the single-device figure.

    python experiments/bench_env.py                       # 2v2 and 4v5 at 1, 64, 1024, 4096 lanes
    python experiments/bench_env.py --scenarios 2v2 --lanes 4096 --steps 200 --host-devices 1
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path


def with_host_devices(env: dict, n: int) -> dict:
    """``env`` (an environment mapping, changed in place and returned) with XLA_FLAGS asking the
    CPU backend for ``n`` host devices; must be in effect before JAX starts its backend."""
    flags = [f for f in env.get("XLA_FLAGS", "").split() if "xla_force_host_platform_device_count" not in f]
    env["XLA_FLAGS"] = " ".join(flags + [f"--xla_force_host_platform_device_count={n}"])
    return env


def make_runner(env, lanes: int, steps: int, sharding):
    import jax
    import jax.numpy as jnp

    params = env.default_params
    vstep = jax.vmap(env.step, in_axes=(0, 0, 0, None))

    def run(keys, state):
        def body(carry, _):
            state, keys = carry
            k = jax.vmap(lambda k: jax.random.split(k, 3))(keys)
            actions = jax.vmap(lambda k: jax.random.randint(k, (env.num_agents,), 0, env.num_actions))(k[:, 1])
            _, state, reward, term, trunc, _ = vstep(k[:, 2], state, actions, params)
            return (state, k[:, 0]), jnp.sum(term | trunc)

        (state, keys), ends = jax.lax.scan(body, (state, keys), None, length=steps)
        return state, keys, jnp.sum(ends)

    return jax.jit(run, in_shardings=(sharding, sharding), out_shardings=(sharding, sharding, None))


def bench(name: str, lanes: int, steps: int, repeats: int = 3) -> dict:
    import jax
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    from dcdac_jax.soccer import make_env

    env = make_env(name)
    devices = jax.devices()
    n_dev = len(devices) if lanes % len(devices) == 0 else 1
    mesh = Mesh(devices[:n_dev], ("data",))
    sharding = NamedSharding(mesh, PartitionSpec("data"))
    keys = jax.random.split(jax.random.key(0), lanes)
    _, state = jax.vmap(env.reset, in_axes=(0, None))(keys, env.default_params)
    keys, state = jax.device_put((keys, state), sharding)
    run = make_runner(env, lanes, steps, sharding)
    t0 = time.perf_counter()
    compiled = run.lower(keys, state).compile()
    compile_s = time.perf_counter() - t0
    state, keys, ends = compiled(keys, state)  # warm-up
    jax.block_until_ready(state)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        state, keys, ends = compiled(keys, state)
        jax.block_until_ready(state)
        best = min(best, time.perf_counter() - t0)
    sps = lanes * steps / best
    return dict(scenario=name, lanes=lanes, steps=steps, devices=n_dev, compile_s=round(compile_s, 3),
                run_s=round(best, 4), env_steps_per_s=round(sps), episodes_ended=int(ends))


def bench_env_main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", nargs="+", default=["2v2", "4v5"])
    ap.add_argument("--lanes", nargs="+", type=int, default=[1, 64, 1024, 4096])
    ap.add_argument("--steps", type=int, default=100, help="scan length per timed call")
    ap.add_argument("--host-devices", type=int, default=None,
                    help="CPU only: split the CPU into this many devices (default: one per core)")
    ap.add_argument("--out", default="experiments/results/bench_env.json")
    args = ap.parse_args(argv)
    with_host_devices(os.environ, args.host_devices or os.cpu_count() or 1)
    import jax

    rows = []
    for name in args.scenarios:
        for lanes in args.lanes:
            steps = args.steps if lanes > 1 else max(args.steps, 1000)
            row = bench(name, lanes, steps)
            rows.append(row)
            print(f"{name:4s} lanes={lanes:5d} devices={row['devices']}  compile {row['compile_s']:6.2f} s  "
                  f"run {row['run_s']:7.3f} s  {row['env_steps_per_s']:>10,d} env-steps/s", flush=True)
    out = dict(device=str(jax.devices()[0]), num_devices=len(jax.devices()), backend=jax.default_backend(),
               jax=jax.__version__, cpu_count=os.cpu_count(), machine=platform.machine(), results=rows)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=2))
    print(f"wrote {args.out}")
    return out


if __name__ == "__main__":
    bench_env_main()
