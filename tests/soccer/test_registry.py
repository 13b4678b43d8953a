"""Versioned environment ids (dcdac_jax/soccer/registry.py) and the spaces of the env."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dcdac_jax
from dcdac_jax.soccer import SIM_VERSION, env_id, make, registered_ids
from dcdac_jax.soccer.spaces import Box, Discrete


def test_ids_name_scenario_and_simulator_version():
    assert env_id("2v2") == f"HFO-2v2-v{SIM_VERSION}" == "HFO-2v2-v0"
    assert {"HFO-1v0-v0", "HFO-1v1-v0", "HFO-2v2-v0", "HFO-2v5-v0", "HFO-4v5-v0"} <= set(registered_ids())
    env = make("HFO-4v5-v0", max_trial_time=100)
    assert (env.name, env.num_agents, env.default_params.max_trial_time) == ("4v5", 4, 100)
    assert make("3v3").name == "3v3" and dcdac_jax.make("HFO-3v3-v0").name == "3v3"


@pytest.mark.parametrize("bad, match", [("HFO-2v2-v7", "simulator version 7"), ("HFO-2v2", "not an id"),
                                        ("HFO-twovtwo-v0", "not an id"), ("2x2", "scenario")])  # fmt: skip
def test_bad_ids(bad, match):
    with pytest.raises(ValueError, match=match):
        make(bad)


def test_spaces_per_agent():
    env = make("HFO-2v2-v0")
    assert env.agents == ("agent_0", "agent_1")
    obs_space, act_space = env.observation_space("agent_1"), env.action_space("agent_0")
    assert isinstance(obs_space, Box) and obs_space.shape == (85,) and (obs_space.low, obs_space.high) == (-1.0, 1.0)
    assert isinstance(act_space, Discrete) and act_space.n == 12
    assert env.observation_space() == obs_space  # the same for every agent
    with pytest.raises(ValueError, match="unknown agent"):
        env.action_space("agent_2")
    obs, _ = env.reset(jax.random.key(0))
    assert all(bool(obs_space.contains(o)) for o in obs)
    assert not bool(obs_space.contains(jnp.full((85,), 1.5))) and not bool(obs_space.contains(jnp.zeros(84)))
    draws = jax.vmap(act_space.sample)(jax.random.split(jax.random.key(1), 500))
    assert set(np.unique(np.asarray(draws)).tolist()) == set(range(12))
    assert bool(act_space.contains(11)) and not bool(act_space.contains(12)) and not bool(act_space.contains(-1))
    assert bool(obs_space.contains(obs_space.sample(jax.random.key(2))))


def test_step_info_keys():
    env = make("HFO-1v0-v0")
    obs, s = jax.jit(env.reset)(jax.random.key(0))
    _, _, _, te, tr, info = jax.jit(env.step)(jax.random.key(1), s, jnp.array([0], jnp.int32))
    assert {"terminated", "truncated", "final_obs", "outcome", "episode_length", "kick_fault"} <= set(info)
    assert bool(info["terminated"]) == bool(te) and bool(info["truncated"]) == bool(tr)
