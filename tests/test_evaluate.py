"""Policy evaluation (dcdac_jax/evaluate.py): episode counting without length bias, Wilson intervals."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dcdac_jax.evaluate import evaluate, format_result, interval_text, wilson_interval
from dcdac_jax.soccer import make_env
from dcdac_jax.soccer.actions import SHOOT


def test_wilson_interval_hand_case():
    # 50 of 100: p = 0.5, z = 1.96: centre = (0.5 + 1.9208/100)/(1 + 3.8416/100) = 0.5,
    # half = 1.96 sqrt(0.0025 + 0.000096)/1.038416 = 0.0962
    lo, hi = wilson_interval(50, 100)
    np.testing.assert_allclose([lo, hi], [0.5 - 0.0962, 0.5 + 0.0962], atol=2e-4)
    assert np.isnan(wilson_interval(0, 0)[0])


def test_the_printed_interval_of_no_goals_or_all_goals_is_inside_zero_and_one():
    # rounding puts Wilson's bound for 0 of 5 (or 5 of 5) just outside [0, 1]: printed, "-0.000"
    assert wilson_interval(0, 5)[0] < 0 and wilson_interval(5, 5)[1] > 1
    for goals, n in ((0, 5), (0, 20)):
        assert interval_text(*wilson_interval(goals, n)).startswith("0.000-")
    for n in (5, 19):
        assert interval_text(*wilson_interval(n, n)).endswith("-1.000")
    assert interval_text(0.25, 0.5) == "0.250-0.500"  # inside: as it is
    res = evaluate(make_env("1v0", max_trial_time=5), lambda k, s, o: jnp.full((1,), SHOOT, jnp.int32), 5,
                   jax.random.key(0), name="idle", lanes=5)  # fmt: skip
    assert "(95% CI 0.000-" in format_result(res)  # no goal in 5: dcdac eval's line


def test_idle_attacker_times_out_every_episode():
    """SHOOT without the ball is no command: with a 5-cycle clock every episode is OUT_OF_TIME
    after exactly 5 cycles, each lane ends one per round, and the count is trimmed to 20."""
    env = make_env("1v0", max_trial_time=5)
    idle = lambda key, state, obs: jnp.full((1,), SHOOT, jnp.int32)  # noqa: E731
    res = evaluate(env, idle, 20, jax.random.key(0), name="idle", lanes=8)
    assert res.episodes == 20 and res.outcomes == {
        "GOAL": 0,
        "CAPTURED_BY_DEFENSE": 0,
        "OUT_OF_BOUNDS": 0,
        "OUT_OF_TIME": 20,
    }
    assert res.goal_rate == 0.0 and res.mean_length == 5.0 and res.kick_fault_rate == 1.0
    z2 = 1.96**2
    assert res.ci95[0] == pytest.approx(0.0, abs=1e-12) and res.ci95[1] == pytest.approx(z2 / (20 + z2))  # p = 0
    assert "goal rate 0.000" in format_result(res) and res.as_row()["n_OUT_OF_TIME"] == 20
    with pytest.raises(ValueError, match="episodes"):
        evaluate(env, idle, 0, jax.random.key(0))
