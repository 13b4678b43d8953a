"""where_map (soccer/lanes.py) and Env.step_lanes against the plain vmap of Env.step."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dcdac_jax.rollout import reset_lanes
from dcdac_jax.soccer import make_env
from dcdac_jax.soccer.lanes import capacity_tiers, where_map


def _fn(x, y):
    return {"a": jnp.sin(x) * y[0], "b": (y * 2.0 + x).astype(jnp.float32)}


def _reference(mask, x, y, into):
    out = jax.vmap(_fn)(x, y)
    return {
        "a": np.where(mask, np.asarray(out["a"]), np.asarray(into["a"])),
        "b": np.where(mask[:, None], np.asarray(out["b"]), np.asarray(into["b"])),
    }


@pytest.mark.parametrize("selected", [0, 1, 3, 4, 5, 9, 16])  # empty, in each tier, and every lane
def test_where_map_equals_masked_vmap_in_every_branch(selected):
    lanes = 16
    rng = np.random.default_rng(selected)
    x = jnp.asarray(rng.normal(size=lanes), jnp.float32)
    y = jnp.asarray(rng.normal(size=(lanes, 3)), jnp.float32)
    mask = np.zeros(lanes, bool)
    mask[rng.choice(lanes, selected, replace=False)] = True
    into = {"a": jnp.full((lanes,), -7.0), "b": jnp.full((lanes, 3), 5.0)}
    got = jax.jit(lambda m: where_map(_fn, m, (x, y), into, tiers=(2, 4)))(jnp.asarray(mask))
    want = _reference(mask, x, y, into)
    for k in want:
        np.testing.assert_allclose(np.asarray(got[k]), want[k], rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(np.asarray(got["a"])[~mask], -7.0)  # unselected lanes untouched


def test_where_map_under_an_outer_vmap():
    lanes = 8
    x = jnp.arange(2 * lanes, dtype=jnp.float32).reshape(2, lanes)
    y = jnp.ones((2, lanes, 3))
    masks = jnp.asarray(np.array([[1, 0, 0, 0, 0, 0, 0, 0], [1, 1, 1, 1, 1, 0, 1, 1]], bool))
    into = {"a": jnp.zeros((2, lanes)), "b": jnp.zeros((2, lanes, 3))}
    got = jax.vmap(lambda m, a, b, i: where_map(_fn, m, (a, b), i, tiers=(1, 2)))(masks, x, y, into)
    for r in range(2):
        want = _reference(np.asarray(masks[r]), x[r], y[r], jax.tree.map(lambda v: v[r], into))
        np.testing.assert_allclose(np.asarray(got["a"][r]), want["a"], rtol=1e-6)


def test_capacity_tiers():
    assert capacity_tiers(4096, (1 / 32, 1 / 8)) == (128, 512)
    assert capacity_tiers(100, (1 / 32, 1 / 8), min_lanes=1, min_extra=1) == (4, 13)
    assert capacity_tiers(100, (1 / 32, 1 / 8), min_lanes=1) == (13,)  # a 4-lane gather is not worth a branch
    assert capacity_tiers(256, (1 / 16, 1 / 4)) == (64,) and capacity_tiers(1024, (1 / 16, 1 / 4)) == (64, 256)
    assert capacity_tiers(4, (1 / 32, 1 / 8), min_lanes=1) == (1,)
    assert capacity_tiers(1, (1 / 32,), min_lanes=1) == ()  # one lane: nothing to gather
    assert capacity_tiers(100, (1 / 32, 1 / 8)) == ()  # fewer lanes than gathering pays for


def test_step_lanes_checks_actions():
    env = make_env("2v2")
    obs, st = jax.jit(lambda k: reset_lanes(env, k, 4))(jax.random.key(0))
    keys = jax.random.split(jax.random.key(1), 4)
    with pytest.raises(ValueError, match=r"shape \(lanes, 2\)"):
        env.step_lanes(keys, st, jnp.zeros((4, 3), jnp.int32))
    with pytest.raises(TypeError, match="integers"):
        env.step_lanes(keys, st, jnp.zeros((4, 2), jnp.float32))
