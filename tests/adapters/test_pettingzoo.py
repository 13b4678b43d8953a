"""The PettingZoo adapter (dcdac_jax/adapters/pettingzoo.py): PettingZoo's own API and seed tests,
and one episode against the simulator's ``step_env``."""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from pettingzoo.test import parallel_api_test, parallel_seed_test  # noqa: E402

from dcdac_jax.adapters.pettingzoo import HFOParallelEnv, parallel_env  # noqa: E402
from dcdac_jax.soccer import make  # noqa: E402

# short clocks: random attackers end episodes (terminated and truncated) inside the tests' cycles
SHORT = dict(max_trial_time=40, max_untouched_time=15)
SCENARIOS = ["HFO-2v2-v0", "HFO-1v1-v0"]


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_parallel_api_test_passes_without_warnings(scenario):
    env = parallel_env(scenario, **SHORT)
    assert env.metadata["name"] == scenario
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(env, num_cycles=100)
    assert [str(w.message) for w in caught] == []


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_parallel_seed_test_passes(scenario):
    parallel_seed_test(lambda: parallel_env(scenario, **SHORT), num_cycles=100)


def test_seeds_and_continued_streams():
    env = parallel_env("2v2", **SHORT)
    a, _ = env.reset(seed=1)
    b, _ = env.reset()  # continues the seed-1 stream
    c, _ = env.reset(seed=1)
    d, _ = env.reset()
    e, _ = env.reset(seed=2)
    for agent in env.possible_agents:
        np.testing.assert_array_equal(a[agent], c[agent])
        np.testing.assert_array_equal(b[agent], d[agent])
        assert not np.array_equal(a[agent], b[agent]) and not np.array_equal(a[agent], e[agent])
    big, _ = env.reset(seed=2**40 + 1)  # higher words are not dropped
    assert not np.array_equal(big["agent_0"], env.reset(seed=1)[0]["agent_0"])
    with pytest.raises(ValueError, match="non-negative"):
        env.reset(seed=-1)


def test_spaces_are_cached_and_outputs_typed():
    env = HFOParallelEnv("HFO-2v2-v0", render_mode="rgb_array", **SHORT)
    assert env.possible_agents == ["agent_0", "agent_1"] and env.agents == []
    for agent in env.possible_agents:
        assert env.observation_space(agent) is env.observation_space(agent)
        assert env.action_space(agent) is env.action_space(agent)
        assert env.observation_space(agent).shape == (env.hfo.obs_dim,)
        assert env.observation_space(agent).dtype == np.float32 and env.action_space(agent).n == 12
    obs, infos = env.reset(seed=0)
    assert infos == {"agent_0": {}, "agent_1": {}}
    obs, rew, term, trunc, infos = env.step({"agent_0": np.int64(10), "agent_1": 3})
    for agent in env.possible_agents:
        assert obs[agent].dtype == np.float32 and obs[agent] in env.observation_space(agent)
        assert type(rew[agent]) is float and type(term[agent]) is bool and type(trunc[agent]) is bool
        assert set(infos[agent]) == {"outcome", "episode_length", "kick_fault"}
        assert infos[agent]["episode_length"] == 1
    frame = env.render()
    assert frame is not None and frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    with pytest.raises(ValueError, match="missing"):
        env.step({"agent_0": 0})
    with pytest.raises(ValueError, match=r"\[0, 11\]"):
        env.step({"agent_0": 0, "agent_1": 12})


def test_episode_equals_the_simulator_and_agents_leave_at_the_end():
    """The adapter's documented key schedule replayed on ``Env.reset`` / ``Env.step_env``."""
    env = parallel_env("HFO-2v2-v0", **SHORT)
    sim = make("HFO-2v2-v0", **SHORT)
    ref_step = jax.jit(lambda k, s, a: sim.step_env(k, s, a))
    obs, _ = env.reset(seed=5)
    key, k = jax.random.split(jax.random.key(5))
    ref_obs, state = sim.reset(k)
    np.testing.assert_allclose(np.stack([obs[a] for a in env.possible_agents]), ref_obs, rtol=1e-6, atol=1e-6)
    rng = np.random.default_rng(0)
    for t in range(1, SHORT["max_trial_time"] + 1):
        acts = rng.integers(0, 12, size=2)
        obs, rew, term, trunc, infos = env.step(dict(zip(env.possible_agents, acts)))
        key, k = jax.random.split(key)
        ref_obs, state, ref_rew, ref_term, ref_trunc, ref_info = ref_step(k, state, jnp.asarray(acts, jnp.int32))
        for i, agent in enumerate(env.possible_agents):
            np.testing.assert_allclose(obs[agent], ref_obs[i], rtol=1e-5, atol=1e-6)
            np.testing.assert_allclose(rew[agent], ref_rew[i], rtol=1e-6, atol=1e-6)
            assert term[agent] == bool(ref_term) and trunc[agent] == bool(ref_trunc)
            assert infos[agent]["outcome"] == int(ref_info["outcome"])
            assert infos[agent]["episode_length"] == t
            assert infos[agent]["kick_fault"] == bool(ref_info["kick_fault"][i])
        if bool(ref_term) or bool(ref_trunc):
            break
        assert env.agents == env.possible_agents
    assert bool(ref_term) or bool(ref_trunc), "the short clock ends every episode"
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    env.reset()
    assert env.agents == env.possible_agents
