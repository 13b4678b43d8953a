"""Hausknecht & Stone's shaped HFO reward (dcdac_jax/soccer/reward.py) through Env.step,
hand-worked from the reward's formula (proximity 1 - 2 d / D, kick bonus, ball-to-goal, goal)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from simtools import STEP, place

from dcdac_jax.soccer import GOAL, IN_PLAY, OUT_OF_TIME, deterministic, make_env

ENV2 = make_env("2v2")
ENV1 = make_env("1v0")
DP2 = deterministic(ENV2.default_params)
DP1 = deterministic(ENV1.default_params)
IDLE2 = jnp.array([11, 11], jnp.int32)  # SHOOT without the ball: no command
FAR2 = [[1.0, -33.0], [1.0, 33.0], [52.0, -33.0], [52.0, 33.0]]
D = 85.91  # max HFO distance: proximity = 1 - 2 d / D


def test_goal_reward_scorer_and_teammate():
    # last holder attacker 0, ball (51, 0) v (2.5, 0) crosses on this cycle; shaping deltas are 0
    # on the terminal cycle, so the reward is exactly 5 for the scorer and 1 for the teammate
    for holder, expect in ((0, [5.0, 1.0]), (1, [1.0, 5.0])):
        s = place(ENV2, DP2, [51.0, 0.0], [2.5, 0.0], players=FAR2, holder=jnp.int32(holder))
        _, _, r, te, tr, info = STEP(ENV2, jax.random.PRNGKey(0), s, IDLE2, DP2)
        assert int(info["outcome"]) == GOAL and bool(te)
        np.testing.assert_array_equal(r, expect)
        assert r.dtype == jnp.float32
    # sparse reward: 1 to every attacker for the goal
    s = place(ENV2, DP2, [51.0, 0.0], [2.5, 0.0], players=FAR2, holder=jnp.int32(0))
    _, _, r, _, _, info = STEP(ENV2, jax.random.PRNGKey(0), s, IDLE2, DP2.replace(sparse_reward=True))
    np.testing.assert_array_equal(r, [1.0, 1.0])


def test_sparse_reward_is_zero_without_goal():
    # attacker 0 drifts 0.5 m toward the ball: the shaped reward is positive, the sparse one 0
    s = place(
        ENV2,
        DP2,
        [30.0, 0.0],
        players=[[20.0, 0.0], [1.0, 33.0], [52.0, -33.0], [52.0, 33.0]],
        vel=[[0.5, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]],
    )
    _, _, r, _, _, info = STEP(ENV2, jax.random.PRNGKey(0), s, IDLE2, DP2.replace(sparse_reward=True))
    assert int(info["outcome"]) == IN_PLAY
    np.testing.assert_array_equal(r, [0.0, 0.0])
    _, _, r, _, _, _ = STEP(ENV2, jax.random.PRNGKey(0), s, IDLE2, DP2)
    # nobody holds the ball: r_move = d(proximity) = 2 * 0.5 / 85.91 = 0.0116401; teammate at rest: 0
    np.testing.assert_allclose(r, [2 * 0.5 / D, 0.0], atol=1e-6)


def test_ball_to_goal_shaping_for_holder_and_teammate():
    # holder attacker 0 at (1, -33), ball (30, 0) rolling 1 m toward goal (v (1, 0)), nobody near.
    # ball-goal 22.5 -> 21.5 m: -3 * d(2 d / D) = 3 * 2 * 1 / 85.91 = 0.0698405
    # attacker 0's own ball distance sqrt(29^2 + 33^2) = 43.93177 -> sqrt(30^2 + 33^2) = 44.59821:
    # d(proximity) = -2 * 0.66644 / 85.91 = -0.0155149; total 0.0543257
    # attacker 1: a teammate holds; with its kickable bonus already paid it gets 0.2 of the
    # ball-goal term (0.0139681), without it 0
    d0 = math.hypot(29, 33)
    d1 = math.hypot(30, 33)
    r0 = 3 * 2 * 1.0 / D - 2 * (d1 - d0) / D
    for bonus1, r1 in ((False, 0.0), (True, 0.2 * 3 * 2 * 1.0 / D)):
        s = place(
            ENV2,
            DP2,
            [30.0, 0.0],
            [1.0, 0.0],
            players=FAR2,
            holder=jnp.int32(0),
            got_kick_bonus=jnp.array([True, bonus1]),
        )
        _, s2, r, _, _, info = STEP(ENV2, jax.random.PRNGKey(0), s, IDLE2, DP2)
        assert int(info["outcome"]) == IN_PLAY
        np.testing.assert_allclose(s2.ball_pos, [31.0, 0.0], atol=1e-6)
        np.testing.assert_allclose(r, [r0, r1], atol=2e-6)
    assert r0 == pytest.approx(0.0543257, abs=1e-6)


def test_first_kickable_bonus_paid_once_per_episode():
    # 1v0, ball at rest at (30, 0); attacker at (28.8, 0) drifting at 0.5 m/cycle, AUTOPASS (8)
    # (no teammate: nothing happens)
    act = jnp.array([8], jnp.int32)
    s = place(ENV1, DP1, [30.0, 0.0], players=[[28.8, 0.0]], vel=[[0.5, 0.0]])
    # cycle 1: 1.2 -> 0.7 m, kickable: d(prox) = 2 * 0.5 / D plus the bonus 1
    _, s, r, _, _, info = STEP(ENV1, jax.random.PRNGKey(0), s, act, DP1)
    np.testing.assert_allclose(r, [1.0 + 2 * 0.5 / D], atol=1e-6)
    assert bool(s.got_kick_bonus[0]) and int(s.holder) == 0 and bool(info["kick_fault"][0])
    # cycle 2: drifts 0.2 more (0.5 m from the ball), still kickable: no new bonus
    _, s, r, _, _, _ = STEP(ENV1, jax.random.PRNGKey(1), s, act, DP1)
    np.testing.assert_allclose(r, [2 * 0.2 / D], atol=1e-6)
    # move the attacker 5 m away (kickable -1), then back to 1.2 m drifting in: kickable -1 -> +1
    # again, but the bonus was already paid this episode
    s = s.replace(player_pos=jnp.array([[25.0, 0.0]]), player_vel=jnp.zeros((1, 2)))
    _, s, r, _, _, _ = STEP(ENV1, jax.random.PRNGKey(2), s, act, DP1)
    np.testing.assert_allclose(r, [-2 * 4.5 / D], atol=1e-6)  # prox(5.0) - prox(0.5)
    s = s.replace(player_pos=jnp.array([[28.8, 0.0]]), player_vel=jnp.array([[0.5, 0.0]]))
    _, s, r, _, _, _ = STEP(ENV1, jax.random.PRNGKey(3), s, act, DP1)
    np.testing.assert_allclose(r, [2 * 4.3 / D], atol=1e-6)  # prox(0.7) - prox(5.0), no bonus
    assert bool(s.got_kick_bonus[0])
    # a new episode makes it available again
    s = s.replace(untouched=jnp.int32(101))
    _, s, _, te, _, info = STEP(ENV1, jax.random.PRNGKey(4), s.replace(player_pos=jnp.array([[5.0, 5.0]])), act, DP1)
    assert bool(te) and int(info["outcome"]) == OUT_OF_TIME
    assert not bool(s.got_kick_bonus[0])
