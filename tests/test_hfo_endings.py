"""experiments/hfo/endings.py: hand-made trials classified, HFO's log format read back, and the
simulator's batched episodes equal to one-by-one ones (to rounding)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import jax
import numpy as np
import pytest

ROOT = Path(__file__).parents[1]
_spec = importlib.util.spec_from_file_location("endings", ROOT / "experiments" / "hfo" / "endings.py")
assert _spec is not None and _spec.loader is not None
endings = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(endings)


def _trial(ball, vel, off, dfn, outcome):
    return np.asarray(ball, float), np.asarray(vel, float), np.asarray(off, float), np.asarray(dfn, float), outcome


def _shot_trial(outcome, keeper_at_ball: bool):
    """An attacker at (30, 0) kicks the ball toward the goal at 2.5 m/cycle at cycle 1."""
    t = 8
    ball = np.zeros((t, 2))
    vel = np.zeros((t, 2))
    ball[0] = (30.5, 0.0)
    for k in range(1, t):
        vel[k] = (2.5 * 0.94 ** (k - 1), 0.0)
        ball[k] = ball[k - 1] + vel[k]
    off = np.tile([[30.0, 0.0]], (t, 1, 1))
    keeper = ball[-1] + (0.5, 0.0) if keeper_at_ball else (51.0, 5.0)
    dfn = np.tile([[keeper[0], keeper[1]], [20.0, 20.0]], (t, 1, 1))
    return _trial(ball, vel, off, dfn, outcome)


def test_endings_hand_worked():
    caught = _shot_trial("CAPTURED", keeper_at_ball=True)
    assert endings.classify(*caught) == "CAPTURED-goalie-kick"
    assert endings.classify(*_shot_trial("GOAL", keeper_at_ball=False)) == "GOAL"
    # the shot: kicked from 22.5 m (ball at 30.5 the cycle before the kick... counted from it)
    np.testing.assert_allclose(endings.last_shot(caught[0], caught[1], caught[2]), 52.5 - 30.5)
    # a still ball taken by the field defender with the attacker 1 m away: a lost dribble
    t = 7
    ball = np.tile([[10.0, 0.0]], (t, 1))
    lost = _trial(ball, np.zeros((t, 2)), np.tile([[[9.0, 0.0]]], (t, 1, 1)),
                  np.tile([[[50.0, 0.0], [10.5, 0.0]]], (t, 1, 1)), "CAPTURED")  # fmt: skip
    assert endings.classify(*lost) == "CAPTURED-field-dribble"
    far = _trial(ball, np.zeros((t, 2)), np.tile([[[0.0, 0.0]]], (t, 1, 1)), lost[3], "CAPTURED")
    assert endings.classify(*far) == "CAPTURED-field-loose"
    # a shot wide of the post over the goal line; a ball dribbled over the touch line
    wide = _shot_trial("OUT", keeper_at_ball=False)
    wide[0][:, 1] = np.linspace(0.0, 9.0, len(wide[0]))
    assert endings.classify(*wide) == "OUT-goal-line-kick"
    side = _trial(np.tile([[20.0, 34.2]], (t, 1)), np.zeros((t, 2)), np.tile([[[20.0, 33.0]]], (t, 1, 1)),
                  lost[3], "OUT")  # fmt: skip
    assert endings.classify(*side) == "OUT-touch-dribble"
    assert endings.out_line([-0.3, 10.0]) == "halfway"
    s = endings.summarise([caught, _shot_trial("GOAL", keeper_at_ball=False), lost])
    assert s["trials"] == 3 and abs(sum(s["endings"].values()) - 1.0) < 1e-12
    assert s["shots"] == [{"from_m": 20.0, "to_m": 25.0, "shots": 2, "goal": 0.5, "goalie": 0.5}]


def test_hfo_logs_are_read(tmp_path):
    # the lines endings.py reads, in rcssserver's formats: (show T ((b) x y vx vy) ((side unum) type
    # state x y ...) ...) in the .rcg, "T,0\t(referee MODE)" in the .rcl
    shows = []
    for t in range(1, 7):
        x = 40.0 + t
        shows.append(f"(show {t} ((b) {x} 0 1 0) ((l 11) 0 0x1 {x - 0.5} 0 0 0 0 0 (v h 90)) "
                     "((r 1) 1 0x9 50 0 0 0 0 0 (v h 90)) ((r 2) 0 0x1 30 10 0 0 0 0 (v h 90)) "
                     "((l 7) 0 0 -10 -37 0 0))")  # fmt: skip
    (tmp_path / "run.rcg").write_text("ULG5\n" + "\n".join(shows) + "\n")
    (tmp_path / "run.rcl").write_text("0,0\t(referee play_on)\n3,0\t(referee IN_GAME-L11)\n5,0\t(referee GOAL-11)\n")
    trials = endings.hfo_trials(tmp_path, 1, 2)
    assert len(trials) == 1
    ball, vel, off, dfn, outcome = trials[0]
    assert outcome == "GOAL" and ball.shape == (5, 2) and off.shape == (5, 1, 2) and dfn.shape == (5, 2, 2)
    np.testing.assert_allclose(ball[:, 0], [41, 42, 43, 44, 45])
    np.testing.assert_allclose(dfn[0], [[50.0, 0.0], [30.0, 10.0]])  # the goalie first; player 7 (state 0) left out


@pytest.mark.slow  # the endings tool's batched program (HFO analysis, an experiment); its classifier is tested above
def test_batched_episodes_are_the_one_by_one_episodes():
    from dcdac_jax.soccer import make_env
    from dcdac_jax.soccer.episode import episodes_program, go_to_ball_and_shoot_policy, rollout_episode

    env = make_env("1v1")
    policy = go_to_ball_and_shoot_policy(1)
    keys = jax.random.split(jax.random.key(4), 2)
    length, frames, actions, _, outcome = jax.device_get(episodes_program(env, policy)(keys, env.default_params, 120))
    for i in range(2):
        ep = rollout_episode(env, policy, keys[i], max_steps=120)
        assert int(length[i]) == ep.length and int(outcome[i]) == ep.outcome
        # the same episode; vmapped kernels may round differently in the last place
        np.testing.assert_allclose(frames["ball"][i, : ep.length + 1], ep.ball, atol=1e-4)
        np.testing.assert_array_equal(actions[i, : ep.length], ep.actions)
