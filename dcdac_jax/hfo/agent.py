"""One HFO offense agent: a process that plays a policy through HFO's Python client.

    python -m dcdac_jax.hfo.agent --hfo DIR --policy SPEC --port P --seed K --agent-out F.jsonl

It connects with HFO's ``LOW_LEVEL_FEATURE_SET``, and every cycle reads the features, acts with
the policy on them (sampled, as ``dcdac eval`` does; ``--greedy``: the most likely action; a
``scripted:<scenario>`` policy: the demonstrator on the decoded world; ``random:<scenario>``:
uniformly random actions) and sends the HFO command
of :func:`dcdac_jax.adapters.hfo.hfo_command` (``--actions simulator``: this simulator's own
skill commands as HFO's DASH / TURN / KICK). Each trial's outcome and length, as HFO reports them
to the agent, go to ``--agent-out`` (one JSON line per trial) and its action counts to
``<agent-out>.summary.json`` when the server goes down. ``--record N --record-out F.npz`` keeps
its first N cycles (features, action, command): the fixtures the mapping's tests read.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from pathlib import Path

__all__ = ["CONFIG_DIR", "RANDOM", "SCRIPTED", "main", "play"]

CONFIG_DIR = "bin/teams/base/config/formations-dt"
"""agent2d's formation files in a build, which HFO's client hands to the server."""
SCRIPTED = "scripted:"
"""``--policy scripted:<scenario>``: the scripted demonstrator on the decoded world."""
RANDOM = "random:"
"""``--policy random:<scenario>``: uniformly random actions (the floor of a fidelity panel)."""


def play(args) -> int:
    """Connect, play until the server goes down, write the trials (JSONL) and a summary."""
    import faulthandler

    import jax
    import numpy as np

    faulthandler.enable()

    from dcdac_jax.adapters import hfo as bridge
    from dcdac_jax.evaluate import scripted_policy
    from dcdac_jax.policies import load_policy
    from dcdac_jax.soccer import make_env

    sys.path.insert(0, str(args.hfo))
    hfo_client = importlib.import_module("hfo.hfo")  # HFO's Python client, hfo/hfo.py of the build

    scripted = args.policy.startswith(SCRIPTED)
    random = args.policy.startswith(RANDOM)
    policy = None if scripted or random else load_policy(args.policy)
    scenario = args.policy.split(":", 1)[1] if scripted or random else policy.scenario  # pyright: ignore[reportOptionalMemberAccess]
    env = make_env(scenario)
    sc, params = env.scenario, env.default_params
    a, d = env.num_agents, env.obs_dim
    if scripted:
        demonstrator = jax.jit(scripted_policy(env, params))
    elif not random:
        logits_fn = jax.jit(policy.logits)  # pyright: ignore[reportOptionalMemberAccess]
    # compile before connecting: the server waits for every agent each cycle, and an agent that
    # hears nothing for 5 s takes the server for dead
    blank = np.zeros(bridge.feature_size(sc), np.float32)
    blank_world = bridge.decode(blank, sc, params)
    if scripted:
        demonstrator(jax.random.key(0), bridge.lane_state(blank_world, sc.offense_unums[0], sc, params)[0],
                     np.zeros((a, d), np.float32))  # fmt: skip
    elif not random:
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
        elif random:
            action = int(rng.integers(12))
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
        arrays: dict = {k: np.asarray(v) for k, v in rec.items()}
        arrays.update(unum=unum, scenario=sc.name, fullstate=args.fullstate == "yes")
        np.savez_compressed(args.record_out, **arrays)
    summary = {"unum": unum, "action_counts": counts.tolist(), "busy_s": round(busy, 2)}
    Path(args.agent_out).with_suffix(".summary.json").write_text(json.dumps(summary))
    client.act(hfo_client.QUIT)
    return 0


def parser() -> argparse.ArgumentParser:
    """The agent process's arguments (``play.run_policy`` passes them)."""
    p = argparse.ArgumentParser(description="one HFO offense agent playing a policy")
    p.add_argument("--hfo", type=Path, required=True, help="the built HFO tree (its hfo/hfo.py client)")
    p.add_argument("--policy", required=True, help="pretrained:<name>, a run, a .npz, or scripted:<scenario>")
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--agent-out", required=True, help="its trials, one JSON line each")
    p.add_argument("--greedy", action="store_true")
    p.add_argument("--verbose", action="store_true")
    p.add_argument("--actions", choices=("hfo", "simulator"), default="hfo")
    p.add_argument("--record", type=int, default=0)
    p.add_argument("--record-out", type=Path)
    p.add_argument("--fullstate", choices=("yes", "no"), default="no")
    return p


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    args.hfo = args.hfo.resolve()
    return play(args)


if __name__ == "__main__":
    raise SystemExit(main())
