"""Export the default runs' final policies as the committed pretrained teams.

    python experiments/pretrained.py              # after paper.py fig5 / fig7 / fig6 (their defaults' seed 0)
    python experiments/pretrained.py --only 2v2 --method dcdac-ppo-adaptive

For each scenario the seed-0 run of ``--method`` (default ``dcdac-appo-adaptive``, the
``dcdac train`` defaults; ``runs/<method>-s0`` of Fig. 5 (2v2), Fig. 7 (2v5) and Fig. 6 (4v5),
whose checkpoints must still be there) is exported with ``Policy.export`` to
``dcdac_jax/pretrained/<scenario>.npz``; the exported file (not the run) is evaluated over 2,000
fresh episodes beside the scripted demonstrator (the keys of ``dcdac_jax.evaluate``:
``policy_eval_seed(seed)``, ``demonstrator_eval_key()``), and
``dcdac_jax/pretrained/index.json`` records how it was made and what it scored.
``tests/test_pretrained.py`` re-evaluates each file with the recorded key and episode count and
checks that it lands inside the recorded 95% interval.

    python experiments/pretrained.py --agent2d    # the teams of the agent2d simulator

``--agent2d`` indexes the teams trained in the ``agent2d`` simulator and measured in real HFO
(:data:`AGENT2D_SOURCES`) as ``<scenario>-agent2d``: the run's exported final policy (kept as
``dcdac_jax/pretrained/<scenario>-agent2d.npz``, or exported from the run's checkpoints where they
are), evaluated in that simulator, with its HFO goal rates from the run's ``transfer.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax

from dcdac_jax.evaluate import evaluate, evaluate_scripted, policy_eval_seed
from dcdac_jax.files import read_csv
from dcdac_jax.learn.config import TEAM_GOAL_REWARD
from dcdac_jax.policies import PRETRAINED_DIR, PRETRAINED_PREFIX, load_policy
from dcdac_jax.run_dir import read_run
from dcdac_jax.soccer.params import simulator_overrides

SOURCES = {  # scenario -> (figure, its sweep directory)
    "2v2": ("fig5", Path("experiments/results/figures/fig5")),
    "2v5": ("fig7", Path("experiments/results/figures/fig7")),
    "4v5": ("fig6", Path("experiments/results/figures/fig6")),
}
DEFAULT_METHOD = "dcdac-appo-adaptive"
"""The figures' name for the ``dcdac train`` defaults (``experiments/paper.py``)."""
EVAL_EPISODES = 2000
HFO_RESULTS = Path("experiments/results/hfo/agent2d-dribble")
AGENT2D_SOURCES = {"2v2": HFO_RESULTS / "2v2-s0", "4v5": HFO_RESULTS / "4v5-s0-linear"}
"""Scenario -> the run trained in the ``agent2d`` simulator whose final policy is ``<scenario>-agent2d``."""


def index_entry(name: str, run: Path, made_by: str, simulator: str, episodes: int) -> dict:
    """The ``index.json`` entry of the committed team ``name`` (``PRETRAINED_DIR/<name>.npz``, the
    final policy of ``run``): the file evaluated in the run's own simulator over ``episodes`` fresh
    episodes with ``policy_eval_seed(seed)``, beside the scripted demonstrator there."""
    config, _ = read_run(run)
    last = read_csv(run / "metrics.csv")[0][-1]
    policy = load_policy(f"{PRETRAINED_PREFIX}{name}")
    env = config.make_env()
    eval_seed = policy_eval_seed(config.seed)
    team = evaluate(env, policy.lane_policy(), episodes, jax.random.key(eval_seed), name=f"{PRETRAINED_PREFIX}{name}")
    return dict(
        file=f"{name}.npz",
        source=str(run),
        made_by=made_by,
        env_steps=int(float(last["env_steps"])),
        share_params=config.share_params,
        hidden=list(config.hidden),
        simulator=simulator,
        eval_seed=eval_seed,
        eval=team.as_row(),
        demonstrator=evaluate_scripted(env, episodes).as_row(),
    )


