import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dcdac_jax.learn.networks import (
    ActorCritic,
    apply_agents,
    init_agent_params,
    log_prob_entropy,
    num_param_copies,
    sample_actions,
)

A, D = 3, 5
NET = ActorCritic(hidden=(8, 8), num_actions=12)


@pytest.fixture(scope="module")
def params():
    return init_agent_params(jax.random.PRNGKey(0), NET, A, D)


def test_param_layout_and_independence(params):
    assert num_param_copies(params) == A
    for leaf in jax.tree_util.tree_leaves(params):
        assert leaf.shape[0] == A
    k = np.asarray(params["params"]["torso_0"]["kernel"])
    chex.assert_shape(k, (A, D, 8))
    assert not np.allclose(k[0], k[1]) and not np.allclose(k[1], k[2])


def test_orthogonal_init_gains(params):
    p = params["params"]
    w = np.asarray(p["torso_1"]["kernel"][0])  # square [8, 8]
    np.testing.assert_allclose(w.T @ w, 2.0 * np.eye(8), atol=1e-5)
    wp = np.asarray(p["policy"]["kernel"][0])  # [8, 12]: orthonormal rows, gain 0.01
    np.testing.assert_allclose(wp @ wp.T, 1e-4 * np.eye(8), atol=1e-8)
    wv = np.asarray(p["value"]["kernel"][0])  # [8, 1]: unit column
    np.testing.assert_allclose(np.sum(wv**2), 1.0, atol=1e-5)
    np.testing.assert_array_equal(np.asarray(p["torso_0"]["bias"]), 0.0)


def test_apply_agents_shapes_and_per_agent(params):
    T, L = 2, 4
    obs = jax.random.normal(jax.random.PRNGKey(1), (T, L, A, D))
    logits, value = apply_agents(NET, params, obs)
    chex.assert_shape(logits, (T, L, A, 12))
    chex.assert_shape(value, (T, L, A))
    for i in range(A):
        p_i = jax.tree_util.tree_map(lambda x: x[i], params)
        l_i, v_i = NET.apply(p_i, obs[:, :, i, :])
        np.testing.assert_allclose(logits[:, :, i], l_i, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(value[:, :, i], v_i, rtol=1e-5, atol=1e-6)
    # equal inputs -> different outputs for independent agents
    same = jnp.broadcast_to(obs[:, :, :1], obs.shape)
    _, v_same = apply_agents(NET, params, same)
    assert not np.allclose(v_same[..., 0], v_same[..., 1])
    # jit agrees with eager
    lj, vj = jax.jit(apply_agents, static_argnums=0)(NET, params, obs)
    np.testing.assert_allclose(lj, logits, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(vj, value, rtol=1e-5, atol=1e-6)
    # no batch dims: [A, D]
    l0, v0 = apply_agents(NET, params, obs[0, 0])
    chex.assert_shape([l0, v0], [(A, 12), (A,)])


def test_shared_params():
    sp = init_agent_params(jax.random.PRNGKey(2), NET, A, D, share=True)
    assert num_param_copies(sp) == 1
    x = jax.random.normal(jax.random.PRNGKey(3), (4, 1, D))
    obs = jnp.broadcast_to(x, (4, A, D))
    logits, value = apply_agents(NET, sp, obs)
    chex.assert_shape([logits, value], [(4, A, 12), (4, A)])
    for i in range(1, A):
        np.testing.assert_allclose(logits[:, i], logits[:, 0], rtol=1e-6)
        np.testing.assert_allclose(value[:, i], value[:, 0], rtol=1e-6)


def _mlp64(p, x):
    """The network in float64 numpy: ReLU torso, then the policy and value heads."""
    p = jax.tree_util.tree_map(lambda v: np.asarray(v, np.float64), p["params"])
    h = np.asarray(x, np.float64)
    for i in range(len(NET.hidden)):
        h = np.maximum(h @ p[f"torso_{i}"]["kernel"] + p[f"torso_{i}"]["bias"], 0.0)
    return h @ p["policy"]["kernel"] + p["policy"]["bias"], (h @ p["value"]["kernel"] + p["value"]["bias"])[..., 0]


@pytest.mark.parametrize("share", [True, False])
def test_apply_agents_against_float64(share):
    params = init_agent_params(jax.random.PRNGKey(4), NET, A, D, share=share)
    obs = jax.random.normal(jax.random.PRNGKey(5), (3, 2, A, D))
    logits, value = apply_agents(NET, params, obs)
    for i in range(A):
        p_i = jax.tree_util.tree_map(lambda x, i=i: x[0 if share else i], params)
        l64, v64 = _mlp64(p_i, obs[:, :, i])
        np.testing.assert_allclose(logits[:, :, i], l64, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(value[:, :, i], v64, rtol=1e-5, atol=1e-6)


def test_shared_gradient_sums_every_agents_rows():
    """The shared copy's gradient is the sum of the gradients of each agent's own rows."""
    sp = init_agent_params(jax.random.PRNGKey(9), NET, A, D, share=True)
    obs = jax.random.normal(jax.random.PRNGKey(10), (6, A, D))

    def loss(p):
        logits, value = apply_agents(NET, p, obs)
        return jnp.sum(jnp.tanh(logits)) + jnp.sum(value**2)

    def loss_agent(p, i):
        logits, value = NET.apply(jax.tree_util.tree_map(lambda x: x[0], p), obs[:, i])
        return jnp.sum(jnp.tanh(logits)) + jnp.sum(value**2)

    g = jax.grad(loss)(sp)
    parts = [jax.grad(loss_agent)(sp, i) for i in range(A)]
    total = jax.tree_util.tree_map(lambda *xs: sum(xs), *parts)
    jax.tree_util.tree_map(lambda x, y: np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-6), g, total)


def test_bad_agent_count(params):
    with pytest.raises(ValueError, match="leading axis"):
        apply_agents(NET, params, jnp.zeros((2, A + 1, D)))


def test_log_prob_entropy_and_sampling():
    logits = jnp.array([[0.0, 0.0, jnp.log(2.0)], [1.0, 2.0, 3.0]])
    actions = jnp.array([2, 0])
    logp, ent = log_prob_entropy(logits, actions)
    ref = jax.nn.log_softmax(logits)
    np.testing.assert_allclose(logp, [ref[0, 2], ref[1, 0]], rtol=1e-6)
    np.testing.assert_allclose(logp[0], np.log(0.5), rtol=1e-6)
    p = np.exp(np.asarray(ref))
    np.testing.assert_allclose(ent, -(p * np.asarray(ref)).sum(-1), rtol=1e-5)
    _, ent_u = log_prob_entropy(jnp.zeros((12,)), jnp.array(3))
    np.testing.assert_allclose(ent_u, np.log(12.0), rtol=1e-6)
    a, lp = sample_actions(jax.random.PRNGKey(0), logits)
    assert a.dtype == jnp.int32 and a.shape == (2,)
    np.testing.assert_allclose(lp, log_prob_entropy(logits, a)[0], rtol=1e-6)
