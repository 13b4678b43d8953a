"""The training state pytree and the per-chunk episode counters.

Both are pure pytrees of arrays (``flax.struct.dataclass``), so a state can be saved with any
array checkpointer, restored, sharded or vmapped.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from dcdac_jax.learn.beta import BetaState
from dcdac_jax.learn.policy_lag import PolicyLag
from dcdac_jax.rollout import Transition
from dcdac_jax.soccer.referee import GOAL, NUM_OUTCOMES

__all__ = ["EpisodeStats", "LearnBatch", "TrainState", "episode_stats"]


@struct.dataclass
class LearnBatch:
    """What one learner step trains on.

    Attributes:
        traj: the rollout, :class:`~dcdac_jax.rollout.Transition` ``[T, L, ...]``.
        last_obs: the observation after its last step, ``[L, A, D]``.
        demo: demonstration rows ``(obs, action, ret)`` (``[B, ...]``, or ``[S, B, ...]`` one batch
            per PPO minibatch step), None without demonstrations.
        beta_weight: the weight of the demonstration loss in eq. (7), float32 ``[]`` (stop-gradient).
    """

    traj: Transition
    last_obs: jax.Array
    demo: Any = None
    beta_weight: Any = None


@struct.dataclass
class EpisodeStats:
    """Counters of the episodes that ended in one reporting window (one chunk).

    Attributes:
        goals, episodes: int32 ``[]``.
        worker_goals, worker_episodes: int32 ``[W]``, the same per worker (block of lanes).
        return_sum: float32 ``[A]``, sum over ended episodes of each attacker's episode return.
        length_sum: int32 ``[]``, sum of the ended episodes' lengths (cycles).
        outcome_counts: int32 ``[NUM_OUTCOMES]``, ended episodes by outcome code.
    """

    goals: jax.Array
    episodes: jax.Array
    worker_goals: jax.Array
    worker_episodes: jax.Array
    return_sum: jax.Array
    length_sum: jax.Array
    outcome_counts: jax.Array

    @classmethod
    def zeros(cls, num_workers: int, num_agents: int) -> EpisodeStats:
        return cls(
            goals=jnp.zeros((), jnp.int32),
            episodes=jnp.zeros((), jnp.int32),
            worker_goals=jnp.zeros((num_workers,), jnp.int32),
            worker_episodes=jnp.zeros((num_workers,), jnp.int32),
            return_sum=jnp.zeros((num_agents,), jnp.float32),
            length_sum=jnp.zeros((), jnp.int32),
            outcome_counts=jnp.zeros((NUM_OUTCOMES,), jnp.int32),
        )

    def __add__(self, other: EpisodeStats) -> EpisodeStats:
        return jax.tree.map(lambda a, b: a + b, self, other)


def episode_stats(traj: Transition, ep_return: jax.Array, num_workers: int):
    """Counters of the episodes that end in a rollout ``traj [T, L]``, and the running returns.

    ``ep_return`` float32 ``[L, A]`` is each lane's return so far at the start of the rollout;
    returns ``(EpisodeStats, ep_return after the rollout)``. Lanes are split into ``num_workers``
    contiguous blocks for the per-worker counts. Cycle by cycle (a ``lax.scan``), in the order the
    rewards arrived.
    """
    lanes, agents = ep_return.shape
    W, Lw = num_workers, lanes // num_workers

    def step(carry, tr):
        ep_ret, stats = carry
        done = tr.terminated | tr.truncated
        ep_ret = ep_ret + tr.reward
        goal = done & (tr.outcome == GOAL)
        done_i, goal_i = done.astype(jnp.int32), goal.astype(jnp.int32)
        outcome = jnp.where(done, tr.outcome, 0)
        stats = EpisodeStats(
            goals=stats.goals + goal_i.sum(),
            episodes=stats.episodes + done_i.sum(),
            worker_goals=stats.worker_goals + goal_i.reshape(W, Lw).sum(1),
            worker_episodes=stats.worker_episodes + done_i.reshape(W, Lw).sum(1),
            return_sum=stats.return_sum + jnp.where(done[:, None], ep_ret, 0.0).sum(0),
            length_sum=stats.length_sum + jnp.where(done, tr.episode_length, 0).sum().astype(jnp.int32),
            outcome_counts=stats.outcome_counts + jnp.zeros((NUM_OUTCOMES,), jnp.int32).at[outcome].add(done_i),
        )
        ep_ret = jnp.where(done[:, None], 0.0, ep_ret)
        return (ep_ret, stats), None

    fields = Transition(
        obs=None,
        action=None,
        reward=traj.reward,
        terminated=traj.terminated,
        truncated=traj.truncated,
        outcome=traj.outcome,
        episode_length=traj.episode_length,
    )
    (ep_ret, stats), _ = jax.lax.scan(step, (ep_return, EpisodeStats.zeros(W, agents)), fields)
    return stats, ep_ret


class TrainState(struct.PyTreeNode):
    """Everything that evolves during training.

    Attributes:
        params: network variables, leaves ``[P, ...]`` (``P = A``, or 1 with ``share_params``).
        opt_state: optax state of ``chain(clip_by_global_norm, adam)``.
        lag: :class:`PolicyLag` ring buffer of the last ``policy_lag`` parameter snapshots.
        beta: :class:`BetaState` of the beta controller (scalars).
        env_state: batched environment state, leaves ``[L, ...]``.
        obs: float32 ``[L, A, D]``, current observations.
        ep_return: float32 ``[L, A]``, return so far of each lane's running episode.
        key: uint32 raw PRNG key data (``jax.random.key_data`` layout).
        update: int32, updates done so far.
        env_steps: int32, lane-steps done so far.
        stats: :class:`EpisodeStats` of the current reporting window.
    """

    params: Any
    opt_state: Any
    lag: PolicyLag
    beta: BetaState
    env_state: Any
    obs: jax.Array
    ep_return: jax.Array
    key: jax.Array
    update: jax.Array
    env_steps: jax.Array
    stats: EpisodeStats
