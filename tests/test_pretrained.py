"""The committed pretrained teams (``dcdac_jax/pretrained``): each loads by name through the
policy API and the CLI, and still scores inside the 95% interval published in its index entry
when evaluated again with the recorded key and episode count, in the simulator it records."""

from __future__ import annotations

import jax
import pytest

from dcdac_jax.cli import main
from dcdac_jax.evaluate import evaluate, policy_spec_simulator
from dcdac_jax.policies import load_policy, pretrained_index, pretrained_names
from dcdac_jax.soccer import DEFAULT_SIMULATOR, SIMULATORS, make_env, simulator_of, simulator_overrides

SCENARIOS = ["2v2", "2v5", "4v5"]
AGENT2D_TEAMS = ["2v2-agent2d", "4v5-agent2d"]
NAMES = sorted(SCENARIOS + AGENT2D_TEAMS)


def scenario_of(name: str) -> str:
    return name.split("-")[0]


def test_every_default_scenario_has_a_team_and_an_index_entry():
    assert pretrained_names() == NAMES
    index = pretrained_index()
    assert sorted(index) == NAMES
    for name, entry in index.items():
        e, d = entry["eval"], entry["demonstrator"]
        assert e["scenario"] == d["scenario"] == scenario_of(name) and e["episodes"] == d["episodes"] >= 1000
        assert entry["simulator"] == ("agent2d" if name in AGENT2D_TEAMS else "calibrated"), name
        # the published claim: every team is above its demonstrator, interval against rate
        assert e["ci95_low"] > d["goal_rate"], name


def test_agent2d_teams_record_their_hfo_trials():
    # both ways (HFO's own world model and --fullstate), each a real run's counts
    for name in AGENT2D_TEAMS:
        hfo = pretrained_index()[name]["hfo"]
        assert sorted(h["fullstate"] for h in hfo) == [False, True], name
        for h in hfo:
            assert sum(h["outcomes"].values()) == h["episodes"] >= 300
            assert h["goal_rate"] == pytest.approx(h["outcomes"]["GOAL"] / h["episodes"])
            assert h["ci95"][0] < h["goal_rate"] < h["ci95"][1]


def test_a_pretrained_team_names_its_simulator():
    assert policy_spec_simulator("pretrained:2v2-agent2d") == "agent2d"
    assert policy_spec_simulator("pretrained:2v2") == "calibrated"
    assert policy_spec_simulator("scripted") is None and policy_spec_simulator("runs/x") is None
    assert set(SIMULATORS) == {"calibrated", "agent2d", "server"} and simulator_overrides("calibrated") == {}
    assert simulator_overrides("server") == {**simulator_overrides("agent2d"), "perception": "hfo"}
    assert DEFAULT_SIMULATOR == "server"


def test_the_simulator_of_a_runs_overrides():
    agent2d, server = simulator_overrides("agent2d"), simulator_overrides("server")
    assert simulator_of({}) == "calibrated" and simulator_of({"reward_goal_teammate": 5.0}) == "calibrated"
    assert simulator_of(agent2d) == "agent2d" and simulator_of({**server, "reward_goal_teammate": 5.0}) == "server"
    assert simulator_of({**agent2d, "perception": "exact"}) == "agent2d"
    assert simulator_of({**server, "catch_dist": 1.085}) == "calibrated"  # a changed preset value is none of them


def test_a_run_directory_names_the_simulator_it_trained_in(tmp_path):
    from dcdac_jax.learn.config import TrainConfig
    from dcdac_jax.run_dir import write_run

    for name in SIMULATORS:
        run = tmp_path / name
        run.mkdir()
        write_run(run, TrainConfig(scenario="1v0", env_overrides=simulator_overrides(name)), None)
        assert policy_spec_simulator(str(run)) == name


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_pretrained_team_scores_inside_its_published_interval(name):
    entry = pretrained_index()[name]
    policy = load_policy(f"pretrained:{name}")
    assert policy.scenario == scenario_of(name) and policy.source == f"pretrained:{name}"
    assert list(policy.hidden) == entry["hidden"]
    env = make_env(policy.scenario, **simulator_overrides(entry["simulator"]))
    res = evaluate(env, policy.lane_policy(), entry["eval"]["episodes"], jax.random.key(entry["eval_seed"]))
    lo, hi = entry["eval"]["ci95_low"], entry["eval"]["ci95_high"]
    assert lo <= res.goal_rate <= hi, f"{name}: {res.goal_rate:.3f} outside the published {lo:.3f}-{hi:.3f}"


def test_cli_evaluates_a_pretrained_team_by_name(capsys):
    main(["eval", "--policy", "pretrained:2v2", "--episodes", "64", "--lanes", "64"])
    out = capsys.readouterr().out
    assert out.startswith("2v2 pretrained:2v2: goal rate ") and "over 64 episodes" in out


@pytest.mark.slow
def test_cli_evaluates_an_agent2d_team_in_its_own_simulator(capsys):
    # the same episodes as evaluate() in the agent2d simulator, and not those of the calibrated one
    args = ["eval", "--policy", "pretrained:2v2-agent2d", "--episodes", "64", "--lanes", "64", "--seed", "3"]
    policy = load_policy("pretrained:2v2-agent2d").lane_policy()
    key = jax.random.key(3)
    own = evaluate(make_env("2v2", **simulator_overrides("agent2d")), policy, 64, key, lanes=64)
    other = evaluate(make_env("2v2"), policy, 64, key, lanes=64)
    assert own.outcomes != other.outcomes
    for extra, res in (([], own), (["--sim", "agent2d"], own), (["--sim", "calibrated"], other)):
        main(args + extra)
        captured = capsys.readouterr()
        counts = ", ".join(f"{k} {v}" for k, v in res.outcomes.items())
        assert f"goal rate {res.goal_rate:.3f}" in captured.out and counts in captured.out, (extra, captured.out)
        assert ("simulator: agent2d" in captured.err) == (not extra)


def test_unknown_pretrained_name_lists_the_available_ones():
    with pytest.raises(ValueError, match="no such pretrained team; available: pretrained:2v2, pretrained:2v2-agent2d"):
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
