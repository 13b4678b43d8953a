"""Where one training update goes, and what this CPU could do at best (issue: training speed).

Times, for the default configuration of a scenario with the learner of ``--algo`` (``dcdac``,
the single-pass V-trace learner, unless told; ``dcdac-appo`` is the training default) on one
host device, compile apart:

* ``update``: one whole ``learner.update`` (rollout + demonstration batch + learner step + lag);
* ``rollout (acting)``: its rollout alone, the workers acting with their lag snapshots;
* ``rollout (random)``: the same rollout with uniform random actions (the simulator alone);
* ``learner step``: the learner step alone on a recorded trajectory (forward, backward,
  V-trace or PPO's epochs, optimiser) with its demonstration batches;

one gradient of the shared network on a minibatch's rows, and the whole learner step, each as one
flat product (how the learners run it) and vmapped over the agents (the former layout, whose
gradient rounds differently), the learner steps timed in alternation; and, as
yardsticks measured in the same process, a 2048 x 2048 f32 matmul (the peak), a matmul
of the learner's own first-layer shape, and an elementwise kernel's throughput. From
these it prints the bound the network alone puts on env-steps/s at the measured throughput of
its own shapes. JSON to ``--out``.

    python experiments/profile_train.py                       # 2v2 and 4v5
    python experiments/profile_train.py --scenarios 4v5 --repeats 20
    python experiments/profile_train.py --algo dcdac-ppo --out experiments/results/benchmarks/profile_train_ppo.json
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from dcdac_jax.bench import with_host_devices, write_results  # noqa: E402


def best_time(fn, *args, repeats: int) -> float:
    """Best wall time (s) of ``repeats`` calls of a compiled ``fn`` after one warm-up call."""
    import jax

    jax.block_until_ready(fn(*args))
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t)
    return best


def yardsticks(rows: int, obs_dim: int, width: int, repeats: int) -> dict:
    """GFLOP/s of a 2048^2 matmul and of a [rows, obs_dim] x [obs_dim, width] one; GB/s of a
    fused elementwise kernel (``tanh(x) * 2 + 1``) over 16M floats, in G elements/s."""
    import jax
    import jax.numpy as jnp

    k = jax.random.key(0)
    big = jax.random.normal(k, (2048, 2048), jnp.float32)
    t_big = best_time(jax.jit(lambda x: x @ x), big, repeats=repeats)
    x = jax.random.normal(k, (rows, obs_dim), jnp.float32)
    w = jax.random.normal(k, (obs_dim, width), jnp.float32)
    t_layer = best_time(jax.jit(lambda a, b: jnp.maximum(a @ b, 0.0)), x, w, repeats=repeats)
    v = jax.random.normal(k, (1 << 24,), jnp.float32)
    t_elem = best_time(jax.jit(lambda a: jnp.tanh(a) * 2.0 + 1.0), v, repeats=repeats)
    return dict(
        matmul_peak_gflops=2 * 2048**3 / t_big / 1e9,
        layer_matmul_gflops=2 * rows * obs_dim * width / t_layer / 1e9,
        layer_shape=[rows, obs_dim, width],
        elementwise_gelem_per_s=v.size / t_elem / 1e9,
    )


def vmapped_apply(net, params, obs):
    """The former layout of ``apply_agents`` for a shared copy: the network vmapped over the agent
    axis (the same forward as one flat product, a gradient summed in another order)."""
    import jax

    shared = jax.tree.map(lambda x: x[0], params)
    flat = obs.reshape((-1,) + obs.shape[-2:])
    logits, values = jax.vmap(net.apply, in_axes=(None, 1), out_axes=1)(shared, flat)
    return logits.reshape(obs.shape[:-1] + logits.shape[-1:]), values.reshape(obs.shape[:-1])


def learner_step_layouts(flat, make_learn, args, rounds: int) -> dict:
    """ms of the whole learner step with ``apply_agents`` as the learners run it (one flat product
    per layer: ``flat``, the step already compiled) and with the former vmapped layout, timed in
    alternation (``rounds`` calls each, best and median), so that the machine's drift falls on
    both alike. ``make_learn()`` builds the step's function again; the former layout is swapped
    into the learner modules only while that one is traced."""
    import statistics
    from unittest import mock

    import jax

    from dcdac_jax.learn import dcdac, ppo, truncation

    with (
        mock.patch.object(ppo, "apply_agents", vmapped_apply),
        mock.patch.object(dcdac, "apply_agents", vmapped_apply),
        mock.patch.object(truncation, "apply_agents", vmapped_apply),
    ):
        vmapped = jax.jit(make_learn())
        jax.block_until_ready(vmapped(*args))  # traced and compiled under the swap
    times = {"flat_product": [], "vmap_over_agents": []}
    for _ in range(rounds):
        for name, fn in (("flat_product", flat), ("vmap_over_agents", vmapped)):
            t0 = time.perf_counter()
            jax.block_until_ready(fn(*args))
            times[name].append(time.perf_counter() - t0)
    out = {}
    for name, ts in times.items():
        out[f"{name}_best_ms"] = round(1e3 * min(ts), 2)
        out[f"{name}_median_ms"] = round(1e3 * statistics.median(ts), 2)
    return out


def shared_layouts(net, params, obs, actions, repeats: int) -> dict:
    """ms of one gradient of a PPO-style minibatch loss (log-prob, entropy, value) of the shared
    network on ``obs [..., A, D]``: through ``apply_agents`` (one flat ``[rows, D]`` product per
    layer, as the learners run it) and with the network vmapped over the agent axis (the former
    layout: the same forward, a gradient summed in another order)."""
    import jax
    import jax.numpy as jnp

    from dcdac_jax.learn.networks import apply_agents, log_prob_entropy

    def grad_of(forward):
        def loss(p):
            logits, values = forward(p, obs)
            logp, ent = log_prob_entropy(logits, actions)
            return jnp.mean(logp) + jnp.mean(jnp.square(values)) + jnp.mean(ent)

        return jax.jit(jax.grad(loss))

    return dict(
        rows=int(obs[..., 0].size),
        vmap_over_agents_ms=round(
            1e3 * best_time(grad_of(lambda p, o: vmapped_apply(net, p, o)), params, repeats=repeats), 3
        ),
        flat_product_ms=round(
            1e3 * best_time(grad_of(lambda p, o: apply_agents(net, p, o)), params, repeats=repeats), 3
        ),
    )


def profile(scenario: str, repeats: int, algo: str = "dcdac") -> dict:
    import jax
    from bench_train import network_flops_per_env_step, small_demo_buffer

    from dcdac_jax.bench import random_batched_policy
    from dcdac_jax.learn import TrainConfig, make_train
    from dcdac_jax.learn.config import PPO_ALGOS
    from dcdac_jax.learn.demo_buffer import sample_demo
    from dcdac_jax.learn.state import LearnBatch
    from dcdac_jax.learn.trainer import LEARNERS
    from dcdac_jax.rollout import rollout

    cfg = TrainConfig.for_scenario(scenario, algo=algo)
    env = cfg.make_env()
    learner = make_train(cfg, small_demo_buffer(env, cfg.gamma))
    state = learner.init(jax.random.key(0))
    inputs, p = learner.inputs, learner.inputs.env_params
    T = cfg.rollout_len

    update = jax.jit(learner.update)
    state, _ = update(state, inputs)  # leave the initial parameters behind

    def acting(s):
        return rollout(env, learner.behaviour_policy(s), p, s.env_state, s.obs, s.key, T)

    def random(s):
        return rollout(env, random_batched_policy(env), p, s.env_state, s.obs, s.key, T)

    (_, last_obs), traj = jax.jit(acting)(state)
    demo_key = jax.random.key(1)

    def make_learn():
        step = LEARNERS[cfg.algo](cfg, learner.net, learner.optimizer)

        def learn(s, traj, last_obs):
            demo = None
            if cfg.uses_demo:
                demo = sample_demo(demo_key, inputs.demo, cfg.demo_batch * cfg.demo_draws)
                if cfg.algo in PPO_ALGOS:
                    demo = jax.tree.map(lambda x: x.reshape((cfg.demo_draws, cfg.demo_batch) + x.shape[1:]), demo)
            return step(s.params, s.opt_state, LearnBatch(traj, last_obs, demo, 0.1), demo_key)[:2]

        return learn

    learn = jax.jit(make_learn())

    t = dict(
        update=best_time(update, state, inputs, repeats=repeats),
        rollout_acting=best_time(jax.jit(acting), state, repeats=repeats),
        rollout_random=best_time(jax.jit(random), state, repeats=repeats),
        learner_step=best_time(learn, state, traj, last_obs, repeats=repeats),
    )
    steps = cfg.steps_per_update
    flops = network_flops_per_env_step(cfg, env.obs_dim, env.num_agents)
    mb = cfg.num_lanes // cfg.ppo_minibatches  # a PPO minibatch's lanes (the V-trace learner: 1/4 of its batch)
    layouts = shared_layouts(learner.net, state.params, traj.obs[:, :mb], traj.action[:, :mb], 2 * repeats)
    step_layouts = {}
    if cfg.share_params:
        step_layouts = learner_step_layouts(learn, make_learn, (state, traj, last_obs), 2 * repeats)
    ys = yardsticks((T + 1) * cfg.num_lanes * env.num_agents, env.obs_dim, cfg.hidden[0], repeats)
    return dict(
        scenario=scenario,
        algo=algo,
        lanes=cfg.num_lanes,
        rollout_len=T,
        env_steps_per_update=steps,
        share_params=cfg.share_params,
        hidden=list(cfg.hidden),
        ms={k: round(1e3 * v, 3) for k, v in t.items()},
        env_steps_per_s={k: round(steps / v) for k, v in t.items()},
        shares_of_update={
            "simulator": round(t["rollout_random"] / t["update"], 3),
            "acting network": round((t["rollout_acting"] - t["rollout_random"]) / t["update"], 3),
            "learner step": round(t["learner_step"] / t["update"], 3),
        },
        net_flops_per_env_step=round(flops),
        **{k: (round(v, 1) if isinstance(v, float) else v) for k, v in ys.items()},
        network_bound_env_steps_per_s_at_layer_matmul=round(ys["layer_matmul_gflops"] * 1e9 / flops),
        network_bound_env_steps_per_s_at_peak=round(ys["matmul_peak_gflops"] * 1e9 / flops),
        shared_network_gradient=layouts,
        learner_step_layouts=step_layouts,
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", nargs="+", default=["2v2", "4v5"])
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--algo", default="dcdac", help="dcdac: single-pass V-trace; dcdac-appo: the defaults; dcdac-ppo")
    ap.add_argument("--out", default="experiments/results/benchmarks/profile_train.json")
    args = ap.parse_args(argv)
    with_host_devices(os.environ, 1)
    rows = []
    for sc in args.scenarios:
        r = profile(sc, args.repeats, args.algo)
        rows.append(r)
        ms, sh = r["ms"], r["shares_of_update"]
        print(
            f"{sc} {args.algo}: update {ms['update']:.1f} ms ({r['env_steps_per_s']['update']:,} env-steps/s); "
            f"rollout acting {ms['rollout_acting']:.1f} ms, random {ms['rollout_random']:.1f} ms; "
            f"learner step {ms['learner_step']:.1f} ms; shares {sh}; matmul peak "
            f"{r['matmul_peak_gflops']:.0f} GFLOP/s, layer shape {r['layer_shape']} {r['layer_matmul_gflops']:.0f} "
            f"GFLOP/s, elementwise {r['elementwise_gelem_per_s']:.2f} Gelem/s; network alone bounds the loop at "
            f"{r['network_bound_env_steps_per_s_at_layer_matmul']:,} env-steps/s (its own shapes) / "
            f"{r['network_bound_env_steps_per_s_at_peak']:,} (at the peak); one shared-network gradient of "
            f"{r['shared_network_gradient']['rows']} rows: {r['shared_network_gradient']['vmap_over_agents_ms']} ms "
            f"vmapped over the agents, {r['shared_network_gradient']['flat_product_ms']} ms as one flat product; "
            f"the whole learner step, alternating: {r['learner_step_layouts']}",
            flush=True,
        )
    write_results(args.out, rows)


if __name__ == "__main__":
    main()
