import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dcdac_jax.learn import losses as L


def test_weighted_mean():
    x = jnp.array([1.0, 2.0, 3.0, 4.0])
    assert float(L.weighted_mean(x)) == pytest.approx(2.5)
    assert float(L.weighted_mean(x, jnp.array([1.0, 0.0, 1.0, 0.0]))) == pytest.approx(2.0)
    assert float(L.weighted_mean(x, jnp.zeros(4))) == 0.0  # empty mask: 0, not NaN
    # weights summing below 1 are divided by 1
    assert float(L.weighted_mean(jnp.array([2.0, 4.0]), jnp.array([0.25, 0.25]))) == pytest.approx(1.5)
    # mask broadcast over trailing agent axis
    x2 = jnp.arange(6.0).reshape(3, 2)
    assert float(L.weighted_mean(x2, jnp.array([[1.0], [0.0], [1.0]]))) == pytest.approx(2.5)


def test_policy_gradient_loss_numbers():
    logp = jnp.array([-0.5, -2.0])
    adv = jnp.array([2.0, 1.0])
    assert float(L.policy_gradient_loss(logp, adv)) == pytest.approx(1.5)
    assert float(L.policy_gradient_loss(logp, adv, jnp.array([0.0, 1.0]))) == pytest.approx(2.0)
    g_adv = jax.grad(lambda a: L.policy_gradient_loss(logp, a))(adv)
    np.testing.assert_array_equal(g_adv, 0.0)


def test_policy_gradient_grad_wrt_logits():
    # probs = [1/4, 1/4, 1/2]; action 2; advantage 3
    logits = jnp.array([[0.0, 0.0, np.log(2.0)]])
    action = jnp.array([2])
    adv = jnp.array([3.0])

    def f(lg):
        logp = jax.nn.log_softmax(lg)[jnp.arange(1), action]
        return L.policy_gradient_loss(logp, adv)

    assert float(f(logits)) == pytest.approx(3.0 * np.log(2.0), rel=1e-6)
    g = jax.grad(f)(logits)
    # d/dlogits [-A log p_a] = -A (onehot - p)
    np.testing.assert_allclose(g, [[0.75, 0.75, -1.5]], rtol=1e-6)


def test_demo_loss_numbers_and_stop_gradient():
    logp = jnp.array([-1.0, -2.0])
    G = jnp.array([3.0, 1.0])
    V = jnp.array([1.0, 1.5])  # A = [2, -0.5]
    assert float(L.demo_loss(logp, G, V)) == pytest.approx(0.5)
    assert float(L.demo_loss(logp, G, V, advantage="clipped_positive")) == pytest.approx(1.0)
    assert float(L.demo_loss(logp, G, V, mask=jnp.array([0.0, 1.0]))) == pytest.approx(-1.0)
    for adv in L.DEMO_ADVANTAGES:
        gv = jax.grad(lambda v: L.demo_loss(logp, G, v, advantage=adv))(V)
        gG = jax.grad(lambda g: L.demo_loss(logp, g, V, advantage=adv))(G)
        np.testing.assert_array_equal(gv, 0.0)
        np.testing.assert_array_equal(gG, 0.0)
    glp = jax.grad(lambda lp: L.demo_loss(lp, G, V))(logp)
    np.testing.assert_allclose(glp, [-1.0, 0.25], rtol=1e-6)
    with pytest.raises(ValueError, match="unknown demo advantage"):
        L.demo_loss(logp, G, V, advantage="bogus")


