"""Tests for dcdac_jax.learn.demo_buffer: demonstration returns, incomplete episodes, device buffer, sampling."""

from __future__ import annotations

import types

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dcdac_jax.demo import dataset as dd
from dcdac_jax.learn.demo_buffer import (
    DemoBuffer,
    discounted_returns,
    incomplete_episode_mask,
    make_demo_buffer,
    pad_demo_buffers,
    pad_demo_rows,
    sample_demo,
)
from dcdac_jax.rollout import Transition

GAMMA = 0.9

# ----------------------------------------------------------------------------
# Hand-worked example 1: T=6, L=2, A=2, gamma=0.9.
#
# lane 0: terminated at t=2; episode t=3..5 never ends (incomplete trailing episode).
#   agent 0 rewards [1, 0, 2 | 0, 0, 1]
#     G2 = 2              G1 = 0 + .9*2 = 1.8      G0 = 1 + .9*1.8 = 2.62
#     G5 = 1              G4 = 0 + .9*1 = 0.9      G3 = 0 + .9*0.9 = 0.81
#   agent 1 rewards [0, 0, 0 | 0, 0, 10]
#     G2 = G1 = G0 = 0    (without the reset G2 would be .9*8.1 = 7.29)
#     G5 = 10             G4 = 9                   G3 = 8.1
# lane 1: terminated at t=1, truncated at t=5 (both episodes complete).
#   agent 0 rewards [3, -1 | 0, 0, 0, 5]
#     G1 = -1             G0 = 3 + .9*-1 = 2.1
#     G5 = 5  G4 = 4.5  G3 = 4.05  G2 = 3.645
#   agent 1 rewards [0, 0 | 0, 1, 0, 0]
#     G1 = G0 = 0         (without the reset G1 would be .9^2*1 = 0.81)
#     G5 = 0  G4 = 0  G3 = 1  G2 = 0.9
# ----------------------------------------------------------------------------

G6 = np.zeros((6, 2, 2))
G6[:, 0, 0] = [2.62, 1.8, 2, 0.81, 0.9, 1]
G6[:, 0, 1] = [0, 0, 0, 8.1, 9, 10]
G6[:, 1, 0] = [2.1, -1, 3.645, 4.05, 4.5, 5]
G6[:, 1, 1] = [0, 0, 0.9, 1, 0, 0]
INCOMPLETE6 = np.zeros((6, 2), bool)
INCOMPLETE6[3:, 0] = True
KEPT6 = [(0, 0), (0, 1), (1, 0), (1, 1), (2, 0), (2, 1), (3, 1), (4, 1), (5, 1)]  # time-major (t, lane)

# ----------------------------------------------------------------------------
# Hand-worked example 2 (the tiny record): T=4, L=2, A=1, gamma=0.9.
#
# lane 0: rewards [1, 2 | 4, 8], the episode ends at t=1 (mid-lane); t=2..3 never end.
#     G1 = 2              G0 = 1 + .9*2 = 2.8
#     G3 = 8              G2 = 4 + .9*8 = 11.2     (dropped from the buffer: unfinished)
#     (without the reset: G1 = 2 + .9*11.2 = 12.08, G0 = 11.872)
# lane 1: rewards [0.5, 0, -1, 2], truncated at t=3 (one complete episode, not bootstrapped).
#     G3 = 2   G2 = -1 + .9*2 = 0.8   G1 = 0 + .9*0.8 = 0.72   G0 = 0.5 + .9*0.72 = 1.148
# Kept rows, time-major: (0,0) (0,1) (1,0) (1,1) (2,1) (3,1) -> N = 8 - 2 = 6.
# ----------------------------------------------------------------------------

G4 = np.array([[2.8, 1.148], [2.0, 0.72], [11.2, 0.8], [8.0, 2.0]], np.float64)[..., None]  # [T, L, A]
KEPT4 = [(0, 0), (0, 1), (1, 0), (1, 1), (2, 1), (3, 1)]
RET4 = np.array([2.8, 1.148, 2.0, 0.72, 0.8, 2.0], np.float64)[:, None]  # [N, A]


