"""``dcdac eval`` and ``dcdac render``: a policy played in the simulator, scored or drawn."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from dcdac_jax.cli.common import POLICY_HELP, SIM_HELP, positive, sim_pairs
from dcdac_jax.files import writable_output
from dcdac_jax.logs import progress_printer

__all__ = ["add_eval", "add_render", "cmd_eval", "cmd_render"]

OWN_SIM_HELP = SIM_HELP.split("; ")[0] + "; default: a trained team's own, else server"


def cmd_eval(args):
    import jax

    from dcdac_jax import evaluate as ev
    from dcdac_jax.evaluate import evaluate, format_result
    from dcdac_jax.rollout import check_lane_memory
    from dcdac_jax.soccer import make_env

    positive("--episodes", args.episodes)
    positive("--lanes", args.lanes)
    if args.json:
        writable_output(args.json, "--json", suffixes=(".json",))
    if args.rcg:
        positive("--rcg-episodes", args.rcg_episodes)
        writable_output(args.rcg, "--rcg", suffixes=(".rcg",))
    if args.greedy and not ev.is_trained_spec(args.policy):
        raise ValueError(f"--greedy: only a trained --policy has action probabilities, not {args.policy!r}")
    from dcdac_jax.learn.overrides import env_overrides
    from dcdac_jax.soccer.params import DEFAULT_SIMULATOR

    scenario = args.scenario or ev.policy_spec_scenario(args.policy)
    sim = args.sim or ev.policy_spec_simulator(args.policy)
    if args.sim is None and sim not in (None, DEFAULT_SIMULATOR):
        sys.stderr.write(f"simulator: {sim}, the one {args.policy} was trained in (--sim for another)\n")
    env = make_env(scenario or "2v2", **env_overrides(sim_pairs(sim) + (args.set or []), "dcdac eval"))
    check_lane_memory(env, args.lanes, int(env.default_params.max_trial_time), "eval --lanes")
    policy, name = ev.policy_from_spec(env, args.policy, args.greedy)
    res = evaluate(
        env,
        policy,
        args.episodes,
        jax.random.key(args.seed),
        name=name,
        lanes=args.lanes,
        progress=progress_printer(f"eval {env.name}"),
    )
    print(format_result(res))
    if args.json:
        Path(args.json).write_text(json.dumps(res.as_row(), indent=2))
    if args.rcg:  # replays of a few fresh episodes of the same policy (a key apart from the evaluation's)
        from dcdac_jax.soccer import rcg, render

        keys = jax.random.split(jax.random.fold_in(jax.random.key(args.seed), 1), args.rcg_episodes)
        episodes = [render.rollout_episode(env, policy, k) for k in keys]
        rcg.write_rcg(args.rcg, episodes, params=env.default_params)
        print(f"wrote {args.rcg}: {env.name} {name}, {rcg.describe(episodes)}")
    return res


def cmd_render(args):
    import jax

    from dcdac_jax import evaluate as ev
    from dcdac_jax.soccer import make_env, rcg, render

    png = args.out if args.out is not None or args.rcg else "episode.png"  # --rcg alone draws no picture
    if png:
        writable_output(png, "--out", suffixes=(".png",))
    if args.gif:
        writable_output(args.gif, "--gif", suffixes=(".gif",))
    if args.rcg:
        writable_output(args.rcg, "--rcg", suffixes=(".rcg",))
    from dcdac_jax.soccer.params import DEFAULT_SIMULATOR, simulator_overrides

    sim = args.sim or ev.policy_spec_simulator(args.policy) or DEFAULT_SIMULATOR
    env = make_env(args.scenario or ev.policy_spec_scenario(args.policy) or "2v2", **simulator_overrides(sim))
    policy, _ = ev.policy_from_spec(env, args.policy)
    ep = render.rollout_episode(env, policy, jax.random.key(args.seed))
    if png:
        render.plot_episode(ep, png)
        print(f"wrote {png}: {env.name} {args.policy}, {ep.outcome_name} after {ep.length} cycles")
    if args.gif:
        render.animate_episode(ep, args.gif)
        print(f"wrote {args.gif}")
    if args.rcg:
        rcg.write_rcg(args.rcg, [ep], params=env.default_params)
        print(f"wrote {args.rcg}: {env.name} {args.policy}, {rcg.describe([ep])}")


def add_eval(sub) -> None:
    """``dcdac eval``: its arguments, run by :func:`cmd_eval`."""
    e = sub.add_parser("eval", help="evaluate a policy over N episodes")
    e.add_argument("--policy", default="scripted", help=POLICY_HELP)
    e.add_argument("--greedy", action="store_true", help="a trained policy's most likely actions instead of samples")
    e.add_argument("--scenario", default=None)
    e.add_argument("--episodes", type=int, default=2000)
    e.add_argument("--lanes", type=int, default=256)
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--json", default=None, help="also write the result as JSON here")
    e.add_argument("--rcg", default=None, help="also write replays of the policy here (RoboCup game log .rcg, ULG5)")
    e.add_argument("--rcg-episodes", type=int, default=3, help="episodes in the --rcg replay file (default 3)")
    e.add_argument("--set", action="append", metavar="env_overrides.FIELD=VALUE",
                   help="a simulator parameter (EnvParams field, JSON value); repeatable")  # fmt: skip
    e.add_argument("--sim", default=None,
                   help=OWN_SIM_HELP)  # fmt: skip
    e.set_defaults(fn=cmd_eval)


def add_render(sub) -> None:
    """``dcdac render``: its arguments, run by :func:`cmd_render`."""
    r = sub.add_parser("render", help="draw one episode (PNG, optional GIF, optional .rcg replay)")
    r.add_argument("--scenario", default=None, help="default: the trained policy's, else 2v2")
    r.add_argument("--policy", default="scripted", help=POLICY_HELP)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--out", default=None, help="PNG picture (default episode.png, none when only --rcg is given)")
    r.add_argument("--gif", default=None)
    r.add_argument("--rcg", default=None, help="RoboCup game log (.rcg, ULG5) for soccerwindow2 / rcssmonitor")
    r.add_argument("--sim", default=None, help=OWN_SIM_HELP)
    r.set_defaults(fn=cmd_render)
