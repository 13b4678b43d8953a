"""Env API: make_env, reset placement, bad input, determinism, vmap agreement, reward, invariants."""

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from simtools import RESET, STEP, canon, place

from dcdac_jax.soccer import IN_PLAY, OUT_OF_TIME, SCENARIOS, Env, deterministic, make_env
from dcdac_jax.soccer.params import START_OFFSETS

ENV2 = make_env("2v2")  # static argument: always the default env, params passed explicitly
ENV1 = make_env("1v0")
P2 = ENV2.default_params
DP2 = deterministic(P2)
DP1 = deterministic(ENV1.default_params)
IDLE2 = jnp.array([11, 11], jnp.int32)  # SHOOT without the ball: no command
FAR2 = [[1.0, -33.0], [1.0, 33.0], [52.0, -33.0], [52.0, 33.0]]
D = 85.91  # max HFO distance: proximity = 1 - 2 d / D


def random_actions(key, n):
    return jax.random.randint(key, (n,), 0, 12, dtype=jnp.int32)


# ----------------------------------------------------------------------------- make_env
@pytest.mark.parametrize(
    "name,agents,players,obs_dim",
    [
        ("1v0", 1, 1, 58),
        ("1v1", 1, 2, 67),
        ("2v2", 2, 4, 85),
        ("2v5", 2, 7, 112),
        ("4v5", 4, 9, 130),
    ],
)
def test_make_env_sizes(name, agents, players, obs_dim):
    env = make_env(name)
    # obs_dim = 58 + 9 (T + O): T = agents - 1 teammates, O = defense count (goalie included)
    assert obs_dim == 58 + 9 * ((agents - 1) + (players - agents))
    assert (env.num_agents, env.num_players, env.obs_dim, env.num_actions) == (agents, players, obs_dim, 12)
    assert name in SCENARIOS


def test_make_env_params_and_overrides():
    p = make_env("2v2").default_params
    assert (p.ball_decay, p.player_decay, p.ball_speed_max, p.player_speed_max) == (0.94, 0.4, 3.0, 1.05)
    assert p.kickable_area == pytest.approx(1.085)
    assert (p.player_rand, p.ball_rand, p.kick_rand) == (0.1, 0.05, 0.1)  # noise on by default
    assert (p.max_untouched_time, p.max_trial_time) == (100, 500)
    q = make_env("2v2", deterministic_mode=True, max_trial_time=200, sparse_reward=True).default_params
    assert (q.player_rand, q.ball_rand, q.kick_rand) == (0.0, 0.0, 0.0)
    assert (q.max_trial_time, q.sparse_reward) == (200, True)
    assert q.ball_decay == 0.94  # the rest untouched
    assert make_env("3v3").obs_dim == 58 + 9 * (2 + 3)  # any "<n>v<m>"


def test_make_env_bad_input():
    with pytest.raises(ValueError, match="bogus"):
        make_env("bogus")
    with pytest.raises(ValueError, match="3x3"):
        make_env("3x3")
    with pytest.raises(ValueError, match="0v2"):
        make_env("0v2")  # at least one attacker
    with pytest.raises(TypeError):
        make_env(22)
    with pytest.raises(TypeError, match="not_a_field"):
        make_env("2v2", not_a_field=1)
    with pytest.raises(TypeError, match="ball_decy"):
        make_env("2v2", deterministic_mode=True, ball_decy=0.9)


# ----------------------------------------------------------------------------- reset
def test_reset_shapes():
    obs, s = RESET(ENV2, jax.random.PRNGKey(0), P2)
    chex.assert_shape(obs, (2, 85))
    assert obs.dtype == jnp.float32
    chex.assert_shape([s.ball_pos, s.ball_vel, s.prev_ball_pos], (2,))
    chex.assert_shape([s.player_pos, s.player_vel], (4, 2))
    chex.assert_shape([s.player_body, s.stamina, s.effort, s.recovery, s.capacity], (4,))
    chex.assert_shape([s.time, s.untouched, s.turnover, s.holder], ())


