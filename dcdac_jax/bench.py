"""Environment throughput: random attacker actions + scripted defense, ``rollout`` (scan of vmapped steps).

Prints compile time and steady-state env-steps/s (lane-steps per second) for each scenario and
lane count, beside JaxMARL's MPE simple_spread timed the same way in the same run (the ratio
follows each row), and writes them to JSON. Lanes are sharded over all local devices with a
``jax.sharding.Mesh`` (data axis over lanes). On CPU, XLA runs one program on one core, so by
default the CPU is split into one host device per core (``--host-devices``, set before JAX
starts).

    python experiments/bench_env.py                       # 2v2 and 4v5 at 1, 64, 1024, 4096 lanes
    python experiments/bench_env.py --scenarios 2v2 --lanes 4096 --steps 200 --host-devices 1
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from collections.abc import MutableMapping
from pathlib import Path


def with_host_devices(env: MutableMapping[str, str], n: int) -> MutableMapping[str, str]:
    """``env`` (an environment mapping, changed in place and returned) with XLA_FLAGS asking the
    CPU backend for ``n`` host devices; must be in effect before JAX starts its backend."""
    flags = [f for f in env.get("XLA_FLAGS", "").split() if "xla_force_host_platform_device_count" not in f]
    env["XLA_FLAGS"] = " ".join(flags + [f"--xla_force_host_platform_device_count={n}"])
    return env


def cpu_model() -> str:
    """The CPU's model name (``lscpu``'s "Model name", read from /proc/cpuinfo), for every figure."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def cpu_identity() -> dict:
    """What decides whether two machines compute the same floats here: the CPU's model name, family
    and model numbers, the vector extensions XLA's CPU code may use (/proc/cpuinfo), the cores this
    process may run on and the cache sizes (the products' blocking follows both)."""
    fields: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            key = key.strip().lower()
            if key in ("model name", "vendor_id", "cpu family", "model", "flags") and key not in fields:
                fields[key] = value.strip()
            if not line.strip() and fields:
                break
    except OSError:
        pass
    flags = set(fields.get("flags", "").split())
    caches = {}
    for index in sorted(Path("/sys/devices/system/cpu/cpu0/cache").glob("index*")):
        try:
            level, kind = (index / "level").read_text().strip(), (index / "type").read_text().strip()
            caches[f"L{level}{'d' if kind == 'Data' else 'i' if kind == 'Instruction' else ''}"] = (
                index / "size").read_text().strip()  # fmt: skip
        except OSError:
            continue
    return {
        "cpu": fields.get("model name") or cpu_model(),
        "vendor": fields.get("vendor_id"),
        "family": fields.get("cpu family"),
        "model": fields.get("model"),
        "isa": sorted(flags & {"sse4_2", "avx", "avx2", "fma", "avx512f", "avx512_bf16", "amx_tile"}),
        "cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "caches": caches,
    }


def machine_info() -> dict:
    """What every benchmark JSON records about where it ran: CPU model, JAX device and version."""
    import jax

    return dict(
        cpu=cpu_model(),
        device=str(jax.devices()[0]),
        num_devices=len(jax.devices()),
        backend=jax.default_backend(),
        jax=jax.__version__,
        cpu_count=os.cpu_count(),
        machine=platform.machine(),
    )


def write_results(path, rows, **extra) -> dict:
    """Write a benchmark's JSON: :func:`machine_info`, ``extra`` fields and ``results=rows``;
    print where it went and return the object."""
    out = dict(machine_info(), **extra, results=rows)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(out, indent=2))
    print(f"wrote {path}")
    return out


def random_batched_policy(env):
    """Uniform random actions ``[L, A]`` for every lane from one key
    (:func:`dcdac_jax.soccer.actions.random_policy` as a batched policy of ``rollout``)."""
    from dcdac_jax.soccer.actions import random_policy

    policy = random_policy(env.num_agents)
    return lambda key, env_state, obs: (policy(key, env_state, obs), {})


def make_runner(env, steps: int, sharding):
    """jit: ``(key, env_state, obs) -> (env_state, obs, episodes ended)`` over ``steps`` cycles of
    :func:`dcdac_jax.rollout.rollout` with random attackers; each device of ``sharding``'s mesh
    runs its own lanes (``shard_map``; its key folded with the device index)."""
    import jax
    import jax.numpy as jnp

    from dcdac_jax.rollout import rollout

    params = env.default_params
    policy = random_batched_policy(env)

    def run(key, state, obs):  # the lanes of one device
        key = jax.random.fold_in(key, jax.lax.axis_index("data"))
        (state, obs), tr = rollout(env, policy, params, state, obs, key, steps)
        return state, obs, jax.lax.psum(jnp.sum(tr.terminated | tr.truncated), "data")

    from jax.sharding import PartitionSpec

    lane, rep = PartitionSpec("data"), PartitionSpec()
    per_device = jax.shard_map(run, mesh=sharding.mesh, in_specs=(rep, lane, lane), out_specs=(lane, lane, rep))
    return jax.jit(per_device)


