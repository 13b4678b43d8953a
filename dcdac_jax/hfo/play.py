"""A policy, or HFO's own agent2d offense, played for a number of trials against agent2d's defense.

:func:`run_policy` starts ``bin/HFO`` with ``--offense-agents A`` and one
:mod:`dcdac_jax.hfo.agent` process per attacker; :func:`run_npc_offense` lets HFO's agent2d
NPCs attack instead (the yardstick). Both return one result row: the goal rate with its 95%
Wilson interval, the outcome counts, the mean trial length in cycles, HFO's end-of-run
statistics and the command line. :func:`simulated` is the same policy's rate in this simulator.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

from dcdac_jax.hfo.agent import RANDOM, SCRIPTED
from dcdac_jax.hfo.match import Match, Trial, supervise
from dcdac_jax.hfo.server import OUTCOMES, parse_stats, recorded_command, server_command
from dcdac_jax.progress import Progress

__all__ = [
    "HFOSettings",
    "outcome_cells",
    "policy_scenario",
    "record_path",
    "run_npc_offense",
    "run_policy",
    "server_overrides",
    "simulated",
    "transfer_markdown",
    "trial_row",
    "yardstick_markdown",
]


@dataclasses.dataclass(frozen=True)
class HFOSettings:
    """How a policy is played in HFO."""

    hfo: Path
    """The build (``bin/HFO``, ``hfo/hfo.py``)."""
    python: str = sys.executable
    """The Python ``bin/HFO`` runs under (it needs numpy)."""
    trials: int = 1000
    """Trials of the run."""
    seed: int = 1
    """HFO's ``--seed`` and the agents' action sampling."""
    port: int = 6000
    """The server's port."""
    greedy: bool = False
    """Agents take the most likely action instead of a sample."""
    actions: str = "hfo"
    """``"hfo"``: HFO's agent2d behaviours for the 12 actions; ``"simulator"``: this simulator's
    skill commands sent as DASH / TURN / KICK."""
    verbose: bool = False
    """Agents log every command (in their logs)."""
    record: int = 0
    """Cycles each agent keeps as a fixture (``record_out``)."""
    record_out: Path | None = None
    """Where agent 0 writes its recording (:func:`record_path` for the others)."""
    log_dir: Path | None = None
    """Keep HFO's game logs (``.rcg`` / ``.rcl``) here, a folder per run; None: none."""
    stall_s: float = 60.0
    """Stop the run (keeping the trials finished) when no trial ends for this many seconds."""


def policy_scenario(spec: str) -> str:
    """The scenario a policy spec plays (``scripted:<scenario>``, ``random:<scenario>`` or a
    trained policy's own)."""
    if spec.startswith((SCRIPTED, RANDOM)):
        return spec.split(":", 1)[1]
    from dcdac_jax.policies import load_policy

    return load_policy(spec).scenario


def record_path(record_out: Path, agent: int) -> Path:
    """Where agent ``agent`` (0-based launch order) writes its recording of ``record_out``."""
    return record_out if agent == 0 else record_out.with_name(f"{record_out.stem}-agent{agent}{record_out.suffix}")


def _rate(goals: int, n: int) -> dict:
    """``episodes``, ``goal_rate`` and its 95% Wilson interval ``ci95`` of ``goals`` in ``n`` trials."""
    from dcdac_jax.evaluate import wilson_interval

    lo, hi = wilson_interval(goals, n)
    return {"episodes": n, "goal_rate": goals / n if n else math.nan, "ci95": [lo, hi]}


def trial_row(trials: list[Trial]) -> dict:
    """The result cells of ``trials``: ``episodes``, ``goal_rate``, ``ci95``, ``outcomes`` (counts),
    ``outcome_shares`` and ``mean_length`` (HFO's frames per trial)."""
    n = len(trials)
    counts = {k: sum(t.outcome == k for t in trials) for k in OUTCOMES}
    return {
        **_rate(counts["GOAL"], n),
        "outcomes": counts,
        "outcome_shares": {k: v / n if n else math.nan for k, v in counts.items()},
        "mean_length": sum(t.cycles for t in trials) / n if n else math.nan,
    }