@pytest.fixture(scope="module")
def resets_4v5():
    env = make_env("4v5")
    keys = jax.random.split(jax.random.PRNGKey(42), 512)
    vreset = jax.jit(jax.vmap(Env.reset, in_axes=(None, 0, None)), static_argnums=0)
    # default placement, and one with the ball fixed at (20, 0) and offsets scaled 5 m (never clamped)
    fixed = env.default_params.replace(ball_x_min=20.0, ball_x_max=20.0, ball_y_max=0.0, offense_offset_scale=5.0)
    return jax.device_get(vreset(env, keys, env.default_params)[1]), jax.device_get(vreset(env, keys, fixed)[1])


def test_reset_placement_ranges(resets_4v5):
    s, _ = resets_4v5
    # ball x in [0, 10.5], y in [-27.2, 27.2], at rest
    assert s.ball_pos[:, 0].min() >= 0.0 and s.ball_pos[:, 0].max() <= 10.5
    assert np.abs(s.ball_pos[:, 1]).max() <= 27.2
    assert s.ball_pos[:, 0].max() > 9.0 and s.ball_pos[:, 0].min() < 1.5  # spread over the range
    np.testing.assert_array_equal(s.ball_vel, 0.0)
    # attackers clamped to x in [-0.1, 52.5], y in [-27.2, 27.2]
    att = s.player_pos[:, :4]
    assert att[..., 0].min() >= -0.1 and att[..., 0].max() <= 52.5
    assert np.abs(att[..., 1]).max() <= 27.2 + 1e-5
    # goalkeeper on (52.5, 0); other defenders x in [42, 52.5], |y| <= 27.2
    np.testing.assert_array_equal(s.player_pos[:, 4], np.tile([52.5, 0.0], (512, 1)))
    dfd = s.player_pos[:, 5:]
    assert dfd[..., 0].min() >= 42.0 and dfd[..., 0].max() <= 52.5
    assert np.abs(dfd[..., 1]).max() <= 27.2
    # everything at rest and fresh
    np.testing.assert_array_equal(s.player_vel, 0.0)
    np.testing.assert_array_equal(s.stamina, 8000.0)
    np.testing.assert_array_equal(s.effort, 1.0)
    np.testing.assert_array_equal(s.recovery, 1.0)
    np.testing.assert_array_equal(s.capacity, 130600.0)
    assert (s.time == 0).all() and (s.untouched == 0).all() and (s.turnover == 0).all() and (s.holder == -1).all()
    np.testing.assert_array_equal(s.prev_ball_pos, s.ball_pos)
    assert np.abs(s.player_body).max() <= math.pi


def test_reset_attacker_offsets_are_distinct_draws_from_hfo_list(resets_4v5):
    # ball fixed at (20, 0) and scale 5: attacker i at ball + 5 (U(0,1)^2 + offset_i), so the offset
    # is floor((p - ball) / 5), every draw a member of HFO's list and distinct within a lane
    _, s = resets_4v5
    rel = (s.player_pos[:, :4] - np.array([20.0, 0.0])) / 5.0
    cells = np.floor(rel).astype(int)  # [512, 4, 2]
    frac = rel - cells
    assert frac.min() >= 0.0 and frac.max() < 1.0
    allowed = {tuple(o) for o in START_OFFSETS}
    counts = {o: 0 for o in allowed}
    first = {o: 0 for o in allowed}
    for lane in cells:
        picks = [tuple(c) for c in lane]
        assert set(picks) <= allowed
        assert len(set(picks)) == 4  # without replacement
        for p in picks:
            counts[p] += 1
        first[picks[0]] += 1
    # 2048 draws over 10 offsets: 204.8 expected each (sd ~13.6); 512 first picks: 51.2 (sd ~6.8)
    assert all(140 <= c <= 270 for c in counts.values()), counts
    assert all(20 <= c <= 85 for c in first.values()), first