@pytest.fixture
def record6() -> Transition:
    """Example 1 as a numpy Transition [6, 2, ...]; obs encode (t, lane, agent) and are all distinct."""
    T, L, A, D = 6, 2, 2, 3
    reward = np.zeros((T, L, A), np.float32)
    reward[:, 0, 0] = [1, 0, 2, 0, 0, 1]
    reward[:, 0, 1] = [0, 0, 0, 0, 0, 10]
    reward[:, 1, 0] = [3, -1, 0, 0, 0, 5]
    reward[:, 1, 1] = [0, 0, 0, 1, 0, 0]
    terminated = np.zeros((T, L), bool)
    terminated[2, 0] = terminated[1, 1] = True
    truncated = np.zeros((T, L), bool)
    truncated[5, 1] = True
    t, ln, a, d = np.meshgrid(*map(np.arange, (T, L, A, D)), indexing="ij")
    obs = (1000 * t + 100 * ln + 10 * a + d).astype(np.float32)
    action = (np.arange(T)[:, None, None] + np.arange(L)[None, :, None] + np.arange(A)[None, None, :]) % 4
    outcome = np.where(terminated, 1, np.where(truncated, 4, 0)).astype(np.int32)
    return Transition(
        obs=obs,
        action=action.astype(np.int32),
        reward=reward,
        terminated=terminated,
        truncated=truncated,
        outcome=outcome,
    )


def _tiny(end_lane0_by: str = "terminated") -> Transition:
    T, L = 4, 2  # A = 1 attacker, D = 2 observation entries
    t, ln = np.meshgrid(np.arange(T), np.arange(L), indexing="ij")
    obs = np.stack([t / 4, -ln / 2], axis=-1)[:, :, None, :].astype(np.float32)  # [T, L, 1, 2], in [-1, 1]
    action = (2 * t + ln)[:, :, None].astype(np.int32)  # 0..7, distinct per (t, lane)
    reward = np.array([[1, 0.5], [2, 0], [4, -1], [8, 2]], np.float32)[:, :, None]
    terminated = np.zeros((T, L), bool)
    truncated = np.zeros((T, L), bool)
    (terminated if end_lane0_by == "terminated" else truncated)[1, 0] = True
    truncated[3, 1] = True
    outcome = np.where(terminated, 1, np.where(truncated, 4, 0)).astype(np.int32)
    return Transition(
        obs=obs, action=action, reward=reward, terminated=terminated, truncated=truncated, outcome=outcome
    )


@pytest.fixture
def tiny_record() -> Transition:
    """Example 2 as a numpy Transition [4, 2, ...]."""
    return _tiny()


def _rows(x, kept):
    return np.stack([np.asarray(x)[t, lane] for t, lane in kept])


# ----------------------------------------------------------------------------
# Returns
# ----------------------------------------------------------------------------


def test_discounted_returns_hand_worked(record6):
    ret = discounted_returns(record6.reward, record6.done, GAMMA)
    assert ret.dtype == np.float32 and ret.shape == (6, 2, 2)
    np.testing.assert_allclose(ret, G6, rtol=1e-6, atol=1e-6)


def test_discounted_returns_tiny_hand_worked(tiny_record):
    ret = discounted_returns(tiny_record.reward, tiny_record.done, GAMMA)
    assert ret.dtype == np.float32 and ret.shape == (4, 2, 1)
    np.testing.assert_allclose(ret, G4, rtol=1e-6, atol=1e-7)


def test_discounted_returns_without_agent_axis(record6):
    ret = discounted_returns(record6.reward[:, :, 1], record6.done, GAMMA)
    assert ret.shape == (6, 2)
    np.testing.assert_allclose(ret, G6[:, :, 1], rtol=1e-6, atol=1e-6)


def test_discounted_returns_accumulate_in_float64():
    # gamma = 1, one episode, rewards [-1e8, 1e8, 1]: G0 = 1 exactly. Summed in float32 the 1 is
    # lost in G1 = 1e8 + 1 (float32 spacing at 1e8 is 8) and G0 would come out 0.
    reward = np.array([-1e8, 1e8, 1], np.float32)[:, None]
    done = np.array([False, False, True])[:, None]
    ret = discounted_returns(reward, done, 1.0)
    assert ret.dtype == np.float32
    assert ret[0, 0] == 1.0 and ret[2, 0] == 1.0


