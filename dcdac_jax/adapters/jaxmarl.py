"""The simulator as a JaxMARL ``MultiAgentEnv`` (the ``jaxmarl`` extra: ``pip install dcdac-jax[jaxmarl]``).

One lane per call, as every JaxMARL environment: vmap it over lanes. Agents ``agent_0 ...`` are
the attackers (the defense is scripted), observations and rewards are dicts keyed by agent, dones
have ``__all__``; the episode ends for all agents at once. ``step`` is JaxMARL's own (``step_env``
here, then its auto-reset from a fresh ``reset``), so JaxMARL's wrappers (``LogWrapper``, ...)
run on it unchanged. Every one of the 12 actions is available at every step.

JaxMARL's conventions, which its baselines rely on: each agent's action is an integer of shape
``()`` or ``(1,)``; every ``infos`` leaf is per agent, shape ``[num_agents]`` in the agents' order
(a baseline reshapes each leaf of a batch of lanes to ``num_agents * num_envs`` actors):
``outcome`` (int32, see ``soccer.referee``), ``episode_length`` (int32, cycles so far),
``terminated``, ``truncated`` (bool, the same for every agent) and ``kick_fault`` (bool, this agent
kicked without the ball).

    from dcdac_jax.adapters.jaxmarl import HFOJaxMARL
    env = HFOJaxMARL("HFO-2v2-v0")
    obs, state = env.reset(key)
    obs, state, rewards, dones, infos = env.step(key, state, {a: 0 for a in env.agents})
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from dcdac_jax.adapters import missing_extra

try:
    from jaxmarl.environments.multi_agent_env import MultiAgentEnv
    from jaxmarl.environments.spaces import Box, Discrete
except ModuleNotFoundError as err:
    raise missing_extra(__name__, "jaxmarl", err) from err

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

    def _actions(self, actions) -> jax.Array:
        """The agents' actions as int32 ``[A]``; each must have shape ``()`` or ``(1,)``."""
        out = []
        for a in self.agents:
            x = jnp.asarray(actions[a])
            if x.shape not in ((), (1,)):
                raise ValueError(
                    f"{self.hfo.name}: the action of {a} must have shape () or (1,) (one lane; vmap over lanes), "
                    f"got {x.shape}"
                )
            out.append(x.reshape(()))
        return jnp.stack(out).astype(jnp.int32)

    def step_env(self, key, state, actions):
        obs, state, reward, terminated, truncated, info = self.hfo.step_env(
            key,
            state,  # pyright: ignore[reportArgumentType]  (jaxmarl types it as its base State)
            self._actions(actions),
            self.params,
        )
        done = terminated | truncated
        dones = {a: done for a in self.agents}
        dones["__all__"] = done
        per_agent = lambda x: jnp.broadcast_to(x, (self.num_agents,))
        infos = {
            "outcome": per_agent(info["outcome"]),
            "episode_length": per_agent(info["episode_length"]),
            "terminated": per_agent(terminated),
            "truncated": per_agent(truncated),
            "kick_fault": info["kick_fault"],
        }
        return self._split(obs), state, self._split(reward), dones, infos

    def get_obs(self, state):
        return self._split(observe(state, self.params, self.hfo.scenario))

    @partial(jax.jit, static_argnums=(0,))
    def get_avail_actions(self, state):
        del state
        return {a: jnp.ones((self.hfo.num_actions,), jnp.bool_) for a in self.agents}
