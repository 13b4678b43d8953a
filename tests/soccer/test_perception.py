"""rcssserver's quantised sight (``soccer.perception``) against a float64 loop of its formulas,
hand-worked cases, and its use by the observation and the shot / pass search."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from simtools import place

from dcdac_jax.soccer import deterministic, make_env
from dcdac_jax.soccer.actions import kick_options
from dcdac_jax.soccer.observe import observe
from dcdac_jax.soccer.perception import seen_distance, seen_positions, sight_normals

ENV = make_env("2v2")
P = deterministic(ENV.default_params)
PS = P.replace(hfo_perception=True)
OBSERVE = jax.jit(observe, static_argnums=2)
KICK_OPTIONS = jax.jit(kick_options, static_argnums=2)


def rcss_seen(viewer, face, target, qstep=0.1):
    """float64 loop of rcssserver's VisualSenderPlayer: calcQuantDist and Rad2IDeg, then the
    seen position as librcsc places it."""
    dx, dy = target[0] - viewer[0], target[1] - viewer[1]
    d = math.hypot(dx, dy)
    if d == 0.0:
        return np.array(viewer, float)
    qd = np.rint(math.exp(np.rint(math.log(d + 1e-10) / qstep) * qstep) / 0.1) * 0.1
    qa = np.rint(math.degrees(math.atan2(dy, dx) - face))
    a = face + math.radians(qa)
    return np.array([viewer[0] + qd * math.cos(a), viewer[1] + qd * math.sin(a)])


def away_from_ties(d, qstep=0.1):
    """True when neither rounding of calcQuantDist is within float32's reach of a half step."""
    u = math.log(d) / qstep
    e = math.exp(np.rint(u) * qstep) / 0.1
    return abs(u - math.floor(u) - 0.5) > 1e-4 and abs(e - math.floor(e) - 0.5) > 1e-3


def test_seen_distance_hand_worked():
    # log(12.4) = 2.5177 -> 2.5 -> exp 12.1825 -> 12.2; log(5) = 1.6094 -> 1.6 -> 4.953 -> 5.0;
    # log(0.5) = -0.6931 -> -0.7 -> 0.4966 -> 0.5; log(40) = 3.6889 -> 3.7 -> 40.447 -> 40.4
    got = seen_distance(jnp.array([12.4, 5.0, 0.5, 40.0]), P)
    np.testing.assert_allclose(got, [12.2, 5.0, 0.5, 40.4], atol=1e-5)


def test_seen_distance_against_float64_loop():
    ds = [d for d in np.linspace(0.3, 80.0, 2001) if away_from_ties(d)]
    got = np.asarray(seen_distance(jnp.asarray(ds, jnp.float32), P))
    want = np.array([np.rint(math.exp(np.rint(math.log(d) / 0.1) * 0.1) / 0.1) * 0.1 for d in ds])
    np.testing.assert_allclose(got, want, atol=2e-5)
    # the log-scale rounding errs by at most a half step of the log (5.1%) plus the 0.05 m rounding
    assert np.all(np.abs(want - ds) <= np.asarray(ds) * (math.exp(0.05) - 1.0) + 0.05 + 1e-9)
    assert np.max(np.abs(want - ds) / np.asarray(ds)) > 0.04  # and it does err that much


def test_seen_positions_against_float64_loop():
    rng = np.random.default_rng(0)
    viewers = rng.uniform([-10, -30], [50, 30], size=(6, 2))
    faces = rng.uniform(-math.pi, math.pi, size=6)
    targets = rng.uniform([-10, -30], [52, 30], size=(9, 2))
    targets[0] = viewers[0]  # a viewer sees itself where it is
    got = np.asarray(
        seen_positions(
            jnp.asarray(viewers, jnp.float32), jnp.asarray(faces, jnp.float32), jnp.asarray(targets, jnp.float32), P
        )
    )
    assert got.shape == (6, 9, 2)
    for v in range(6):
        for t in range(9):
            want = rcss_seen(viewers[v], faces[v], targets[t])
            d = np.linalg.norm(targets[t] - viewers[v])
            if d > 0 and not away_from_ties(d):
                continue
            np.testing.assert_allclose(got[v, t], want, atol=1e-3)


def test_seen_direction_rounds_to_a_whole_degree():
    # 10 m away at 10.3 degrees from a viewer facing 20 degrees: the bearing relative to the face
    # is -9.7 degrees, rounded to -10, so the target is seen at 10 degrees, 10.0 m away
    face = math.radians(20.0)
    t = 10.0 * np.array([math.cos(math.radians(10.3)), math.sin(math.radians(10.3))])
    got = np.asarray(seen_positions(jnp.zeros((1, 2)), jnp.array([face]), jnp.asarray([t], jnp.float32), P))[0, 0]
    np.testing.assert_allclose(
        got, 10.0 * np.array([math.cos(math.radians(10.0)), math.sin(math.radians(10.0))]), atol=1e-4
    )