def export_one(scenario: str, episodes: int = EVAL_EPISODES, method: str = DEFAULT_METHOD) -> dict:
    """Export ``scenario``'s seed-0 run of ``method`` and evaluate the file -> its ``index.json`` entry."""
    fig, sweep_dir = SOURCES[scenario]
    name = f"{method}-s0"
    run = sweep_dir / "runs" / name
    load_policy(run).export(PRETRAINED_DIR / f"{scenario}.npz")
    made_by = f"python experiments/paper.py {fig} (its {name}), then python experiments/pretrained.py"
    return index_entry(scenario, run, made_by, "calibrated", episodes)


def hfo_rates(path: Path, transfer: Path) -> list[dict]:
    """The HFO trials of the policy file ``path`` in ``transfer`` (``experiments/hfo/transfer.py``'s
    JSON): per run, fullstate or not, episodes, goal rate and its 95% interval."""
    runs = json.loads(transfer.read_text())["runs"]
    keep = ("fullstate", "episodes", "goal_rate", "ci95", "outcomes", "mean_length")
    return [{k: r[k] for k in keep} for r in runs if Path(r["policy"]) == path]


def train_command(config) -> str:
    """The ``dcdac train --sim agent2d`` command line of a run trained in the ``agent2d`` simulator:
    its scenario, seed and budget, and a ``--set`` for every other field that differs from the
    defaults."""
    from dcdac_jax.learn.config import TrainConfig
    from dcdac_jax.learn.overrides import override_pairs

    pairs = override_pairs(
        config, TrainConfig.for_scenario(config.scenario), skip=("scenario", "seed", "env_steps", "env_overrides")
    )
    flags = [f"--scenario {config.scenario} --seed {config.seed} --env-steps {config.env_steps} --sim agent2d"]
    flags += [f"--set {p}" for p in sorted(pairs, key=lambda p: p.partition("=")[0].partition(".")[0])]
    return "dcdac train " + " ".join(flags)


def export_agent2d(scenario: str, episodes: int = EVAL_EPISODES) -> dict:
    """Index entry of ``<scenario>-agent2d``, the final policy of :data:`AGENT2D_SOURCES`'s run
    evaluated in the ``agent2d`` simulator it was trained in (``ValueError`` if it was not)."""
    run = AGENT2D_SOURCES[scenario]
    name = f"{scenario}-agent2d"
    config, _ = read_run(run)
    wanted = {**TEAM_GOAL_REWARD, **simulator_overrides("agent2d")}
    if dict(config.env_overrides) != wanted:
        raise ValueError(f"{run}: trained with env_overrides {dict(config.env_overrides)}, not the agent2d simulator's")
    path = PRETRAINED_DIR / f"{name}.npz"
    if not path.exists():
        load_policy(run).export(path)
    made_by = f"{train_command(config)}, its final policy exported; then python experiments/pretrained.py --agent2d"
    entry = index_entry(name, run, made_by, "agent2d", episodes)
    return {**entry, "hfo": hfo_rates(Path("dcdac_jax/pretrained") / path.name, HFO_RESULTS / "transfer.json")}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="+", choices=sorted(SOURCES), default=sorted(SOURCES))
    ap.add_argument("--episodes", type=int, default=EVAL_EPISODES)
    ap.add_argument("--method", default=DEFAULT_METHOD, help="the figures' method whose seed-0 run is exported")
    ap.add_argument("--agent2d", action="store_true", help="index the agent2d simulator's teams instead")
    args = ap.parse_args(argv)
    index_path = PRETRAINED_DIR / "index.json"
    index = json.loads(index_path.read_text()) if index_path.exists() else {}
    todo = sorted(AGENT2D_SOURCES) if args.agent2d else args.only
    for scenario in todo:
        if args.agent2d:
            entry = export_agent2d(scenario, args.episodes)
        else:
            entry = export_one(scenario, args.episodes, args.method)
        index[f"{scenario}-agent2d" if args.agent2d else scenario] = entry
        e, d = entry["eval"], entry["demonstrator"]
        print(f"{scenario}: {entry['file']} from {entry['source']}: goal rate {e['goal_rate']:.3f} "
              f"({e['ci95_low']:.3f}-{e['ci95_high']:.3f}), demonstrator {d['goal_rate']:.3f} "
              f"({d['ci95_low']:.3f}-{d['ci95_high']:.3f}), {e['episodes']} episodes each")  # fmt: skip
    index_path.write_text(json.dumps(dict(sorted(index.items())), indent=2) + "\n")


if __name__ == "__main__":
    main()
