"""Throughput of the PettingZoo / Gymnasium adapters beside the raw simulator (random attackers).

env-steps/s = lane-steps per second, compile apart (the first call of each row is timed on its
own as ``compile_s``). Rows:

- ``raw vmap loop``: ``jit(vmap(env.step))`` over ``--lanes`` lanes, one call per cycle in a
  Python loop; the random actions are drawn inside the call, nothing leaves the device.
- ``raw rollout scan``: the simulator's own ``rollout`` (``lax.scan`` of vmapped steps,
  ``dcdac_jax.bench.bench``, best of 3 calls of ``--rollout-steps`` cycles), ``--lanes`` lanes.
- ``raw step_env loop``: ``jit(env.step_env)`` on one lane, the baseline of the one-lane adapters.
- ``pettingzoo``: ``HFOParallelEnv``, one lane, dict actions in and numpy dicts out, ``reset()``
  when the agents have left (its time counts, its cycles do not).
- ``gymnasium single``: ``HFOSingleAgentEnv`` (``--single-scenario``, default 1v0), likewise.
- ``jaxmarl scan``: JaxMARL's ``LogWrapper(HFOJaxMARL)``, vmapped, in a ``lax.scan`` (compile time
  includes the first call).
- ``gymnasium vector``: ``HFOVectorEnv``, ``--lanes`` lanes (same-step auto-reset), numpy actions
  ``[L, A]`` in and numpy arrays out.

The adapters' actions are drawn up front on the host (numpy); each loop row runs for about
``--seconds``. One JAX device (no host-device split).

    python experiments/bench_adapters.py                 # 2v2, 64 lanes, 1v0 for the single-agent env
    python experiments/bench_adapters.py --seconds 1 --out /tmp/bench_adapters.json
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

from dcdac_jax.adapters.gymnasium import HFOSingleAgentEnv, HFOVectorEnv
from dcdac_jax.adapters.pettingzoo import HFOParallelEnv
from dcdac_jax.bench import bench, write_results
from dcdac_jax.rollout import reset_lanes
from dcdac_jax.soccer import make

ACTION_TABLE = 4096  # pre-drawn host action rows, cycled


def timed_loop(step, seconds: float, finish=lambda: None) -> tuple[int, float]:
    """Call ``step()`` until ``seconds`` have passed, then ``finish()`` -> (calls, elapsed seconds)."""
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        step()
        n += 1
    finish()
    return n, time.perf_counter() - t0


def row(what: str, scenario: str, lanes: int, compile_s: float, steps: int, run_s: float) -> dict:
    return dict(
        row=what,
        scenario=scenario,
        lanes=lanes,
        compile_s=round(compile_s, 3),
        steps=steps,
        run_s=round(run_s, 4),
        env_steps_per_s=round(steps * lanes / run_s),
    )


def bench_raw_loop(scenario: str, lanes: int, seconds: float) -> dict:
    """``jit(vmap(env.step))`` (``lanes`` > 1) or ``jit(env.step_env)`` (one lane), one call per cycle."""
    env = make(scenario)
    a = env.num_agents
    if lanes > 1:
        vstep = jax.vmap(env.step, in_axes=(0, 0, 0, None))
        step_fn = lambda k, s, acts: vstep(jax.random.split(k, lanes), s, acts, env.default_params)[1]
        obs, state = reset_lanes(env, jax.random.key(0), lanes)
        shape = (lanes, a)
    else:
        step_fn = lambda k, s, acts: env.step_env(k, s, acts)[1]
        obs, state = env.reset(jax.random.key(0))
        shape = (a,)

    @jax.jit
    def cycle(key, state):
        key, k_act, k_env = jax.random.split(key, 3)
        acts = jax.random.randint(k_act, shape, 0, env.num_actions, dtype=jnp.int32)
        return key, step_fn(k_env, state, acts)

    carry = [jax.random.key(1), state]
    t0 = time.perf_counter()
    carry[:] = cycle(*carry)
    jax.block_until_ready(carry[1])
    compile_s = time.perf_counter() - t0

    def one():
        carry[:] = cycle(*carry)

    n, run_s = timed_loop(one, seconds, lambda: jax.block_until_ready(carry[1]))
    what = "raw vmap loop" if lanes > 1 else "raw step_env loop"
    return row(what, scenario, lanes, compile_s, n, run_s)


def bench_rollout(scenario: str, lanes: int, steps: int) -> dict:
    """The simulator's ``rollout`` scan of ``steps`` cycles (``dcdac_jax.bench.bench``: best of 3 calls)."""
    r = bench(scenario, lanes, steps, repeats=3)
    return row("raw rollout scan", scenario, lanes, r["compile_s"], steps, r["run_s"])


