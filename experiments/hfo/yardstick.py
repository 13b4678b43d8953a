"""HFO's own agent2d offense against its agent2d defense, in the real server: the yardstick that
trained teams playing in HFO are compared with.

    python experiments/hfo/yardstick.py --trials 1000 \
        --out experiments/results/hfo/agent2d_yardstick.json

Runs ``bin/HFO --headless --offense-npcs A --defense-npcs D`` per scenario with the trial clock
of this project's simulator (``max_trial_time`` 500 cycles, ``max_untouched_time`` 100: HFO's
``--frames-per-trial`` and ``--untouched-time``) and reads HFO's end-of-run statistics. Writes
the JSON and a Markdown table beside it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from dcdac_jax.bench import cpu_model
from dcdac_jax.hfo.build import find_build
from dcdac_jax.hfo.play import HFOSettings, run_npc_offense, yardstick_markdown
from dcdac_jax.hfo.server import build_versions


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="agent2d offense against agent2d defense in the real HFO server")
    p.add_argument("--hfo", type=Path, default=None, help="the HFO build (default: dcdac hfo build's)")
    p.add_argument("--python", default=sys.executable, help="the Python bin/HFO runs under (needs numpy)")
    p.add_argument("--scenarios", default="2v2,2v5,4v5", help="comma-separated <offense>v<defense>")
    p.add_argument("--trials", type=int, default=1000)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--port", type=int, default=6000)
    p.add_argument("--fullstate", action="store_true")
    p.add_argument("--log-dir", type=Path, help="keep HFO's game logs, one folder per scenario (default: none)")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    try:
        hfo = find_build(args.hfo)
    except FileNotFoundError as e:
        p.error(str(e))
    settings = HFOSettings(hfo=hfo, python=args.python, trials=args.trials, seed=args.seed, port=args.port,
                           log_dir=args.log_dir)  # fmt: skip
    rows = []
    for sc in args.scenarios.split(","):
        a, d = (int(x) for x in sc.lower().split("v"))
        row = run_npc_offense(settings, a, d, args.fullstate)
        print(f"{row['scenario']}: {row['goal_rate']:.3f} over {row['episodes']} trials ({row['wall_s']} s)")
        rows.append(row)
    out = {"cpu": cpu_model(), "versions": build_versions(hfo), "runs": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    args.out.with_suffix(".md").write_text(yardstick_markdown(rows))
    print(f"wrote {args.out} and {args.out.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
