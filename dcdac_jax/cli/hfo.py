"""``dcdac hfo build`` and ``dcdac hfo eval``: the real HFO server built here, and a team played in it.

    dcdac hfo build [--prefix ~/.cache/dcdac-jax/hfo]
    dcdac hfo eval --policy pretrained:2v2 --trials 500 [--fullstate] [--seed 1] [--out eval.json]
    dcdac hfo eval --policy agent2d --scenario 4v5 --trials 1000     # HFO's own offense, the yardstick

The build is :mod:`dcdac_jax.hfo.build`'s; the run, :mod:`dcdac_jax.hfo.play`'s.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from dcdac_jax.cli.common import positive
from dcdac_jax.files import writable_output

__all__ = ["add_hfo", "cmd_hfo_build", "cmd_hfo_eval", "eval_output_path"]

AGENT2D = "agent2d"
"""``--policy agent2d``: HFO's own agent2d offense (``--offense-npcs``), the yardstick."""


def cmd_hfo_build(args) -> None:
    from dcdac_jax.hfo.build import build

    origins = {"hfo": args.hfo_src, "rcssserver": args.rcssserver_src, "librcsc": args.librcsc_src}
    try:
        tree = build(args.prefix, origins, args.jobs)
    except RuntimeError as err:
        raise SystemExit(f"dcdac hfo build: error: {err}") from None
    print(f"play in it with: dcdac hfo eval --policy pretrained:2v2 --trials 500 --hfo {tree.parent}")


def eval_output_path(policy: str, scenario: str, fullstate: bool, seed: int) -> Path:
    """Where ``dcdac hfo eval`` writes without ``--out``: ``hfo-eval-<mode>-seed<K>.json`` in a run
    directory policy's own folder, else ``hfo-eval-<policy>-<scenario>-<mode>-seed<K>.json`` here."""
    mode = "fullstate" if fullstate else "noisy"
    if Path(policy).is_dir():
        return Path(policy) / f"hfo-eval-{mode}-seed{seed}.json"
    name = policy.replace("pretrained:", "").replace("/", "_").removesuffix(".npz")
    return Path(f"hfo-eval-{name}-{scenario}-{mode}-seed{seed}.json")


def _scenario(args) -> str:
    """The scenario played: the trained policy's own (``--scenario`` must agree), else
    ``--scenario`` (default 2v2)."""
    from dcdac_jax import evaluate as ev
    from dcdac_jax.soccer import parse_scenario

    if args.policy in ("scripted", "random", AGENT2D):
        if args.greedy:
            raise ValueError(f"--greedy: only a trained --policy has action probabilities, not {args.policy!r}")
        return parse_scenario(args.scenario or "2v2").name
    if not ev.is_trained_spec(args.policy):
        raise ValueError(f"--policy must be scripted, random, agent2d, pretrained:<name>, a training run directory "
                         f"or an exported .npz, got {args.policy!r}")  # fmt: skip
    own = ev.policy_spec_scenario(args.policy)
    if args.scenario and own and parse_scenario(args.scenario).name != own:
        raise ValueError(f"--scenario {args.scenario}: {args.policy} plays {own}")
    return own or parse_scenario(args.scenario or "2v2").name


def cmd_hfo_eval(args) -> dict:
    from dcdac_jax.hfo.build import find_build
    from dcdac_jax.hfo.match import free_port
    from dcdac_jax.hfo.play import HFOSettings, run_npc_offense, run_policy, server_overrides, simulated
    from dcdac_jax.hfo.server import build_versions
    from dcdac_jax.progress import Progress
    from dcdac_jax.soccer import parse_scenario

    positive("--trials", args.trials)
    if args.sim_episodes < 0:
        raise ValueError(f"--sim-episodes must be >= 0 (0: no simulated rate), got {args.sim_episodes}")
    scenario = _scenario(args)
    out = Path(args.out) if args.out else eval_output_path(args.policy, scenario, args.fullstate, args.seed)
    writable_output(out, "--out", suffixes=(".json",))
    tree = find_build(args.hfo)
    port = free_port(args.port)
    settings = HFOSettings(hfo=tree, trials=args.trials, seed=args.seed, port=port, greedy=args.greedy,
                           stall_s=args.stall_s, log_dir=Path(args.log_dir) if args.log_dir else None)  # fmt: skip
    mode = "with fullstate" if args.fullstate else "without fullstate (noisy perception)"
    print(f"HFO {scenario}: {args.policy} against agent2d's defense, {args.trials} trials {mode}, seed {args.seed}, "
          f"port {port}", file=sys.stderr)  # fmt: skip
    with Progress(args.trials, "trials", "hfo eval", every_s=args.progress_s) as progress:
        try:
            if args.policy == AGENT2D:
                sc = parse_scenario(scenario)
                row = run_npc_offense(settings, sc.num_offense, sc.num_defense, args.fullstate, progress)
            else:
                row = run_policy(settings, _agent_spec(args.policy, scenario), scenario, args.fullstate, progress)
        except RuntimeError as err:
            raise SystemExit(f"dcdac hfo eval: error: {err}") from None
    row["policy"] = args.policy
    doc = {"policy": args.policy, "scenario": scenario, "fullstate": args.fullstate, "greedy": args.greedy,
           "trials": row["episodes"], **row, "hfo": build_versions(tree)}  # fmt: skip
    if args.sim_episodes and args.policy != AGENT2D and row["episodes"]:
        # beside it, the simulator of what the server plays, whatever simulator the policy was trained in
        sim = simulated(
            _agent_spec(args.policy, scenario), args.sim_episodes, args.seed, server_overrides(args.fullstate)
        )
        doc["simulated"] = {"simulator": "agent2d" if args.fullstate else "server", **sim}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=2) + "\n")
    print(_summary(doc))
    print(f"wrote {out}")
    if doc["stopped"]:
        print(f"stopped early: {doc['stopped']} ({row['episodes']} of {args.trials} trials kept)", file=sys.stderr)
        if "Ctrl-C" in doc["stopped"]:
            raise SystemExit(130)
        raise SystemExit(1)
    return doc


