import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dcdac_jax.learn.beta import (
    BetaConfig,
    BetaState,
    beta_init,
    beta_update,
    goal_rate_from_counts,
)

NAN = float("nan")
update_jit = jax.jit(beta_update, static_argnums=0)


def run(cfg, rates, jit=False):
    st = beta_init(cfg)
    out = []
    fn = update_jit if jit else beta_update
    for g in rates:
        st = fn(cfg, st, jnp.asarray(g, jnp.float32))
        out.append(st)
    return out


def col(states, name):
    return np.array([np.asarray(getattr(s, name)) for s in states])


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(schedule="bogus"), "schedule"),
        (dict(beta0=-0.1), "beta0"),
        (dict(beta0=1.5), "beta0"),
        (dict(patience=0), "patience"),
        (dict(min_delta=-1.0), "min_delta"),
        (dict(decay_rate=0.0), "decay_rate"),
        (dict(horizon=0), "horizon"),
    ],
)
def test_bad_config(kwargs, match):
    with pytest.raises(ValueError, match=match):
        BetaConfig(**kwargs)


def test_config_hashable_and_init():
    cfg = BetaConfig()
    hash(cfg)
    st = beta_init(cfg)
    assert isinstance(st, BetaState)
    assert float(st.beta) == pytest.approx(0.1) and st.best.shape == ()
    assert math.isinf(float(st.best)) and int(st.since_best) == 0 and int(st.steps) == 0


# hand simulation, patience 3, min_delta 0.01
PLATEAU_RATES = [0.1, 0.2, 0.205, NAN, 0.19, 0.3, 0.3, 0.29, NAN, 0.1, 0.9, 0.95]
PLATEAU_SINCE = [0, 0, 1, 1, 2, 0, 1, 2, 2, 3, 0, 0]
PLATEAU_BEST = [0.1, 0.2, 0.2, 0.2, 0.2, 0.3, 0.3, 0.3, 0.3, 0.3, 0.9, 0.95]
PLATEAU_BETA = [0.1] * 9 + [0.0] * 3


@pytest.mark.parametrize("jit", [False, True])
def test_plateau_hand_sequence(jit):
    cfg = BetaConfig(schedule="plateau", beta0=0.1, patience=3, min_delta=0.01, gate="none")
    states = run(cfg, PLATEAU_RATES, jit=jit)
    np.testing.assert_array_equal(col(states, "since_best"), PLATEAU_SINCE)
    np.testing.assert_allclose(col(states, "best"), PLATEAU_BEST, rtol=1e-6)
    np.testing.assert_allclose(col(states, "beta"), PLATEAU_BETA, rtol=1e-6)
    np.testing.assert_array_equal(col(states, "steps"), np.arange(1, len(PLATEAU_RATES) + 1))


def test_plateau_exactly_after_patience_and_absorbing():
    patience = 4
    cfg = BetaConfig(schedule="plateau", beta0=0.1, patience=patience, gate="none")
    # first window sets best; then `patience` non-improving windows switch beta off
    states = run(cfg, [0.5] * (patience + 1) + [0.9, 1.0, NAN, 0.2])
    betas = col(states, "beta")
    np.testing.assert_allclose(betas[:patience], 0.1, rtol=1e-6)
    np.testing.assert_array_equal(betas[patience:], 0.0)


def test_nan_windows_change_nothing():
    cfg = BetaConfig(schedule="plateau", patience=2, gate="none")
    st = beta_update(cfg, beta_init(cfg), 0.4)
    st = beta_update(cfg, st, 0.4)
    for _ in range(5):
        nxt = beta_update(cfg, st, NAN)
        for f in ("beta", "best", "since_best"):
            np.testing.assert_array_equal(getattr(nxt, f), getattr(st, f))
        assert int(nxt.steps) == int(st.steps) + 1
        st = nxt
    assert float(st.beta) == pytest.approx(0.1)


def test_fixed():
    cfg = BetaConfig(schedule="fixed", beta0=0.2, patience=1)
    states = run(cfg, [0.1, 0.1, 0.1, NAN, 0.0, 0.5])
    np.testing.assert_allclose(col(states, "beta"), 0.2, rtol=1e-6)
    np.testing.assert_array_equal(col(states, "since_best"), [0, 1, 2, 2, 3, 0])


