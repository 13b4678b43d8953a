"""Actor-critic network for independent attackers.

Each attacker owns a copy of :class:`ActorCritic`. The copies are stored as one params pytree
whose leaves carry a leading *agent axis* ``[A, ...]`` and the network is ``vmap``-ed over that
axis by :func:`apply_agents`.

Parameter sharing: with ``share=True`` :func:`init_agent_params` stores **one** copy with a
leading axis of size 1 (``[1, ...]``), and :func:`apply_agents` applies that copy to all
agents' rows at once (one ``[B * A, D]`` product per layer). Every consumer of the params (optimiser,
policy-lag buffer, checkpoints) therefore sees the same ``[P, ...]`` layout with ``P in {1, A}``.
"""

from __future__ import annotations

import math
from typing import Any

import distrax
import flax.linen as nn
import jax
import jax.numpy as jnp

Params = Any


class ActorCritic(nn.Module):
    """Shared FC+ReLU torso, a policy head (logits) and a scalar value head.

    Orthogonal initialisation: gain sqrt(2) for the torso, 0.01 for the policy head (near-uniform
    initial policy), 1.0 for the value head; biases zero.

    Call: ``obs [..., D] -> (logits [..., num_actions], value [...])``.
    """

    hidden: tuple[int, ...] = (256, 256)
    num_actions: int = 12

    @nn.compact
    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        x = obs.astype(jnp.float32)
        for i, width in enumerate(self.hidden):
            x = nn.Dense(
                width,
                kernel_init=nn.initializers.orthogonal(math.sqrt(2.0)),
                bias_init=nn.initializers.zeros,
                name=f"torso_{i}",
            )(x)
            x = nn.relu(x)
        logits = nn.Dense(
            self.num_actions,
            kernel_init=nn.initializers.orthogonal(0.01),
            bias_init=nn.initializers.zeros,
            name="policy",
        )(x)
        value = nn.Dense(
            1,
            kernel_init=nn.initializers.orthogonal(1.0),
            bias_init=nn.initializers.zeros,
            name="value",
        )(x)
        return logits, value[..., 0]


def num_param_copies(params: Params) -> int:
    """Size ``P`` of the leading agent axis of a params pytree (``A``, or 1 when shared)."""
    leaves = jax.tree_util.tree_leaves(params)
    if not leaves:
        raise ValueError("params pytree has no leaves")
    return int(leaves[0].shape[0])


def init_agent_params(key: jax.Array, net: ActorCritic, num_agents: int, obs_dim: int, share: bool = False) -> Params:
    """Initialise per-agent parameters with a leading agent axis.

    Args:
        key: PRNG key.
        net: the (unbound) module.
        num_agents: number of attackers ``A``.
        obs_dim: observation size ``D``.
        share: if False (default, independent learners), ``A`` independently initialised copies
            stacked on axis 0 (``[A, ...]``). If True, one copy with leading axis 1
            (``[1, ...]``), broadcast to every agent by :func:`apply_agents`.

    Returns:
        The flax variables dict (``{"params": ...}``) with the leading axis added to every leaf.
    """
    if num_agents < 1:
        raise ValueError(f"num_agents must be >= 1, got {num_agents}")
    dummy = jnp.zeros((1, obs_dim), jnp.float32)
    n = 1 if share else num_agents
    keys = jax.random.split(key, n)
    return jax.vmap(lambda k: net.init(k, dummy))(keys)


def apply_agents(net: ActorCritic, params: Params, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Apply each agent's network to its own observations.

    Args:
        net: the module.
        params: variables with leading axis ``P`` where ``P == A`` (independent) or ``P == 1``
            (shared, broadcast to all agents).
        obs: ``[..., A, D]`` with any number of leading batch dims (e.g. ``[T, L, A, D]``).

    Returns:
        ``logits [..., A, num_actions]`` and ``value [..., A]``.
    """
    if obs.ndim < 2:
        raise ValueError(f"obs must be [..., A, D], got shape {obs.shape}")
    *lead, a, d = obs.shape
    p = num_param_copies(params)
    if p not in (1, a):
        raise ValueError(f"params have leading axis {p}, expected {a} (one copy per agent) or 1 (shared)")
    flat = obs.reshape((-1, a, d))  # [B, A, D]
    if p == a:
        fn = jax.vmap(net.apply, in_axes=(0, 1), out_axes=1)
        logits, value = fn(params, flat)
    else:  # shared copy: one product per layer over every agent's rows ([B * A, D])
        shared = jax.tree_util.tree_map(lambda x: x[0], params)
        logits, value = net.apply(shared, flat.reshape((-1, d)))
    logits, value = jnp.asarray(logits), jnp.asarray(value)
    return logits.reshape((*lead, a, logits.shape[-1])), value.reshape((*lead, a))


def log_prob_entropy(logits: jax.Array, actions: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Categorical log-probability of ``actions`` and the policy entropy.

    ``logits [..., N]``, ``actions [...]`` (int) -> ``(logp [...], entropy [...])``.
    """
    dist = distrax.Categorical(logits=logits)
    return jnp.asarray(dist.log_prob(actions)), jnp.asarray(dist.entropy())


def sample_actions(key: jax.Array, logits: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Sample actions from ``logits [..., N]``; returns ``(actions int32 [...], logp [...])``.

    The log-probabilities are the behaviour log-probs ``log mu(a|s)`` a worker records.
    """
    dist = distrax.Categorical(logits=logits)
    actions, logp = dist.sample_and_log_prob(seed=key)
    return jnp.asarray(actions).astype(jnp.int32), jnp.asarray(logp)
