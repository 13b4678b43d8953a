"""HFO low-level features (``LowLevelFeatureExtractor`` without the last-action flag): size, range,
hand-checked values."""

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from simtools import RESET, STEP

from dcdac_jax.soccer import EnvState, deterministic, make_env
from dcdac_jax.soccer.observe import observe

OBSERVE = jax.jit(observe, static_argnums=2)
VOBSERVE = jax.jit(jax.vmap(observe, in_axes=(0, None, None)), static_argnums=2)
D = 85.91
SCEN = {"1v0": (1, 0), "1v1": (1, 1), "2v2": (2, 2), "2v5": (2, 5), "4v5": (4, 5)}


# ----------------------------------------------------------------------------- size
@pytest.mark.parametrize("name", list(SCEN))
def test_observation_length(name):
    a, d = SCEN[name]
    expect = 58 + 9 * ((a - 1) + d)  # T = a - 1 teammates, O = d opponents (goalie included)
    env = make_env(name)
    assert env.obs_dim == expect
    obs, state = jax.eval_shape(lambda k: env.reset(k, env.default_params), jax.random.PRNGKey(0))
    assert obs.shape == (a, expect) and obs.dtype == jnp.float32
    step_obs = jax.eval_shape(
        lambda k, s: env.step(k, s, jnp.zeros((a,), jnp.int32), env.default_params), jax.random.PRNGKey(0), state
    )
    assert step_obs[0].shape == (a, expect) and step_obs[5]["final_obs"].shape == (a, expect)
    assert step_obs[2].shape == (a,)


def test_observation_length_table():
    assert [make_env(n).obs_dim for n in SCEN] == [58, 67, 85, 112, 130]


# ----------------------------------------------------------------------------- range
def blank_states(env, n):
    """n fresh-looking states (numpy), for features that only read the state."""
    p, a = env.num_players, env.num_agents
    z = lambda *shape: np.zeros((n,) + shape, np.float32)
    return EnvState(
        ball_pos=z(2),
        ball_vel=z(2),
        player_pos=z(p, 2),
        player_vel=z(p, 2),
        player_body=z(p),
        stamina=z(p) + 8000.0,
        effort=z(p) + 1.0,
        recovery=z(p) + 1.0,
        capacity=z(p) + 130600.0,
        collided_ball=np.zeros((n, p), bool),
        collided_player=np.zeros((n, p), bool),
        time=np.zeros(n, np.int32),
        untouched=np.zeros(n, np.int32),
        turnover=np.zeros(n, np.int32),
        holder=np.full(n, -1, np.int32),
        prev_ball_pos=z(2),
        got_kick_bonus=np.zeros((n, a), bool),
        prev_ball_prox=z(a),
        prev_kickable=z(a) - 1.0,
        prev_ball_goal=z(),
        episode=np.zeros(n, np.int32),
    )


def random_states(env, seed, n):
    """n random states: players and ball anywhere around the half field, any velocity and body."""
    rng = np.random.default_rng(seed)
    p = env.num_players
    lo, hi = np.array([-10.0, -40.0]), np.array([62.0, 40.0])

    def disc(shape, r):  # uniform in the disc of radius r: vectors [..., 2]
        radius = r * np.sqrt(rng.uniform(size=shape))
        ang = rng.uniform(-math.pi, math.pi, size=shape)
        return np.stack([radius * np.cos(ang), radius * np.sin(ang)], -1).astype(np.float32)

    f32 = lambda x: np.asarray(x, np.float32)
    return blank_states(env, n).replace(
        player_pos=f32(rng.uniform(lo, hi, size=(n, p, 2))),
        player_vel=disc((n, p), 1.05),
        player_body=f32(rng.uniform(-math.pi, math.pi, size=(n, p))),
        ball_pos=f32(rng.uniform(lo, hi, size=(n, 2))),
        ball_vel=disc((n,), 3.0),
        stamina=f32(rng.uniform(0.0, 8000.0, size=(n, p))),
        collided_ball=rng.uniform(size=(n, p)) < 0.3,
        collided_player=rng.uniform(size=(n, p)) < 0.3,
    )


@pytest.fixture(scope="module")
def random_obs():
    out = {}
    for i, name in enumerate(SCEN):
        env = make_env(name)
        s = random_states(env, 100 + i, 512)
        out[name] = (env, np.asarray(VOBSERVE(s, env.default_params, env.scenario)))
    return out


