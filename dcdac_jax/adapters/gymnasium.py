"""The simulator as Gymnasium environments (the ``gymnasium`` extra: ``pip install dcdac-jax[gymnasium]``).

:class:`HFOSingleAgentEnv` is a ``gymnasium.Env`` over one lane with one attacker (1v0, 1v1,
1vN): observation ``Box(-1, 1, (obs_dim,), float32)``, action ``Discrete(12)``, no auto-reset
(``Env.step_env``; stepping an ended episode raises ``ResetNeeded``).

:class:`HFOVectorEnv` is a ``gymnasium.vector.VectorEnv`` over ``num_envs`` lanes of any
scenario, one jitted ``vmap(Env.step)`` per call. A lane is the whole offense: its observation is
``[A, obs_dim]`` (attacker order ``agent_0 ...``), its action ``MultiDiscrete([12] * A)`` (one
high-level action per attacker), its reward the *sum* over attackers of the simulator's
per-attacker rewards (``info["attacker_rewards"]`` ``[N, A]`` keeps them apart). Auto-reset is
Gymnasium's same-step mode (``metadata["autoreset_mode"] = AutoresetMode.SAME_STEP``): after a
step that ends a lane's episode, the returned observation of that lane is the fresh episode's
first one, the terminal observation is in ``info["final_obs"]`` and ``info["_final_obs"]`` marks
those lanes. Unlike ``SyncVectorEnv``, ``final_obs`` is one dense float32 array ``[N, A, obs_dim]``
(rows of lanes that did not end hold that step's observation), and the other keys describe the
step just taken in every lane (``outcome``, ``episode_length``, ``kick_fault`` ``[N, A]``,
``attacker_rewards``), each with an all-true ``_key`` mask.

Seeding: ``reset(seed=s)`` starts the key stream ``jax.random.key(s)`` (seeds of 2**32 and more
fold in their higher words); each reset and each step splits one key off the stream, so a seed
and a sequence of actions fix everything that follows, and ``reset()`` without a seed continues
the stream (drawn from ``np_random`` if no seed was ever given). Steps and resets are jitted once
per scenario and parameter set, and shared by all instances in the process.

    from dcdac_jax.adapters.gymnasium import make_single_agent_env, make_vector_env, register_gymnasium
    env = make_single_agent_env("HFO-1v0-v0")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    envs = make_vector_env("HFO-2v2-v0", num_envs=64)
    register_gymnasium()  # then gymnasium.make("dcdac/HFO-1v0-v0"), gymnasium.make_vec("dcdac/HFO-2v2-v0", 64)
"""

from __future__ import annotations

from typing import Any

import jax
import numpy as np

from dcdac_jax.adapters import missing_extra

try:
    import gymnasium
    from gymnasium.vector import AutoresetMode, VectorEnv
    from gymnasium.vector.utils import batch_space
except ModuleNotFoundError as err:
    raise missing_extra(__name__, "gymnasium", err) from err

from dcdac_jax.adapters.host import (  # noqa: F401  (RENDER_FPS, seed_key: re-exported)
    RENDER_FPS,
    STEP_INFO_KEYS,
    check_actions,
    gymnasium_space,
    lane_programs,
    on_device,
    seed_key,
    stream_key,
    to_host,
    vector_programs,
)
from dcdac_jax.soccer.params import SCENARIOS
from dcdac_jax.soccer.raster import render_rgb
from dcdac_jax.soccer.registry import env_id, make

__all__ = [
    "HFOSingleAgentEnv",
    "HFOVectorEnv",
    "make_single_agent_env",
    "make_vector_env",
    "register_gymnasium",
    "render_rgb",
]


def _check_render_mode(render_mode, modes) -> None:
    if render_mode is not None and render_mode not in modes:
        raise ValueError(f"render_mode must be None or one of {modes}, got {render_mode!r}")


# ------------------------------------------------------------------------------ single agent


