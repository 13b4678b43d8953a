"""Tests for dcdac_jax.soccer.render: rollout shapes and ending, PNG and GIF output."""

from __future__ import annotations

import jax
import numpy as np
import pytest
from PIL import Image

from dcdac_jax.soccer import NUM_ACTIONS, make_env, render

MAX_STEPS = 20


@pytest.fixture(scope="module")
def episode():
    env = make_env("1v1")
    return render.rollout_episode(env, render.random_policy(env.num_agents), jax.random.PRNGKey(3), max_steps=MAX_STEPS)


def test_rollout_shapes_and_end(episode):
    t, p, a = episode.length, 2, 1
    assert 1 <= t <= MAX_STEPS
    assert (episode.num_offense, episode.num_defense, episode.num_players) == (1, 1, 2)
    assert episode.ball.shape == (t + 1, 2)
    assert episode.players.shape == (t + 1, p, 2)
    assert episode.body.shape == (t + 1, p)
    assert episode.actions.shape == (t, a) and episode.actions.dtype == np.int32
    assert episode.rewards.shape == (t, a)
    assert np.all((episode.actions >= 0) & (episode.actions < NUM_ACTIONS))
    assert np.all(np.isfinite(episode.players)) and np.all(np.isfinite(episode.ball))
    assert episode.outcome != 0 or episode.length == MAX_STEPS
    # one cycle moves nobody further than a kicked ball can travel (no auto-reset jump in the last frame)
    assert np.max(np.linalg.norm(np.diff(episode.players, axis=0), axis=-1)) < 3.0
    assert np.max(np.linalg.norm(np.diff(episode.ball, axis=0), axis=-1)) < 3.5
    # goalkeeper starts on the goal line
    np.testing.assert_allclose(episode.players[0, 1], [52.5, 0.0])


def test_rollout_stops_at_first_done():
    env = make_env("1v1", max_trial_time=5)
    ep = render.rollout_episode(env, render.random_policy(1), jax.random.PRNGKey(0), max_steps=50)
    assert ep.length <= 5 and ep.outcome != 0
    assert ep.ball.shape == (ep.length + 1, 2)


def test_plot_writes_png(episode, tmp_path):
    path = tmp_path / "ep.png"
    render.plot_episode(episode, path, title="test", dpi=40, figsize=(5.0, 6.0))
    assert path.stat().st_size > 0
    with Image.open(path) as im:
        assert im.format == "PNG"
        assert im.size == (200, 240)


def test_animate_writes_gif(episode, tmp_path):
    path = tmp_path / "ep.gif"
    render.animate_episode(episode, path, fps=10, dpi=30, figsize=(4.0, 4.8))
    assert path.stat().st_size > 0
    with Image.open(path) as im:
        assert im.format == "GIF"
        assert 1 < im.n_frames <= episode.length + 1  # Pillow may merge identical frames