@pytest.mark.parametrize("name", list(SCEN))
def test_observations_finite_and_bounded_on_random_states(random_obs, name):
    env, obs = random_obs[name]
    chex.assert_shape(obs, (512, env.num_agents, env.obs_dim))
    assert np.isfinite(obs).all()
    assert np.abs(obs).max() <= 1.0 + 1e-6  # see the strict test below for the exact bound
    a, d = SCEN[name]
    t = a - 1
    unums = obs[..., 58 + 8 * (t + d) :]
    chex.assert_shape(unums, (512, a, t + d))
    allowed = np.array([u / 100 for u in env.scenario.offense_unums + env.scenario.defense_unums] + [-1.0])
    assert (np.abs(unums[..., None] - allowed).min(axis=-1) < 1e-6).all()
    # a missing slot (unum -1) is all zeros; listed opponents come nearest first
    blocks = obs[..., 58 : 58 + 8 * (t + d)].reshape(512, a, t + d, 8)
    missing = unums == -1.0
    np.testing.assert_array_equal(blocks[missing], 0.0)
    for lo, hi in ((0, t), (t, t + d)):
        prox = np.where(missing[..., lo:hi], -10.0, blocks[..., lo:hi, 2])
        valid = ~missing[..., lo:hi]
        # valid slots first, then missing ones; proximity non-increasing among the valid ones
        assert (np.diff(valid.astype(int), axis=-1) <= 0).all()
        dif = np.diff(prox, axis=-1)
        both = valid[..., 1:] & valid[..., :-1]
        assert (dif[both] <= 1e-6).all()


def test_observations_bounded_over_random_rollouts():
    for name in ("1v0", "2v2"):
        env = make_env(name)
        params = env.default_params
        key = jax.random.PRNGKey(5)
        obs, s = RESET(env, key, params)
        worst = np.abs(np.asarray(obs)).max()
        for _ in range(200):
            key, ka, ks = jax.random.split(key, 3)
            acts = jax.random.randint(ka, (env.num_agents,), 0, 12, dtype=jnp.int32)
            obs, s, r, te, tr, info = STEP(env, ks, s, acts, params)
            o = np.asarray(obs)
            assert np.isfinite(o).all() and np.isfinite(np.asarray(info["final_obs"])).all()
            worst = max(worst, np.abs(o).max(), np.abs(np.asarray(info["final_obs"])).max())
        assert worst <= 1.0 + 1e-6, (name, worst)


def test_features_exactly_within_unit_interval_facing_the_goal():
    # a 1v0 attacker facing the goal centre from a grid of positions: the cos feature (index 14)
    # is cos(0) = 1, computed as u . heading with a float32-normalised u; it comes out 1.0000001
    env = make_env("1v0")
    xs, ys = np.meshgrid(np.arange(1.0, 50.0, 1.0), np.array([0.0, 3.0, -10.0, 20.0]))
    pos = np.stack([xs.ravel(), ys.ravel()], -1).astype(np.float32)
    body = np.arctan2(-pos[:, 1], 52.5 - pos[:, 0]).astype(np.float32)
    batch = blank_states(env, len(pos)).replace(
        player_pos=pos[:, None, :], player_body=body[:, None], ball_pos=pos + np.float32([5.0, 0.0])
    )
    obs = np.asarray(VOBSERVE(batch, env.default_params, env.scenario))
    np.testing.assert_allclose(obs[:, 0, 13], 0.0, atol=1e-6)  # facing the goal: (sin, cos) = (0, 1)
    np.testing.assert_allclose(obs[:, 0, 14], 1.0, atol=1e-6)
    assert np.abs(obs).max() <= 1.0


# ----------------------------------------------------------------------------- hand-checked values
ENV2 = make_env("2v2")
P2 = deterministic(ENV2.default_params)


def scene(**kw):
    """2v2: attacker 0 (40, 0) facing +x at rest; attacker 1 (40, 5) facing +y moving (0, 0.375);
    goalie (52.5, 0) facing +x; defender (45, 3) facing -x moving (0.3, 0.4); ball (40.9, 0) v (1.5, 0)."""
    _, s = RESET(ENV2, jax.random.PRNGKey(0), P2)
    f = dict(
        player_pos=jnp.array([[40.0, 0.0], [40.0, 5.0], [52.5, 0.0], [45.0, 3.0]]),
        player_vel=jnp.array([[0.0, 0.0], [0.0, 0.375], [0.0, 0.0], [0.3, 0.4]]),
        player_body=jnp.array([0.0, math.pi / 2, 0.0, math.pi]),
        ball_pos=jnp.array([40.9, 0.0]),
        ball_vel=jnp.array([1.5, 0.0]),
    )
    f.update(kw)
    return s.replace(**f)