class HFOSingleAgentEnv(gymnasium.Env):
    """One lane of a one-attacker scenario (``"HFO-1v0-v0"``, ``"1v1"``, ...) as a ``gymnasium.Env``.

    ``observation_space`` ``Box(-1, 1, (obs_dim,), float32)``, ``action_space`` ``Discrete(12)``;
    ``step`` returns the simulator's reward (float), ``terminated`` / ``truncated`` as the referee
    decides them (truncated: the ``max_trial_time`` clock) and ``info`` ``outcome`` (int, see
    ``soccer.referee``), ``episode_length`` (int), ``kick_fault`` (bool). ``overrides`` are
    ``EnvParams`` fields (and ``deterministic_mode``) as in ``make_env``; ``device`` a
    ``jax.Device`` to run on (default: JAX's; for one lane the CPU is usually the fastest).
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": RENDER_FPS}

    def __init__(self, scenario: str = "HFO-1v0-v0", render_mode: str | None = None, device=None, **overrides):
        self.hfo = make(scenario, **overrides)
        if self.hfo.num_agents != 1:
            raise ValueError(
                f"{env_id(self.hfo.name)} has {self.hfo.num_agents} attackers; HFOSingleAgentEnv takes one "
                "(1v0, 1v1, ...): use HFOVectorEnv or the PettingZoo adapter for teams"
            )
        _check_render_mode(render_mode, self.metadata["render_modes"])
        self.metadata = {**type(self).metadata, "name": env_id(self.hfo.name)}
        self.render_mode = render_mode
        self.observation_space = gymnasium_space(self.hfo.observation_space())
        self.action_space = gymnasium_space(self.hfo.action_space())
        self._device = device
        self._reset_fn, self._step_fn = lane_programs(self.hfo)
        self._key = None
        self._state = None
        self._ended = True

    @property
    def sim_state(self):
        """The current ``EnvState`` of the lane (device arrays; ``None`` before the first reset)."""
        return self._state

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """-> (obs float32 [obs_dim], {}). ``options`` are accepted and ignored."""
        super().reset(seed=seed)
        self._key = stream_key(self._key, seed, self.np_random, self._device)
        self._key, self._state, obs = self._reset_fn(self._key)
        self._ended = False
        return np.array(obs[0]), {}

    def step(self, action):
        """-> (obs float32 [obs_dim], reward float, terminated bool, truncated bool, info dict)."""
        if self._ended:
            raise gymnasium.error.ResetNeeded("the episode has ended (or never began): call reset() before step()")
        actions = check_actions(action, (1,), self.hfo.num_actions)
        self._key, self._state, out = self._step_fn(self._key, self._state, actions)
        obs, reward, terminated, truncated, info = to_host(out)
        self._ended = bool(terminated or truncated)
        info = {
            "outcome": int(info["outcome"]),
            "episode_length": int(info["episode_length"]),
            "kick_fault": bool(info["kick_fault"][0]),
        }
        return obs[0], float(reward[0]), bool(terminated), bool(truncated), info

    def render(self):
        """uint8 ``[H, W, 3]`` (:func:`render_rgb`) with ``render_mode="rgb_array"``, else ``None``."""
        if self.render_mode != "rgb_array" or self._state is None:
            return None
        return render_rgb(self.hfo, self._state)


# ------------------------------------------------------------------------------------ vector


class HFOVectorEnv(VectorEnv):
    """``num_envs`` auto-resetting lanes of a scenario as a ``gymnasium.vector.VectorEnv`` (same-step mode).

    Per lane: observation ``Box(-1, 1, (A, obs_dim), float32)``, action ``MultiDiscrete([12] * A)``,
    reward the sum over attackers; batched spaces add a leading ``num_envs`` axis. See the module
    docstring for ``info``. ``reset(options={"reset_mask": bool [N]})`` resets only those lanes.
    ``overrides`` and ``device`` as in :class:`HFOSingleAgentEnv`.
    """

    metadata: dict[str, Any] = {
        "render_modes": ["rgb_array"],
        "render_fps": RENDER_FPS,
        "autoreset_mode": AutoresetMode.SAME_STEP,
    }

    def __init__(
        self,
        scenario: str = "HFO-2v2-v0",
        num_envs: int = 1,
        render_mode: str | None = None,
        device=None,
        **overrides,
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self.hfo = make(scenario, **overrides)
        _check_render_mode(render_mode, self.metadata["render_modes"])
        self.metadata = {**type(self).metadata, "name": env_id(self.hfo.name)}
        self.render_mode = render_mode
        self.num_envs = int(num_envs)
        a = self.hfo.num_agents
        self.single_observation_space = gymnasium_space(self.hfo.observation_space(), (a,))
        self.single_action_space = gymnasium_space(self.hfo.action_space(), (a,))
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._device = device
        self._reset_fn, self._reset_masked_fn, self._step_fn = vector_programs(self.hfo, self.num_envs)
        self._key = None
        self._state = None
        self._obs = None

    @property
    def sim_state(self):
        """The lanes' ``EnvState`` (device arrays, leading axis ``num_envs``; ``None`` before reset)."""
        return self._state

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """-> (obs float32 [N, A, obs_dim], {}). ``seed`` an int (one stream for all lanes) or None."""
        super().reset(seed=seed)
        self._key = stream_key(self._key, seed, self.np_random, self._device)
        mask = None if options is None else options.get("reset_mask")
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},)")
            if self._state is None:
                raise gymnasium.error.ResetNeeded("reset_mask needs a previous full reset()")
            self._key, self._state, self._obs = self._reset_masked_fn(self._key, self._state, self._obs, mask)
        else:
            self._key, self._state, self._obs = self._reset_fn(self._key)
        return np.array(self._obs), {}

    def step(self, actions):
        """``actions`` int [N, A] -> (obs [N, A, obs_dim] float32, rewards [N] float32, terminations [N]
        bool, truncations [N] bool, infos); ending lanes are already reset (same-step mode)."""
        if self._state is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        acts = check_actions(actions, (self.num_envs, self.hfo.num_agents), self.hfo.num_actions)
        self._key, self._state, out = self._step_fn(self._key, self._state, acts)
        self._obs = out[0]
        obs, reward, terminated, truncated, info = to_host(out)
        done = terminated | truncated
        every = np.ones((self.num_envs,), np.bool_)
        infos: dict[str, Any] = {}
        for name in (*STEP_INFO_KEYS, "attacker_rewards"):
            infos[name] = info[name]
            infos[f"_{name}"] = every.copy()
        infos["final_obs"] = info["final_obs"]
        infos["_final_obs"] = done
        return obs, reward, terminated, truncated, infos

    def render(self):
        """A tuple of uint8 ``[H, W, 3]`` frames, one per lane, with ``render_mode="rgb_array"``."""
        if self.render_mode != "rgb_array" or self._state is None:
            return None
        host = jax.device_get(self._state)
        return tuple(render_rgb(self.hfo, jax.tree.map(lambda x: x[i], host)) for i in range(self.num_envs))


