"""The one transition record and the one rollout loop over auto-resetting lanes.

Training, evaluation, demonstration collection, the benchmarks and the tests all run
:func:`rollout`: a ``lax.scan`` over ``num_steps`` cycles of ``L`` lanes, each cycle a policy call
on the current observations followed by ``env.step_lanes`` (``vmap(env.step)``, auto-reset). It records one
:class:`Transition` per cycle, stacked time-major ``[T, L, ...]``; a demonstration dataset is a
saved batch of the same record (:mod:`dcdac_jax.demo.dataset`).

A *batched policy* is ``policy(key, env_state, obs [L, A, D]) -> (actions int32 [L, A], extras)``
with ``extras`` a dict of per-lane arrays stored on the transition (``logp`` and ``value`` of a
learning agent's behaviour policy, or nothing). :func:`lane_policy` lifts a one-lane policy
``(key, state, obs [A, D]) -> actions [A]`` (one key per lane) to that form.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from dcdac_jax.soccer import threefry
from dcdac_jax.soccer.eager import compiled_when_eager
from dcdac_jax.soccer.env import Env

__all__ = ["Transition", "check_lane_memory", "lane_policy", "reset_lanes", "rollout"]

BatchedPolicy = Callable[[jax.Array, Any, jax.Array], tuple[jax.Array, dict]]


@struct.dataclass
class Transition:
    """One cycle of a lane (leaves gain leading ``[T, L]`` axes in a rollout; jax arrays on
    device, numpy arrays in a loaded dataset).

    Attributes:
        obs: float32 ``[A, D]``, observation before acting.
        action: int32 ``[A]``.
        reward: float32 ``[A]``, shaped reward of the cycle.
        terminated, truncated: bool ``[]``; the cycle ended the episode (terminal state / time
            limit). The next transition of the lane is the first of a fresh episode.
        outcome: int32 ``[]``, the referee's code (``soccer.referee``: 0 IN_PLAY, 1 GOAL, ...).
        episode_length: int32 ``[]``, cycles of the episode so far, this one included.
        kick_fault: bool ``[A]``, a kick action without the ball (``None`` in datasets).
        final_obs: float32 ``[A, D]``, the observation after the cycle before any reset
            (``None`` in datasets).
        logp, value: float32 ``[A]``, behaviour log-probability of ``action`` and value, when
            the policy gives them (``None`` otherwise).
    """

    obs: Any
    action: Any
    reward: Any
    terminated: Any
    truncated: Any
    outcome: Any
    episode_length: Any = None
    kick_fault: Any = None
    final_obs: Any = None
    logp: Any = None
    value: Any = None

    @property
    def done(self) -> jax.Array:
        """bool: the cycle ended the episode (``terminated | truncated``)."""
        return self.terminated | self.truncated


def lane_policy(policy: Callable, lanes: int) -> BatchedPolicy:
    """A batched policy from a one-lane ``policy(key, state, obs) -> int32 [A]``: one key per lane
    (``jax.random.split(key, lanes)``), no extras."""
    vpol = jax.vmap(policy)

    def batched(key, env_state, obs):
        return vpol(jax.random.split(key, lanes), env_state, obs).astype(jnp.int32), {}

    return batched


def check_lane_memory(env: Env, lanes: int, steps: int, what: str = "--lanes", fraction: float = 0.5) -> None:
    """``ValueError`` unless ``lanes >= 1`` and a record of ``steps`` cycles of ``lanes`` lanes
    (observations twice: before acting and final) fits in ``fraction`` of the memory free now."""
    if not isinstance(lanes, int) or lanes < 1:
        raise ValueError(f"{what} must be an integer >= 1, got {lanes!r}")
    per_step = env.num_agents * (2 * env.obs_dim * 4 + 4 + 4 + 1) + 16  # obs, final_obs, action, reward, ...
    need = lanes * max(int(steps), 1) * per_step
    try:
        free = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return  # no way to tell on this platform
    if need > fraction * free:
        raise ValueError(
            f"{what} {lanes:,}: {steps} cycles of that many {env.name} lanes need about {need / 2**30:.1f} GiB, "
            f"more than {fraction:.0%} of the {free / 2**30:.1f} GiB free; use fewer lanes"
        )


@compiled_when_eager(static_argnums=(0, 2))
def reset_lanes(env: Env, key, lanes: int, params=None):
    """``lanes`` fresh episodes -> ``(obs [L, A, D], env_state [L])`` (keys ``split(key, lanes)``)."""
    params = env.default_params if params is None else params
    return jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(key, lanes), params)


def rollout(env: Env, policy: BatchedPolicy, env_params, env_state, obs, key, num_steps: int, step=None):
    """``num_steps`` cycles of every lane -> ``((env_state, obs), Transition [T, L, ...])``.

    ``step``: the batched step ``(keys [L], states, actions [L, A], env_params)``, by default
    ``env.step_lanes`` (the trainer passes it wrapped in ``shard_map`` on a device mesh).

    Each cycle splits its key (one of ``split(key, num_steps)``) into a policy key and a step
    key; the step key is split once per lane. Lanes auto-reset, so the returned
    ``(env_state, obs)`` continue the same lanes in a later call. Pure; the caller jits.
    """
    lanes = obs.shape[0]
    step = env.step_lanes if step is None else step

    def body(carry, k):
        env_state, obs = carry
        k_act, k_env = jax.random.split(k)
        actions, extras = policy(k_act, env_state, obs)
        nobs, nstate, reward, term, trunc, info = step(threefry.split(k_env, lanes), env_state, actions, env_params)
        tr = Transition(
            obs=obs,
            action=actions,
            reward=reward,
            terminated=term,
            truncated=trunc,
            outcome=info["outcome"],
            episode_length=info["episode_length"],
            kick_fault=info["kick_fault"],
            final_obs=info["final_obs"],
            **extras,
        )
        return (nstate, nobs), tr

    return jax.lax.scan(body, (env_state, obs), jax.random.split(key, num_steps))
