"""Time-limit truncation: bootstrapping a cut episode from the value of its real final state.

A step that ends an episode by the time limit (truncated, not terminated) is not a terminal
state: its target gets ``gamma V(final_obs)`` added to the reward and is otherwise treated as
terminal (discount 0), so the cut episode is bootstrapped from its own final observation
instead of the reset observation that follows it in the trajectory.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from dcdac_jax.learn.networks import ActorCritic, apply_agents
from dcdac_jax.rollout import Transition

sg = jax.lax.stop_gradient

__all__ = ["bootstrapped_rewards", "final_values"]


def final_values(net: ActorCritic, params, traj: Transition) -> jax.Array:
    """``V(final_obs)`` ``[T, L, A]`` (stop-gradient), zeros when no step of ``traj`` is truncated.

    Only truncated steps read it and a 16-step trajectory rarely holds one, so the forward pass
    runs under ``lax.cond``.
    """

    def run():
        return sg(apply_agents(net, params, traj.final_obs)[1])

    return jax.lax.cond(
        jnp.any(traj.truncated & ~traj.terminated), run, lambda: jnp.zeros(traj.reward.shape, jnp.float32)
    )


def bootstrapped_rewards(traj: Transition, v_final: jax.Array, gamma: float):
    """Rewards and discounts ``[T, L, A]``: ``r + gamma V(final_obs)`` at truncated steps,
    discount ``gamma (1 - done)``."""
    term = traj.terminated[..., None]
    trunc = (traj.truncated & ~traj.terminated)[..., None]
    rewards = traj.reward + jnp.where(trunc, gamma * sg(v_final), 0.0)
    discounts = gamma * (1.0 - (term | trunc).astype(jnp.float32))
    discounts = jnp.broadcast_to(discounts, rewards.shape)
    return rewards, discounts