# --------------------------------------------------------------------------------- factories


def make_single_agent_env(scenario_or_id: str = "HFO-1v0-v0", **overrides) -> HFOSingleAgentEnv:
    """:class:`HFOSingleAgentEnv` of a one-attacker scenario (versioned id or ``"1v1"``-style name)."""
    return HFOSingleAgentEnv(scenario_or_id, **overrides)


def make_vector_env(scenario_or_id: str = "HFO-2v2-v0", num_envs: int = 64, **overrides) -> HFOVectorEnv:
    """:class:`HFOVectorEnv` of ``num_envs`` lanes (versioned id or scenario name)."""
    return HFOVectorEnv(scenario_or_id, num_envs, **overrides)


def register_gymnasium(namespace: str = "dcdac") -> list[str]:
    """Register the preset scenarios with Gymnasium as ``<namespace>/HFO-<n>v<m>-v0`` -> their ids.

    Every id has a vector entry point (``gymnasium.make_vec(id, num_envs)`` builds an
    :class:`HFOVectorEnv`); the one-attacker ids also an entry point for ``gymnasium.make``
    (:class:`HFOSingleAgentEnv`). Keyword arguments of ``make`` / ``make_vec`` are ``EnvParams``
    overrides. Ids already registered are left alone (calling it twice is harmless).
    """
    ids = []
    for name, sc in SCENARIOS.items():
        gid = f"{namespace}/{env_id(name)}"
        ids.append(gid)
        if gid in gymnasium.registry:
            continue
        gymnasium.register(
            gid,
            entry_point=f"{__name__}:HFOSingleAgentEnv" if sc.num_offense == 1 else None,
            vector_entry_point=f"{__name__}:HFOVectorEnv",
            kwargs={"scenario": name},
        )
    return ids
