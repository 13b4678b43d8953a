"""Programs that must agree bit for bit, compiled as users' runs compile them.

Each pair here is two compiled programs of the same arithmetic: ``Env.step_lanes`` (gathered
branches) against ``vmap(Env.step)``, and ``Env.step`` against ``Env.step_env`` plus the reset.
They agree exactly with the code generation of users' runs, not with the tests'
faster-compiling one, so the ``users_codegen`` tests of this file run together in one child
process compiled as users' runs are (``tests/conftest.py``), in the heavy tier (``-m slow``:
they compile the default simulator's step three times with XLA's full optimisation). The
default tier holds their light twin: the same comparison of ``step_lanes`` with the suite's
flags, where the two programs round differently, the discrete outputs exact and the floats
to a tolerance.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dcdac_jax.rollout import reset_lanes
from dcdac_jax.soccer import make_env
from dcdac_jax.soccer.actions import GO_TO_BALL, SHOOT

USERS_CODEGEN = (pytest.mark.users_codegen, pytest.mark.slow)


def users_codegen(test):
    for mark in USERS_CODEGEN:
        test = mark(test)
    return test


def random_actions(key, n):
    return jax.random.randint(key, (n,), 0, 12, dtype=jnp.int32)


# ----------------------------------------------------------------------------- step_lanes
def _compare_lanes(env, lanes, steps, action_fn, seed=0, state_atol=0.0):
    """Run vmap(step) and step_lanes side by side; every output agrees (observations to float
    rounding: the two programs fuse the same arithmetic differently), states exactly (their
    float fields within ``state_atol``, integer and boolean ones exactly, where it is not 0)."""
    obs, st = reset_lanes(env, jax.random.key(seed), lanes)
    ref = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))
    new = jax.jit(env.step_lanes)
    p = env.default_params
    s_ref, s_new = st, st
    key = jax.random.key(seed + 1)
    ends, kick_lanes = 0, 0
    for t in range(steps):
        key, k1, k2 = jax.random.split(key, 3)
        keys = jax.random.split(k1, lanes)
        acts = action_fn(t, k2)
        r_ref, r_new = ref(keys, s_ref, acts, p), new(keys, s_new, acts, p)
        for a, b in zip(jax.tree.leaves(r_ref), jax.tree.leaves(r_new), strict=True):
            a, b = np.asarray(a), np.asarray(b)
            if a.dtype == np.float32:
                np.testing.assert_allclose(b, a, rtol=0, atol=max(1e-6, state_atol), err_msg=f"cycle {t}")
            else:
                np.testing.assert_array_equal(b, a, err_msg=f"cycle {t}")
        for a, b in zip(jax.tree.leaves(r_ref[1]), jax.tree.leaves(r_new[1]), strict=True):
            a, b = np.asarray(a), np.asarray(b)
            if state_atol and a.dtype == np.float32:
                np.testing.assert_allclose(b, a, rtol=0, atol=state_atol, err_msg=f"state, cycle {t}")
            else:
                np.testing.assert_array_equal(b, a, err_msg=f"state, cycle {t}")
        s_ref, s_new = r_ref[1], r_new[1]
        ends += int(np.sum(np.asarray(r_ref[3] | r_ref[4])))
        attackers = np.asarray(s_ref.player_pos)[:, : env.num_agents]
        near = np.linalg.norm(np.asarray(s_ref.ball_pos)[:, None] - attackers, axis=-1)
        kick_lanes = max(kick_lanes, int(np.sum(np.any(near <= p.kickable_area, axis=-1))))  # most in one cycle
    return ends, kick_lanes


@users_codegen
def test_step_lanes_equals_vmapped_step_with_random_actions():
    env = make_env("2v2")
    lanes = 128
    ends, kick_lanes = _compare_lanes(env, lanes, 80, lambda t, k: jax.random.randint(k, (lanes, 2), 0, 12))
    assert ends > 20 and kick_lanes > 0  # resets and kick searches happened, through the gathered branches


def _every_lane_ends_and_many_kick(state_atol=0.0):
    # a 4-cycle clock: all lanes truncate together (more than any gather size: the full branch);
    # chasing the ball then shooting puts many lanes in the kick search at once (2v2, as above:
    # the environment parameters are arguments of the compared programs, so both tests share them)
    env = make_env("2v2", max_trial_time=4, offense_offset_scale=0.0)  # attackers start on the ball
    lanes = 128
    actions = lambda t, k: jnp.full((lanes, 2), GO_TO_BALL if t % 3 else SHOOT, jnp.int32)
    ends, kick_lanes = _compare_lanes(env, lanes, 13, actions, state_atol=state_atol)
    assert ends >= 3 * lanes and kick_lanes > lanes // 4  # one cycle had more than the kick-search gather holds


@users_codegen
def test_step_lanes_when_every_lane_ends_and_every_lane_can_kick():
    _every_lane_ends_and_many_kick()


def test_step_lanes_is_the_vmapped_step_to_rounding_with_the_suites_flags():
    """The light twin of the two tests above: every output and state field of step_lanes and
    vmap(step) over the ending and kicking cycles, discrete ones exactly, floats within 1e-4."""
    _every_lane_ends_and_many_kick(state_atol=1e-4)


# ----------------------------------------------------------------------------- step_env
@users_codegen
def test_step_is_step_env_plus_reset():
    """Env.step = Env.step_env with the first half of split(key), then the reset of an ended lane;
    step_env alone keeps the terminal state: every state field exactly, the observations to
    float rounding (as for ``step_lanes`` above: the two programs fuse the same arithmetic
    differently). 2v2 on 128 lanes with a 4-cycle clock: ``step`` is the vmapped step compared
    above (the parameters are its arguments), ``step_env`` one more program."""
    env = make_env("2v2", max_trial_time=4)
    lanes, p = 128, env.default_params
    step = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))
    step_env = jax.jit(jax.vmap(env.step_env, in_axes=(0, 0, 0, None)))
    first_half = jax.vmap(lambda k: jax.random.split(k)[0])
    _, st = reset_lanes(env, jax.random.key(1), lanes)
    key = jax.random.key(100)
    ended = kept = 0
    for _ in range(9):
        key, k1, k2 = jax.random.split(key, 3)
        keys = jax.random.split(k1, lanes)
        act = random_actions(k2, lanes * 2).reshape(lanes, 2)
        obs, nst, r, te, tu, info = step(keys, st, act, p)
        obs_e, st_e, r_e, te_e, tu_e, info_e = step_env(first_half(keys), st, act, p)
        np.testing.assert_array_equal(r, r_e)
        np.testing.assert_array_equal(te, te_e)
        np.testing.assert_array_equal(tu, tu_e)
        assert set(info) == set(info_e) | {"final_obs"}
        np.testing.assert_array_equal(info["outcome"], info_e["outcome"])
        np.testing.assert_array_equal(info["episode_length"], info_e["episode_length"])
        np.testing.assert_allclose(info["final_obs"], obs_e, rtol=0, atol=1e-6)  # to float rounding, as above
        done = np.asarray(te | tu)
        # an ended lane: step_env keeps the terminal state, step resets it
        np.testing.assert_array_equal(np.asarray(st_e.time)[done], np.asarray(info_e["episode_length"])[done])
        assert np.all(np.asarray(st_e.time)[done] >= 1)
        assert np.all(np.asarray(nst.time)[done] == 0)
        np.testing.assert_array_equal(np.asarray(nst.episode)[done], np.asarray(st.episode)[done] + 1)
        assert np.all(np.any(np.asarray(obs)[done] != np.asarray(obs_e)[done], axis=(1, 2)))
        # a lane in play: the two agree on everything
        for a, b in zip(jax.tree.leaves(nst), jax.tree.leaves(st_e), strict=True):
            np.testing.assert_array_equal(np.asarray(a)[~done], np.asarray(b)[~done])
        np.testing.assert_allclose(np.asarray(obs)[~done], np.asarray(obs_e)[~done], rtol=0, atol=1e-6)
        ended, kept = ended + int(done.sum()), kept + int((~done).sum())
        st = nst
    assert ended >= 2 * lanes and kept >= 4 * lanes  # a 4-cycle clock over 9 cycles
