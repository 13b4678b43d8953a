"""Trained teams of this simulator in the real HFO server, against HFO's agent2d defense.

    python experiments/hfo/transfer.py \
        --policy pretrained:2v2 --trials 1000 \
        --out experiments/results/hfo/transfer.json

For each policy: ``bin/HFO --headless --offense-agents A --defense-npcs D`` with the simulator's
trial clock (``--frames-per-trial 500 --untouched-time 100``), with and without ``--fullstate``,
and one agent process per attacker (:mod:`dcdac_jax.hfo.agent`) that connects through HFO's
Python client, reads HFO's low-level features, acts with the policy on them (sampled, as
``dcdac eval`` does; ``--greedy`` for the most likely action) and sends the HFO command of
:func:`dcdac_jax.adapters.hfo.hfo_command` (the runner: :func:`dcdac_jax.hfo.play.run_policy`).
Outcomes and trial lengths come from HFO's own status, as each agent sees it; HFO's end-of-run
statistics are kept beside them. The same policies' rates in this simulator (``dcdac eval``,
2,000 episodes) go in the same table. Writes the JSON (appending to an existing file's runs,
replacing a run of the same policy, scenario and fullstate) and a Markdown table beside it.

``--record N --record-out F.npz`` keeps each agent's first N cycles (HFO's features, the uniform
number, the action, the HFO command): the fixtures the mapping's tests read. Agent 0 writes
``F.npz``, agent ``i`` ``F-agent<i>.npz``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from dcdac_jax.hfo.build import find_build
from dcdac_jax.hfo.play import HFOSettings, policy_scenario, run_policy, simulated, transfer_markdown
from dcdac_jax.hfo.server import build_versions


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description="trained policies as HFO offense agents against agent2d")
    p.add_argument("--hfo", type=Path, default=None, help="the HFO build (default: dcdac hfo build's)")
    p.add_argument("--hfo-python", default=sys.executable, help="the Python bin/HFO runs under (needs numpy)")
    p.add_argument("--policy", nargs="+", default=["pretrained:2v2"],
                   help="pretrained:<scenario>, a run, a .npz, or scripted:<scenario> (the demonstrator)")  # fmt: skip
    p.add_argument("--trials", type=int, default=1000)
    p.add_argument("--fullstate", choices=("no", "yes", "both"), default="both")
    p.add_argument("--greedy", action="store_true", help="the most likely action instead of a sample")
    p.add_argument("--actions", choices=("hfo", "simulator"), default="hfo",
                   help="hfo: HFO's agent2d behaviours for the 12 actions; simulator: this simulator's own skill "
                        "commands sent as HFO's DASH / TURN / KICK")  # fmt: skip
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--port", type=int, default=6000)
    p.add_argument("--sim-episodes", type=int, default=2000, help="episodes of the simulator's evaluation (0: none)")
    p.add_argument("--sim", default=None, help="the simulator of that evaluation, as for dcdac eval --sim (default: "
                   "a pretrained team's own, else calibrated)")  # fmt: skip
    p.add_argument("--sim-set", action="append", default=[], metavar="env_overrides.FIELD=VALUE",
                   help="a simulator parameter of that evaluation, as for dcdac eval --set; repeatable")  # fmt: skip
    p.add_argument("--record", type=int, default=0, help="cycles of agent 0 to keep as a fixture")
    p.add_argument("--record-out", type=Path)
    p.add_argument("--out", type=Path)
    p.add_argument("--log-dir", type=Path, help="keep HFO's game logs (.rcg / .rcl), a folder per run (default: none)")
    p.add_argument("--verbose", action="store_true", help="agents log every command (in their logs)")
    return p


def main(argv=None) -> int:
    p = parser()
    args = p.parse_args(argv)
    try:
        hfo = find_build(args.hfo)
    except FileNotFoundError as e:
        p.error(str(e))
    if args.record and not args.record_out:
        p.error("--record needs --record-out")
    from dcdac_jax.evaluate import policy_spec_simulator
    from dcdac_jax.learn.overrides import env_overrides
    from dcdac_jax.soccer.params import simulator_overrides

    try:
        sim_overrides = env_overrides(args.sim_set, "--sim-set")
        simulator_overrides(args.sim or "calibrated")
    except (TypeError, ValueError) as e:
        p.error(str(e))
    from dcdac_jax.bench import cpu_model

    settings = HFOSettings(hfo=hfo, python=args.hfo_python, trials=args.trials, seed=args.seed, port=args.port,
                           greedy=args.greedy, actions=args.actions, verbose=args.verbose, record=args.record,
                           record_out=args.record_out, log_dir=args.log_dir)  # fmt: skip
    doc = {"cpu": None, "versions": None, "simulated": {}, "runs": []}
    if args.out and args.out.exists():
        doc = json.loads(args.out.read_text())
    doc["cpu"] = cpu_model()
    doc["versions"] = build_versions(hfo)
    modes = {"no": [False], "yes": [True], "both": [False, True]}[args.fullstate]
    for spec in args.policy:
        scenario = policy_scenario(spec)
        if args.sim_episodes:
            sim = args.sim or policy_spec_simulator(spec) or "calibrated"
            overrides = {**simulator_overrides(sim), **sim_overrides}
            label = sim + (f" with {args.sim_set}" if args.sim_set else "")
            doc["simulated"][spec] = {**simulated(spec, args.sim_episodes, args.seed, overrides), "simulator": label}
            print(f"{spec} in the simulator: {doc['simulated'][spec]['goal_rate']:.3f}", flush=True)
        for fullstate in modes:
            row = run_policy(settings, spec, scenario, fullstate)
            print(f"{spec} in HFO (fullstate {fullstate}): {row['goal_rate']:.3f} over {row['episodes']} trials "
                  f"({row['wall_s']} s)", flush=True)  # fmt: skip
            key = lambda r: (r["policy"], r["scenario"], r["fullstate"], r.get("greedy"), r.get("actions", "hfo"))
            doc["runs"] = [r for r in doc["runs"] if key(r) != key(row)] + [row]
            if args.out:
                args.out.parent.mkdir(parents=True, exist_ok=True)
                args.out.write_text(json.dumps(doc, indent=1) + "\n")
                args.out.with_suffix(".md").write_text(transfer_markdown(doc))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
