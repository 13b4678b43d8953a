"""Short reference runs of every learner through the ``dcdac`` console script, digested to JSON.

A restructuring must leave every trained number as it was; a speed change may move rounding
and says by how much. This script trains a fixed set of short runs (every algorithm on 2v2, the
defaults, DCDAC on 4v5, a resumed run, a vmapped sweep, two host devices), evaluates each, and
writes one JSON file: every ``metrics.csv`` column but the timings, per chunk, and the
evaluation. ``--compare OLD.json`` reports every difference against an earlier digest (exit 1
when there is any).

    python experiments/reference_runs.py --out /tmp/ref-before.json
    python experiments/reference_runs.py --out /tmp/ref-after.json --compare /tmp/ref-before.json
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

TIMING_COLUMNS = {"sps", "wall_s", "train_wall_s"}
TINY = ["--lanes", "32", "--set", "rollout_len=8", "--set", "updates_per_chunk=2", "--set", "demo_batch=32",
        "--set", "hidden=[32,32]", "--set", "env_overrides.max_trial_time=60"]  # fmt: skip
STEPS = str(32 * 8 * 2 * 3)  # three chunks

RUNS = {
    **{
        f"2v2-{a}": ["--scenario", "2v2", "--algo", a, "--env-steps", STEPS, *TINY]
        for a in ("dcdac", "impala", "bc", "ippo", "dcdac-ppo")
    },  # fmt: skip
    "2v2-dcdac-lag4-sample": [
        "--scenario",
        "2v2",
        "--algo",
        "dcdac",
        "--env-steps",
        STEPS,
        *TINY,
        "--set",
        "policy_lag=4",
        "--demo-mode",
        "sample",
        "--beta0",
        "0.5",
    ],  # fmt: skip
    "2v2-dcdac-ppo-off": [
        "--scenario",
        "2v2",
        "--algo",
        "dcdac-ppo",
        "--env-steps",
        STEPS,
        *TINY,
        "--beta",
        "fixed",
        "--beta0",
        "0",
        "--set",
        "c_e_off=0.01",
        "--set",
        "lr_off=1e-3",
    ],  # fmt: skip
    "4v5-dcdac": ["--scenario", "4v5", "--algo", "dcdac", "--env-steps", STEPS, *TINY],
    "2v2-defaults": ["--scenario", "2v2", "--env-steps", str(256 * 16 * 10 * 2)],
    "2v2-dcdac-2dev": ["--scenario", "2v2", "--algo", "dcdac", "--env-steps", STEPS, *TINY, "--host-devices", "2"],
}


def digest_run(run_dir: Path) -> dict:
    """``{"metrics": [row without timings], "eval": eval.json without paths}`` of a run directory."""
    with (run_dir / "metrics.csv").open() as f:
        rows = [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in csv.DictReader(f)]
    out: dict = {"metrics": rows}
    if (run_dir / "eval.json").exists():
        ev = json.loads((run_dir / "eval.json").read_text())
        out["eval"] = {k: v for k, v in ev.items() if k not in ("policy", "name", *TIMING_COLUMNS)}
    return out


def dcdac(args: list[str], env: dict) -> None:
    """``dcdac ARGS`` in a child process; a new demo, train or sweep in the calibrated simulator
    unless ARGS name another (the digest's runs are all of it, comparable from digest to digest)."""
    if args[0] in ("demo", "train", "sweep") and "--resume" not in args and "--sim" not in args:
        args = [*args, "--sim", "calibrated"]
    cmd = [sys.executable, "-m", "dcdac_jax.cli", *args]
    print("$ dcdac " + " ".join(args), file=sys.stderr, flush=True)
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, help="digest JSON to write")
    ap.add_argument("--compare", default=None, help="an earlier digest: report every difference")
    ap.add_argument("--only", nargs="*", default=None, help="a subset of the runs (names as in the digest)")
    args = ap.parse_args(argv)
    env = dict(os.environ, DCDAC_COMPILATION_CACHE=os.environ.get("DCDAC_COMPILATION_CACHE", "1"))
    digest: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        demos = {s: work / f"demos-{s}.npz" for s in ("2v2", "4v5")}
        for s, path in demos.items():
            dcdac(["demo", "--scenario", s, "--episodes", "64", "--lanes", "64", "--out", str(path)], env)
        for name, run_args in RUNS.items():
            if args.only is not None and name not in args.only:
                continue
            out = work / name
            demo_args = ["--demos", str(demos[run_args[1]])]
            dcdac(["train", *run_args, *demo_args, "--out", str(out), "--eval-episodes", "64", "--quiet"], env)
            digest[name] = digest_run(out)
        if args.only is None or "2v2-dcdac-resumed" in args.only:  # 2 chunks, then resumed to 3
            out = work / "resumed"
            base = [a if a != STEPS else str(32 * 8 * 2 * 2) for a in RUNS["2v2-dcdac"]]
            dcdac(["train", *base, "--demos", str(demos["2v2"]), "--out", str(out), "--eval-episodes", "0", "--quiet"],
                  env)  # fmt: skip
            dcdac(["train", "--resume", str(out), "--env-steps", STEPS, "--eval-episodes", "64", "--quiet"], env)
            digest["2v2-dcdac-resumed"] = digest_run(out)
        if args.only is None or any(n.startswith("sweep") for n in args.only):
            out = work / "sweep"
            dcdac(["sweep", "--scenario", "2v2", "--algo", "dcdac", "--env-steps", STEPS, "--vmap", "--seeds", "2",
                   "--grid", "beta.beta0=0.05,0.2", *TINY[2:], "--set", "num_lanes=32", "--eval-episodes", "64",
                   "--out", str(out), "--quiet"], env)  # fmt: skip
            for run in sorted((out / "runs").iterdir()):
                digest[f"sweep-{run.name}"] = digest_run(run)
    Path(args.out).write_text(json.dumps(digest, indent=1))
    print(f"wrote {args.out}: {len(digest)} runs", file=sys.stderr)
    if args.compare:
        return compare(json.loads(Path(args.compare).read_text()), digest)
    return 0


def _same(a, b) -> bool:
    if a == b:
        return True
    try:
        return math.isnan(float(a)) and math.isnan(float(b))
    except (TypeError, ValueError):
        return False


def compare(old: dict, new: dict) -> int:
    """Print every differing value of two digests; 0 when they are identical (timings apart)."""
    diffs = 0
    for name in sorted(set(old) | set(new)):
        if name not in old or name not in new:
            print(f"{name}: only in {'new' if name in new else 'old'}")
            diffs += 1
            continue
        a, b = old[name], new[name]
        if len(a["metrics"]) != len(b["metrics"]):
            print(f"{name}: {len(a['metrics'])} chunks before, {len(b['metrics'])} after")
            diffs += 1
        for i, (ra, rb) in enumerate(zip(a["metrics"], b["metrics"], strict=False)):
            for k in sorted(set(ra) | set(rb)):
                if not _same(ra.get(k), rb.get(k)):
                    print(f"{name} chunk {i}: {k} {ra.get(k)} -> {rb.get(k)}")
                    diffs += 1
        for k in sorted(set(a.get("eval", {})) | set(b.get("eval", {}))):
            if not _same(a.get("eval", {}).get(k), b.get("eval", {}).get(k)):
                print(f"{name} eval: {k} {a.get('eval', {}).get(k)} -> {b.get('eval', {}).get(k)}")
                diffs += 1
    cells = sum(len(r) for v in new.values() for r in v["metrics"])
    print(f"{len(new)} runs, {cells} metric values: {diffs} difference(s)")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