# ----------------------------------------------------------------------------- actions input
def test_bad_action_shapes_and_dtypes():
    _, s = RESET(ENV2, jax.random.PRNGKey(0), P2)
    k = jax.random.PRNGKey(1)
    for bad in (jnp.zeros((3,), jnp.int32), jnp.zeros((1, 2), jnp.int32), jnp.int32(0)):
        with pytest.raises(ValueError, match="shape"):
            STEP(ENV2, k, s, bad, P2)
    with pytest.raises(TypeError, match="dtype"):
        STEP(ENV2, k, s, jnp.array([1.0, 2.0]), P2)
    with pytest.raises(TypeError):
        STEP(ENV2, k, s, jnp.array([True, False]), P2)


def test_out_of_range_actions_are_clipped():
    # attacker 0 has the ball (0.5 m ahead) so SHOOT (11) and MOVE_E (0) both act, differently
    players = [[39.5, 0.0], [30.0, 10.0], [52.5, 0.0], [45.0, 25.0]]
    s = place(ENV2, DP2, [40.0, 0.0], players=players)
    k = jax.random.PRNGKey(3)
    out = lambda a: STEP(ENV2, k, s, jnp.array(a, jnp.int32), DP2)
    chex.assert_trees_all_equal(out([99, 4]), out([11, 4]))
    chex.assert_trees_all_equal(out([-5, 4]), out([0, 4]))
    chex.assert_trees_all_equal(out([2, 1000]), out([2, 11]))
    # and the comparison is not vacuous: the two actions do different things here
    assert not np.allclose(out([11, 4])[1].ball_pos, out([0, 4])[1].ball_pos)
    assert bool(out([11, 4])[5]["kick_fault"][0]) is False
    # SHOOT without the ball is a kick fault (attacker 1)
    assert bool(out([0, 11])[5]["kick_fault"][1]) is True


# ----------------------------------------------------------------------------- determinism, vmap
def trajectory(key, steps=25, params=P2):
    k_reset, key = jax.random.split(key)
    _, s = RESET(ENV2, k_reset, params)
    out = []
    for _ in range(steps):
        key, ka, ks = jax.random.split(key, 3)
        obs, s, r, te, tr, info = STEP(ENV2, ks, s, random_actions(ka, 2), params)
        out.append(jax.device_get((obs, s.ball_pos, s.player_pos, r, te, tr, info["outcome"])))
    return out


def test_same_key_same_trajectory_different_key_differs():
    a, b, c = trajectory(jax.random.PRNGKey(7)), trajectory(jax.random.PRNGKey(7)), trajectory(jax.random.PRNGKey(8))
    chex.assert_trees_all_equal(a, b)
    assert not np.allclose(np.array([x[1] for x in a]), np.array([x[1] for x in c]))


def test_noise_is_keyed_and_deterministic_mode_is_not():
    # same state and actions, two step keys: noisy params give different players; deterministic
    # params give identical outcomes for any key (reset draws aside)
    _, s = RESET(ENV2, jax.random.PRNGKey(0), P2)
    s = s.replace(player_vel=jnp.full((4, 2), 0.3))
    acts = jnp.array([0, 2], jnp.int32)
    n1 = STEP(ENV2, jax.random.PRNGKey(1), s, acts, P2)[1]
    n2 = STEP(ENV2, jax.random.PRNGKey(2), s, acts, P2)[1]
    assert not np.allclose(n1.player_pos, n2.player_pos)
    d1 = STEP(ENV2, jax.random.PRNGKey(1), s, acts, DP2)[1]
    d2 = STEP(ENV2, jax.random.PRNGKey(2), s, acts, DP2)[1]
    np.testing.assert_array_equal(d1.player_pos, d2.player_pos)
    np.testing.assert_array_equal(d1.ball_pos, d2.ball_pos)


VSTEP = jax.jit(jax.vmap(Env.step, in_axes=(None, 0, 0, 0, None)), static_argnums=0)
VRESET = jax.jit(jax.vmap(Env.reset, in_axes=(None, 0, None)), static_argnums=0)