def _agent_spec(policy: str, scenario: str) -> str:
    """The agent processes' ``--policy``: ``scripted:<scenario>``, ``random:<scenario>`` or the spec."""
    return f"{policy}:{scenario}" if policy in ("scripted", "random") else policy


def _summary(doc: dict) -> str:
    """The report's lines: the server's rate and outcomes beside the simulated rate."""
    sh = doc["outcome_shares"]
    from dcdac_jax.evaluate import interval_text

    text = (f"HFO {doc['scenario']} {doc['policy']}: goal rate {doc['goal_rate']:.3f} "
            f"({interval_text(*doc['ci95'])}) over "
            f"{doc['trials']} trials; captured {sh['CAPTURED_BY_DEFENSE']:.3f}, "
            f"out of bounds {sh['OUT_OF_BOUNDS']:.3f}, out of time {sh['OUT_OF_TIME']:.3f}; "
            f"mean trial {doc['mean_length']:.1f} cycles")  # fmt: skip
    sim = doc.get("simulated")
    if sim:
        seen = sim["env_overrides"].get("perception", "exact")
        text += (f"\nsimulator ({sim['simulator']}, {seen} perception): goal rate {sim['goal_rate']:.3f} "
                 f"({interval_text(sim['ci95_low'], sim['ci95_high'])}) over {sim['episodes']} episodes")  # fmt: skip
    return text


def add_hfo(sub) -> None:
    """``dcdac hfo build`` and ``dcdac hfo eval``: their arguments."""
    from dcdac_jax.hfo.build import DEFAULT_PREFIX, SOURCES

    h = sub.add_parser("hfo", help="the real HFO server: build it, play a team in it")
    hs = h.add_subparsers(dest="hfo_cmd", required=True)
    b = hs.add_parser("build", help="build HFO, its rcssserver and librcsc from source (headless, ~10 min)")
    b.add_argument("--prefix", default=str(DEFAULT_PREFIX), help=f"where the build goes (default {DEFAULT_PREFIX})")
    for name, src in SOURCES.items():
        where = f"a git URL or local repository of {name} (default {src.url}, commit {src.commit})"
        b.add_argument(f"--{name}-src", default=None, help=where)
    b.add_argument("--jobs", type=int, default=None, help="parallel compile jobs (default: the CPU count)")
    b.set_defaults(fn=cmd_hfo_build)
    e = hs.add_parser("eval", help="play a policy in HFO against agent2d's defense")
    e.add_argument("--policy", required=True,
                   help="a training run directory, pretrained:<name>, an exported .npz, scripted (the demonstrator), "
                        "random, or agent2d (HFO's own offense)")  # fmt: skip
    e.add_argument("--scenario", default=None, help="for scripted and agent2d (default 2v2); a trained team's own")
    e.add_argument("--trials", type=int, default=500)
    e.add_argument("--fullstate", action="store_true", help="agents see the exact state (HFO --fullstate)")
    e.add_argument("--seed", type=int, default=1, help="HFO's --seed and the agents' action sampling")
    e.add_argument("--greedy", action="store_true", help="a trained policy's most likely actions")
    e.add_argument("--hfo", default=None, help=f"the build (default {DEFAULT_PREFIX}; `dcdac hfo build` makes one)")
    e.add_argument("--out", default=None, help="the result JSON (default: hfo-eval-...json, in a run directory's own)")
    e.add_argument("--log-dir", default=None,
                   help="keep the server's game logs (.rcg replay, .rcl commands) here, a folder per run")  # fmt: skip
    e.add_argument("--port", type=int, default=6000, help="first port to try (the next free ones are taken)")
    e.add_argument("--sim-episodes", type=int, default=2000, help="episodes of the simulated rate beside it")
    e.add_argument("--stall-s", type=float, default=60.0, help="stop when no trial ends for this long (s)")
    e.add_argument("--progress-s", type=float, default=30.0, help="seconds between progress lines off a terminal")
    e.set_defaults(fn=cmd_hfo_eval)
