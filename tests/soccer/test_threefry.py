"""soccer/threefry.py: the published known answers, and jax.random's own bits for the same keys."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dcdac_jax.soccer import threefry


@pytest.mark.parametrize(
    "key, counter, expected",
    [  # Random123's known-answer vectors for Threefry-2x32, 20 rounds
        ((0, 0), (0, 0), (0x6B200159, 0x99BA4EFE)),
        ((0xFFFFFFFF, 0xFFFFFFFF), (0xFFFFFFFF, 0xFFFFFFFF), (0x1CB996FC, 0xBB002BE7)),
        ((0x13198A2E, 0x03707344), (0x243F6A88, 0x85A308D3), (0xC4923A9C, 0x483DF7A0)),
    ],
)
def test_known_answers(key, counter, expected):
    words = [jnp.uint32(w) for w in (*key, *counter)]
    out = jax.jit(threefry.threefry2x32)(*words)
    assert (int(out[0]), int(out[1])) == expected


@pytest.mark.parametrize("seed", [0, 1, 12345, 2**31 + 7])
@pytest.mark.parametrize("shape", [(1,), (30,), (4, 9)])
def test_uniform_is_jax_random_uniform_bit_for_bit(seed, shape):
    key = jax.random.key(seed)
    ours = jax.jit(threefry.uniform, static_argnums=1)(key, shape)
    np.testing.assert_array_equal(ours, jax.random.uniform(key, shape))


def test_split_is_jax_random_split_and_vmaps_over_lanes():
    keys = jax.random.split(jax.random.key(3), 64)
    ours = jax.jit(jax.vmap(threefry.split))(keys)
    theirs = jax.vmap(jax.random.split)(keys)
    np.testing.assert_array_equal(jax.random.key_data(ours), jax.random.key_data(theirs))
    assert ours.dtype == theirs.dtype and ours.shape == (64, 2)
    many = threefry.split(jax.random.key(9), 5)
    theirs = jax.random.split(jax.random.key(9), 5)
    np.testing.assert_array_equal(jax.random.key_data(many), jax.random.key_data(theirs))
    # raw uint32[2] keys (the legacy PRNGKey) too
    raw = jax.random.PRNGKey(4)
    np.testing.assert_array_equal(threefry.split(raw), jax.random.split(raw))
    np.testing.assert_array_equal(threefry.uniform(raw, (7,)), jax.random.uniform(raw, (7,)))


def test_other_key_implementations_are_jax_randoms():
    key = jax.random.key(5, impl="rbg")
    np.testing.assert_array_equal(threefry.uniform(key, (6,)), jax.random.uniform(key, (6,)))
    np.testing.assert_array_equal(
        jax.random.key_data(threefry.split(key, 3)), jax.random.key_data(jax.random.split(key, 3))
    )


def test_the_other_counter_layout_is_jax_randoms():
    key = jax.random.key(11)
    jax.config.update("jax_threefry_partitionable", False)
    try:
        np.testing.assert_array_equal(threefry.uniform(key, (9,)), jax.random.uniform(key, (9,)))
        theirs = jax.random.split(key, 3)
        np.testing.assert_array_equal(jax.random.key_data(threefry.split(key, 3)), jax.random.key_data(theirs))
    finally:
        jax.config.update("jax_threefry_partitionable", True)
