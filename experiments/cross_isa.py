"""Where runs part across CPUs: the default job's first chunks under XLA settings that change how
it compiles for the CPU (instruction set, threads, cores), against this machine's default and the
committed Table 2 run of the same seed.

    python experiments/cross_isa.py --work runs/cross-isa \
        --out experiments/results/reproducibility/cross_isa.json

Each setting runs ``dcdac train --scenario 2v2 --env-steps 122880 --eval-episodes 0`` (three
chunks, the compilation cache off) in a child process; a setting whose run directory already has
its three ``metrics.csv`` rows is read, not run again. Compares every metric but the timings, row
by row, and the sha256 of the collected demonstration dataset. Then three products alone, with
all cores and with one, to show which of them follows the core count.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from dcdac_jax.bench import cpu_identity

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "experiments/results/figures/fig5/runs/dcdac-appo-adaptive-s0"
SETTINGS = {  # name: (XLA_FLAGS, command prefix)
    "default": ("", []),
    "isa-avx2": ("--xla_cpu_max_isa=AVX2", []),
    "isa-avx": ("--xla_cpu_max_isa=AVX", []),
    "isa-sse42": ("--xla_cpu_max_isa=SSE4_2", []),
    "eigen-1thread": ("--xla_cpu_multi_thread_eigen=false", []),
    "one-core": ("", ["taskset", "-c", "0"]),
    "default-again": ("", []),
}
TIMINGS = {"sps", "wall_s"}
CHUNKS = 3


def metrics(run: Path) -> list[dict]:
    with open(run / "metrics.csv") as f:
        return [{k: v for k, v in r.items() if k not in TIMINGS} for r in csv.DictReader(f)]


def sha256(path: Path) -> str | None:
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.exists() else None


PRODUCTS = (
    "import dcdac_jax, jax, jax.numpy as jnp, numpy as np\n"
    "x = jax.random.normal(jax.random.key(0), (8192, 86)); w = jax.random.normal(jax.random.key(1), (86, 256))\n"
    "bits = lambda a: int(np.asarray(a).view(np.uint32).sum(dtype=np.uint64))\n"
    "print(bits(jax.jit(lambda x, w: x @ w)(x, w)), bits(jax.jit(lambda x, w: x.T @ (x @ w))(x, w)),"
    " bits(jax.jit(lambda x: jnp.sum(x, 0))(x)))\n"
)


def products(prefix: list[str]) -> dict:
    """The bits of a forward product (contraction 86 long), a weight-gradient-like product
    (contraction over a batch of 8192) and a batch sum, in a child process run with ``prefix``."""
    out = subprocess.run([*prefix, sys.executable, "-c", PRODUCTS], capture_output=True, text=True, check=True)
    fwd, grad, total = (int(v) for v in out.stdout.split())
    return {"forward_dot": fwd, "batch_contraction_dot": grad, "batch_sum": total}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--work", type=Path, required=True, help="where the runs go (kept, read again on a rerun)")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--only", nargs="*", default=None, help="a subset of the settings")
    args = p.parse_args(argv)
    ref = metrics(COMMITTED)[:CHUNKS]
    ref_demos = json.loads((COMMITTED / "config.json").read_text())["demos"]["sha256"]
    rows = []
    for name, (flags, prefix) in SETTINGS.items():
        if args.only and name not in args.only:
            continue
        run = args.work / name
        seconds = None
        if not (run / "metrics.csv").exists() or len(metrics(run)) < CHUNKS:
            subprocess.run(["rm", "-rf", str(run)], check=True)
            env = {**os.environ, "XLA_FLAGS": flags, "DCDAC_COMPILATION_CACHE": "0"}
            cmd = [*prefix, "dcdac", "train", "--scenario", "2v2", "--env-steps", str(40960 * CHUNKS),
                   "--eval-episodes", "0", "--quiet", "--sim", "calibrated", "--out", str(run)]  # fmt: skip
            t0 = time.perf_counter()
            subprocess.run(cmd, env=env, check=True)
            seconds = round(time.perf_counter() - t0, 1)
        got = metrics(run)[:CHUNKS]
        first_diff = next((i for i, (a, b) in enumerate(zip(got, ref, strict=True)) if a != b), None)
        demos = json.loads((run / "config.json").read_text())["demos"]["sha256"]
        rows.append({
            "setting": name, "xla_flags": flags, "prefix": " ".join(prefix), "wall_s": seconds,
            "rows_equal_committed": [a == b for a, b in zip(got, ref, strict=True)],
            "first_differing_chunk": None if first_diff is None else first_diff + 1,
            "chunk1_entropy": float(got[0]["entropy"]), "chunk1_goals": int(float(got[0]["goals"])),
            "chunk3_goal_rate": float(got[-1]["goal_rate"]),
            "demos_equal_committed": demos == ref_demos,
        })  # fmt: skip
        print(rows[-1], flush=True)
    doc = {"machine": cpu_identity(), "committed_run": str(COMMITTED.relative_to(ROOT)),
           "committed_chunk1": {"entropy": float(ref[0]["entropy"]), "goals": int(float(ref[0]["goals"]))},
           "date": time.strftime("%Y-%m-%d"), "runs": rows,
           "products": {"all cores": products([]), "one core": products(["taskset", "-c", "0"])}}  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
