"""Pure loss functions of the DCDAC learner and its baselines.

Equation numbers refer to the DCDAC paper (section 3).

Conventions:
  * Arrays are time-major ``[T, ...]`` (any trailing batch/agent dims); every loss reduces to a
    scalar.
  * ``mask`` is an optional float weight broadcastable to the per-element loss (1 = valid,
    0 = padding). Means are weighted means ``sum(w * x) / max(sum(w), 1)``; ``mask=None`` is a
    plain mean. An all-zero mask gives 0, never NaN.
  * Targets and advantages are wrapped in ``stop_gradient`` inside the losses, so the caller can
    pass values straight from the network.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

sg = jax.lax.stop_gradient

DEMO_ADVANTAGES = ("return_minus_value", "clipped_positive", "normalised_positive")


def weighted_mean(x: jax.Array, mask: jax.Array | None = None) -> jax.Array:
    """``sum(w x) / max(sum(w), 1)`` with ``w`` broadcast to ``x``; plain mean if ``mask`` is None."""
    if mask is None:
        return jnp.mean(x)
    w = jnp.broadcast_to(jnp.asarray(mask, x.dtype), x.shape)
    return jnp.sum(w * x) / jnp.maximum(jnp.sum(w), 1.0)


def policy_gradient_loss(logp: jax.Array, pg_adv: jax.Array, mask: jax.Array | None = None) -> jax.Array:
    """Eq. (2): ``l_pg = -mean(log pi(a_t|s_t) * sg(pg_adv_t))``.

    ``pg_adv`` is the V-trace policy-gradient advantage, which already contains the truncated
    importance weight: ``rho_t (r_t + gamma_t v_{t+1} - V(s_t))``.
    """
    return -weighted_mean(logp * sg(pg_adv), mask)


def demo_advantage(
    demo_return: jax.Array,
    value_demo: jax.Array,
    advantage: str = "return_minus_value",
    mask: jax.Array | None = None,
) -> jax.Array:
    """Advantage ``A(s^D, a^D)`` used by eq. (4), stop-gradient.

    * ``"return_minus_value"`` (paper): ``G^D_t - V(s^D_t)``, the discounted demonstration
      return minus the current value estimate.
    * ``"clipped_positive"`` (variant, self-imitation-learning style): ``max(G - V, 0)``, i.e.
      only imitate demonstrated actions that did better than the critic expects, never push
      probability away from them.
    * ``"normalised_positive"``: ``max(G - V, 0)`` divided by its mean over the batch (within
      ``mask``), so the weights average 1 and eq. (4) is a weighted cross-entropy whose size does
      not depend on the reward's scale or on how many demonstrated steps did better than the
      critic expects (with a goal-only reward, the share of a dataset's steps that precede a
      goal). A batch with no positive advantage gives all-zero weights.
    """
    if advantage not in DEMO_ADVANTAGES:
        raise ValueError(f"unknown demo advantage {advantage!r}; expected one of {DEMO_ADVANTAGES}")
    adv = sg(demo_return - value_demo)
    if advantage in ("clipped_positive", "normalised_positive"):
        adv = jnp.maximum(adv, 0.0)
    if advantage == "normalised_positive":
        scale = weighted_mean(adv, mask)
        adv = adv / jnp.where(scale > 0, scale, 1.0)  # scale 0: no positive weight within the mask
    return adv


def demo_loss(
    logp_demo: jax.Array,
    demo_return: jax.Array,
    value_demo: jax.Array,
    mask: jax.Array | None = None,
    advantage: str = "return_minus_value",
) -> jax.Array:
    """Eq. (4): ``l_D = -mean(log pi(a^D_t|s^D_t) * sg(A(s^D_t, a^D_t)))``.

    The advantage (see :func:`demo_advantage`) is stop-gradient: no gradient reaches the value
    head through this loss.
    """
    adv = demo_advantage(demo_return, value_demo, advantage, mask)
    return -weighted_mean(logp_demo * adv, mask)


def value_loss(vs: jax.Array, values: jax.Array, mask: jax.Array | None = None) -> jax.Array:
    """Eq. (5): ``l_v = mean(1/2 (sg(v_t) - V(s_t))^2)`` with ``v_t`` the V-trace target."""
    return weighted_mean(0.5 * jnp.square(sg(vs) - values), mask)


def entropy_bonus(entropy: jax.Array, mask: jax.Array | None = None) -> jax.Array:
    """Eq. (6): mean policy entropy ``H = mean(-sum_a pi log pi)`` (a bonus: subtracted in eq. 7)."""
    return weighted_mean(entropy, mask)


def dcdac_loss(
    beta: jax.Array | float,
    l_d: jax.Array,
    l_pg: jax.Array,
    l_v: jax.Array,
    entropy: jax.Array,
    c_v: float = 0.5,
    c_e: float = 0.01,
) -> jax.Array:
    """Eq. (7): ``l = beta l_D + (1 - beta) (l_pg + c_v l_v - c_e H)``.

    ``entropy`` is the scalar from :func:`entropy_bonus`. ``beta`` is treated as a constant
    (stop-gradient). The defaults ``c_v = 0.5``, ``c_e = 0.01`` are IMPALA's usual costs (the
    paper does not state them). With ``beta = 0`` this is the IMPALA loss; ``l_d`` must still be
    finite (the masked means above never produce NaN).
    """
    beta = sg(jnp.asarray(beta, jnp.float32))
    return beta * l_d + (1.0 - beta) * (l_pg + c_v * l_v - c_e * entropy)


def bc_loss(logits_demo: jax.Array, actions_demo: jax.Array, mask: jax.Array | None = None) -> jax.Array:
    """Behaviour cloning: cross-entropy ``-mean(log softmax(logits)[a^D])``."""
    logp = jax.nn.log_softmax(logits_demo, axis=-1)
    logp_a = jnp.take_along_axis(logp, actions_demo[..., None].astype(jnp.int32), axis=-1)[..., 0]
    return -weighted_mean(logp_a, mask)


def ppo_clip_loss(
    logp_new: jax.Array,
    logp_old: jax.Array,
    adv: jax.Array,
    clip_eps: float = 0.2,
    mask: jax.Array | None = None,
) -> jax.Array:
    """PPO clipped surrogate (IPPO baseline):
    ``-mean(min(r A, clip(r, 1-eps, 1+eps) A))`` with ``r = exp(logp_new - sg(logp_old))`` and
    ``A`` stop-gradient."""
    ratio = jnp.exp(logp_new - sg(logp_old))
    adv = sg(adv)
    surr = jnp.minimum(ratio * adv, jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps) * adv)
    return -weighted_mean(surr, mask)


class GAEOutput(NamedTuple):
    advantages: jax.Array  # [T, ...]
    returns: jax.Array  # [T, ...] = advantages + values (value targets)


def gae(
    rewards: jax.Array,
    values: jax.Array,
    bootstrap: jax.Array,
    discounts: jax.Array,
    lam: float = 0.95,
) -> GAEOutput:
    """Generalised advantage estimation, time-major, by a reverse ``lax.scan``.

    ``delta_t = r_t + d_t V_{t+1} - V_t`` (``V_T = bootstrap``),
    ``A_t = delta_t + d_t lam A_{t+1}``, ``returns_t = A_t + V_t``.

    Args:
        rewards, values, discounts: ``[T, ...]``; ``discounts = gamma * (1 - terminated)``.
            (For a truncated step, fold ``gamma V(final_obs)`` into the reward or the values
            before calling; that is the caller's business.)
        bootstrap: ``[...]`` value of the state after the last step.
        lam: GAE lambda.

    Returns:
        :class:`GAEOutput` ``(advantages, returns)``, both stop-gradient.
    """
    rewards, values, bootstrap, discounts = map(sg, (rewards, values, bootstrap, discounts))
    next_values = jnp.concatenate([values[1:], bootstrap[None]], axis=0)
    deltas = rewards + discounts * next_values - values

    def step(acc, xs):
        delta, d = xs
        acc = delta + d * lam * acc
        return acc, acc

    _, adv = jax.lax.scan(step, jnp.zeros_like(bootstrap), (deltas, discounts), reverse=True)
    return GAEOutput(adv, adv + values)
