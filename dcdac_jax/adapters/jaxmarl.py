"""The simulator as a JaxMARL ``MultiAgentEnv`` (the ``jaxmarl`` extra: ``pip install dcdac-jax[jaxmarl]``).

One lane per call, as every JaxMARL environment: vmap it over lanes. Agents ``agent_0 ...`` are
the attackers (the defense is scripted), observations and rewards are dicts keyed by agent, dones
have ``__all__``; the episode ends for all agents at once. ``step`` is JaxMARL's own (``step_env``
here, then its auto-reset from a fresh ``reset``), so JaxMARL's wrappers (``LogWrapper``, ...)
run on it unchanged. Every one of the 12 actions is available at every step.

    from dcdac_jax.adapters.jaxmarl import HFOJaxMARL
    env = HFOJaxMARL("HFO-2v2-v0")
    obs, state = env.reset(key)
    obs, state, rewards, dones, infos = env.step(key, state, {a: 0 for a in env.agents})
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
from jaxmarl.environments.multi_agent_env import MultiAgentEnv
from jaxmarl.environments.spaces import Box, Discrete

from dcdac_jax.soccer.observe import observe
from dcdac_jax.soccer.registry import env_id, make

__all__ = ["HFOJaxMARL"]


class HFOJaxMARL(MultiAgentEnv):
    """Half-field offense ``name`` (a versioned id like ``"HFO-2v2-v0"`` or a scenario like
    ``"2v2"``), ``EnvParams`` overrides as keyword arguments."""

    def __init__(self, name: str = "HFO-2v2-v0", **overrides):
        self.hfo = make(name, **overrides)
        super().__init__(num_agents=self.hfo.num_agents)
        self.params = self.hfo.default_params
        self.agents = list(self.hfo.agents)
        self.observation_spaces = {a: Box(-1.0, 1.0, (self.hfo.obs_dim,)) for a in self.agents}
        self.action_spaces = {a: Discrete(self.hfo.num_actions) for a in self.agents}

    @property
    def name(self) -> str:
        return env_id(self.hfo.name)

    @property
    def agent_classes(self) -> dict:
        return {"attacker": list(self.agents)}

    def _split(self, x) -> dict:
        return {a: x[i] for i, a in enumerate(self.agents)}

    @partial(jax.jit, static_argnums=(0,))
    def reset(self, key):
        obs, state = self.hfo.reset(key, self.params)
        return self._split(obs), state

    def step_env(self, key, state, actions):
        acts = jnp.stack([jnp.asarray(actions[a]) for a in self.agents]).astype(jnp.int32)
        obs, state, reward, terminated, truncated, info = self.hfo.step_env(
            key,
            state,  # pyright: ignore[reportArgumentType]  (jaxmarl types it as its base State)
            acts,
            self.params,
        )
        done = terminated | truncated
        dones = {a: done for a in self.agents}
        dones["__all__"] = done
        infos = {
            "outcome": info["outcome"],
            "episode_length": info["episode_length"],
            "terminated": terminated,
            "truncated": truncated,
        }
        return self._split(obs), state, self._split(reward), dones, infos

    def get_obs(self, state):
        return self._split(observe(state, self.params, self.hfo.scenario))

    @partial(jax.jit, static_argnums=(0,))
    def get_avail_actions(self, state):
        del state
        return {a: jnp.ones((self.hfo.num_actions,), jnp.bool_) for a in self.agents}
