"""V-trace off-policy value targets and policy-gradient advantages.

Implements the V-trace target of eq. 1 of the DCDAC paper, which is the
V-trace operator of IMPALA (Espeholt et al. 2018, "IMPALA: Scalable
Distributed Deep-RL with Importance Weighted Actor-Learner Architectures"):

    vs_s = V(x_s) + sum_{t=s}^{s+n-1} gamma^{t-s} (prod_{i=s}^{t-1} c_i) delta_t V
    delta_t V = rho_t (r_t + gamma V(x_{t+1}) - V(x_t))
    rho_t = min(rho_bar, pi(a_t|x_t) / mu(a_t|x_t))
    c_i   = lambda min(c_bar, pi(a_i|x_i) / mu(a_i|x_i))

with ``lambda = 1`` as in eq. 1; ``lambda < 1`` is the lambda of Espeholt et al. (2018), a mix of
n-step targets, which on-policy (``pi = mu``, truncations >= 1) are GAE(lambda)'s value targets.
Here the per-step discount d_t (gamma times the not-terminated flag) replaces
gamma, and the sum runs to the end of the trajectory (n = T - s), so the
target is computed with the equivalent backward recursion

    vs_t - V(x_t) = delta_t + d_t c_t (vs_{t+1} - V(x_{t+1})),  vs_T = V(x_T),

evaluated with a reverse ``jax.lax.scan`` over the time axis.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

__all__ = ["VTraceOutput", "vtrace"]


class VTraceOutput(NamedTuple):
    """Outputs of :func:`vtrace` (both time-major ``[T, ...]``, no gradient)."""

    vs: jax.Array
    pg_advantages: jax.Array


def _check_shapes(log_rhos, discounts, rewards, values, bootstrap_value) -> None:
    """Static (trace-time) shape validation with explicit messages."""
    if values.ndim < 1:
        raise ValueError(
            "vtrace: `values` must be time-major with rank >= 1 ([T, ...]); "
            f"got shape {values.shape} (rank {values.ndim})."
        )
    if values.shape[0] < 1:
        raise ValueError(f"vtrace: the time axis must be non-empty; `values` has shape {values.shape}.")
    for name, arr in (
        ("log_rhos", log_rhos),
        ("discounts", discounts),
        ("rewards", rewards),
    ):
        if arr.ndim != values.ndim:
            raise ValueError(
                f"vtrace: `{name}` has rank {arr.ndim} (shape {arr.shape}) but "
                f"`values` has rank {values.ndim} (shape {values.shape}); all of "
                "log_rhos, discounts, rewards and values must have the same [T, ...] shape."
            )
        if arr.shape != values.shape:
            raise ValueError(
                f"vtrace: `{name}` has shape {arr.shape} but `values` has shape "
                f"{values.shape}; all of log_rhos, discounts, rewards and values "
                "must have the same [T, ...] shape."
            )
    expected = values.shape[1:]
    if bootstrap_value.shape != expected:
        raise ValueError(
            f"vtrace: `bootstrap_value` has shape {bootstrap_value.shape} "
            f"(rank {bootstrap_value.ndim}) but must equal values.shape[1:] = "
            f"{expected} (values shape {values.shape})."
        )


def vtrace(
    log_rhos,
    discounts,
    rewards,
    values,
    bootstrap_value,
    rho_bar: float = 1.0,
    c_bar: float = 1.0,
    pg_rho_bar: float = 1.0,
    lam: float = 1.0,
) -> VTraceOutput:
    """V-trace value targets and policy-gradient advantages.

    All sequence inputs are time-major with any trailing batch shape ``B``.

    Args:
      log_rhos: ``[T, *B]`` log importance ratios ``log pi(a|x) - log mu(a|x)``.
      discounts: ``[T, *B]`` per-step discounts ``gamma * (1 - terminated)``.
      rewards: ``[T, *B]`` rewards ``r_t``.
      values: ``[T, *B]`` critic values ``V(x_t)``.
      bootstrap_value: ``[*B]`` value ``V(x_T)`` of the state after the last step.
      rho_bar: truncation level of ``rho_t`` in the TD errors.
      c_bar: truncation level of the trace coefficients ``c_t``.
      pg_rho_bar: truncation level of ``rho_t`` in the policy-gradient advantages.
      lam: the factor ``lambda`` in ``c_i = lambda min(c_bar, pi/mu)`` (1: eq. 1).

    Returns:
      ``VTraceOutput(vs, pg_advantages)``, both ``[T, *B]`` and wrapped in
      ``jax.lax.stop_gradient``:
        ``vs``: V-trace targets (eq. 1).
        ``pg_advantages``: ``min(pg_rho_bar, rho_t) * (r_t + d_t vs_{t+1} - V(x_t))``
        with ``vs_T = bootstrap_value``.

    Raises:
      ValueError: if the shapes are inconsistent (checked at trace time).
    """
    log_rhos = jnp.asarray(log_rhos)
    discounts = jnp.asarray(discounts)
    rewards = jnp.asarray(rewards)
    values = jnp.asarray(values)
    bootstrap_value = jnp.asarray(bootstrap_value)
    _check_shapes(log_rhos, discounts, rewards, values, bootstrap_value)

    dtype = jnp.result_type(log_rhos, discounts, rewards, values, bootstrap_value)
    if not jnp.issubdtype(dtype, jnp.floating):
        dtype = jnp.result_type(float)
    log_rhos, discounts, rewards, values, bootstrap_value = (
        x.astype(dtype) for x in (log_rhos, discounts, rewards, values, bootstrap_value)
    )

    # Eq. 1 of the DCDAC paper / Espeholt et al. 2018 (IMPALA), eqs. for
    # delta_t V, rho_t = min(rho_bar, pi/mu) and c_i = lambda min(c_bar, pi/mu).
    ratios = jnp.exp(log_rhos)
    rhos = jnp.minimum(jnp.asarray(rho_bar, dtype), ratios)
    cs = jnp.asarray(lam, dtype) * jnp.minimum(jnp.asarray(c_bar, dtype), ratios)

    # V(x_{t+1}) for t = 0..T-1, with V(x_T) = bootstrap_value.
    values_tp1 = jnp.concatenate([values[1:], bootstrap_value[None]], axis=0)
    deltas = rhos * (rewards + discounts * values_tp1 - values)
    trace_coefs = discounts * cs

    # Backward recursion on a_t = vs_t - V(x_t):  a_t = delta_t + d_t c_t a_{t+1},
    # a_T = 0.
    def step(acc, xs):
        delta_t, coef_t = xs
        acc = delta_t + coef_t * acc
        return acc, acc

    init = jnp.zeros_like(bootstrap_value)
    _, vs_minus_v = jax.lax.scan(step, init, (deltas, trace_coefs), reverse=True)
    vs = vs_minus_v + values

    vs_tp1 = jnp.concatenate([vs[1:], bootstrap_value[None]], axis=0)
    pg_rhos = jnp.minimum(jnp.asarray(pg_rho_bar, dtype), ratios)
    pg_advantages = pg_rhos * (rewards + discounts * vs_tp1 - values)

    return VTraceOutput(
        vs=jax.lax.stop_gradient(vs),
        pg_advantages=jax.lax.stop_gradient(pg_advantages),
    )