def _finish(match: Match, requested: int) -> dict:
    """A supervised run's common cells: the trials' row, why it stopped early (or None), HFO's
    end-of-run statistics when it printed them, the wall time."""
    stopped = match.stopped
    if stopped is None and len(match.trials) < requested:
        stopped = f"the server ended after {len(match.trials)} of {requested} trials"
    try:
        stats = parse_stats(match.server_log)
    except ValueError:
        stats = None
    return {**trial_row(match.trials), "trials_requested": requested, "stopped": stopped, "hfo_stats": stats,
            "wall_s": round(match.wall_s, 1)}  # fmt: skip


def _progress(progress: Progress | None) -> Callable[[list[Trial]], None]:
    """The ``on_trial`` callback that counts trials and shows the running goal rate."""
    from dcdac_jax.evaluate import interval_text

    seen: list[Trial] = []

    def on_trial(new: list[Trial]) -> None:
        seen.extend(new)
        if progress is not None:
            r = trial_row(seen)
            progress.update(len(new), f"goal rate {r['goal_rate']:.3f} ({interval_text(*r['ci95'])})")

    return on_trial


def run_policy(settings: HFOSettings, spec: str, scenario: str, fullstate: bool,
               progress: Progress | None = None) -> dict:  # fmt: skip
    """One HFO run of ``spec``: the server, its agent2d defense, one agent process per attacker ->
    the result row (outcomes and lengths as the server reports them; when the run finished, each
    agent's own record of the outcomes must agree). ``RuntimeError`` with the agents' logs when
    an agent fails before any trial ends."""
    from dcdac_jax.soccer import parse_scenario

    s = settings
    sc = parse_scenario(scenario)
    a, d = sc.num_offense, sc.num_defense
    log_dir = s.log_dir and s.log_dir / f"{scenario}-{'fullstate' if fullstate else 'noisy'}"
    cmd, env = server_command(s.hfo, s.python, f"--offense-agents={a}", d, s.trials, s.seed, s.port, fullstate,
                              log_dir)  # fmt: skip
    tmp = Path(tempfile.mkdtemp(prefix="hfo-play-"))
    agent_cmds = []
    for i in range(a):
        acmd = [sys.executable, "-m", "dcdac_jax.hfo.agent", "--hfo", str(s.hfo), "--policy", spec,
                "--port", str(s.port), "--seed", str(s.seed), "--agent-out", str(tmp / f"agent{i}.jsonl"),
                "--actions", s.actions, "--fullstate", "yes" if fullstate else "no"]  # fmt: skip
        acmd += ["--greedy"] * s.greedy + ["--verbose"] * s.verbose
        if s.record and s.record_out:
            acmd += ["--record", str(s.record), "--record-out", str(record_path(s.record_out, i))]
        agent_cmds.append(acmd)
    agent_env = {**os.environ, "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false", "JAX_PLATFORMS": "cpu"}
    match = supervise(cmd, env, s.hfo, agent_cmds, tmp, _progress(progress), stall_s=s.stall_s, agent_env=agent_env)
    row = _finish(match, s.trials)
    if not match.trials and match.stopped:
        logs = "\n".join(f"agent {i}: " + (tmp / f"agent{i}.log").read_text(errors="replace")[-1500:]
                         for i in range(a) if (tmp / f"agent{i}.log").exists())  # fmt: skip
        raise RuntimeError(f"no HFO trial finished: {match.stopped}; logs in {tmp}\n{logs}")
    if row["stopped"] is None:
        seen = [[json.loads(x)["outcome"] for x in (tmp / f"agent{i}.jsonl").read_text().splitlines()]
                for i in range(a)]  # fmt: skip
        if any(o != [t.outcome for t in match.trials] for o in seen):
            raise RuntimeError(f"the agents and the server saw different trial outcomes; logs in {tmp}")
    summaries = [json.loads(p.read_text()) for i in range(a) if (p := tmp / f"agent{i}.summary.json").exists()]
    return {
        "policy": spec,
        "scenario": scenario,
        "fullstate": fullstate,
        "greedy": s.greedy,
        "actions": s.actions,
        **row,
        "action_counts": [x["action_counts"] for x in summaries],
        "unums": [x["unum"] for x in summaries],
        "agents_busy_s": [x["busy_s"] for x in summaries],
        "seed": s.seed,
        "command": recorded_command(cmd),
    }