@pytest.mark.parametrize("jit", [False, True])
def test_smooth_hand_sequence(jit):
    # patience 4 -> decay starts at since_best >= 2; halve each time; < 0.02 -> 0 for good
    cfg = BetaConfig(schedule="smooth", beta0=0.1, patience=4, decay_rate=0.5, floor=0.02, gate="none")
    rates = [0.5, 0.5, 0.5, 0.8, 0.8, NAN, 0.8, 0.8, 0.9, 0.9]
    since = [0, 1, 2, 0, 1, 1, 2, 3, 0, 1]
    betas = [0.1, 0.1, 0.05, 0.05, 0.05, 0.05, 0.025, 0.0, 0.0, 0.0]
    states = run(cfg, rates, jit=jit)
    np.testing.assert_array_equal(col(states, "since_best"), since)
    np.testing.assert_allclose(col(states, "beta"), betas, rtol=1e-6)


def test_linear():
    cfg = BetaConfig(schedule="linear", beta0=0.2, horizon=4)
    states = run(cfg, [0.1, NAN, 0.3, 0.4, 0.5, 0.6])
    np.testing.assert_allclose(col(states, "beta"), [0.15, 0.1, 0.05, 0.0, 0.0, 0.0], atol=1e-7)


def test_controller_rejects_vector_rate():
    cfg = BetaConfig()
    with pytest.raises(ValueError, match="scalar goal rate"):
        beta_update(cfg, beta_init(cfg), jnp.array([0.1, 0.2]))


def test_goal_rate_from_counts():
    g = goal_rate_from_counts(jnp.array([3, 0, 0]), jnp.array([4, 5, 0]))
    np.testing.assert_allclose(g[:2], [0.75, 0.0])
    assert np.isnan(g[2])


def test_scan_under_jit():
    cfg = BetaConfig(schedule="plateau", beta0=0.1, patience=3, min_delta=0.01, gate="none")

    @jax.jit
    def go(rates):
        def body(st, g):
            st = beta_update(cfg, st, g)
            return st, st.beta

        return jax.lax.scan(body, beta_init(cfg), rates)[1]

    np.testing.assert_allclose(go(jnp.array(PLATEAU_RATES, jnp.float32)), PLATEAU_BETA, rtol=1e-6)


# gate="demonstrator", demonstrator rate 0.25, patience 2: windows stalled below the demonstrator
# do not count; once best > 0.25 they do.
GATE_RATES = [0.1, 0.1, 0.1, 0.2, 0.2, 0.2, 0.3, 0.3, NAN, 0.29, 0.5]
GATE_SINCE = [0, 0, 0, 0, 0, 0, 0, 1, 1, 2, 0]
GATE_BETA = [0.1] * 9 + [0.0] * 2


@pytest.mark.parametrize("schedule", ["plateau", "smooth"])
def test_gate_counts_the_plateau_only_above_the_demonstrator(schedule):
    cfg = BetaConfig(schedule=schedule, beta0=0.1, patience=2, min_delta=0.01, gate="demonstrator", decay_rate=0.5,
                     floor=0.06)  # fmt: skip
    st, since, betas = beta_init(cfg), [], []
    for g in GATE_RATES:
        st = update_jit(cfg, st, jnp.float32(g), jnp.float32(0.25))
        since.append(int(st.since_best))
        betas.append(float(st.beta))
    np.testing.assert_array_equal(since, GATE_SINCE)
    if schedule == "plateau":
        np.testing.assert_allclose(betas, GATE_BETA, rtol=1e-6)
    else:  # smooth decays from since_best >= 1: 0.1 -> 0.05 < floor -> 0
        np.testing.assert_allclose(betas, [0.1] * 7 + [0.0] * 4, rtol=1e-6)
    # ungated, the same rates switch beta off after the first two stalled windows
    ungated = run(BetaConfig(schedule="plateau", beta0=0.1, patience=2, min_delta=0.01, gate="none"), GATE_RATES)
    assert float(ungated[2].beta) == 0.0


def test_gate_needs_the_demonstrator_rate():
    with pytest.raises(ValueError, match="gate"):
        BetaConfig(gate="bogus")
    cfg = BetaConfig(gate="demonstrator")
    with pytest.raises(ValueError, match="demo_rate"):
        beta_update(cfg, beta_init(cfg), 0.3)
