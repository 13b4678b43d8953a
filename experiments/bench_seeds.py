"""Does vmapping seeds into one compiled program pay? Env-steps/s of S independent training runs
(different seeds) stepped by one ``jit(vmap(chunk))``, against one seed's plain chunk (what
``paper.py`` runs, seed after seed).

For each S, the S seeds' ``TrainState`` s are stacked on a leading axis and one program runs a
chunk of every seed at once (the learner, V-trace, beta controller and policy lag of each seed
stay separate: ``vmap`` over the whole state). Prints total env-steps/s over all seeds (first
chunk, incl. compile, reported apart) and writes JSON to ``--out`` with each row's speed-up over
the plain chunk. Below 1, running the seeds one after another (as ``paper.py`` does) is faster.

    python experiments/bench_seeds.py                       # 2v2 dcdac, S = 1, 2, 4
    python experiments/bench_seeds.py --scenario 4v5 --seeds 1 2
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_train import small_demo_buffer  # noqa: E402


def measure(learner, num_seeds: int, chunks: int) -> dict:
    """``num_seeds`` = 0: the plain ``jit(update_chunk)`` of one seed, what ``paper.py`` runs seed
    after seed; otherwise ``jit(vmap(update_chunk))`` over that many seeds."""
    import jax

    cfg = learner.config
    if num_seeds == 0:
        state = learner.init(jax.random.key(0))
        chunk = jax.jit(learner.update_chunk)
    else:
        states = [learner.init(jax.random.key(s)) for s in range(num_seeds)]
        state = jax.tree.map(lambda *xs: jax.numpy.stack(xs), *states)
        chunk = jax.jit(jax.vmap(learner.update_chunk, in_axes=(0, None)))
    t0 = time.perf_counter()
    state, m = chunk(state, learner.inputs)
    jax.block_until_ready((state, m))
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(chunks):
        state, m = chunk(state, learner.inputs)
    jax.block_until_ready((state, m))
    run = time.perf_counter() - t0
    steps = max(1, num_seeds) * chunks * cfg.steps_per_update * cfg.updates_per_chunk
    return dict(
        scenario=cfg.scenario,
        algo=cfg.algo,
        seeds=max(1, num_seeds),
        vmapped=num_seeds > 0,
        lanes_per_seed=cfg.num_lanes,
        first_chunk_incl_compile_s=round(first, 2),
        run_s=round(run, 3),
        env_steps=steps,
        env_steps_per_s=round(steps / run),
        device=jax.devices()[0].platform,
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="2v2")
    ap.add_argument("--algo", default="dcdac")
    ap.add_argument("--seeds", nargs="+", type=int, default=[1, 2, 4])
    ap.add_argument("--chunks", type=int, default=3)
    ap.add_argument("--out", default="experiments/results/benchmarks/bench_seeds.json")
    args = ap.parse_args(argv)
    if min(args.seeds) < 1 or args.chunks < 1:
        ap.error("--seeds and --chunks must be >= 1")
    from dcdac_jax.bench import write_results
    from dcdac_jax.learn import TrainConfig, make_train

    cfg = TrainConfig.for_scenario(args.scenario, algo=args.algo)
    learner = make_train(cfg, small_demo_buffer(cfg.make_env(), cfg.gamma) if cfg.uses_demo else None)
    rows = []
    for s in [0] + args.seeds:
        row = measure(learner, s, args.chunks)
        rows.append(row)
        what = f"seeds={s} vmapped" if s else "1 seed, plain update_chunk"
        print(
            f"{args.scenario} {args.algo} {what}: {row['env_steps_per_s']:>8,d} env-steps/s in all "
            f"({row['env_steps_per_s'] / row['seeds']:,.0f} per seed; first chunk incl. compile "
            f"{row['first_chunk_incl_compile_s']:.1f} s)",
            flush=True,
        )
    base = rows[0]["env_steps_per_s"]  # seeds one after another with the plain chunk
    for r in rows:
        r["speedup_vs_sequential"] = round(r["env_steps_per_s"] / base, 3)
    write_results(args.out, rows)


if __name__ == "__main__":
    main()