def test_observation_reads_the_seen_players():
    players = [[30.0, 2.0], [38.3, -9.1], [46.7, 3.3], [50.2, -0.4]]
    s = place(ENV, P, [30.6, 2.0], players=players, body=[0.3, -0.2, 2.0, 3.0])
    exact, seen = np.asarray(OBSERVE(s, P, ENV.scenario)), np.asarray(OBSERVE(s, PS, ENV.scenario))
    # self, landmarks, lines and ball: exact either way
    np.testing.assert_array_equal(exact[:, :58], seen[:, :58])
    for a in range(2):
        me = np.array(players[a], float)
        face = float(s.player_body[a])
        others = [i for i in range(4) if i != a]
        mates, opps = [i for i in others if i < 2], [i for i in others if i >= 2]
        for slot0, group in ((58, mates), (58 + 8 * len(mates), opps)):
            pts = [rcss_seen(me, face, np.array(players[i], float)) for i in group]
            order = np.argsort([np.linalg.norm(p - me) for p in pts], kind="stable")
            for k, j in enumerate(order):
                rel = pts[j] - me
                d = np.linalg.norm(rel)
                b = math.atan2(rel[1], rel[0]) - face
                block = seen[a, slot0 + 8 * k : slot0 + 8 * k + 3]
                np.testing.assert_allclose(block, [math.sin(b), math.cos(b), 1.0 - 2.0 * d / 85.91], atol=2e-5)
    # and they differ from the exact picture (the goalie 20 m away: up to 1 m off)
    assert np.max(np.abs(exact[:, 58:] - seen[:, 58:])) > 1e-3


def test_shot_and_pass_search_read_the_passers_picture():
    players = [[40.0, 1.0], [44.0, -12.0], [51.3, 2.4], [46.6, -4.7]]
    body = [0.4, 0.0, 3.1, 2.0]
    s = place(ENV, P, [40.6, 1.0], players=players, body=body)
    shot, pas = KICK_OPTIONS(s, PS, ENV.scenario)
    # the same search on a state where the players stand where the passer (attacker 0) sees them
    seen = [rcss_seen(np.array(players[0], float), body[0], np.array(p, float)) for p in players]
    s2 = s.replace(player_pos=jnp.asarray(np.array(seen), jnp.float32))
    shot2, pas2 = KICK_OPTIONS(s2, P, ENV.scenario)
    for x, y in zip(jax.tree.leaves((shot, pas)), jax.tree.leaves((shot2, pas2))):
        np.testing.assert_allclose(x, y, atol=2e-3)
    shot0, _ = KICK_OPTIONS(s, P, ENV.scenario)
    assert abs(float(shot0[1]) - float(shot[1])) > 1e-3  # the goalie's seen place moves the margin


def test_perception_is_static_and_named():
    assert make_env("2v2", hfo_perception=True).default_params.hfo_perception is True
    assert "hfo_perception" not in [str(p) for p, _ in jax.tree_util.tree_leaves_with_path(PS)]
    with pytest.raises(ValueError, match="hfo_perception must be a bool"):
        make_env("2v2", hfo_perception=1)


def test_sight_normals_are_standard_normal_and_a_function_of_the_state():
    _, s = jax.jit(ENV.reset)(jax.random.PRNGKey(3), P)
    draws = jax.jit(jax.vmap(lambda t: sight_normals(s.replace(time=t), 2)))(jnp.arange(4000, dtype=jnp.int32))
    z = np.asarray(draws).reshape(-1, 2)  # 4000 cycles x 2 viewers x 4 players
    assert z.shape == (32000, 2)
    np.testing.assert_allclose(z.mean(axis=0), 0.0, atol=0.03)
    np.testing.assert_allclose(z.std(axis=0), 1.0, atol=0.02)
    assert abs(np.corrcoef(z[:, 0], z[:, 1])[0, 1]) < 0.03
    # the share beyond 1.96 sigma is a normal's 5%
    assert abs(np.mean(np.abs(z) > 1.96) - 0.05) < 0.006
    again = np.asarray(sight_normals(s.replace(time=jnp.int32(7)), 2))
    np.testing.assert_array_equal(again, np.asarray(draws[7]))  # the same state, the same picture
    other = np.asarray(sight_normals(s.replace(time=jnp.int32(7), episode=s.episode + 1), 2))
    assert np.max(np.abs(other - again)) > 0.1  # another episode, another picture


def test_sight_noise_scales_with_distance():
    pn = PS.replace(sight_noise=0.03)
    viewer = jnp.zeros((1, 2))
    targets = jnp.array([[5.0, 0.0], [20.0, 0.0]])
    z = jnp.ones((1, 2, 2))
    exact = np.asarray(seen_positions(viewer, jnp.zeros(1), targets, pn))
    noisy = np.asarray(seen_positions(viewer, jnp.zeros(1), targets, pn, z))
    # the error is 0.03 m per metre of true distance along each axis: 0.15 m at 5 m, 0.6 m at 20 m
    np.testing.assert_allclose(noisy - exact, [[[0.15, 0.15], [0.6, 0.6]]], atol=1e-5)