STEPS = ("step_lanes", "vmap(step)")


def add_step_argument(ap) -> None:
    """``--step``: which batched env step(s) a benchmark times (default both, in the same run)."""
    ap.add_argument(
        "--step",
        nargs="+",
        choices=STEPS,
        default=list(STEPS),
        help="batched env step(s) to time: Env.step_lanes and the plain vmap(Env.step) it replaced",
    )


def reference_env(env):
    """``env`` whose batched step is the plain ``vmap(Env.step)`` (every lane computes the kick
    search and a reset every cycle): the step before ``Env.step_lanes``, measured alongside it."""
    import jax

    from dcdac_jax.soccer.env import Env

    class VmapStepEnv(Env):
        def step_lanes(self, keys, states, actions, params=None):
            return jax.vmap(self.step, in_axes=(0, 0, 0, None))(keys, states, actions, params)

    return VmapStepEnv(env.scenario, env.default_params)


def lane_mesh(lanes: int):
    """``(mesh over the local devices with a "data" axis, device count)``: all devices when they
    divide ``lanes``, else one."""
    import jax
    from jax.sharding import Mesh

    devices = jax.devices()
    n_dev = len(devices) if lanes % len(devices) == 0 else 1
    return Mesh(devices[:n_dev], ("data",)), n_dev


def time_scan(run, key, carry: tuple, repeats: int, **row) -> dict:
    """Compile ``run(key, *carry) -> (*carry, episodes ended)`` (jitted), call it once to warm
    up, then ``repeats`` times (carry threaded, key folded each time) -> ``row`` plus
    ``compile_s``, the best ``run_s``, ``env_steps_per_s`` (``lanes * steps`` over it) and
    ``episodes_ended`` of the last call."""
    import jax

    t0 = time.perf_counter()
    compiled = run.lower(key, *carry).compile()
    compile_s = time.perf_counter() - t0
    *state, ends = compiled(key, *carry)  # warm-up
    jax.block_until_ready(state)
    best = float("inf")
    for i in range(repeats):
        key = jax.random.fold_in(key, i)
        t0 = time.perf_counter()
        *state, ends = compiled(key, *state)
        jax.block_until_ready(state)
        best = min(best, time.perf_counter() - t0)
    return dict(
        row,
        compile_s=round(compile_s, 3),
        run_s=round(best, 4),
        env_steps_per_s=round(row["lanes"] * row["steps"] / best),
        episodes_ended=int(ends),
    )


def bench(name: str, lanes: int, steps: int, repeats: int = 3, step: str = "step_lanes",
          perception: str = "exact") -> dict:  # fmt: skip
    import jax
    from jax.sharding import NamedSharding, PartitionSpec

    from dcdac_jax.rollout import reset_lanes
    from dcdac_jax.soccer import make_env

    if step not in STEPS:
        raise ValueError(f"step must be one of {STEPS}, got {step!r}")
    env = make_env(name, perception=perception)
    if step == "vmap(step)":
        env = reference_env(env)
    mesh, n_dev = lane_mesh(lanes)
    sharding = NamedSharding(mesh, PartitionSpec("data"))
    obs, state = reset_lanes(env, jax.random.key(0), lanes)
    state, obs = jax.device_put((state, obs), sharding)
    run = make_runner(env, steps, sharding)
    return time_scan(run, jax.random.key(1), (state, obs), repeats, scenario=name, step=step, lanes=lanes,
                     steps=steps, devices=n_dev, perception=perception)  # fmt: skip


ANCHOR = "MPE_simple_spread_v3"
"""The yardstick every simulator figure is printed beside: JaxMARL's MPE simple_spread (3
agents, 3 landmarks, 25-cycle episodes), random actions, the same lanes, scan and devices."""