def obs_of(s):
    return np.asarray(OBSERVE(s, P2, ENV2.scenario))


def test_self_and_landmark_features_hand_checked():
    o = obs_of(scene())[0]
    chex.assert_shape(o, (85,))
    expect = {
        0: 1.0,
        1: 1.0,
        2: 0.0,
        3: 0.0,  # valid flags; body - velocity angle (0, 0) at rest
        4: -1.0,  # speed 0 over [0, 0.46]
        5: 0.0,
        6: 1.0,  # body angle 0: (sin, cos)
        7: 1.0,  # stamina 8000 over [0, 8000]
        8: -1.0,
        9: -1.0,
        10: -1.0,
        11: -1.0,  # not frozen, no collisions
        12: 1.0,  # ball 0.9 m away <= 1.085: kickable
        # goal centre (52.5, 0) straight ahead 12.5 m: (0, 1), 1 - 2 * 12.5 / 85.91 = 0.709000
        13: 0.0,
        14: 1.0,
        15: 1 - 25 / D,
        # post (52.5, -7.01): d = sqrt(12.5^2 + 7.01^2) = sqrt(205.3901) = 14.33143;
        # sin = -7.01/d = -0.489133, cos = 12.5/d = 0.872208, prox = 1 - 2d/85.91 = 0.666362
        16: -0.489133,
        17: 0.872208,
        18: 0.666362,
        19: 0.489133,
        20: 0.872208,
        21: 0.666362,  # post (52.5, +7.01)
        22: 0.0,
        23: -1.0,
        24: 1 - 8 / D,  # penalty box centre (36, 0) 4 m behind
        31: 0.0,
        32: -1.0,
        33: 1 - 80 / D,  # centre (0, 0) 40 m behind
        # lines: x = 0 at 40 m (D 57.75), goal line 12.5 m, touch lines 34 m each (D 71.4)
        46: 1 - 80 / 57.75,
        47: 1 - 25 / 57.75,
        48: 1 - 68 / 71.4,
        49: 1 - 68 / 71.4,
        # ball 0.9 m straight ahead, moving 1.5 m/cycle along +x: speed norm 2*1.5/5 - 1 = -0.4
        50: 1.0,
        51: 0.0,
        52: 1.0,
        53: 1 - 1.8 / D,
        54: 1.0,
        55: -0.4,
        56: 0.0,
        57: 1.0,
    }
    for i, v in expect.items():
        assert o[i] == pytest.approx(v, abs=2e-6), i  # hand values to 6 decimals
    # corner (52.5, -34): rel (12.5, -34), d = 36.22499
    d = math.hypot(12.5, 34.0)
    np.testing.assert_allclose(o[37:40], [-34 / d, 12.5 / d, 1 - 2 * d / D], atol=2e-6)


def test_other_player_blocks_hand_checked():
    o0, o1 = obs_of(scene())
    # attacker 0's teammate (attacker 1, unum 7) at (40, 5): bearing +90 deg -> (1, 0);
    # prox 1 - 10/85.91; body +90 deg -> (1, 0); speed 0.375 over [0, 0.75] -> 0; velocity +y -> (1, 0)
    np.testing.assert_allclose(o0[58:66], [1, 0, 1 - 10 / D, 1, 0, 0, 1, 0], atol=2e-6)
    # opponents nearest first: defender (45, 3) d = sqrt(34) = 5.830952, then the goalie (12.5 m)
    d = math.sqrt(34.0)
    np.testing.assert_allclose(o0[66:74], [3 / d, 5 / d, 1 - 2 * d / D, 0, -1, 2 * 0.5 / 0.75 - 1, 0.8, 0.6], atol=2e-6)
    np.testing.assert_allclose(o0[74:82], [0, 1, 1 - 25 / D, 0, 1, -1, 0, 1], atol=2e-6)  # goalie at rest
    np.testing.assert_allclose(o0[82:85], [0.07, 0.02, 0.01], atol=1e-7)  # unums / 100
    # attacker 1 (body +90 deg, moving along its body): body - velocity = 0 -> (0, 1)
    # speed 0.375 over [0, 0.46] -> 2 * 0.375 / 0.46 - 1 = 0.630435; not kickable (5.08 m)
    np.testing.assert_allclose(o1[[2, 3, 4, 5, 6, 12]], [0, 1, 2 * 0.375 / 0.46 - 1, 1, 0, -1], atol=2e-6)
    # goal centre seen by attacker 1: rel (12.5, -5), d = 13.46291, bearing - body = -111.8 deg
    d = math.hypot(12.5, 5.0)
    np.testing.assert_allclose(o1[13:16], [-12.5 / d, -5 / d, 1 - 2 * d / D], atol=2e-6)
    np.testing.assert_allclose(o1[82], 0.11, atol=1e-7)  # its teammate is attacker 0, unum 11


