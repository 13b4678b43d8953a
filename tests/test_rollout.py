"""The one rollout (dcdac_jax/rollout.py) against a hand-written loop of Env.step."""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np

from dcdac_jax.rollout import Transition, lane_policy, reset_lanes, rollout
from dcdac_jax.soccer import make_env
from dcdac_jax.soccer.actions import random_policy

ENV = make_env("1v1", max_trial_time=6)  # short episodes: some lanes end inside the rollout
LANES, STEPS = 4, 9


def test_rollout_equals_a_python_loop_of_env_step():
    params = ENV.default_params
    policy = lane_policy(random_policy(ENV.num_agents), LANES)
    obs0, st0 = reset_lanes(ENV, jax.random.key(0), LANES)
    (st_end, obs_end), tr = jax.jit(lambda s, o, k: rollout(ENV, policy, params, s, o, k, STEPS))(
        st0, obs0, jax.random.key(1)
    )
    chex.assert_shape(tr.obs, (STEPS, LANES, 1, ENV.obs_dim))
    chex.assert_shape((tr.action, tr.reward, tr.kick_fault), (STEPS, LANES, 1))
    chex.assert_shape((tr.terminated, tr.truncated, tr.outcome, tr.episode_length), (STEPS, LANES))
    assert tr.logp is None and tr.value is None  # a policy without extras stores none

    pol = jax.jit(jax.vmap(random_policy(ENV.num_agents)))
    step = jax.jit(jax.vmap(ENV.step))  # all lanes at once, one Python iteration per cycle
    obs, st = obs0, st0
    for t, k in enumerate(jax.random.split(jax.random.key(1), STEPS)):  # the documented key schedule
        k_act, k_env = jax.random.split(k)
        act = pol(jax.random.split(k_act, LANES), st, obs).astype(jnp.int32)
        nobs, nst, r, te, tu, info = step(jax.random.split(k_env, LANES), st, act)
        np.testing.assert_allclose(tr.obs[t], obs, rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(tr.action[t], act)
        np.testing.assert_allclose(tr.reward[t], r, rtol=1e-6, atol=1e-6)
        np.testing.assert_array_equal(tr.terminated[t], te)
        np.testing.assert_array_equal(tr.truncated[t], tu)
        np.testing.assert_array_equal(tr.outcome[t], info["outcome"])
        np.testing.assert_array_equal(tr.episode_length[t], info["episode_length"])
        np.testing.assert_allclose(tr.final_obs[t], info["final_obs"], rtol=1e-5, atol=1e-6)
        obs, st = nobs, nst
    np.testing.assert_allclose(obs_end, obs, rtol=1e-5, atol=1e-6)  # the carry continues the lanes
    np.testing.assert_array_equal(st_end.time, st.time)
    assert int(jnp.sum(tr.done)) > 0  # 9 cycles with a 6-cycle clock: every lane ended once


def test_extras_are_recorded_and_done_property():
    def policy(key, env_state, obs):
        a = jnp.zeros(obs.shape[:2], jnp.int32)
        return a, {"logp": jnp.full(obs.shape[:2], -1.5), "value": env_state.time[:, None].astype(jnp.float32)}

    obs0, st0 = reset_lanes(ENV, jax.random.key(2), LANES)
    _, tr = jax.jit(lambda s, o: rollout(ENV, policy, ENV.default_params, s, o, jax.random.key(3), STEPS))(st0, obs0)
    np.testing.assert_array_equal(tr.logp, -1.5)
    # the value extra saw the state before each cycle: time counts 0, 1, ... and restarts after an end
    time_before = np.asarray(tr.value[..., 0]).astype(int)
    np.testing.assert_array_equal(time_before[0], 0)
    ended = np.asarray(tr.done)
    np.testing.assert_array_equal(time_before[1:], np.where(ended[:-1], 0, time_before[:-1] + 1))
    assert isinstance(tr, Transition) and tr.done.dtype == jnp.bool_
