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
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax

from dcdac_jax.evaluate import evaluate, evaluate_scripted, policy_eval_seed
from dcdac_jax.files import read_csv
from dcdac_jax.policies import PRETRAINED_DIR, PRETRAINED_PREFIX, load_policy
from dcdac_jax.run_dir import read_run

SOURCES = {  # scenario -> (figure, its sweep directory)
    "2v2": ("fig5", Path("experiments/results/figures/fig5")),
    "2v5": ("fig7", Path("experiments/results/figures/fig7")),
    "4v5": ("fig6", Path("experiments/results/figures/fig6")),
}
DEFAULT_METHOD = "dcdac-appo-adaptive"
"""The figures' name for the ``dcdac train`` defaults (``experiments/paper.py``)."""
EVAL_EPISODES = 2000


def export_one(scenario: str, episodes: int = EVAL_EPISODES, method: str = DEFAULT_METHOD) -> dict:
    """Export ``scenario``'s seed-0 run of ``method`` and evaluate the file -> its ``index.json`` entry."""
    fig, sweep_dir = SOURCES[scenario]
    name = f"{method}-s0"
    run = sweep_dir / "runs" / name
    config, _ = read_run(run)
    last = read_csv(run / "metrics.csv")[0][-1]
    path = load_policy(run).export(PRETRAINED_DIR / f"{scenario}.npz")
    policy = load_policy(f"{PRETRAINED_PREFIX}{scenario}")
    env = config.make_env()
    eval_seed = policy_eval_seed(config.seed)
    key = jax.random.key(eval_seed)
    team = evaluate(env, policy.lane_policy(), episodes, key, name=f"{PRETRAINED_PREFIX}{scenario}").as_row()
    demo = evaluate_scripted(env, episodes).as_row()
    return dict(
        file=path.name,
        source=str(run),
        made_by=f"python experiments/paper.py {fig} (its {name}), then python experiments/pretrained.py",
        env_steps=int(float(last["env_steps"])),
        share_params=config.share_params,
        hidden=list(config.hidden),
        eval_seed=eval_seed,
        eval=team,
        demonstrator=demo,
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="+", choices=sorted(SOURCES), default=sorted(SOURCES))
    ap.add_argument("--episodes", type=int, default=EVAL_EPISODES)
    ap.add_argument("--method", default=DEFAULT_METHOD, help="the figures' method whose seed-0 run is exported")
    args = ap.parse_args(argv)
    index_path = PRETRAINED_DIR / "index.json"
    index = json.loads(index_path.read_text()) if index_path.exists() else {}
    for scenario in args.only:
        entry = export_one(scenario, args.episodes, args.method)
        index[scenario] = entry
        e, d = entry["eval"], entry["demonstrator"]
        print(f"{scenario}: {entry['file']} from {entry['source']}: goal rate {e['goal_rate']:.3f} "
              f"({e['ci95_low']:.3f}-{e['ci95_high']:.3f}), demonstrator {d['goal_rate']:.3f} "
              f"({d['ci95_low']:.3f}-{d['ci95_high']:.3f}), {e['episodes']} episodes each")  # fmt: skip
    index_path.write_text(json.dumps(dict(sorted(index.items())), indent=2) + "\n")


if __name__ == "__main__":
    main()