def test_normalised_positive_advantage_averages_one():
    # A = [2, -0.5, 1, 0]: clipped [2, 0, 1, 0], mean 0.75 -> weights [8/3, 0, 4/3, 0]
    logp = jnp.array([-1.0, -2.0, -3.0, -4.0])
    G = jnp.array([3.0, 1.0, 2.0, 0.0])
    V = jnp.array([1.0, 1.5, 1.0, 0.0])
    w = L.demo_advantage(G, V, "normalised_positive")
    np.testing.assert_allclose(w, [8 / 3, 0.0, 4 / 3, 0.0], rtol=1e-6)
    # the loss is the advantage-weighted mean cross-entropy: (8/3 * 1 + 4/3 * 3) / 4
    assert float(L.demo_loss(logp, G, V, advantage="normalised_positive")) == pytest.approx(5 / 3, rel=1e-6)
    # unchanged by the reward's scale, unlike clipped_positive
    assert float(L.demo_loss(logp, 10 * G, 10 * V, advantage="normalised_positive")) == pytest.approx(5 / 3, rel=1e-6)
    assert float(L.demo_loss(logp, 10 * G, 10 * V, advantage="clipped_positive")) == pytest.approx(12.5, rel=1e-6)
    # the mask's rows only: the third row alone -> weight 1, loss 3
    m = jnp.array([0.0, 1.0, 1.0, 0.0])
    np.testing.assert_allclose(L.demo_advantage(G, V, "normalised_positive", m)[2], 2.0, rtol=1e-6)
    assert float(L.demo_loss(logp, G, V, mask=m, advantage="normalised_positive")) == pytest.approx(3.0, rel=1e-6)
    # no positive advantage: zero weights, a finite zero loss
    zero = L.demo_loss(logp, V - 1.0, V, advantage="normalised_positive")
    assert float(zero) == 0.0 and np.isfinite(float(zero))


def test_demo_loss_value_only_through_shared_params():
    # value head output feeding the advantage gets no gradient through l_D
    def f(w):
        value = w * jnp.array([1.0, 2.0])
        return L.demo_loss(jnp.array([-1.0, -1.0]), jnp.array([5.0, 5.0]), value)

    assert float(jax.grad(f)(0.3)) == 0.0


def test_value_loss_and_entropy():
    vs = jnp.array([1.0, 3.0])
    V = jnp.array([0.0, 1.0])
    assert float(L.value_loss(vs, V)) == pytest.approx(1.25)
    np.testing.assert_allclose(jax.grad(lambda v: L.value_loss(vs, v))(V), [-0.5, -1.0])
    np.testing.assert_array_equal(jax.grad(lambda t: L.value_loss(t, V))(vs), 0.0)
    assert float(L.value_loss(vs, V, jnp.array([1.0, 0.0]))) == pytest.approx(0.5)
    H = jnp.array([1.0, 2.0, 4.0])
    assert float(L.entropy_bonus(H)) == pytest.approx(7.0 / 3.0)
    assert float(L.entropy_bonus(H, jnp.array([0.0, 1.0, 1.0]))) == pytest.approx(3.0)


def test_dcdac_loss_eq7():
    out = L.dcdac_loss(0.1, 2.0, 1.0, 4.0, 3.0, c_v=0.5, c_e=0.1)
    assert float(out) == pytest.approx(0.1 * 2.0 + 0.9 * (1.0 + 2.0 - 0.3))
    assert float(L.dcdac_loss(0.0, 2.0, 1.0, 4.0, 3.0, 0.5, 0.1)) == pytest.approx(2.7)
    assert float(L.dcdac_loss(1.0, 2.0, 1.0, 4.0, 3.0, 0.5, 0.1)) == pytest.approx(2.0)
    g = jax.grad(lambda b: L.dcdac_loss(b, 2.0, 1.0, 4.0, 3.0))(0.3)
    assert float(g) == 0.0
    grads = jax.grad(lambda x: L.dcdac_loss(0.25, *x, c_v=0.5, c_e=0.1))((2.0, 1.0, 4.0, 3.0))
    np.testing.assert_allclose(grads, [0.25, 0.75, 0.375, -0.075], rtol=1e-6)


def test_bc_loss():
    logits = jnp.array([[0.0, 0.0, np.log(2.0)], [0.0, 0.0, np.log(2.0)]])
    actions = jnp.array([2, 0])
    assert float(L.bc_loss(logits, actions)) == pytest.approx(1.5 * np.log(2.0), rel=1e-6)
    assert float(L.bc_loss(logits, actions, jnp.array([1.0, 0.0]))) == pytest.approx(np.log(2.0))


