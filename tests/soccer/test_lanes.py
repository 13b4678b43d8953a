"""where_map (soccer/lanes.py) and Env.step_lanes against the plain vmap of Env.step."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dcdac_jax.rollout import reset_lanes
from dcdac_jax.soccer import make_env
from dcdac_jax.soccer.actions import GO_TO_BALL, SHOOT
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


def _compare_lanes(env, lanes, steps, action_fn, seed=0):
    """Run vmap(step) and step_lanes side by side; every output agrees (observations to float
    rounding: the two programs fuse the same arithmetic differently), states exactly."""
    obs, st = reset_lanes(env, jax.random.key(seed), lanes)
    ref = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))
    new = jax.jit(env.step_lanes)
    p = env.default_params
    s_ref, s_new = st, st
    key = jax.random.key(seed + 1)
    ends, kick_lanes = 0, 0
    for t in range(steps):
        key, k1, k2 = jax.random.split(key, 3)
        keys = jax.random.split(k1, lanes)
        acts = action_fn(t, k2)
        r_ref, r_new = ref(keys, s_ref, acts, p), new(keys, s_new, acts, p)
        for a, b in zip(jax.tree.leaves(r_ref), jax.tree.leaves(r_new), strict=True):
            a, b = np.asarray(a), np.asarray(b)
            if a.dtype == np.float32:
                np.testing.assert_allclose(b, a, rtol=0, atol=1e-6, err_msg=f"cycle {t}")
            else:
                np.testing.assert_array_equal(b, a, err_msg=f"cycle {t}")
        for a, b in zip(jax.tree.leaves(r_ref[1]), jax.tree.leaves(r_new[1]), strict=True):
            np.testing.assert_array_equal(np.asarray(b), np.asarray(a), err_msg=f"state, cycle {t}")
        s_ref, s_new = r_ref[1], r_new[1]
        ends += int(np.sum(np.asarray(r_ref[3] | r_ref[4])))
        attackers = np.asarray(s_ref.player_pos)[:, : env.num_agents]
        near = np.linalg.norm(np.asarray(s_ref.ball_pos)[:, None] - attackers, axis=-1)
        kick_lanes = max(kick_lanes, int(np.sum(np.any(near <= p.kickable_area, axis=-1))))  # most in one cycle
    return ends, kick_lanes


@pytest.mark.users_codegen
def test_step_lanes_equals_vmapped_step_with_random_actions():
    env = make_env("2v2")
    lanes = 128
    ends, kick_lanes = _compare_lanes(env, lanes, 80, lambda t, k: jax.random.randint(k, (lanes, 2), 0, 12))
    assert ends > 20 and kick_lanes > 0  # resets and kick searches happened, through the gathered branches


@pytest.mark.users_codegen
def test_step_lanes_when_every_lane_ends_and_every_lane_can_kick():
    # a 4-cycle clock: all lanes truncate together (more than any gather size: the full branch);
    # chasing the ball then shooting puts many lanes in the kick search at once (2v2, as above:
    # the environment parameters are arguments of the compared programs, so both tests share them)
    env = make_env("2v2", max_trial_time=4, offense_offset_scale=0.0)  # attackers start on the ball
    lanes = 128
    actions = lambda t, k: jnp.full((lanes, 2), GO_TO_BALL if t % 3 else SHOOT, jnp.int32)
    ends, kick_lanes = _compare_lanes(env, lanes, 13, actions)
    assert ends >= 3 * lanes and kick_lanes > lanes // 4  # one cycle had more than the kick-search gather holds


def test_step_lanes_checks_actions():
    env = make_env("2v2")
    obs, st = jax.jit(lambda k: reset_lanes(env, k, 4))(jax.random.key(0))
    keys = jax.random.split(jax.random.key(1), 4)
    with pytest.raises(ValueError, match=r"shape \(lanes, 2\)"):
        env.step_lanes(keys, st, jnp.zeros((4, 3), jnp.int32))
    with pytest.raises(TypeError, match="integers"):
        env.step_lanes(keys, st, jnp.zeros((4, 2), jnp.float32))