def bench_jaxmarl(scenario: str, lanes: int, steps: int) -> dict:
    """JaxMARL's ``LogWrapper`` over ``HFOJaxMARL``, vmapped over lanes, in a ``lax.scan`` of
    ``steps`` cycles (random actions drawn inside), as a JaxMARL training script runs it."""
    from jaxmarl.wrappers.baselines import LogWrapper

    from dcdac_jax.adapters.jaxmarl import HFOJaxMARL

    env = LogWrapper(HFOJaxMARL(scenario))
    agents = env.agents

    @jax.jit
    def run(key, state):
        def body(state, k):
            ka, ks = jax.random.split(k)
            acts = {
                a: jax.random.randint(kk, (lanes,), 0, 12) for a, kk in zip(agents, jax.random.split(ka, len(agents)))
            }
            _, state, _, dones, _ = jax.vmap(env.step)(jax.random.split(ks, lanes), state, acts)
            return state, jnp.sum(dones["__all__"])

        return jax.lax.scan(body, state, jax.random.split(key, steps))

    _, state = jax.vmap(env.reset)(jax.random.split(jax.random.key(0), lanes))
    t0 = time.perf_counter()
    state, _ = jax.block_until_ready(run(jax.random.key(1), state))
    compile_s = time.perf_counter() - t0
    best = float("inf")
    for i in range(3):
        t0 = time.perf_counter()
        state, _ = jax.block_until_ready(run(jax.random.key(2 + i), state))
        best = min(best, time.perf_counter() - t0)
    return row("jaxmarl scan", scenario, lanes, compile_s, steps, best)


def bench_pettingzoo(scenario: str, seconds: float) -> dict:
    env = HFOParallelEnv(scenario)
    acts = np.random.default_rng(0).integers(0, 12, size=(ACTION_TABLE, env.hfo.num_agents))
    t0 = time.perf_counter()
    env.reset(seed=0)
    env.step(dict(zip(env.agents, acts[0])))
    compile_s = time.perf_counter() - t0
    t = [1]

    def one():
        if not env.agents:
            env.reset()
        env.step(dict(zip(env.agents, acts[t[0] % ACTION_TABLE])))
        t[0] += 1

    n, run_s = timed_loop(one, seconds)
    return row("pettingzoo", scenario, 1, compile_s, n, run_s)


def bench_single(scenario: str, seconds: float) -> dict:
    env = HFOSingleAgentEnv(scenario)
    acts = np.random.default_rng(0).integers(0, 12, size=ACTION_TABLE)
    t0 = time.perf_counter()
    env.reset(seed=0)
    env.step(acts[0])
    compile_s = time.perf_counter() - t0
    t, ended = [1], [False]

    def one():
        if ended[0]:
            env.reset()
        _, _, term, trunc, _ = env.step(acts[t[0] % ACTION_TABLE])
        ended[0] = term or trunc
        t[0] += 1

    n, run_s = timed_loop(one, seconds)
    return row("gymnasium single", scenario, 1, compile_s, n, run_s)


def bench_vector(scenario: str, lanes: int, seconds: float) -> dict:
    env = HFOVectorEnv(scenario, lanes)
    acts = np.random.default_rng(0).integers(0, 12, size=(256, lanes, env.hfo.num_agents))
    t0 = time.perf_counter()
    env.reset(seed=0)
    env.step(acts[0])
    compile_s = time.perf_counter() - t0
    t = [1]

    def one():
        env.step(acts[t[0] % len(acts)])
        t[0] += 1

    n, run_s = timed_loop(one, seconds)
    return row("gymnasium vector", scenario, lanes, compile_s, n, run_s)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="2v2", help="scenario of the raw, PettingZoo and vector rows")
    ap.add_argument("--single-scenario", default="1v0", help="one-attacker scenario of the single-agent rows")
    ap.add_argument("--lanes", type=int, default=64)
    ap.add_argument("--seconds", type=float, default=3.0, help="timed run per row (loops)")
    ap.add_argument("--rollout-steps", type=int, default=500, help="scan length of the rollout row")
    ap.add_argument("--out", default="experiments/results/benchmarks/bench_adapters.json")
    args = ap.parse_args(argv)
    sc, single, lanes, sec = args.scenario, args.single_scenario, args.lanes, args.seconds
    runs = [
        lambda: bench_raw_loop(sc, lanes, sec),
        lambda: bench_rollout(sc, lanes, args.rollout_steps),
        lambda: bench_jaxmarl(sc, lanes, args.rollout_steps),
        lambda: bench_vector(sc, lanes, sec),
        lambda: bench_raw_loop(sc, 1, sec),
        lambda: bench_pettingzoo(sc, sec),
        lambda: bench_raw_loop(single, 1, sec),
        lambda: bench_single(single, sec),
    ]
    print(f"{'row':20s} {'scenario':8s} {'lanes':>5s} {'compile s':>9s} {'env-steps/s':>12s}", flush=True)
    rows = []
    for run in runs:
        r = run()
        rows.append(r)
        print(
            f"{r['row']:20s} {r['scenario']:8s} {r['lanes']:5d} {r['compile_s']:9.2f} {r['env_steps_per_s']:12,d}",
            flush=True,
        )
    return write_results(args.out, rows, seconds_per_row=sec)


if __name__ == "__main__":
    main()