def test_discounted_returns_edge_gammas(record6):
    reward, done = record6.reward, record6.done
    np.testing.assert_array_equal(discounted_returns(reward, done, 0.0), reward)
    # gamma = 1: undiscounted reward-to-go within the episode.
    g1 = discounted_returns(reward, done, 1.0)
    assert g1[0, 0, 0] == 3 and g1[3, 0, 1] == 10 and g1[2, 1, 0] == 5 and g1[0, 1, 1] == 0


@pytest.mark.parametrize("gamma", [1.5, -0.1, float("nan")])
def test_discounted_returns_rejects_bad_gamma(record6, gamma):
    with pytest.raises(ValueError, match="gamma"):
        discounted_returns(record6.reward, record6.done, gamma)


def test_discounted_returns_rejects_bad_shapes(record6):
    with pytest.raises(ValueError, match="done"):
        discounted_returns(record6.reward, record6.done[:, :1], GAMMA)
    with pytest.raises(ValueError, match="done"):
        discounted_returns(record6.reward, record6.done[:-1], GAMMA)
    with pytest.raises(ValueError, match="reward"):
        discounted_returns(record6.reward[:, 0, 0], record6.done[:, 0], GAMMA)


def test_incomplete_episode_mask(record6, tiny_record):
    np.testing.assert_array_equal(incomplete_episode_mask(record6.done), INCOMPLETE6)
    want = np.zeros((4, 2), bool)
    want[2:, 0] = True
    np.testing.assert_array_equal(incomplete_episode_mask(tiny_record.done), want)
    # A lane that never ends an episode is entirely incomplete.
    assert incomplete_episode_mask(np.zeros((4, 1), bool)).all()
    # A done at the last step leaves nothing incomplete.
    done = np.zeros((4, 1), bool)
    done[-1] = True
    assert not incomplete_episode_mask(done).any()
    # The step that ends an episode belongs to it (complete); only the steps after the last end don't.
    np.testing.assert_array_equal(
        incomplete_episode_mask(np.array([[0], [1], [0], [1], [0]], bool))[:, 0], [False, False, False, False, True]
    )


def test_incomplete_episode_mask_rejects_bad_rank():
    with pytest.raises(ValueError, match="done"):
        incomplete_episode_mask(np.zeros(4, bool))
    with pytest.raises(ValueError, match="done"):
        incomplete_episode_mask(np.zeros((4, 2, 1), bool))


# ----------------------------------------------------------------------------
# Device buffer
# ----------------------------------------------------------------------------


@pytest.mark.parametrize("end_lane0_by", ["terminated", "truncated"])
def test_make_demo_buffer_tiny_hand_worked(end_lane0_by):
    rec = _tiny(end_lane0_by)
    buf = make_demo_buffer(rec, GAMMA)
    assert isinstance(buf, DemoBuffer)
    # 4 * 2 = 8 (step, lane) pairs minus lane 0's unfinished t=2, 3.
    assert buf.size == 6
    chex.assert_shape(buf.obs, (6, 1, 2))
    chex.assert_shape((buf.action, buf.ret), (6, 1))
    assert buf.obs.dtype == jnp.float32 and buf.action.dtype == jnp.int32 and buf.ret.dtype == jnp.float32
    # Exactly the rows of finished episodes, time-major: action 2 t + lane names the row.
    np.testing.assert_array_equal(np.asarray(buf.action)[:, 0], [0, 1, 2, 3, 5, 7])
    np.testing.assert_array_equal(np.asarray(buf.obs), _rows(rec.obs, KEPT4))
    np.testing.assert_allclose(np.asarray(buf.ret), RET4, rtol=1e-6, atol=1e-7)
    # Lane 0's unfinished rows (obs [t/4, 0] for t = 2, 3) are not in the buffer.
    for t in (2, 3):
        assert not (np.asarray(buf.obs)[:, 0] == rec.obs[t, 0, 0]).all(axis=-1).any()