def test_ppo_clip_loss():
    logp_old = jnp.zeros(3)
    logp_new = jnp.log(jnp.array([1.5, 0.5, 1.0]))
    adv = jnp.array([1.0, -1.0, 1.0])
    # per-sample surrogate: min(1.5, 1.2)=1.2; min(-0.5, -0.8)=-0.8; 1.0
    expected = -(1.2 - 0.8 + 1.0) / 3.0
    assert float(L.ppo_clip_loss(logp_new, logp_old, adv, 0.2)) == pytest.approx(expected, rel=1e-6)
    g = jax.grad(lambda lp: L.ppo_clip_loss(lp, logp_old, adv, 0.2))(logp_new)
    np.testing.assert_allclose(g, [0.0, 0.0, -1.0 / 3.0], atol=1e-7)
    for gi in jax.grad(lambda lo, a: L.ppo_clip_loss(logp_new, lo, a, 0.2), argnums=(0, 1))(logp_old, adv):
        np.testing.assert_array_equal(gi, 0.0)


def _gae_ref(r, v, boot, d, lam):
    r, v, boot, d = (np.asarray(x, np.float64) for x in (r, v, boot, d))
    T = r.shape[0]
    adv = np.zeros_like(r)
    acc = np.zeros_like(boot)
    for t in reversed(range(T)):
        nv = boot if t == T - 1 else v[t + 1]
        acc = r[t] + d[t] * nv - v[t] + d[t] * lam * acc
        adv[t] = acc
    return adv, adv + v


@pytest.mark.parametrize("lam", [0.0, 0.9, 1.0])
def test_gae_matches_numpy(lam):
    rng = np.random.default_rng(0)
    T, B = 6, 3
    r = rng.normal(size=(T, B)).astype(np.float32)
    v = rng.normal(size=(T, B)).astype(np.float32)
    boot = rng.normal(size=(B,)).astype(np.float32)
    d = (0.99 * (rng.random((T, B)) > 0.2)).astype(np.float32)
    out = L.gae(jnp.array(r), jnp.array(v), jnp.array(boot), jnp.array(d), lam)
    chex.assert_shape([out.advantages, out.returns], [(T, B), (T, B)])
    adv_ref, ret_ref = _gae_ref(r, v, boot, d, lam)
    np.testing.assert_allclose(out.advantages, adv_ref, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(out.returns, ret_ref, rtol=1e-5, atol=1e-5)
    jout = jax.jit(L.gae)(jnp.array(r), jnp.array(v), jnp.array(boot), jnp.array(d), lam)
    np.testing.assert_allclose(jout.advantages, out.advantages, rtol=1e-6, atol=1e-6)


def test_gae_lambda_one_is_discounted_return():
    r = jnp.array([1.0, 0.0, 2.0])
    v = jnp.array([0.3, -0.2, 0.7])
    d = jnp.array([0.5, 0.5, 0.5])
    adv, ret = L.gae(r, v, jnp.array(4.0), d, 1.0)
    # G_2 = 2 + .5*4 = 4; G_1 = 0 + .5*4 = 2; G_0 = 1 + .5*2 = 2
    np.testing.assert_allclose(ret, [2.0, 2.0, 4.0], rtol=1e-6)


def test_losses_jit_matches_eager():
    rng = np.random.default_rng(1)
    logp = jnp.array(-rng.random((4, 2)), jnp.float32)
    G = jnp.array(rng.normal(size=(4, 2)), jnp.float32)
    V = jnp.array(rng.normal(size=(4, 2)), jnp.float32)
    m = jnp.array([[1.0], [1.0], [0.0], [1.0]])
    for fn, args in [
        (L.demo_loss, (logp, G, V, m)),
        (L.policy_gradient_loss, (logp, G, m)),
        (L.value_loss, (G, V, m)),
    ]:
        np.testing.assert_allclose(jax.jit(fn)(*args), fn(*args), rtol=1e-6)
