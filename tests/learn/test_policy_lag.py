import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dcdac_jax.learn.policy_lag import PolicyLag, lag_get, lag_init, lag_push, worker_params


def P(i):
    return {"w": jnp.full((2, 3), float(i)), "b": {"c": jnp.full((3,), i, jnp.int32)}}


def val(p):
    w = float(p["w"][0, 0])
    np.testing.assert_array_equal(p["w"], w)
    np.testing.assert_array_equal(p["b"]["c"], int(w))
    return int(w)


def test_init_shapes():
    buf = lag_init(P(0), 3)
    assert isinstance(buf, PolicyLag) and buf.size == 3 and int(buf.head) == 0
    chex.assert_shape([buf.snapshots["w"], buf.snapshots["b"]["c"]], [(3, 2, 3), (3, 3)])
    for lag in range(3):
        assert val(lag_get(buf, lag)) == 0
    with pytest.raises(ValueError):
        lag_init(P(0), 0)


def test_push_and_get_sequence():
    buf = lag_init(P(0), 3)
    buf = lag_push(buf, P(1))
    assert [val(lag_get(buf, k)) for k in range(3)] == [1, 0, 0]  # unfilled slots: initial
    for i in range(2, 5):
        buf = lag_push(buf, P(i))
    assert [val(lag_get(buf, k)) for k in range(3)] == [4, 3, 2]
    assert val(lag_get(buf, 7)) == 2  # clipped to K-1
    assert val(lag_get(buf, -3)) == 4  # clipped to 0


def test_k1_is_synchronous():
    buf = lag_init(P(0), 1)
    for i in range(1, 4):
        buf = lag_push(buf, P(i))
        assert [val(lag_get(buf, k)) for k in range(3)] == [i, i, i]


def test_under_jit_traced_lag_and_workers():
    push = jax.jit(lag_push)
    get = jax.jit(lag_get)
    buf = lag_init(P(0), 4)
    for i in range(1, 7):
        buf = push(buf, P(i))
    assert [val(get(buf, jnp.int32(k))) for k in range(5)] == [6, 5, 4, 3, 3]

    wp = jax.jit(worker_params)(buf, jnp.array([0, 2, 1, 9]))
    chex.assert_shape([wp["w"], wp["b"]["c"]], [(4, 2, 3), (4, 3)])
    np.testing.assert_array_equal(wp["w"][:, 0, 0], [6, 4, 5, 3])
    np.testing.assert_array_equal(wp["b"]["c"][:, 0], [6, 4, 5, 3])

    # whole loop inside one jit (lax.scan): push i, read lag 1 -> i-1
    @jax.jit
    def loop(buf):
        def body(b, i):
            b = lag_push(b, P(0) | {"w": jnp.full((2, 3), i.astype(jnp.float32))})
            return b, lag_get(b, 1)["w"][0, 0]

        return jax.lax.scan(body, buf, jnp.arange(10, 14))[1]

    np.testing.assert_array_equal(loop(lag_init(P(0), 2)), [0, 10, 11, 12])


def test_worker_params_rejects_scalar():
    with pytest.raises(ValueError, match="lags"):
        worker_params(lag_init(P(0), 2), jnp.int32(0))