def test_make_demo_buffer_drops_incomplete(record6):
    buf = make_demo_buffer(record6, GAMMA)
    # 6 * 2 = 12 (step, lane) pairs minus lane 0's 3 incomplete steps.
    assert buf.size == 9
    chex.assert_shape(buf.obs, (9, 2, 3))
    chex.assert_shape((buf.action, buf.ret), (9, 2))
    np.testing.assert_array_equal(np.asarray(buf.obs), _rows(record6.obs, KEPT6))
    np.testing.assert_array_equal(np.asarray(buf.action), _rows(record6.action, KEPT6))
    np.testing.assert_allclose(np.asarray(buf.ret), _rows(G6, KEPT6), rtol=1e-6, atol=1e-6)


def test_make_demo_buffer_drops_a_lane_that_never_ends(tiny_record):
    rec = tiny_record.replace(truncated=np.zeros_like(tiny_record.truncated))  # lane 1 never ends now
    buf = make_demo_buffer(rec, GAMMA)
    assert buf.size == 2
    np.testing.assert_array_equal(np.asarray(buf.action)[:, 0], [0, 2])  # (t=0, lane 0), (t=1, lane 0)
    np.testing.assert_allclose(np.asarray(buf.ret)[:, 0], [2.8, 2.0], rtol=1e-6)


def test_make_demo_buffer_from_a_loaded_dataset(tmp_path, tiny_record):
    meta = {"scenario": "1v1", "num_agents": 1, "obs_dim": 2, "num_actions": 8, "env_params": {}}
    ds = dd.load_dataset(dd.save_dataset(tmp_path / "tiny.npz", tiny_record, meta))
    buf = make_demo_buffer(ds.transitions, GAMMA)  # read-only host arrays
    assert buf.size == 6
    np.testing.assert_array_equal(np.asarray(buf.obs), _rows(tiny_record.obs, KEPT4))
    np.testing.assert_array_equal(np.asarray(buf.action)[:, 0], [0, 1, 2, 3, 5, 7])
    np.testing.assert_allclose(np.asarray(buf.ret), RET4, rtol=1e-6, atol=1e-7)


def test_make_demo_buffer_accepts_any_record_with_the_fields(tiny_record):
    # Device arrays, and no outcome / extra fields: only obs, action, reward, terminated, truncated.
    rec = types.SimpleNamespace(
        **{k: jnp.asarray(getattr(tiny_record, k)) for k in ("obs", "action", "reward", "terminated", "truncated")}
    )
    buf = make_demo_buffer(rec, GAMMA)
    assert buf.size == 6
    np.testing.assert_allclose(np.asarray(buf.ret), RET4, rtol=1e-6, atol=1e-7)


def test_make_demo_buffer_without_complete_episode_raises(tiny_record):
    rec = tiny_record.replace(
        terminated=np.zeros_like(tiny_record.terminated), truncated=np.zeros_like(tiny_record.truncated)
    )
    with pytest.raises(ValueError, match="no complete episode"):
        make_demo_buffer(rec, GAMMA)


def test_make_demo_buffer_rejects_bad_gamma(tiny_record):
    with pytest.raises(ValueError, match="gamma"):
        make_demo_buffer(tiny_record, 1.1)


# ----------------------------------------------------------------------------
# Sampling
# ----------------------------------------------------------------------------