@pytest.mark.parametrize("lanes", [1, pytest.param(4096, marks=pytest.mark.slow)])
def test_vmapped_step_agrees_with_single_lane(lanes):
    key = jax.random.PRNGKey(11)
    k_reset, k_act, k_step = jax.random.split(key, 3)
    _, batch = VRESET(ENV2, jax.random.split(k_reset, lanes), P2)
    probe = sorted({0, lanes // 2, lanes - 1})
    singles = {i: jax.tree.map(lambda x: x[i], batch) for i in probe}
    for t in range(3):
        acts = jax.random.randint(jax.random.fold_in(k_act, t), (lanes, 2), 0, 12, dtype=jnp.int32)
        keys = jax.random.split(jax.random.fold_in(k_step, t), lanes)
        vout = VSTEP(ENV2, keys, canon(batch), acts, P2)
        batch = vout[1]
        chex.assert_shape(vout[0], (lanes, 2, 85))
        chex.assert_shape(vout[2], (lanes, 2))
        chex.assert_shape([vout[3], vout[4], vout[5]["outcome"]], (lanes,))
        for i in probe:
            sout = STEP(ENV2, keys[i], singles[i], acts[i], P2)
            singles[i] = sout[1]
            lane = jax.tree.map(lambda x: x[i], vout)
            assert_same(lane, sout)


def assert_same(a, b):
    """Float leaves equal to float32 round-off, integer and bool leaves exactly."""
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    assert jax.tree.structure(a) == jax.tree.structure(b)
    for x, y in zip(la, lb):
        assert x.shape == y.shape and x.dtype == y.dtype
        if jnp.issubdtype(x.dtype, jnp.floating):
            np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-5)
        else:
            np.testing.assert_array_equal(x, y)


# ----------------------------------------------------------------------------- invariants
def make_rollout(lanes, steps, short_lanes):
    """jit(scan(vmap(step))) over random actions; lanes >= lanes - short_lanes use max_trial_time 60.

    Returns a function key -> dict of accumulated checks and counters.
    """
    env = ENV2
    vstep_p = jax.vmap(Env.step, in_axes=(None, 0, 0, 0, jax.tree.map(lambda _: None, P2).replace(max_trial_time=0)))
    limit = jnp.where(jnp.arange(lanes) >= lanes - short_lanes, 60, 500).astype(jnp.int32)
    params = P2.replace(max_trial_time=limit)

    def float_ok(tree):
        leaves = [x for x in jax.tree.leaves(tree) if jnp.issubdtype(x.dtype, jnp.floating)]
        return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in leaves]))

    def run(key):
        k0, k1 = jax.random.split(key)
        _, st = jax.vmap(Env.reset, in_axes=(None, 0, None))(env, jax.random.split(k0, lanes), P2)

        def body(carry, k):
            st, acc = carry
            ka, ks = jax.random.split(k)
            acts = jax.random.randint(ka, (lanes, 2), 0, 12, dtype=jnp.int32)
            obs, nst, r, te, tr, info = vstep_p(env, jax.random.split(ks, lanes), st, acts, params)
            out, length = info["outcome"], info["episode_length"]
            done = te | tr
            checks = dict(
                finite=float_ok((nst, obs, r, info["final_obs"])),
                obs_bounded=jnp.all(jnp.abs(obs) <= 1.0 + 1e-6) & jnp.all(jnp.abs(info["final_obs"]) <= 1.0 + 1e-6),
                obs_bounded_exact=jnp.all(jnp.abs(obs) <= 1.0) & jnp.all(jnp.abs(info["final_obs"]) <= 1.0),
                not_both=~jnp.any(te & tr),
                done_iff_outcome=jnp.all(done == (out != IN_PLAY)),
                outcome_range=jnp.all((out >= 0) & (out <= 4)),
                trunc_is_clock=jnp.all(jnp.where(tr, (out == OUT_OF_TIME) & (length == limit), True)),
                length_bound=jnp.all(length <= 500) & jnp.all(length <= limit) & jnp.all(length >= 1),
                time_consistent=jnp.all(jnp.where(done, nst.time == 0, nst.time == length)),
                time_advances=jnp.all(jnp.where(done, True, nst.time == st.time + 1)),
            )
            acc = dict(
                {n: acc[n] & v for n, v in checks.items()},
                counts=acc["counts"] + jnp.sum(jax.nn.one_hot(out, 5, dtype=jnp.int32) * done[:, None], axis=0),
                ended=acc["ended"] + jnp.sum(done),
                ended_len=acc["ended_len"] + jnp.sum(jnp.where(done, length, 0)),
                trunc=acc["trunc"] + jnp.sum(tr),
                trunc500=acc["trunc500"] + jnp.sum(tr & (length == 500)),
                max_len=jnp.maximum(acc["max_len"], jnp.max(length)),
            )
            return (nst, acc), None

        acc0 = dict(
            finite=True,
            obs_bounded=True,
            obs_bounded_exact=True,
            not_both=True,
            done_iff_outcome=True,
            outcome_range=True,
            trunc_is_clock=True,
            length_bound=True,
            time_consistent=True,
            time_advances=True,
            counts=jnp.zeros(5, jnp.int32),
            ended=jnp.int32(0),
            ended_len=jnp.int32(0),
            trunc=jnp.int32(0),
            trunc500=jnp.int32(0),
            max_len=jnp.int32(0),
        )
        acc0 = {n: jnp.asarray(v) for n, v in acc0.items()}
        (st, acc), _ = jax.lax.scan(body, (st, acc0), jax.random.split(k1, steps))
        acc["episodes_counter"] = jnp.sum(st.episode)
        acc["time_left"] = jnp.sum(st.time)
        return acc

    return jax.jit(run)