def bench_anchor(lanes: int, steps: int, repeats: int = 3) -> dict:
    """Env-steps/s of JaxMARL's :data:`ANCHOR` under the same harness as :func:`bench`: random
    actions, ``steps`` cycles of a ``lax.scan`` of the vmapped ``env.step`` (JaxMARL's own
    auto-reset), each device of the mesh stepping its own lanes. Needs the ``jaxmarl`` extra."""
    import jax
    import jax.numpy as jnp
    import jaxmarl
    from jax.sharding import NamedSharding, PartitionSpec

    env = jaxmarl.make(ANCHOR)
    agents = env.agents
    n_actions = [int(env.action_space(a).n) for a in agents]  # pyright: ignore[reportAttributeAccessIssue] (Discrete)
    mesh, n_dev = lane_mesh(lanes)
    lane, rep = PartitionSpec("data"), PartitionSpec()
    per_device = lanes // n_dev

    def run(key, state):
        key = jax.random.fold_in(key, jax.lax.axis_index("data"))

        def body(state, k):
            k_act, k_step = jax.random.split(k)
            ka = jax.random.split(k_act, len(agents))
            actions = {a: jax.random.randint(ka[i], (per_device,), 0, n_actions[i]) for i, a in enumerate(agents)}
            _, state, _, dones, _ = jax.vmap(env.step)(jax.random.split(k_step, per_device), state, actions)
            return state, jnp.sum(dones["__all__"])

        state, ends = jax.lax.scan(body, state, jax.random.split(key, steps))
        return state, jax.lax.psum(jnp.sum(ends), "data")

    _, state = jax.vmap(env.reset)(jax.random.split(jax.random.key(0), lanes))
    state = jax.device_put(state, NamedSharding(mesh, lane))
    fn = jax.jit(jax.shard_map(run, mesh=mesh, in_specs=(rep, lane), out_specs=(lane, rep)))
    return time_scan(fn, jax.random.key(1), (state,), repeats, scenario=ANCHOR, step="jaxmarl", lanes=lanes,
                     steps=steps, devices=n_dev)  # fmt: skip


def bench_env_main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", nargs="+", default=["2v2", "4v5"])
    ap.add_argument("--lanes", nargs="+", type=int, default=[1, 64, 1024, 4096])
    ap.add_argument("--steps", type=int, default=100, help="scan length per timed call")
    ap.add_argument(
        "--host-devices",
        type=int,
        default=None,
        help="CPU only: split the CPU into this many devices (default: one per core)",
    )
    add_step_argument(ap)
    ap.add_argument("--perception", nargs="+", choices=("exact", "hfo"), default=["exact"],
                    help="the attackers' perception(s) to time (EnvParams.perception), in the same run")  # fmt: skip
    ap.add_argument(
        "--no-anchor",
        action="store_true",
        help=f"skip JaxMARL's {ANCHOR}, timed at every lane count in the same run (needs the jaxmarl extra)",
    )
    ap.add_argument("--out", default="experiments/results/benchmarks/bench_env.json")
    args = ap.parse_args(argv)
    with_host_devices(os.environ, args.host_devices or os.cpu_count() or 1)
    if not args.no_anchor:
        try:
            import jaxmarl  # noqa: F401
        except ImportError:
            raise SystemExit(
                f"bench_env: the {ANCHOR} yardstick needs JaxMARL: pip install -e '.[jaxmarl]' (or pass --no-anchor)"
            ) from None

    def show(row, ratio=""):
        print(
            f"{row['scenario']:4s} {row['step']:10s} {row.get('perception', ''):5s} lanes={row['lanes']:5d} "
            f"devices={row['devices']}  "
            f"compile {row['compile_s']:6.2f} s  "
            f"run {row['run_s']:7.3f} s  {row['env_steps_per_s']:>10,d} env-steps/s{ratio}",
            flush=True,
        )

    rows, anchors = [], {}
    for lanes in args.lanes:
        steps = args.steps if lanes > 1 else max(args.steps, 1000)
        if not args.no_anchor:
            anchors[lanes] = bench_anchor(lanes, steps)
            rows.append(anchors[lanes])
            show(anchors[lanes])
        for name in args.scenarios:
            for step, perception in ((st, pe) for st in args.step for pe in args.perception):
                row = bench(name, lanes, steps, step=step, perception=perception)
                if lanes in anchors:
                    row["vs_anchor"] = round(row["env_steps_per_s"] / anchors[lanes]["env_steps_per_s"], 3)
                rows.append(row)
                show(row, f"  ({row['vs_anchor']:.2f}x {ANCHOR})" if "vs_anchor" in row else "")
    return write_results(args.out, rows, anchor=None if args.no_anchor else ANCHOR)


if __name__ == "__main__":
    bench_env_main()