def test_sample_demo_under_jit(tiny_record):
    buf = make_demo_buffer(tiny_record, GAMMA)
    B = 3000
    sample = jax.jit(sample_demo, static_argnames="batch_size")
    obs, action, ret = sample(jax.random.PRNGKey(0), buf, batch_size=B)
    chex.assert_shape(obs, (B, 1, 2))
    chex.assert_shape((action, ret), (B, 1))
    assert obs.dtype == jnp.float32 and action.dtype == jnp.int32 and ret.dtype == jnp.float32
    obs, action, ret = map(np.asarray, (obs, action, ret))
    buf_obs, buf_action, buf_ret = map(np.asarray, (buf.obs, buf.action, buf.ret))
    # Each sampled obs is exactly one buffer row, and action / ret come from the same row.
    match = (obs[:, None] == buf_obs[None]).all(axis=(2, 3))  # [B, N]
    assert (match.sum(axis=1) == 1).all()
    idx = match.argmax(axis=1)
    np.testing.assert_array_equal(action, buf_action[idx])
    np.testing.assert_array_equal(ret, buf_ret[idx])
    # Uniform with replacement: every row drawn, none wildly over-represented (expected 500 each).
    counts = np.bincount(idx, minlength=buf.size)
    assert counts.min() > 0 and counts.max() < 2 * B / buf.size
    # Different keys, different batches; same key, same batch (same shapes: no recompilation).
    obs2, _, _ = sample(jax.random.PRNGKey(1), buf, batch_size=B)
    obs3, _, _ = sample(jax.random.PRNGKey(0), buf, batch_size=B)
    assert not np.array_equal(obs, np.asarray(obs2))
    np.testing.assert_array_equal(obs, np.asarray(obs3))


def test_demo_buffer_goal_rate_counts_goals_of_ended_episodes(record6, tiny_record):
    # record6: three episodes end, two by GOAL (t=2 lane 0, t=1 lane 1), one by the time limit.
    assert float(make_demo_buffer(record6, GAMMA).goal_rate) == pytest.approx(2 / 3)
    # the rate is over ended episodes, not over steps: no goal at all gives 0
    none = record6.replace(outcome=np.where(record6.truncated | record6.terminated, 4, 0).astype(np.int32))
    assert float(make_demo_buffer(none, GAMMA).goal_rate) == 0.0
    # a record without outcomes has no known rate
    rec = types.SimpleNamespace(
        **{k: getattr(tiny_record, k) for k in ("obs", "action", "reward", "terminated", "truncated")}
    )
    assert make_demo_buffer(rec, GAMMA).goal_rate is None


def test_pad_demo_buffers_stacks_goal_rates(record6):
    a, b = (
        make_demo_buffer(record6, GAMMA),
        make_demo_buffer(record6.replace(outcome=np.zeros_like(record6.outcome)), GAMMA),
    )
    np.testing.assert_allclose(np.asarray(pad_demo_buffers([a, b]).goal_rate), [2 / 3, 0.0], rtol=1e-6)


def _random_buffer(rows: int, seed: int = 0) -> DemoBuffer:
    rng = np.random.default_rng(seed)
    return DemoBuffer(
        obs=jnp.asarray(rng.normal(size=(rows, 2, 3)), jnp.float32),
        action=jnp.asarray(rng.integers(0, 12, size=(rows, 2)), jnp.int32),
        ret=jnp.asarray(rng.normal(size=(rows, 2)), jnp.float32),
        goal_rate=jnp.float32(0.25),
    )


def test_padded_rows_draw_what_the_buffer_draws_and_share_one_program():
    traces = []

    @jax.jit
    def draw(key, buf):
        traces.append(None)  # once per distinct shape
        return sample_demo(key, buf, 64)

    bufs = [_random_buffer(rows, seed) for seed, rows in enumerate((5, 7, 8))]
    padded = [pad_demo_rows(b, block=8) for b in bufs]
    for b, p in zip(bufs, padded, strict=True):
        assert p.size == 8 and p.rows == b.size and int(p.count) == b.size and float(p.goal_rate) == 0.25
        np.testing.assert_array_equal(np.asarray(p.obs)[: b.size], np.asarray(b.obs))
        assert not np.asarray(p.obs)[b.size :].any()  # zero padding, never drawn
        for k in range(3):
            key = jax.random.key(k)
            for x, y in zip(draw(key, p), sample_demo(key, b, 64), strict=True):  # the unpadded draws
                np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert len(traces) == 1  # 5, 7 and 8 rows: one shape, one compiled program
    assert pad_demo_rows(bufs[0], block=4).size == 8 and pad_demo_rows(padded[0], block=8).size == 8
    # stacking padded buffers for a vmapped sweep keeps each one's rows in use, not its padding
    np.testing.assert_array_equal(np.asarray(pad_demo_buffers(padded).count), [5, 7, 8])
    with pytest.raises(ValueError, match="block must be an integer >= 1"):
        pad_demo_rows(bufs[0], block=0)
