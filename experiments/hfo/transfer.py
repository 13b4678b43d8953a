"""Trained teams of this simulator in the real HFO server, against HFO's agent2d defense (docs/hfo.md).

    python experiments/hfo/transfer.py --hfo ~/.cache/dcdac-jax/hfo/src \
        --hfo-python ~/.cache/dcdac-jax/hfo/venv/bin/python --policy pretrained:2v2 --trials 1000 \
        --out experiments/results/hfo/transfer.json

For each policy: ``bin/HFO --headless --offense-agents A --defense-npcs D`` with the simulator's
trial clock (``--frames-per-trial 500 --untouched-time 100``), with and without ``--fullstate``,
and one agent process per attacker (``--agent``, this script again) that connects through HFO's
Python client, reads HFO's low-level features, acts with the policy on them (sampled, as
``dcdac eval`` does; ``--greedy`` for the most likely action) and sends the HFO command of
:func:`dcdac_jax.adapters.hfo.hfo_command`. Outcomes and trial lengths come from HFO's own status,
as each agent sees it; HFO's end-of-run statistics are kept beside them. The same policies'
rates in this simulator (``dcdac eval``, 2,000 episodes) go in the same table. Writes the JSON
(appending to an existing file's runs, replacing a run of the same policy, scenario and
fullstate) and a Markdown table beside it.

``--record N --record-out F.npz`` keeps each agent's first N cycles (HFO's features, the uniform
number, the action, the HFO command): the fixtures the mapping's tests read. Agent 0 writes
``F.npz``, agent ``i`` ``F-agent<i>.npz``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # yardstick's HFO statistics parser

CONFIG_DIR = "bin/teams/base/config/formations-dt"
SCRIPTED = "scripted:"  # --policy scripted:<scenario>: the scripted demonstrator on the decoded world


def agent_main(args) -> int:
    """One HFO offense agent: connect, play until the server goes down, write its trials (JSONL)."""
    import faulthandler

    import jax
    import numpy as np

    faulthandler.enable()

    from dcdac_jax.adapters import hfo as bridge
    from dcdac_jax.policies import load_policy
    from dcdac_jax.soccer import make_env

    sys.path.insert(0, str(args.hfo))
    from hfo import hfo as hfo_client  # HFO's Python client (hfo/hfo.py and libhfo_c.so of the build)

    from dcdac_jax.evaluate import scripted_policy

    scripted = args.policy.startswith(SCRIPTED)
    policy = None if scripted else load_policy(args.policy)
    env = make_env(args.policy[len(SCRIPTED) :] if scripted else policy.scenario)
    sc, params = env.scenario, env.default_params
    a, d = env.num_agents, env.obs_dim
    if scripted:
        demonstrator = jax.jit(scripted_policy(env, params))
    else:
        logits_fn = jax.jit(policy.logits)
    # compile before connecting: the server waits for every agent each cycle, and an agent that
    # hears nothing for 5 s takes the server for dead
    blank = np.zeros(bridge.feature_size(sc), np.float32)
    blank_world = bridge.decode(blank, sc, params)
    if scripted:
        demonstrator(jax.random.key(0), bridge.lane_state(blank_world, sc.offense_unums[0], sc, params)[0],
                     np.zeros((a, d), np.float32))  # fmt: skip
    else:
        logits_fn(np.zeros((a, d), np.float32)).block_until_ready()
    bridge.kick_targets(blank_world, sc.offense_unums[0], sc, params)
    if args.actions == "simulator":
        bridge.simulator_command(0, blank_world, sc.offense_unums[0], sc, params)
    client = hfo_client.HFOEnvironment()
    client.connectToServer(hfo_client.LOW_LEVEL_FEATURE_SET, str(args.hfo / CONFIG_DIR), args.port, "localhost",
                           "base_left", False)  # fmt: skip
    unum = client.getUnum()
    me = bridge.roster_index(unum, sc)
    rng = np.random.default_rng([args.seed, unum])
    out = open(args.agent_out, "w")
    rec: dict[str, list] = {"features": [], "action": [], "command": [], "params": []}
    status, cycles, counts = 0, 0, np.zeros(12, int)
    busy = 0.0  # seconds spent choosing actions (the rest is HFO)
    while True:
        t0 = time.perf_counter()
        features = client.getState()
        obs = np.zeros((a, d), np.float32)
        obs[me] = bridge.observation(features, sc)
        world = bridge.decode(features, sc, params)
        if scripted:  # the demonstrator decides on the decoded world, as it does on the simulator's state
            state = bridge.lane_state(world, unum, sc, params)[0]
            action = int(demonstrator(jax.random.key(int(rng.integers(2**31))), state, obs)[me])
        else:
            z = np.asarray(logits_fn(obs))[me].astype(np.float64)
            if args.greedy:
                action = int(np.argmax(z))
            else:
                p = np.exp(z - z.max())
                action = int(rng.choice(12, p=p / p.sum()))
        if args.actions == "simulator":
            cmd, cmd_params = bridge.simulator_command(action, world, unum, sc, params)
        else:
            kick = bridge.kick_targets(world, unum, sc, params) if action in (8, 11) and world.kickable else None
            cmd, cmd_params = bridge.hfo_command(action, world, kick, params)
        if len(rec["features"]) < args.record:
            rec["features"].append(np.asarray(features, np.float32).copy())
            rec["action"].append(action)
            rec["command"].append(cmd)
            rec["params"].append(list(cmd_params) + [np.nan] * (3 - len(cmd_params)))
        if args.verbose:
            print(f"cycle {cycles} action {action} -> HFO {cmd} {cmd_params}", file=sys.stderr, flush=True)
        busy += time.perf_counter() - t0
        client.act(cmd, *cmd_params)
        counts[action] += 1
        status = client.step()
        cycles += 1
        if status != 0:
            if status == 5:  # SERVER_DOWN: the run is over
                break
            out.write(json.dumps({"outcome": bridge.HFO_STATUS[status], "cycles": cycles}) + "\n")
            out.flush()
            cycles = 0
    out.close()
    if args.record and args.record_out:
        np.savez_compressed(args.record_out, unum=unum, scenario=sc.name, fullstate=args.fullstate == "yes",
                            **{k: np.asarray(v) for k, v in rec.items()})  # fmt: skip
    summary = {"unum": unum, "action_counts": counts.tolist(), "busy_s": round(busy, 2)}
    Path(args.agent_out).with_suffix(".summary.json").write_text(json.dumps(summary))
    client.act(hfo_client.QUIT)
    return 0


def _wait_for(log: Path, text: str, count: int, server, timeout: float = 120.0) -> None:
    """Until ``text`` is in ``log`` ``count`` times (HFO's trainer waits for each agent in turn)."""
    t0 = time.perf_counter()
    while log.read_text(errors="replace").count(text) < count:
        if server.poll() is not None or time.perf_counter() - t0 > timeout:
            raise RuntimeError(f"HFO did not ask for agent {count} ({log}):\n{log.read_text()[-3000:]}")
        time.sleep(0.2)


def run_policy(args, spec: str, scenario: str, fullstate: bool) -> dict:
    """One HFO run of ``spec``: the server, its agent2d defense, one agent process per attacker."""
    from yardstick import OUTCOMES, parse_stats, server_command

    from dcdac_jax.evaluate import wilson_interval
    from dcdac_jax.soccer import parse_scenario

    sc = parse_scenario(scenario)
    a, d = sc.num_offense, sc.num_defense
    log_dir = args.log_dir and args.log_dir / f"{scenario}-{'fullstate' if fullstate else 'noisy'}"
    cmd, env = server_command(args.hfo, args.hfo_python, f"--offense-agents={a}", d, args.trials, args.seed,
                              args.port, fullstate, log_dir)  # fmt: skip
    tmp = Path(tempfile.mkdtemp(prefix="hfo-transfer-"))
    t0 = time.perf_counter()
    log = open(tmp / "server.log", "w")
    server = subprocess.Popen(cmd, cwd=args.hfo, env=env, stdout=log, stderr=subprocess.STDOUT)
    agents = []
    agent_env = {**os.environ, "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false", "JAX_PLATFORMS": "cpu"}
    for i in range(a):
        acmd = [sys.executable, str(Path(__file__).resolve()), "--agent", "--hfo", str(args.hfo), "--policy", spec,
                "--port", str(args.port), "--seed", str(args.seed),
                "--agent-out", str(tmp / f"agent{i}.jsonl")]  # fmt: skip
        acmd += ["--greedy"] * args.greedy + ["--verbose"] * args.verbose + ["--actions", args.actions]
        if args.record:
            acmd += ["--record", str(args.record), "--record-out", str(record_path(args.record_out, i))]
            acmd += ["--fullstate", "yes" if fullstate else "no"]
        _wait_for(tmp / "server.log", "Waiting for player-controlled agent", i + 1, server)
        agents.append(subprocess.Popen(acmd, env=agent_env, stdout=open(tmp / f"agent{i}.log", "w"),
                                       stderr=subprocess.STDOUT))  # fmt: skip
    codes = [p.wait(timeout=6 * 3600) for p in agents]
    server.wait(timeout=600)
    wall = time.perf_counter() - t0
    if any(codes):
        logs = "\n".join((tmp / f"agent{i}.log").read_text()[-2000:] for i in range(a))
        raise RuntimeError(f"an agent failed (exit codes {codes}); logs in {tmp}:\n{logs}")
    seen = [[json.loads(x) for x in (tmp / f"agent{i}.jsonl").read_text().splitlines()] for i in range(a)]
    trials = seen[0]
    if any([t["outcome"] for t in s] != [t["outcome"] for t in trials] for s in seen):
        raise RuntimeError(f"the agents saw different trial outcomes; logs in {tmp}")
    stats = parse_stats((tmp / "server.log").read_text())
    n = len(trials)
    goals = sum(t["outcome"] == "GOAL" for t in trials)
    lo, hi = wilson_interval(goals, n)
    summaries = [json.loads((tmp / f"agent{i}.summary.json").read_text()) for i in range(a)]
    return {
        "policy": spec,
        "scenario": scenario,
        "fullstate": fullstate,
        "greedy": args.greedy,
        "actions": args.actions,
        "episodes": n,
        "goal_rate": goals / n if n else math.nan,
        "ci95": [lo, hi],
        "outcomes": {k: sum(t["outcome"] == k for t in trials) for k in OUTCOMES},
        "mean_length": sum(t["cycles"] for t in trials) / n if n else math.nan,
        "hfo_stats": stats,
        "action_counts": [s["action_counts"] for s in summaries],
        "unums": [s["unum"] for s in summaries],
        "agents_busy_s": [s["busy_s"] for s in summaries],
        "seed": args.seed,
        "wall_s": round(wall, 1),
        "command": " ".join(cmd[1:]),
    }


def simulated(spec: str, episodes: int, seed: int, overrides: dict | None = None) -> dict:
    """The policy's rate in this simulator (``dcdac eval --seed SEED``'s evaluation), with
    ``EnvParams`` ``overrides`` (``--sim-set``)."""
    import jax

    from dcdac_jax import evaluate as ev
    from dcdac_jax.policies import load_policy
    from dcdac_jax.soccer import make_env

    if spec.startswith(SCRIPTED):
        r = ev.evaluate_scripted(make_env(spec[len(SCRIPTED) :], **(overrides or {})), episodes).as_row()
    else:
        env = make_env(load_policy(spec).scenario, **(overrides or {}))
        policy, _ = ev.policy_from_spec(env, spec)
        r = ev.evaluate(env, policy, episodes, jax.random.key(seed)).as_row()
    out = {k: r[k] for k in r if k.startswith(("goal_rate", "ci95", "n_", "mean_length", "episodes"))}
    return {**out, "env_overrides": overrides or {}}


def markdown(doc: dict) -> str:
    from yardstick import outcome_cells

    lines = ["| policy | scenario | simulator goal rate (95% CI) | actions | HFO fullstate | HFO episodes "
             "| HFO goal rate (95% CI) | captured | out of bounds | out of time | mean length (cycles) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    for r in doc["runs"]:
        s = doc["simulated"].get(r["policy"], {})
        sim = f"{s['goal_rate']:.3f} ({s['ci95_low']:.3f}-{s['ci95_high']:.3f})" if s else "-"
        lines.append(f"| {r['policy']} | {r['scenario']} | {sim} | {r.get('actions', 'hfo')} | "
                     f"{'yes' if r['fullstate'] else 'no'} | {outcome_cells(r)}")  # fmt: skip
    return "\n".join(lines) + "\n"


def record_path(record_out: Path, agent: int) -> Path:
    """Where agent ``agent`` (0-based launch order) writes its recording of ``--record-out``."""
    return record_out if agent == 0 else record_out.with_name(f"{record_out.stem}-agent{agent}{record_out.suffix}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="trained policies as HFO offense agents against agent2d")
    p.add_argument("--hfo", type=Path, required=True, help="the built HFO source tree (bin/HFO, hfo/hfo.py)")
    p.add_argument("--hfo-python", default="python", help="the Python bin/HFO runs under (HFO's venv)")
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
    p.add_argument("--agent", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--agent-out", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    args.hfo = args.hfo.resolve()
    if args.agent:
        args.policy = args.policy[0]
        return agent_main(args)
    if not (args.hfo / "bin" / "HFO").exists():
        p.error(f"{args.hfo}/bin/HFO not found: build HFO first (experiments/hfo/build_hfo.sh)")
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
    from dcdac_jax.policies import load_policy

    doc = {"cpu": None, "versions": None, "simulated": {}, "runs": []}
    if args.out and args.out.exists():
        doc = json.loads(args.out.read_text())
    versions = args.hfo.parent / "versions.json"
    doc["cpu"] = cpu_model()
    doc["versions"] = json.loads(versions.read_text()) if versions.exists() else None
    modes = {"no": [False], "yes": [True], "both": [False, True]}[args.fullstate]
    for spec in args.policy:
        scenario = spec[len(SCRIPTED) :] if spec.startswith(SCRIPTED) else load_policy(spec).scenario
        if args.sim_episodes:
            sim = args.sim or policy_spec_simulator(spec) or "calibrated"
            overrides = {**simulator_overrides(sim), **sim_overrides}
            label = sim + (f" with {args.sim_set}" if args.sim_set else "")
            doc["simulated"][spec] = {**simulated(spec, args.sim_episodes, args.seed, overrides), "simulator": label}
            print(f"{spec} in the simulator: {doc['simulated'][spec]['goal_rate']:.3f}", flush=True)
        for fullstate in modes:
            row = run_policy(args, spec, scenario, fullstate)
            print(f"{spec} in HFO (fullstate {fullstate}): {row['goal_rate']:.3f} over {row['episodes']} trials "
                  f"({row['wall_s']} s)", flush=True)  # fmt: skip
            key = lambda r: (r["policy"], r["scenario"], r["fullstate"], r.get("greedy"), r.get("actions", "hfo"))
            doc["runs"] = [r for r in doc["runs"] if key(r) != key(row)] + [row]
            if args.out:
                args.out.parent.mkdir(parents=True, exist_ok=True)
                args.out.write_text(json.dumps(doc, indent=1) + "\n")
                args.out.with_suffix(".md").write_text(markdown(doc))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
