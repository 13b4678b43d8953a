"""The committed pretrained teams (``dcdac_jax/pretrained``): each loads by name through the
policy API and the CLI, and still scores inside the 95% interval published in its index entry
when evaluated again with the recorded key and episode count."""

from __future__ import annotations

import jax
import pytest

from dcdac_jax.cli import main
from dcdac_jax.evaluate import evaluate
from dcdac_jax.policies import load_policy, pretrained_index, pretrained_names
from dcdac_jax.soccer import make_env

SCENARIOS = ["2v2", "2v5", "4v5"]


def test_every_default_scenario_has_a_team_and_an_index_entry():
    assert pretrained_names() == SCENARIOS
    index = pretrained_index()
    assert sorted(index) == SCENARIOS
    for name, entry in index.items():
        e, d = entry["eval"], entry["demonstrator"]
        assert e["scenario"] == d["scenario"] == name and e["episodes"] == d["episodes"] >= 1000
        # the published claim: every team is above its demonstrator, interval against rate
        assert e["ci95_low"] > d["goal_rate"], name


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENARIOS)
def test_pretrained_team_scores_inside_its_published_interval(name):
    entry = pretrained_index()[name]
    policy = load_policy(f"pretrained:{name}")
    assert policy.scenario == name and policy.source == f"pretrained:{name}"
    assert list(policy.hidden) == entry["hidden"]
    env = make_env(name)
    res = evaluate(env, policy.lane_policy(), entry["eval"]["episodes"], jax.random.key(entry["eval_seed"]))
    lo, hi = entry["eval"]["ci95_low"], entry["eval"]["ci95_high"]
    assert lo <= res.goal_rate <= hi, f"{name}: {res.goal_rate:.3f} outside the published {lo:.3f}-{hi:.3f}"


def test_cli_evaluates_a_pretrained_team_by_name(capsys):
    main(["eval", "--policy", "pretrained:2v2", "--episodes", "64", "--lanes", "64"])
    out = capsys.readouterr().out
    assert out.startswith("2v2 pretrained:2v2: goal rate ") and "over 64 episodes" in out


def test_unknown_pretrained_name_lists_the_available_ones():
    with pytest.raises(ValueError, match="no such pretrained team; available: pretrained:2v2, pretrained:2v5"):
        load_policy("pretrained:3v3")
    with pytest.raises(SystemExit, match="no such pretrained team"):
        main(["eval", "--policy", "pretrained:3v3", "--episodes", "8"])
    with pytest.raises(SystemExit, match="trained on 4v5, not 2v2"):
        main(["eval", "--policy", "pretrained:4v5", "--scenario", "2v2", "--episodes", "8"])


def test_each_team_names_its_run_and_is_stored_once():
    # index.json's source is a committed run directory; no committed result is a byte copy of a team
    import hashlib
    from pathlib import Path

    from dcdac_jax.policies import PRETRAINED_DIR

    root = Path(__file__).parents[1]
    digest = lambda p: hashlib.sha256(p.read_bytes()).hexdigest()  # noqa: E731
    teams = {digest(PRETRAINED_DIR / e["file"]): name for name, e in pretrained_index().items()}
    for name, entry in pretrained_index().items():
        assert (root / entry["source"] / "config.json").is_file(), name
    copies = [p for p in (root / "experiments" / "results").rglob("*.npz") if digest(p) in teams]
    assert not copies, copies
