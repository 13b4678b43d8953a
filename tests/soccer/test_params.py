"""Simulator constants and scenarios (dcdac_jax/soccer/params.py)."""

import math

import jax
import pytest

from dcdac_jax.soccer import SCENARIOS, EnvParams, deterministic, parse_scenario
from dcdac_jax.soccer.params import START_OFFSETS, check_env_overrides


def test_parse_scenario_counts_and_obs_dim():
    sc = parse_scenario("4v5")
    assert (sc.num_offense, sc.num_defense, sc.num_players) == (4, 5, 9)
    assert sc.obs_dim == 58 + 9 * (3 + 5)  # HFO: 58 + 9 per other player
    assert parse_scenario("1v0").obs_dim == 58
    for bad in ("4x5", "v5", "0v1", "", "2v2v2"):
        with pytest.raises(ValueError):
            parse_scenario(bad)
    assert {"1v0", "1v1", "2v2", "2v5", "4v5"} <= set(SCENARIOS)


def test_check_env_overrides_names_unknown_fields():
    check_env_overrides({"max_trial_time": 100, "ball_rand": 0.0})
    with pytest.raises(TypeError, match=r"\['bogus', 'nope'\]"):
        check_env_overrides({"nope": 1, "max_trial_time": 1, "bogus": 2})


def test_deterministic_zeroes_the_noise_only():
    p = EnvParams()
    q = deterministic(p)
    assert (q.player_rand, q.ball_rand, q.kick_rand) == (0.0, 0.0, 0.0)
    assert (p.player_rand, p.ball_rand, p.kick_rand) == (0.1, 0.05, 0.1)  # rcssserver defaults
    assert q.ball_decay == p.ball_decay == 0.94 and q.max_trial_time == p.max_trial_time == 500


def test_start_offsets_are_hfo_distinct_grid_points():
    assert len(START_OFFSETS) == len(set(START_OFFSETS)) == 10
    assert all(math.hypot(x, y) > 0 for x, y in START_OFFSETS)


def test_program_switches_are_static():
    # agent2d_dribble and hfo_perception pick which code is traced: they live in the pytree's
    # structure (a change compiles another program, jit retraces), not among its leaves
    on = EnvParams(agent2d_dribble=True, hfo_perception=True)
    names = {jax.tree_util.keystr(k) for k, _ in jax.tree_util.tree_leaves_with_path(on)}
    assert ".agent2d_dribble" not in names and ".hfo_perception" not in names and ".sight_noise" in names
    assert jax.tree_util.tree_structure(on) != jax.tree_util.tree_structure(EnvParams())
    traced = []
    f = jax.jit(lambda p: traced.append(p.agent2d_dribble) or p.sight_noise)
    f(EnvParams()), f(on), f(on)
    assert traced == [False, True]  # one trace per setting, each a Python bool