def check_invariants(acc, lanes, steps):
    acc = jax.device_get(acc)
    for name in (
        "finite",
        "obs_bounded",
        "not_both",
        "done_iff_outcome",
        "outcome_range",
        "trunc_is_clock",
        "length_bound",
        "time_consistent",
        "time_advances",
    ):
        assert bool(acc[name]), name
    counts = acc["counts"]
    assert counts[IN_PLAY] == 0  # an ended step always has an outcome
    assert int(acc["ended"]) == int(counts[1:].sum())  # counts add up
    assert int(acc["episodes_counter"]) == int(acc["ended"])  # every lane's episode counter agrees
    # every simulated cycle belongs to an ended episode or to the running one
    assert int(acc["ended_len"]) + int(acc["time_left"]) == lanes * steps
    assert int(acc["max_len"]) <= 500
    assert int(acc["trunc"]) <= int(counts[OUT_OF_TIME])  # truncations are OUT_OF_TIME endings
    return counts


@pytest.fixture(scope="module")
def rollout_small():
    lanes, steps = 64, 1000
    run = make_rollout(lanes, steps, short_lanes=16)
    return lanes, steps, run(jax.random.PRNGKey(2024))


def test_random_rollout_invariants(rollout_small):
    lanes, steps, acc = rollout_small
    counts = check_invariants(acc, lanes, steps)
    # 64 x 1000 cycles of random play end many episodes (about 870), by several kinds of outcome; the 16 lanes
    # with a 60-cycle clock get truncated
    assert int(acc["ended"]) > 500
    assert counts[2] > 0 and counts[4] > 0
    assert int(acc["trunc"]) > 0 and int(acc["trunc"]) <= counts[OUT_OF_TIME]


def test_random_rollout_observations_exactly_within_unit_interval(rollout_small):
    _, _, acc = rollout_small
    assert bool(acc["obs_bounded_exact"])


@pytest.mark.slow
def test_random_rollout_invariants_large():
    lanes, steps = 512, 3000
    run = make_rollout(lanes, steps, short_lanes=0)
    acc = run(jax.random.PRNGKey(7))
    counts = check_invariants(acc, lanes, steps)
    assert int(acc["trunc"]) == int(acc["trunc500"])  # with the 500 clock: truncation = length 500
    assert int(acc["ended"]) > 5000 and counts[1:].sum() == int(acc["ended"])
