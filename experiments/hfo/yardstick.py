"""HFO's own agent2d offense against its agent2d defense, in the real server: the yardstick that
trained teams playing in HFO are compared with (docs/hfo.md).

    python experiments/hfo/yardstick.py --hfo ~/.cache/dcdac-jax/hfo/src \
        --python ~/.cache/dcdac-jax/hfo/venv/bin/python --trials 1000 \
        --out experiments/results/hfo/agent2d_yardstick.json

Runs ``bin/HFO --headless --offense-npcs A --defense-npcs D`` per scenario with the trial clock
of this project's simulator (``max_trial_time`` 500 cycles, ``max_untouched_time`` 100: HFO's
``--frames-per-trial`` and ``--untouched-time``) and reads HFO's end-of-run statistics. Writes
the JSON and a Markdown table beside it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import subprocess
import time
from pathlib import Path

from dcdac_jax.bench import cpu_model
from dcdac_jax.evaluate import wilson_interval

STATS = {
    "trials": r"Trials\s*:\s*(\d+)",
    "GOAL": r"Goals\s*:\s*(\d+)",
    "CAPTURED_BY_DEFENSE": r"Defense Captured\s*:\s*(\d+)",
    "OUT_OF_BOUNDS": r"Balls Out of Bounds\s*:\s*(\d+)",
    "OUT_OF_TIME": r"Out of Time\s*:\s*(\d+)",
    "total_frames": r"TotalFrames = (\d+)",
}


def parse_stats(text: str) -> dict:
    """HFO's ``printStats`` lines -> counts; ``ValueError`` naming what is missing."""
    out = {}
    for name, pattern in STATS.items():
        m = re.findall(pattern, text)
        if not m:
            raise ValueError(f"HFO printed no {name!r} line ({pattern}); last output:\n{text[-2000:]}")
        out[name] = int(m[-1])
    return out


OUTCOMES = ("GOAL", "CAPTURED_BY_DEFENSE", "OUT_OF_BOUNDS", "OUT_OF_TIME")


def server_command(hfo: Path, python: str, offense: str, defense: int, trials: int, seed: int, port: int,
                   fullstate: bool, log_dir: Path | None = None) -> tuple[list[str], dict]:  # fmt: skip
    """``(argv, environment)`` of ``bin/HFO`` headless with this simulator's trial clock (500 cycles,
    100 untouched) and agent2d's defense; ``offense``: ``--offense-npcs=N`` or ``--offense-agents=N``;
    ``log_dir``: keep the server's game and command logs (``.rcg`` / ``.rcl``) there, else none."""
    logging = [f"--log-dir={Path(log_dir).resolve()}/"] if log_dir else ["--no-logging"]
    cmd = [python, str(hfo / "bin" / "HFO"), "--headless", *logging, offense,
           f"--defense-npcs={defense}", f"--trials={trials}", "--frames-per-trial=500", "--untouched-time=100",
           f"--seed={seed}", f"--port={port}"] + (["--fullstate"] if fullstate else [])  # fmt: skip
    return cmd, {**os.environ, "PATH": f"{Path(python).parent}:{os.environ.get('PATH', '')}"}


def outcome_cells(r: dict) -> str:
    """A run's Markdown cells: episodes, goal rate (95% CI), captured, out of bounds, out of time,
    mean length."""
    o = r["outcomes"]
    return (
        f"{r['episodes']} | {r['goal_rate']:.3f} ({r['ci95'][0]:.3f}-{r['ci95'][1]:.3f}) | "
        f"{o['CAPTURED_BY_DEFENSE']} | {o['OUT_OF_BOUNDS']} | {o['OUT_OF_TIME']} | {r['mean_length']:.1f} |"
    )


def run_scenario(hfo: Path, python: str, offense: int, defense: int, trials: int, seed: int, port: int,
                 fullstate: bool, log_dir: Path | None = None) -> dict:  # fmt: skip
    cmd, env = server_command(hfo, python, f"--offense-npcs={offense}", defense, trials, seed, port, fullstate,
                              log_dir and Path(log_dir) / f"{offense}v{defense}")  # fmt: skip
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=hfo, capture_output=True, text=True, env=env, timeout=6 * 3600)
    wall = time.perf_counter() - t0
    stats = parse_stats(proc.stdout + proc.stderr)
    n = stats["trials"]
    lo, hi = wilson_interval(stats["GOAL"], n)
    return {
        "scenario": f"{offense}v{defense}",
        "offense": "agent2d (HFO --offense-npcs)",
        "defense": "agent2d (HFO --defense-npcs)",
        "fullstate": fullstate,
        "episodes": n,
        "goal_rate": stats["GOAL"] / n if n else math.nan,
        "ci95": [lo, hi],
        "outcomes": {k: stats[k] for k in OUTCOMES},
        "mean_length": stats["total_frames"] / n if n else math.nan,
        "seed": seed,
        "wall_s": round(wall, 1),
        "command": " ".join(cmd[1:]),
    }


def markdown(rows: list[dict]) -> str:
    lines = ["| scenario | fullstate | episodes | goal rate (95% CI) | captured | out of bounds | out of time | "
             "mean length (cycles) |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    for r in rows:
        lines.append(f"| {r['scenario']} | {'yes' if r['fullstate'] else 'no'} | {outcome_cells(r)}")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="agent2d offense against agent2d defense in the real HFO server")
    p.add_argument("--hfo", type=Path, required=True, help="the built HFO source tree (its bin/HFO)")
    p.add_argument("--python", default="python", help="the Python that has HFO's client and numpy")
    p.add_argument("--scenarios", default="2v2,2v5,4v5", help="comma-separated <offense>v<defense>")
    p.add_argument("--trials", type=int, default=1000)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--port", type=int, default=6000)
    p.add_argument("--fullstate", action="store_true")
    p.add_argument("--log-dir", type=Path, help="keep HFO's game logs, one folder per scenario (default: none)")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    if not (args.hfo / "bin" / "HFO").exists():
        p.error(f"{args.hfo}/bin/HFO not found: build HFO first (experiments/hfo/build_hfo.sh)")
    rows = []
    for sc in args.scenarios.split(","):
        a, d = (int(x) for x in sc.lower().split("v"))
        row = run_scenario(args.hfo, args.python, a, d, args.trials, args.seed, args.port, args.fullstate, args.log_dir)
        print(f"{row['scenario']}: {row['goal_rate']:.3f} over {row['episodes']} trials ({row['wall_s']} s)")
        rows.append(row)
    versions = args.hfo.parent / "versions.json"
    out = {
        "cpu": cpu_model(),
        "versions": json.loads(versions.read_text()) if versions.exists() else None,
        "runs": rows,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    args.out.with_suffix(".md").write_text(markdown(rows))
    print(f"wrote {args.out} and {args.out.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
