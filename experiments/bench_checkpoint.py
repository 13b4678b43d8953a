"""What checkpointing costs the training loop: wall time per chunk of the default DCDAC loop
with no checkpoint, a checkpoint after every chunk written before the next chunk starts (the
former loop), and one written in the background while the next chunk runs (``dcdac train``
today), in rounds that alternate the three so drift on this machine hits each alike.

One host device; compile apart (one warm-up chunk). Prints ms per chunk and env-steps/s per
mode (median over rounds) and the blocking part of a save. JSON to ``--out``.

    python experiments/bench_checkpoint.py                       # 2v2, 5 rounds of 5 chunks
    python experiments/bench_checkpoint.py --scenario 4v5 --rounds 3
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from dcdac_jax.bench import write_results  # noqa: E402

MODES = ("none", "every chunk, blocking", "every chunk, background")


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="2v2")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--chunks", type=int, default=5, help="chunks per mode and round")
    ap.add_argument("--out", default="experiments/results/benchmarks/bench_checkpoint.json")
    args = ap.parse_args(argv)

    import jax
    from bench_train import small_demo_buffer

    from dcdac_jax.checkpoint import Checkpoints
    from dcdac_jax.learn import TrainConfig, make_train
    from dcdac_jax.learn.sharding import jit_update_chunk
    from dcdac_jax.train import steps_per_chunk

    cfg = TrainConfig.for_scenario(args.scenario)
    learner = make_train(cfg, small_demo_buffer(cfg.make_env(), cfg.gamma))
    update_chunk = jit_update_chunk(learner)
    state = learner.init(jax.random.key(0))
    t = time.perf_counter()
    state, _ = jax.block_until_ready(update_chunk(state, learner.inputs))
    compile_s = time.perf_counter() - t
    per_chunk = steps_per_chunk(cfg)
    tmp_dir = tempfile.TemporaryDirectory(prefix="bench_checkpoint_")  # removed on exit
    tmp = Path(tmp_dir.name)
    ckpts = {
        MODES[1]: Checkpoints(tmp / "blocking" / "checkpoints"),
        MODES[2]: Checkpoints(tmp / "background" / "checkpoints", background=True),
    }
    chunk_s: dict[str, list[float]] = {m: [] for m in MODES}
    save_s: dict[str, list[float]] = {m: [] for m in MODES[1:]}
    step = 0
    for r in range(args.rounds):
        for mode in MODES:
            ck = ckpts.get(mode)
            t0 = time.perf_counter()
            for _ in range(args.chunks):
                state, metrics = update_chunk(state, learner.inputs)
                jax.device_get(metrics)  # the loop reads the metrics every chunk
                step += 1
                if ck is not None:
                    ts = time.perf_counter()
                    ck.save(step, state)
                    save_s[mode].append(time.perf_counter() - ts)
            if ck is not None:
                ck.wait()
            chunk_s[mode].append((time.perf_counter() - t0) / args.chunks)
        print(f"round {r + 1}/{args.rounds}: " + "  ".join(f"{m} {chunk_s[m][-1] * 1e3:.0f} ms" for m in MODES))
    tmp_dir.cleanup()
    rows = []
    base = statistics.median(chunk_s[MODES[0]])
    for mode in MODES:
        med = statistics.median(chunk_s[mode])
        row = dict(
            scenario=args.scenario,
            mode=mode,
            ms_per_chunk=round(med * 1e3, 1),
            env_steps_per_s=round(per_chunk / med),
            overhead_vs_none=round(med / base - 1, 3),
            ms_per_chunk_rounds=[round(x * 1e3, 1) for x in chunk_s[mode]],
        )
        if mode in save_s:
            row["save_call_ms_median"] = round(statistics.median(save_s[mode]) * 1e3, 1)
        rows.append(row)
        print(f"{mode:>26s}: {row['ms_per_chunk']:7.1f} ms/chunk  {row['env_steps_per_s']:>8,d} env-steps/s  "
              f"(+{100 * row['overhead_vs_none']:.0f}% over none)"
              + (f"  save call {row['save_call_ms_median']:.0f} ms" if mode in save_s else ""))  # fmt: skip
    return write_results(args.out, rows, compile_s=round(compile_s, 1), env_steps_per_chunk=per_chunk,
                         rounds=args.rounds, chunks=args.chunks)  # fmt: skip


if __name__ == "__main__":
    main()
