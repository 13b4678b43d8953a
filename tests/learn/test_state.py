"""Episode counters of a rollout (dcdac_jax/learn/state.py), hand-worked."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from dcdac_jax.learn.state import EpisodeStats, episode_stats
from dcdac_jax.rollout import Transition
from dcdac_jax.soccer import CAPTURED_BY_DEFENSE, GOAL, IN_PLAY, NUM_OUTCOMES, OUT_OF_TIME


def test_episode_stats_hand_worked():
    # T = 3 steps, L = 4 lanes in W = 2 workers (lanes 0-1, 2-3), A = 1 attacker
    reward = jnp.array([[1.0, 2.0, 0.5, 0.0], [1.0, 2.0, 0.5, 4.0], [1.0, 2.0, 0.5, 1.0]])[..., None]
    term = jnp.array([[False, True, False, False], [False, False, False, True], [True, False, False, False]])
    trunc = jnp.array([[False, False, False, False], [False, False, False, False], [False, False, True, False]])
    outcome = jnp.array(
        [
            [IN_PLAY, GOAL, IN_PLAY, IN_PLAY],
            [IN_PLAY, IN_PLAY, IN_PLAY, CAPTURED_BY_DEFENSE],
            [GOAL, IN_PLAY, OUT_OF_TIME, IN_PLAY],
        ]
    )
    length = jnp.array([[5, 7, 1, 2], [6, 1, 2, 3], [7, 2, 500, 1]])
    traj = Transition(
        obs=None, action=None, reward=reward, terminated=term, truncated=trunc, outcome=outcome, episode_length=length
    )
    ep_return0 = jnp.array([[10.0], [0.0], [0.0], [3.0]])  # returns so far when the rollout starts
    stats, ep_return = episode_stats(traj, ep_return0, num_workers=2)
    # ended: lane 1 at t0 (goal, return 2, length 7), lane 3 at t1 (captured, 3 + 0 + 4 = 7, length 3),
    # lane 0 at t2 (goal, 10 + 3 = 13, length 7), lane 2 at t2 (time, 1.5, length 500)
    assert int(stats.episodes) == 4 and int(stats.goals) == 2
    np.testing.assert_array_equal(stats.worker_episodes, [2, 2])
    np.testing.assert_array_equal(stats.worker_goals, [2, 0])
    np.testing.assert_allclose(stats.return_sum, [2.0 + 7.0 + 13.0 + 1.5])
    assert int(stats.length_sum) == 7 + 3 + 7 + 500
    counts = np.zeros(NUM_OUTCOMES, int)
    counts[[GOAL, CAPTURED_BY_DEFENSE, OUT_OF_TIME]] = [2, 1, 1]
    np.testing.assert_array_equal(stats.outcome_counts, counts)
    # running returns after the rollout: lanes 0, 2 just ended; lane 1 restarted at t1; lane 3 at t2
    np.testing.assert_allclose(ep_return[:, 0], [0.0, 4.0, 0.0, 1.0])


def test_stats_add():
    a = EpisodeStats.zeros(2, 1)
    b = a.replace(goals=jnp.int32(3), worker_goals=jnp.array([1, 2], jnp.int32))
    c = b + b
    assert int(c.goals) == 6 and c.worker_goals.tolist() == [2, 4] and int(c.episodes) == 0