def test_kickable_flag_threshold():
    # kickable area 0.3 + 0.7 + 0.085 = 1.085
    for bx, flag in ((41.0, 1.0), (41.08, 1.0), (41.09, -1.0), (43.0, -1.0)):
        assert obs_of(scene(ball_pos=jnp.array([bx, 0.0])))[0, 12] == flag, bx
    # diagonal: 0.75 * (1, 1) is 1.0607 away -> kickable; 0.77 * (1, 1) is 1.0889 -> not
    assert obs_of(scene(ball_pos=jnp.array([40.75, 0.75])))[0, 12] == 1.0
    assert obs_of(scene(ball_pos=jnp.array([40.77, 0.77])))[0, 12] == -1.0


def test_goal_proximity_for_placed_players():
    # idx 15 = 1 - 2 d / 85.91 for the goal centre (52.5, 0); the player faces the goal: (0, 1)
    for pos in ((10.0, -20.0), (0.0, 0.0), (30.0, 25.0), (52.0, 1.0)):
        body = math.atan2(-pos[1], 52.5 - pos[0])
        s = scene(
            player_pos=jnp.array([pos, [40.0, 5.0], [52.5, 0.0], [45.0, 3.0]]),
            player_body=jnp.array([body, 0.0, 0.0, 0.0]),
        )
        o = obs_of(s)[0]
        d = math.hypot(52.5 - pos[0], pos[1])
        assert o[15] == pytest.approx(1 - 2 * d / D, abs=2e-6)
        np.testing.assert_allclose(o[13:15], [0.0, 1.0], atol=1e-6)
    # facing away from the goal: (0, -1); facing +y with the goal straight ahead in x: (-1, 0)
    s = scene(player_body=jnp.array([math.pi, 0.0, 0.0, 0.0]))
    np.testing.assert_allclose(obs_of(s)[0, 13:15], [0.0, -1.0], atol=1e-6)
    s = scene(player_body=jnp.array([math.pi / 2, 0.0, 0.0, 0.0]))
    np.testing.assert_allclose(obs_of(s)[0, 13:15], [-1.0, 0.0], atol=1e-6)


def test_unlisted_players_are_zero_slots():
    # a defender at x <= 0 is not listed: the goalie moves to the first opponent slot
    s = scene(player_pos=jnp.array([[40.0, 0.0], [40.0, 5.0], [52.5, 0.0], [-1.0, 3.0]]))
    o = obs_of(s)[0]
    np.testing.assert_allclose(o[66:74], [0, 1, 1 - 25 / D, 0, 1, -1, 0, 1], atol=2e-6)
    np.testing.assert_array_equal(o[74:82], 0.0)
    np.testing.assert_allclose(o[83:85], [0.01, -1.0])
    # a teammate at x <= 0 likewise
    s = scene(player_pos=jnp.array([[40.0, 0.0], [-2.0, 5.0], [52.5, 0.0], [45.0, 3.0]]))
    o = obs_of(s)[0]
    np.testing.assert_array_equal(o[58:66], 0.0)
    assert o[82] == -1.0


def test_stamina_and_collision_flags():
    s = scene(
        stamina=jnp.array([4000.0, 8000.0, 8000.0, 8000.0]),
        collided_ball=jnp.array([True, False, False, False]),
        collided_player=jnp.array([False, True, False, False]),
    )
    o = obs_of(s)
    assert o[0, 7] == pytest.approx(0.0, abs=1e-6)  # 4000 over [0, 8000]
    assert (o[0, 9], o[0, 10]) == (1.0, -1.0)
    assert (o[1, 9], o[1, 10]) == (-1.0, 1.0)
    # body - velocity direction: attacker 0 facing +x moving +y -> -90 deg: (-1, 0)
    s = scene(player_vel=jnp.array([[0.0, 0.2], [0.0, 0.375], [0.0, 0.0], [0.3, 0.4]]))
    np.testing.assert_allclose(obs_of(s)[0, 2:4], [-1.0, 0.0], atol=1e-6)