def run_npc_offense(settings: HFOSettings, offense: int, defense: int, fullstate: bool,
                    progress: Progress | None = None) -> dict:  # fmt: skip
    """HFO's agent2d offense (``--offense-npcs``) against its agent2d defense -> the result row."""
    s = settings
    log_dir = s.log_dir and Path(s.log_dir) / f"{offense}v{defense}"
    cmd, env = server_command(s.hfo, s.python, f"--offense-npcs={offense}", defense, s.trials, s.seed, s.port,
                              fullstate, log_dir)  # fmt: skip
    match = supervise(cmd, env, s.hfo, [], Path(tempfile.mkdtemp(prefix="hfo-npc-")), _progress(progress),
                      stall_s=s.stall_s)  # fmt: skip
    return {
        "scenario": f"{offense}v{defense}",
        "offense": "agent2d (HFO --offense-npcs)",
        "defense": "agent2d (HFO --defense-npcs)",
        "fullstate": fullstate,
        **_finish(match, s.trials),
        "seed": s.seed,
        "command": recorded_command(cmd),
    }


def server_overrides(fullstate: bool) -> dict:
    """``EnvParams`` overrides of the simulator of what the server plays: ``--sim agent2d`` (its
    attackers seeing the exact world) with ``--fullstate``, else ``--sim server`` (agent2d with
    HFO's perception)."""
    from dcdac_jax.soccer.params import simulator_overrides

    return simulator_overrides("agent2d" if fullstate else "server")


def simulated(spec: str, episodes: int, seed: int, overrides: dict | None = None, greedy: bool = False) -> dict:
    """The policy's rate in this simulator (``dcdac eval --seed SEED``'s evaluation), with
    ``EnvParams`` ``overrides``; ``greedy``: a trained policy's most likely actions."""
    import jax

    from dcdac_jax import evaluate as ev
    from dcdac_jax.soccer import make_env

    env = make_env(policy_scenario(spec), **(overrides or {}))
    if spec.startswith(SCRIPTED):
        r = ev.evaluate_scripted(env, episodes).as_row()
    elif spec.startswith(RANDOM):
        r = ev.evaluate(env, ev.random_policy(env.num_agents), episodes, jax.random.key(seed)).as_row()
    else:
        policy, _ = ev.policy_from_spec(env, spec, greedy)
        r = ev.evaluate(env, policy, episodes, jax.random.key(seed)).as_row()
    out = {k: r[k] for k in r if k.startswith(("goal_rate", "ci95", "n_", "mean_length", "episodes"))}
    return {**out, "env_overrides": overrides or {}}


def outcome_cells(r: dict) -> str:
    """A run's Markdown cells: episodes, goal rate (95% CI), captured, out of bounds, out of time,
    mean length."""
    o = r["outcomes"]
    return (
        f"{r['episodes']} | {r['goal_rate']:.3f} ({r['ci95'][0]:.3f}-{r['ci95'][1]:.3f}) | "
        f"{o['CAPTURED_BY_DEFENSE']} | {o['OUT_OF_BOUNDS']} | {o['OUT_OF_TIME']} | {r['mean_length']:.1f} |"
    )


def transfer_markdown(doc: dict) -> str:
    """The table of policies played in HFO beside their simulated rates."""
    from dcdac_jax.evaluate import interval_text

    lines = ["| policy | scenario | simulator goal rate (95% CI) | actions | HFO fullstate | HFO episodes "
             "| HFO goal rate (95% CI) | captured | out of bounds | out of time | mean length (cycles) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    for r in doc["runs"]:
        sim_row = doc["simulated"].get(r["policy"], {})
        sim = "-"
        if sim_row:
            sim = f"{sim_row['goal_rate']:.3f} ({interval_text(sim_row['ci95_low'], sim_row['ci95_high'])})"
        lines.append(f"| {r['policy']} | {r['scenario']} | {sim} | {r.get('actions', 'hfo')} | "
                     f"{'yes' if r['fullstate'] else 'no'} | {outcome_cells(r)}")  # fmt: skip
    return "\n".join(lines) + "\n"


def yardstick_markdown(rows: list[dict]) -> str:
    """The table of agent2d's offense in HFO, one row per scenario and mode."""
    lines = ["| scenario | fullstate | episodes | goal rate (95% CI) | captured | out of bounds | out of time | "
             "mean length (cycles) |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    for r in rows:
        lines.append(f"| {r['scenario']} | {'yes' if r['fullstate'] else 'no'} | {outcome_cells(r)}")
    return "\n".join(lines) + "\n"
