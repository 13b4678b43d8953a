"""The simulator as a PettingZoo ``ParallelEnv`` (the ``pettingzoo`` extra: ``pip install dcdac-jax[pettingzoo]``).

One lane of a scenario, numpy in and out. The agents ``agent_0 ... agent_{A-1}`` are the
attackers (the defense is scripted); every agent observes ``Box(-1, 1, (obs_dim,), float32)`` and
acts in ``Discrete(12)`` (the same space object on every call). ``step`` is ``Env.step_env`` (no
auto-reset): rewards are the simulator's per-attacker rewards, the episode ends for all agents at
once (``terminations`` / ``truncations`` as the referee decides them) and then every agent leaves
(``agents == []``) until ``reset``. Per-agent ``infos``: ``outcome`` (int, see ``soccer.referee``),
``episode_length`` (int), ``kick_fault`` (bool, this agent kicked without the ball).

Seeding as in :mod:`dcdac_jax.adapters.gymnasium`: ``reset(seed=s)`` starts the key stream
``jax.random.key(s)``, each reset and step splits a key off it; ``reset()`` continues the stream.

    from dcdac_jax.adapters.pettingzoo import parallel_env
    env = parallel_env("HFO-2v2-v0")
    obs, infos = env.reset(seed=0)
    while env.agents:
        obs, rewards, terminations, truncations, infos = env.step(
            {a: env.action_space(a).sample() for a in env.agents})
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dcdac_jax.adapters import missing_extra

try:
    from pettingzoo import ParallelEnv

    from dcdac_jax.adapters.host import (
        RENDER_FPS,
        check_actions,
        gymnasium_space,
        lane_programs,
        on_device,
        seed_key,
        to_host,
    )
except ModuleNotFoundError as err:  # pettingzoo, or the gymnasium that its extra installs too
    raise missing_extra(__name__, "pettingzoo", err) from err

from dcdac_jax.soccer.raster import render_rgb
from dcdac_jax.soccer.registry import env_id, make

__all__ = ["HFOParallelEnv", "parallel_env"]


class HFOParallelEnv(ParallelEnv):
    """One lane of half-field offense ``scenario`` (a versioned id like ``"HFO-2v2-v0"`` or ``"2v2"``).

    ``overrides`` are ``EnvParams`` fields (and ``deterministic_mode``) as in ``make_env``;
    ``render_mode`` ``None`` or ``"rgb_array"``; ``device`` a ``jax.Device`` to run on (default:
    JAX's; for one lane the CPU is usually the fastest).
    """

    metadata: dict[str, Any] = {"name": "HFO", "render_modes": ["rgb_array"], "render_fps": RENDER_FPS}

    def __init__(self, scenario: str = "HFO-2v2-v0", render_mode: str | None = None, device=None, **overrides):
        self.hfo = make(scenario, **overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.metadata = {**type(self).metadata, "name": env_id(self.hfo.name)}
        self.render_mode = render_mode
        self.possible_agents = list(self.hfo.agents)
        self.agents = []
        self.observation_spaces = {a: gymnasium_space(self.hfo.observation_space(a)) for a in self.possible_agents}
        self.action_spaces = {a: gymnasium_space(self.hfo.action_space(a)) for a in self.possible_agents}
        self._device = device
        self._reset_fn, self._step_fn = lane_programs(self.hfo)
        self._key = None
        self._state = None

    def observation_space(self, agent):
        """``Box(-1, 1, (obs_dim,), float32)``, the same object on every call."""
        return self.observation_spaces[agent]

    def action_space(self, agent):
        """``Discrete(12)``, the same object on every call."""
        return self.action_spaces[agent]

    @property
    def sim_state(self):
        """The current ``EnvState`` (device arrays; ``None`` before the first reset)."""
        return self._state

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        """-> (obs {agent: float32 [obs_dim]}, infos {agent: {}}). ``options`` are ignored."""
        if seed is not None:
            self._key = on_device(seed_key(seed), self._device)
        elif self._key is None:
            self._key = on_device(seed_key(int(np.random.SeedSequence().generate_state(1)[0])), self._device)
        self._key, self._state, obs = self._reset_fn(self._key)
        obs = np.array(obs)
        self.agents = list(self.possible_agents)
        return {a: obs[i] for i, a in enumerate(self.agents)}, {a: {} for a in self.agents}

    def step(self, actions: dict):
        """``actions`` {agent: int in [0, 12)} for every live agent -> (obs, rewards, terminations,
        truncations, infos), dicts keyed by agent; after an ending step ``agents`` is empty."""
        if not self.agents:
            raise RuntimeError("no live agents (the episode has ended or never began): call reset() before step()")
        missing = [a for a in self.agents if a not in actions]
        unknown = [a for a in actions if a not in self.agents]
        if missing or unknown:
            raise ValueError(f"actions must name every live agent {self.agents}; missing {missing}, unknown {unknown}")
        acts = check_actions([actions[a] for a in self.agents], (len(self.agents),), self.hfo.num_actions)
        self._key, self._state, out = self._step_fn(self._key, self._state, acts)
        obs, reward, terminated, truncated, info = to_host(out)
        term, trunc = bool(terminated), bool(truncated)
        outcome, length = int(info["outcome"]), int(info["episode_length"])
        agents = self.agents
        result = (
            {a: obs[i] for i, a in enumerate(agents)},
            {a: float(reward[i]) for i, a in enumerate(agents)},
            dict.fromkeys(agents, term),
            dict.fromkeys(agents, trunc),
            {
                a: {"outcome": outcome, "episode_length": length, "kick_fault": bool(info["kick_fault"][i])}
                for i, a in enumerate(agents)
            },
        )
        if term or trunc:
            self.agents = []
        return result

    def render(self):
        """uint8 ``[H, W, 3]`` with ``render_mode="rgb_array"`` (``adapters.gymnasium.render_rgb``), else ``None``."""
        if self.render_mode != "rgb_array" or self._state is None:
            return None
        return render_rgb(self.hfo, self._state)

    def close(self):
        pass


def parallel_env(scenario_or_id: str = "HFO-2v2-v0", **env_overrides) -> HFOParallelEnv:
    """:class:`HFOParallelEnv` of a scenario (versioned id or name); ``env_overrides`` are
    ``EnvParams`` fields, ``deterministic_mode``, ``render_mode`` or ``device``."""
    return HFOParallelEnv(scenario_or_id, **env_overrides)
