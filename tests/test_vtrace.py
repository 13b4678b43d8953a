"""Tests for dcdac_jax.vtrace against independent float64 numpy references."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dcdac_jax.vtrace import VTraceOutput, vtrace

# JAX runs in float32 here (x64 disabled); references are float64.
RTOL = 1e-5
ATOL = 1e-5


def _random_inputs(seed, T=7, batch=(3, 2), log_rho_scale=1.5, p_terminal=0.2):
    rng = np.random.default_rng(seed)
    shape = (T, *batch)
    log_rhos = rng.normal(0.0, log_rho_scale, size=shape)
    gamma = 0.95
    terminated = rng.random(shape) < p_terminal
    discounts = gamma * (1.0 - terminated.astype(np.float64))
    rewards = rng.normal(size=shape)
    values = rng.normal(size=shape)
    bootstrap = np.asarray(rng.normal(size=batch))
    return log_rhos, discounts, rewards, values, bootstrap


def _naive_vtrace_vs(log_rhos, discounts, rewards, values, bootstrap, rho_bar, c_bar, lam=1.0):
    """Eq. 1 written out as an explicit double loop, in float64.

    vs_s = V_s + sum_{t=s}^{T-1} (prod_{i=s}^{t-1} d_i c_i) rho_t (r_t + d_t V_{t+1} - V_t)
    with V_T = bootstrap and c_i = lam min(c_bar, pi/mu).
    """
    log_rhos, discounts, rewards, values, bootstrap = (
        np.asarray(x, np.float64) for x in (log_rhos, discounts, rewards, values, bootstrap)
    )
    T = values.shape[0]
    ratios = np.exp(log_rhos)
    rhos = np.minimum(rho_bar, ratios)
    cs = lam * np.minimum(c_bar, ratios)
    v_ext = np.concatenate([values, bootstrap[None]], axis=0)  # V_0 .. V_T
    vs = np.zeros_like(values)
    for s in range(T):
        total = np.zeros_like(bootstrap)
        for t in range(s, T):
            prod = np.ones_like(bootstrap)
            for i in range(s, t):
                prod = prod * discounts[i] * cs[i]
            delta_t = rhos[t] * (rewards[t] + discounts[t] * v_ext[t + 1] - values[t])
            total = total + prod * delta_t
        vs[s] = values[s] + total
    return vs


def _naive_pg_advantages(log_rhos, discounts, rewards, values, bootstrap, vs, pg_rho_bar):
    """clip(rho_t, pg_rho_bar) * (r_t + d_t vs_{t+1} - V_t), vs_T = bootstrap, float64."""
    T = values.shape[0]
    adv = np.zeros_like(np.asarray(values, np.float64))
    for t in range(T):
        vs_next = bootstrap if t == T - 1 else vs[t + 1]
        pg_rho = np.minimum(pg_rho_bar, np.exp(log_rhos[t]))
        adv[t] = pg_rho * (rewards[t] + discounts[t] * vs_next - values[t])
    return adv


# ---------------------------------------------------------------------------
# 1. Against the naive float64 double loop of eq. 1.
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("rho_bar,c_bar", [(0.8, 1.3), (2.0, 0.5)])
@pytest.mark.parametrize("seed", [0, 1])
def test_matches_naive_eq1_double_loop(seed, rho_bar, c_bar):
    inputs = _random_inputs(seed)
    log_rhos = inputs[0]
    ratios = np.exp(log_rhos)
    # Make sure clipping is actually exercised on both sides of both thresholds.
    for bar in (rho_bar, c_bar):
        assert np.any(ratios > bar) and np.any(ratios < bar)

    out = vtrace(*inputs, rho_bar=rho_bar, c_bar=c_bar)
    assert isinstance(out, VTraceOutput)
    chex.assert_shape(out.vs, (7, 3, 2))
    chex.assert_shape(out.pg_advantages, (7, 3, 2))

    expected = _naive_vtrace_vs(*inputs, rho_bar=rho_bar, c_bar=c_bar)
    np.testing.assert_allclose(np.asarray(out.vs), expected, rtol=RTOL, atol=ATOL)

    # Sanity: swapping the two thresholds gives a different answer, so the test
    # distinguishes rho_bar from c_bar.
    swapped = _naive_vtrace_vs(*inputs, rho_bar=c_bar, c_bar=rho_bar)
    assert not np.allclose(swapped, expected, rtol=RTOL, atol=ATOL)


def test_matches_naive_three_batch_dims_and_no_batch():
    # [T, lanes, agents, feat] and plain [T].
    for batch in [(2, 3, 2), ()]:
        inputs = _random_inputs(5, T=5, batch=batch)
        out = vtrace(*inputs, rho_bar=0.9, c_bar=0.7)
        chex.assert_shape(out.vs, (5, *batch))
        chex.assert_shape(out.pg_advantages, (5, *batch))
        expected = _naive_vtrace_vs(*inputs, rho_bar=0.9, c_bar=0.7)
        np.testing.assert_allclose(np.asarray(out.vs), expected, rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("lam", [0.0, 0.7, 0.95])
def test_lambda_matches_naive_double_loop(lam):
    inputs = _random_inputs(3)
    out = vtrace(*inputs, rho_bar=1.2, c_bar=0.9, lam=lam)
    expected = _naive_vtrace_vs(*inputs, rho_bar=1.2, c_bar=0.9, lam=lam)
    np.testing.assert_allclose(np.asarray(out.vs), expected, rtol=RTOL, atol=ATOL)
    adv = _naive_pg_advantages(*inputs, expected, pg_rho_bar=1.0)
    np.testing.assert_allclose(np.asarray(out.pg_advantages), adv, rtol=RTOL, atol=ATOL)
    lam_1 = _naive_vtrace_vs(*inputs, rho_bar=1.2, c_bar=0.9)
    assert not np.allclose(lam_1, expected, rtol=RTOL, atol=ATOL)


def _lambda_returns(discounts, rewards, values, bootstrap, lam):
    """The lambda-return of Sutton & Barto (12.3), truncated at T by V_T = bootstrap, in float64:
    G_t = r_t + d_t ((1 - lam) V_{t+1} + lam G_{t+1}), G_T = V_T."""
    discounts, rewards, values, bootstrap = (np.asarray(x, np.float64) for x in (discounts, rewards, values, bootstrap))
    v_ext = np.concatenate([values, bootstrap[None]], axis=0)
    g = np.zeros_like(v_ext)
    g[-1] = bootstrap
    for t in reversed(range(values.shape[0])):
        g[t] = rewards[t] + discounts[t] * ((1.0 - lam) * v_ext[t + 1] + lam * g[t + 1])
    return g[:-1]


def test_lambda_on_policy_targets_are_lambda_returns():
    """With pi = mu (log rho = 0) the targets are the lambda-returns (GAE(lambda)'s value
    targets), whatever the truncations >= 1; lam = 1 is the default, bit for bit."""
    _, discounts, rewards, values, bootstrap = _random_inputs(4)
    zeros = np.zeros_like(rewards)
    for lam in (0.0, 0.5, 0.95, 1.0):
        out = vtrace(zeros, discounts, rewards, values, bootstrap, rho_bar=1.0, c_bar=1.5, lam=lam)
        expected = _lambda_returns(discounts, rewards, values, bootstrap, lam)
        np.testing.assert_allclose(np.asarray(out.vs), expected, rtol=RTOL, atol=ATOL)
    inputs = _random_inputs(6)
    default, lam_1 = vtrace(*inputs), vtrace(*inputs, lam=1.0)
    np.testing.assert_array_equal(np.asarray(default.vs), np.asarray(lam_1.vs))
    np.testing.assert_array_equal(np.asarray(default.pg_advantages), np.asarray(lam_1.pg_advantages))


# ---------------------------------------------------------------------------
# 2. Hand-worked T = 2 example.
# ---------------------------------------------------------------------------
def test_hand_worked_T2():
    # Inputs (scalar batch):
    #   pi/mu    = [2.0, 0.5]          -> log_rhos = [log 2, log 0.5]
    #   d        = [0.9, 0.9]
    #   r        = [1.0, 2.0]
    #   V        = [0.5, 1.0],  V_2 (bootstrap) = 2.0
    #   rho_bar = 1.5, c_bar = 0.5, pg_rho_bar = 1.0
    #
    # Truncated ratios:
    #   rho_0 = min(1.5, 2.0) = 1.5      rho_1 = min(1.5, 0.5) = 0.5
    #   c_0   = min(0.5, 2.0) = 0.5      (c_1 never used: no step after t = 1)
    #
    # TD errors delta_t = rho_t (r_t + d_t V_{t+1} - V_t):
    #   delta_1 = 0.5 * (2.0 + 0.9 * 2.0 - 1.0) = 0.5 * 2.8 = 1.4
    #   delta_0 = 1.5 * (1.0 + 0.9 * 1.0 - 0.5) = 1.5 * 1.4 = 2.1
    #
    # Targets:
    #   vs_1 = V_1 + delta_1 = 1.0 + 1.4 = 2.4
    #   vs_0 = V_0 + delta_0 + d_0 c_0 delta_1 = 0.5 + 2.1 + 0.9 * 0.5 * 1.4
    #        = 0.5 + 2.1 + 0.63 = 3.23
    #
    # PG advantages min(pg_rho_bar, pi/mu) (r_t + d_t vs_{t+1} - V_t), vs_2 = V_2:
    #   pg_0 = min(1, 2.0) * (1.0 + 0.9 * 2.4 - 0.5) = 1.0 * 2.66 = 2.66
    #   pg_1 = min(1, 0.5) * (2.0 + 0.9 * 2.0 - 1.0) = 0.5 * 2.8  = 1.4
    out = vtrace(
        log_rhos=jnp.log(jnp.array([2.0, 0.5])),
        discounts=jnp.array([0.9, 0.9]),
        rewards=jnp.array([1.0, 2.0]),
        values=jnp.array([0.5, 1.0]),
        bootstrap_value=jnp.array(2.0),
        rho_bar=1.5,
        c_bar=0.5,
        pg_rho_bar=1.0,
    )
    chex.assert_shape(out.vs, (2,))
    chex.assert_shape(out.pg_advantages, (2,))
    np.testing.assert_allclose(np.asarray(out.vs), [3.23, 2.4], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(np.asarray(out.pg_advantages), [2.66, 1.4], rtol=1e-6, atol=1e-6)


# ---------------------------------------------------------------------------
# 3. On-policy => n-step bootstrapped discounted return.
# ---------------------------------------------------------------------------
def test_on_policy_equals_n_step_return():
    _, discounts, rewards, values, bootstrap = _random_inputs(3, T=6, batch=(4,))
    T = rewards.shape[0]
    # n-step return, computed forward: G_s = sum_t (prod_{i<t} d_i) r_t + (prod d) V_T.
    expected = np.zeros_like(rewards)
    for s in range(T):
        g = np.zeros_like(bootstrap)
        disc = np.ones_like(bootstrap)
        for t in range(s, T):
            g = g + disc * rewards[t]
            disc = disc * discounts[t]
        expected[s] = g + disc * bootstrap

    out = vtrace(np.zeros_like(rewards), discounts, rewards, values, bootstrap, rho_bar=1.0, c_bar=1.0, pg_rho_bar=1.0)
    np.testing.assert_allclose(np.asarray(out.vs), expected, rtol=RTOL, atol=ATOL)
    # On-policy the pg advantage is the one-step TD of the n-step returns.
    exp_next = np.concatenate([expected[1:], bootstrap[None]], axis=0)
    np.testing.assert_allclose(
        np.asarray(out.pg_advantages),
        rewards + discounts * exp_next - values,
        rtol=RTOL,
        atol=ATOL,
    )


# ---------------------------------------------------------------------------
# 4. A trace split at an episode end equals the two pieces run separately.
# ---------------------------------------------------------------------------
def test_split_at_episode_end():
    log_rhos, discounts, rewards, values, bootstrap = _random_inputs(4, T=7, batch=(3, 2), p_terminal=0.0)
    k = 3
    discounts = discounts.copy()
    discounts[k] = 0.0  # episode ends at step k in every batch element
    kw = dict(rho_bar=0.8, c_bar=1.3, pg_rho_bar=0.9)

    full = vtrace(log_rhos, discounts, rewards, values, bootstrap, **kw)

    # Second piece: steps k+1 .. T-1 with the real bootstrap.
    second = vtrace(log_rhos[k + 1 :], discounts[k + 1 :], rewards[k + 1 :], values[k + 1 :], bootstrap, **kw)
    # First piece: steps 0 .. k; d_k = 0 makes its bootstrap irrelevant, so try
    # two very different ones (including the true V_{k+1}).
    for first_boot in (values[k + 1], np.full(bootstrap.shape, 1e3)):
        first = vtrace(log_rhos[: k + 1], discounts[: k + 1], rewards[: k + 1], values[: k + 1], first_boot, **kw)
        np.testing.assert_allclose(np.asarray(full.vs[: k + 1]), np.asarray(first.vs), rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(
            np.asarray(full.pg_advantages[: k + 1]), np.asarray(first.pg_advantages), rtol=RTOL, atol=ATOL
        )
    np.testing.assert_allclose(np.asarray(full.vs[k + 1 :]), np.asarray(second.vs), rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(
        np.asarray(full.pg_advantages[k + 1 :]), np.asarray(second.pg_advantages), rtol=RTOL, atol=ATOL
    )

    # Both pieces also agree with the float64 reference.
    np.testing.assert_allclose(
        np.asarray(full.vs),
        _naive_vtrace_vs(log_rhos, discounts, rewards, values, bootstrap, rho_bar=0.8, c_bar=1.3),
        rtol=RTOL,
        atol=ATOL,
    )


# ---------------------------------------------------------------------------
# 5. pg_advantages with pg_rho_bar != 1.
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("pg_rho_bar", [0.6, 1.7])
def test_pg_advantages_formula(pg_rho_bar):
    inputs = _random_inputs(6)
    log_rhos, discounts, rewards, values, bootstrap = inputs
    assert np.any(np.exp(log_rhos) > pg_rho_bar) and np.any(np.exp(log_rhos) < pg_rho_bar)
    rho_bar, c_bar = 1.2, 0.9

    out = vtrace(*inputs, rho_bar=rho_bar, c_bar=c_bar, pg_rho_bar=pg_rho_bar)
    vs_ref = _naive_vtrace_vs(*inputs, rho_bar=rho_bar, c_bar=c_bar)
    adv_ref = _naive_pg_advantages(*inputs, vs=vs_ref, pg_rho_bar=pg_rho_bar)
    chex.assert_shape(out.pg_advantages, values.shape)
    np.testing.assert_allclose(np.asarray(out.pg_advantages), adv_ref, rtol=RTOL, atol=ATOL)

    # pg_rho_bar only affects pg_advantages, never vs.
    out_other = vtrace(*inputs, rho_bar=rho_bar, c_bar=c_bar, pg_rho_bar=1.0)
    np.testing.assert_allclose(np.asarray(out_other.vs), np.asarray(out.vs), rtol=0, atol=0)
    assert not np.allclose(np.asarray(out_other.pg_advantages), np.asarray(out.pg_advantages))


# ---------------------------------------------------------------------------
# 6. jit agreement and no gradient flow.
# ---------------------------------------------------------------------------
def test_jit_matches_eager():
    inputs = [jnp.asarray(x, jnp.float32) for x in _random_inputs(7)]
    kw = dict(rho_bar=0.8, c_bar=1.3, pg_rho_bar=0.7)
    eager = vtrace(*inputs, **kw)
    jitted = jax.jit(lambda *a: vtrace(*a, **kw))(*inputs)
    np.testing.assert_allclose(np.asarray(jitted.vs), np.asarray(eager.vs), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(np.asarray(jitted.pg_advantages), np.asarray(eager.pg_advantages), rtol=1e-6, atol=1e-6)


def test_no_gradient_flows():
    log_rhos, discounts, rewards, values, bootstrap = (jnp.asarray(x, jnp.float32) for x in _random_inputs(8))

    def loss(values, rewards, log_rhos, bootstrap):
        out = vtrace(log_rhos, discounts, rewards, values, bootstrap)
        return jnp.sum(out.vs) + jnp.sum(out.pg_advantages)

    def sum_vs(values):
        return jnp.sum(vtrace(log_rhos, discounts, rewards, values, bootstrap).vs)

    g_values = jax.grad(sum_vs)(values)
    chex.assert_shape(g_values, values.shape)
    np.testing.assert_array_equal(np.asarray(g_values), 0.0)

    grads = jax.grad(loss, argnums=(0, 1, 2, 3))(values, rewards, log_rhos, bootstrap)
    for g, x in zip(grads, (values, rewards, log_rhos, bootstrap)):
        chex.assert_shape(g, x.shape)
        np.testing.assert_array_equal(np.asarray(g), 0.0)

    # Control: without stop_gradient the same target would have a nonzero gradient,
    # i.e. the zero above is not an artefact of the test setup.
    def sum_values_plus_vs(values):
        out = vtrace(log_rhos, discounts, rewards, values, bootstrap)
        return jnp.sum(out.vs + values)

    np.testing.assert_array_equal(np.asarray(jax.grad(sum_values_plus_vs)(values)), 1.0)


# ---------------------------------------------------------------------------
# 7. Shape errors.
# ---------------------------------------------------------------------------
def _ok(T=4, batch=(3,)):
    z = np.zeros((T, *batch), np.float32)
    return dict(log_rhos=z, discounts=z + 0.9, rewards=z, values=z, bootstrap_value=np.zeros(batch, np.float32))


@pytest.mark.parametrize(
    "name,bad,match",
    [
        ("rewards", np.zeros((4, 2), np.float32), r"`rewards` has shape \(4, 2\).*\(4, 3\)"),
        ("discounts", np.zeros((5, 3), np.float32), r"`discounts` has shape \(5, 3\)"),
        ("log_rhos", np.zeros((4,), np.float32), r"`log_rhos` has rank 1"),
        (
            "bootstrap_value",
            np.zeros((4, 3), np.float32),
            r"`bootstrap_value` has shape \(4, 3\).*values.shape\[1:\] = \(3,\)",
        ),
        ("bootstrap_value", np.zeros((), np.float32), r"`bootstrap_value` has shape \(\)"),
        ("values", np.zeros((), np.float32), r"`values` must be time-major with rank >= 1"),
    ],
)
def test_shape_errors(name, bad, match):
    kwargs = _ok()
    kwargs[name] = bad
    with pytest.raises(ValueError, match=match):
        vtrace(**kwargs)


def test_shape_error_raised_at_trace_time_under_jit():
    kwargs = _ok()
    kwargs["bootstrap_value"] = np.zeros((2,), np.float32)
    with pytest.raises(ValueError, match="bootstrap_value"):
        jax.jit(lambda kw: vtrace(**kw))(kwargs)


def test_empty_time_axis_rejected():
    kwargs = _ok(T=0)
    with pytest.raises(ValueError, match="time axis must be non-empty"):
        vtrace(**kwargs)
