"""Programs that must agree bit for bit, compiled as users' runs compile them.

Each pair here is two compiled programs of the same arithmetic: ``Env.step_lanes`` (gathered
branches) against ``vmap(Env.step)``, and ``Env.step`` against ``Env.step_env`` plus the reset.
They agree exactly with the code generation of users' runs, not with the tests'
faster-compiling one, so the ``users_codegen`` tests of this file run together in one child
process compiled as users' runs are (``tests/conftest.py``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from simtools import RESET, canon

from dcdac_jax.rollout import reset_lanes
from dcdac_jax.soccer import make_env
from dcdac_jax.soccer.actions import GO_TO_BALL, SHOOT

pytestmark = pytest.mark.users_codegen


def random_actions(key, n):
    return jax.random.randint(key, (n,), 0, 12, dtype=jnp.int32)


# ----------------------------------------------------------------------------- step_lanes
def _compare_lanes(env, lanes, steps, action_fn, seed=0):
    """Run vmap(step) and step_lanes side by side; every output agrees (observations to float
    rounding: the two programs fuse the same arithmetic differently), states exactly."""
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
                np.testing.assert_allclose(b, a, rtol=0, atol=1e-6, err_msg=f"cycle {t}")
            else:
                np.testing.assert_array_equal(b, a, err_msg=f"cycle {t}")
        for a, b in zip(jax.tree.leaves(r_ref[1]), jax.tree.leaves(r_new[1]), strict=True):
            np.testing.assert_array_equal(np.asarray(b), np.asarray(a), err_msg=f"state, cycle {t}")
        s_ref, s_new = r_ref[1], r_new[1]
        ends += int(np.sum(np.asarray(r_ref[3] | r_ref[4])))
        attackers = np.asarray(s_ref.player_pos)[:, : env.num_agents]
        near = np.linalg.norm(np.asarray(s_ref.ball_pos)[:, None] - attackers, axis=-1)
        kick_lanes = max(kick_lanes, int(np.sum(np.any(near <= p.kickable_area, axis=-1))))  # most in one cycle
    return ends, kick_lanes


def test_step_lanes_equals_vmapped_step_with_random_actions():
    env = make_env("2v2")
    lanes = 128
    ends, kick_lanes = _compare_lanes(env, lanes, 80, lambda t, k: jax.random.randint(k, (lanes, 2), 0, 12))
    assert ends > 20 and kick_lanes > 0  # resets and kick searches happened, through the gathered branches


def test_step_lanes_when_every_lane_ends_and_every_lane_can_kick():
    # a 4-cycle clock: all lanes truncate together (more than any gather size: the full branch);
    # chasing the ball then shooting puts many lanes in the kick search at once (2v2, as above:
    # the environment parameters are arguments of the compared programs, so both tests share them)
    env = make_env("2v2", max_trial_time=4, offense_offset_scale=0.0)  # attackers start on the ball
    lanes = 128
    actions = lambda t, k: jnp.full((lanes, 2), GO_TO_BALL if t % 3 else SHOOT, jnp.int32)
    ends, kick_lanes = _compare_lanes(env, lanes, 13, actions)
    assert ends >= 3 * lanes and kick_lanes > lanes // 4  # one cycle had more than the kick-search gather holds


# ----------------------------------------------------------------------------- step_env
def test_step_is_step_env_plus_reset():
    """Env.step = Env.step_env with the first half of split(key), then the reset of an ended lane;
    step_env alone keeps the terminal state."""
    env = make_env("1v1", max_trial_time=4)
    params = env.default_params
    step, step_env = jax.jit(env.step), jax.jit(env.step_env)
    _, st = RESET(env, jax.random.PRNGKey(1), params)
    st = canon(st)
    ended = 0
    for t in range(9):
        k = jax.random.PRNGKey(100 + t)
        act = random_actions(jax.random.PRNGKey(200 + t), 1)
        obs, nst, r, te, tu, info = step(k, st, act)
        obs_e, st_e, r_e, te_e, tu_e, info_e = step_env(jax.random.split(k)[0], st, act)
        np.testing.assert_array_equal(r, r_e)
        assert (bool(te), bool(tu)) == (bool(te_e), bool(tu_e))
        assert set(info) == set(info_e) | {"final_obs"}
        assert int(info["outcome"]) == int(info_e["outcome"]) and int(info["episode_length"]) == int(
            info_e["episode_length"]
        )
        np.testing.assert_array_equal(info["final_obs"], obs_e)
        if bool(te) or bool(tu):
            ended += 1
            assert int(st_e.time) == int(info_e["episode_length"]) >= 1  # not reset: the terminal state
            assert int(nst.time) == 0 and int(nst.episode) == int(st.episode) + 1  # reset by step
            assert not np.array_equal(np.asarray(obs), np.asarray(obs_e))
        else:
            for a, b in zip(jax.tree.leaves(nst), jax.tree.leaves(st_e)):
                np.testing.assert_array_equal(a, b)
            np.testing.assert_array_equal(obs, obs_e)
        st = nst
    assert ended >= 2  # a 4-cycle clock over 9 cycles
