"""The JaxMARL adapter (dcdac_jax/adapters/jaxmarl.py) is a real ``MultiAgentEnv``; JaxMARL's own
``LogWrapper`` runs on it unchanged, jitted and vmapped; the example training script runs."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("jaxmarl")
from jaxmarl.environments.multi_agent_env import MultiAgentEnv  # noqa: E402
from jaxmarl.environments.spaces import Box, Discrete  # noqa: E402
from jaxmarl.wrappers.baselines import LogWrapper  # noqa: E402

from dcdac_jax.adapters.jaxmarl import HFOJaxMARL  # noqa: E402
from dcdac_jax.soccer import make_env  # noqa: E402


def test_is_a_multi_agent_env_with_dict_api():
    env = HFOJaxMARL("HFO-2v2-v0")
    assert isinstance(env, MultiAgentEnv) and env.name == "HFO-2v2-v0"
    assert env.agents == ["agent_0", "agent_1"] and env.num_agents == 2
    assert env.agent_classes == {"attacker": ["agent_0", "agent_1"]}
    for a in env.agents:
        assert isinstance(env.observation_space(a), Box) and env.observation_space(a).shape == (85,)
        assert isinstance(env.action_space(a), Discrete) and env.action_space(a).n == 12
    obs, state = env.reset(jax.random.key(0))
    assert set(obs) == set(env.agents) and obs["agent_0"].shape == (85,)
    avail = env.get_avail_actions(state)
    assert set(avail) == set(env.agents) and bool(jnp.all(avail["agent_1"])) and avail["agent_1"].shape == (12,)
    obs, state, rewards, dones, infos = env.step(jax.random.key(1), state, {"agent_0": 3, "agent_1": 10})
    assert set(rewards) == set(env.agents) and set(dones) == {"agent_0", "agent_1", "__all__"}
    assert {"outcome", "episode_length", "terminated", "truncated"} <= set(infos)


def test_step_env_is_the_simulators_step_and_auto_reset_is_jaxmarls():
    env = HFOJaxMARL("1v1", max_trial_time=3)
    hfo = make_env("1v1", max_trial_time=3)
    obs, state = env.reset(jax.random.key(0))
    o2, s2, r2, d2, i2 = jax.jit(env.step_env)(jax.random.key(1), state, {"agent_0": jnp.int32(5)})
    o_ref, s_ref, r_ref, te, tr, _ = jax.jit(hfo.step_env)(jax.random.key(1), state, jnp.array([5], jnp.int32))
    np.testing.assert_array_equal(o2["agent_0"], o_ref[0])
    np.testing.assert_array_equal(r2["agent_0"], r_ref[0])
    # JaxMARL's step: after the 3-cycle clock ends the episode, the state is a fresh reset
    step = jax.jit(env.step)
    for t in range(3):
        obs, state, rew, dones, infos = step(jax.random.key(10 + t), state, {"agent_0": jnp.int32(11)})
    assert bool(dones["__all__"]) and bool(infos["truncated"]) and int(infos["episode_length"]) == 3
    assert int(state.time) == 0  # reset by JaxMARL's auto-reset


def test_log_wrapper_jitted_and_vmapped():
    env = LogWrapper(HFOJaxMARL("1v0", max_trial_time=5))
    lanes = 4
    obs, state = jax.vmap(env.reset)(jax.random.split(jax.random.key(0), lanes))
    step = jax.jit(jax.vmap(env.step))
    idle = {"agent_0": jnp.full((lanes,), 11, jnp.int32)}  # SHOOT without the ball: no command
    for t in range(5):
        obs, state, rew, dones, info = step(jax.random.split(jax.random.key(t + 1), lanes), state, idle)
    assert obs["agent_0"].shape == (lanes, 58)
    assert bool(jnp.all(dones["__all__"])) and bool(jnp.all(info["returned_episode"]))
    np.testing.assert_array_equal(info["returned_episode_lengths"], 5)  # the 5-cycle clock, every lane
    np.testing.assert_allclose(info["returned_episode_returns"][:, 0], state.returned_episode_returns[:, 0])


def test_example_training_script_runs():
    path = Path(__file__).parents[2] / "examples" / "jaxmarl_ippo.py"
    spec = importlib.util.spec_from_file_location("jaxmarl_ippo", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # flax modules are dataclasses: their module must be importable
    spec.loader.exec_module(mod)
    train = jax.jit(mod.make_train("HFO-1v0-v0", num_envs=4, num_steps=8, updates=3, max_trial_time=10))
    params, returns, episodes = train(jax.random.key(0))
    assert returns.shape == (3,) and bool(jnp.all(jnp.isfinite(returns)))
    assert float(episodes.sum()) >= 4 * 2  # 3 x 8 cycles of 4 lanes with a 10-cycle clock: 2 endings each
    assert all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree.leaves(params))
