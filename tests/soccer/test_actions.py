"""The 12 high-level attacker actions (dcdac_jax/soccer/actions.py) executed in the env: moves,
pass, shoot and dribble, hand-worked from agent2d's skills."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import simtools
from simtools import RESET, STEP

from dcdac_jax.soccer import deterministic, make_env
from dcdac_jax.soccer.physics import length
from dcdac_jax.soccer.referee import OUTCOME_NAMES
from dcdac_jax.soccer.reward import shaping_features

P = deterministic(make_env("2v2").default_params)
ENV2 = make_env("2v2")
DEG = math.pi / 180.0

FAR_DEF = [[52.0, -33.0], [52.0, 33.0]]


def place(ball, players, body=None, vel=None):
    _, s = RESET(ENV2, jax.random.PRNGKey(0), P)
    ball = jnp.asarray(ball, jnp.float32)
    s = s.replace(
        ball_pos=ball,
        prev_ball_pos=ball,
        ball_vel=jnp.zeros(2),
        player_pos=jnp.asarray(players, jnp.float32),
        player_vel=jnp.zeros((4, 2)) if vel is None else jnp.asarray(vel, jnp.float32),
        player_body=jnp.zeros(4) if body is None else jnp.asarray(body, jnp.float32),
    )
    prox, kick, bg = shaping_features(s, P, ENV2.scenario)
    return s.replace(prev_ball_prox=prox, prev_kickable=kick, prev_ball_goal=bg)


def act(s, a0, a1=11):
    return STEP(ENV2, jax.random.PRNGKey(0), s, jnp.array([a0, a1], jnp.int32), P)


def test_move_actions_without_the_ball():
    s = place([30.0, 0.0], [[10.0, 0.0], [1.0, 30.0]] + FAR_DEF)
    # MOVE_E (0) facing +x: full dash, 0.6 m; GO_TO_BALL (10) with the ball straight ahead: the same
    for a in (0, 10):
        _, s2, _, _, _, info = act(s, a)
        np.testing.assert_allclose(s2.player_pos[0], [10.6, 0.0], atol=1e-5)
        assert not bool(info["kick_fault"][0])
    # MOVE_S (6 -> 270 deg = -y) facing +x: 90 deg off, so it turns first (at rest the full 90 deg)
    _, s2, _, _, _, _ = act(s, 6)
    np.testing.assert_allclose(s2.player_pos[0], [10.0, 0.0], atol=1e-6)
    assert float(s2.player_body[0]) == pytest.approx(-90 * DEG, abs=1e-5)
    # MOVE_NE (1 -> +45 deg) facing +45 deg: dash along the diagonal
    s45 = place([30.0, 0.0], [[10.0, 0.0], [1.0, 30.0]] + FAR_DEF, body=[45 * DEG, 0.0, 0.0, 0.0])
    _, s2, _, _, _, _ = act(s45, 1)
    np.testing.assert_allclose(s2.player_pos[0], [10.0 + 0.6 / math.sqrt(2), 0.6 / math.sqrt(2)], atol=1e-5)


def test_pass_action_hand_worked():
    # attacker 0 at (30, 0) facing +x with the ball 0.5 m ahead; attacker 1 at (30.5, 10), open.
    # Pass speed 1.5 + 10 * 0.06 = 2.1 toward (30.5, 10), i.e. along +y; it fits in one kick
    # (max 100 * 0.027 * (1 - 0.25 * 0.115/0.7) = 2.589). Ball after the cycle: (30.5, 2.1),
    # stored velocity (0, 2.1 * 0.94) = (0, 1.974)
    s = place([30.5, 0.0], [[30.0, 0.0], [30.5, 10.0]] + FAR_DEF)
    _, s2, _, _, _, info = act(s, 8)
    np.testing.assert_allclose(s2.ball_pos, [30.5, 2.1], atol=1e-4)
    np.testing.assert_allclose(s2.ball_vel, [0.0, 1.974], atol=1e-4)
    assert not bool(info["kick_fault"][0])


def test_shoot_action_hand_worked():
    # attacker 0 at (40, 0) facing +x, ball 0.5 m ahead. A shot wants 3.0 m/cycle, more than one kick
    # gives: full power, accel 2.7 * (1 - 0.25 * 0.115/0.7) = 2.589107 toward a goal-mouth target
    s = place([40.5, 0.0], [[40.0, 0.0], [1.0, 30.0]] + FAR_DEF)
    _, s2, _, _, _, info = act(s, 11)
    v = np.asarray(s2.ball_vel)
    assert np.linalg.norm(v) == pytest.approx(2.589107 * 0.94, abs=1e-4)
    np.testing.assert_allclose(np.linalg.norm(np.asarray(s2.ball_pos) - [40.5, 0.0]), 2.589107, atol=1e-4)
    y_at_goal = float(s2.ball_pos[1]) + v[1] / v[0] * (52.5 - float(s2.ball_pos[0]))
    assert v[0] > 0 and abs(y_at_goal) <= 7.01
    assert not bool(info["kick_fault"][0])


def test_dribble_action_kicks_ball_ahead():
    # MOVE_E (0) with the ball at the feet: a short kick along +x, the ball stays ahead of the player
    s = place([30.5, 0.0], [[30.0, 0.0], [1.0, 30.0]] + FAR_DEF)
    _, s2, _, _, _, _ = act(s, 0)
    assert float(s2.ball_vel[0]) > 0.5 and abs(float(s2.ball_vel[1])) < 1e-5
    assert float(s2.ball_pos[0]) > float(s2.player_pos[0, 0]) + 0.385


def test_agent2d_dribble_dodges_a_defender_in_the_way():
    # MOVE_E with a defender 2.7 m ahead-left (2.5, 1.0) of a player facing +y: Body_Dribble2008
    # dodges along its body line (+y: 68 degrees from the defender, the point 4.4 m ahead 4.2 m
    # from it) and, the ball still kickable after a dash that way, dashes; the plain dribble
    # kicks along +x into the defender
    s = place([30.5, 5.0], [[30.0, 5.0], [1.0, 30.0], [52.0, -33.0], [32.5, 6.0]], body=[90 * DEG, 0.0, 0.0, 0.0])
    plain = STEP(ENV2, jax.random.PRNGKey(0), s, jnp.array([0, 11], jnp.int32), P)[1]
    a2d = STEP(ENV2, jax.random.PRNGKey(0), s, jnp.array([0, 11], jnp.int32), P.replace(agent2d_dribble=True))[1]
    assert float(plain.ball_vel[0]) > 0.5 and abs(float(plain.ball_vel[1])) < 0.2
    assert float(jnp.linalg.norm(a2d.ball_vel)) < 1e-6  # the ball left alone
    assert float(a2d.player_vel[0, 1]) > 0.2 and abs(float(a2d.player_vel[0, 0])) < 1e-3


def test_agent2d_dribble_keeps_the_ball_at_the_feet():
    # 25 cycles of MOVE_E from rest, the ball just ahead, no defender near: agent2d's dribble
    # keeps it kickable in most cycles (kick, dashes, kick, ...) and covers at least 15 m; the
    # plain dribble kicks it ahead and chases it
    a2d = P.replace(agent2d_dribble=True)

    def run(params):
        s = place([10.6, 0.0], [[10.0, 0.0], [1.0, 30.0]] + FAR_DEF)
        kickable = 0
        for t in range(25):
            s = STEP(ENV2, jax.random.PRNGKey(t), s, jnp.array([0, 11], jnp.int32), params)[1]
            kickable += float(jnp.linalg.norm(s.ball_pos - s.player_pos[0])) <= params.kickable_area
        return kickable, float(s.player_pos[0, 0]) - 10.0, s

    kept, moved, s = run(a2d)
    assert kept >= 20 and moved >= 15.0
    assert abs(float(s.ball_pos[1])) < 1.0  # along the body line (+x)
    plain_kept, _, _ = run(P)
    assert plain_kept < kept


def test_random_policy_one_lane_and_many_lanes():
    from dcdac_jax.soccer.actions import NUM_ACTIONS, random_policy

    policy = random_policy(2)
    one = policy(jax.random.key(0), None, jnp.zeros((2, 85)))
    many = policy(jax.random.key(0), None, jnp.zeros((4096, 2, 85)))
    assert one.shape == (2,) and many.shape == (4096, 2)
    assert one.dtype == many.dtype == jnp.int32
    counts = np.bincount(np.asarray(many).ravel(), minlength=NUM_ACTIONS)
    expected = 8192 / NUM_ACTIONS
    assert np.all(np.abs(counts - expected) < 0.25 * expected)  # uniform: each action within 25% of 1/12
    with pytest.raises(ValueError, match=r"not \[\.\.\., 2, D\]"):
        policy(jax.random.key(0), None, jnp.zeros((3, 85)))


def test_agent2d_dribble_without_defenders():
    # 1v0 has no defender to dodge or to reach the ball: HFO's dribble (an empty defender axis
    # in every search) keeps the ball at the lone attacker's feet toward the goal, and its shot
    # from there scores
    from dcdac_jax.soccer import AGENT2D

    env = make_env("1v0", **AGENT2D)
    params = deterministic(env.default_params)
    s = simtools.place(env, params, [25.5, 0.0], players=[[25.0, 0.0]])
    for t in range(40):
        dribbling = float(s.ball_pos[0]) < 38.0
        _, s, _, term, _, info = STEP(env, jax.random.PRNGKey(t), s, jnp.array([0 if dribbling else 11]), params)
        if dribbling:
            assert float(length(s.ball_pos - s.player_pos[0])) < 2.0  # kept at the feet
            assert not bool(term)
            x = float(s.player_pos[0, 0])
        elif bool(term):
            break  # (the step returns the next episode's state)
    assert bool(term) and OUTCOME_NAMES[int(info["outcome"])] == "GOAL"
    assert t < 39 and x > 35.0  # it dribbled 10 m and more, then scored


@pytest.mark.parametrize("tier", [64, 4])  # every kicking lane gathered; more of them than the gather holds
def test_the_dribble_kick_search_of_the_kicking_lanes_only_gives_every_lanes_command(tier):
    # Env.step_lanes runs librcsc's kick search (keep_dribble) only where the dribbler kicks;
    # every lane's command must be the one the search on every lane gives
    from dcdac_jax.rollout import reset_lanes
    from dcdac_jax.soccer import AGENT2D, skills
    from dcdac_jax.soccer.actions import KICK, _agent2d_dribble, action_direction, agent2d_dribble_lanes, attack_context

    env = make_env("2v2", **AGENT2D, offense_offset_scale=0.0)  # attackers start on the ball
    params, sc, lanes = env.default_params, env.scenario, 128
    _, states = reset_lanes(env, jax.random.key(3), lanes)  # random bodies: some dribblers turn, some kick
    actions = jax.random.randint(jax.random.key(99), (lanes, 2), 0, 8)

    def both(states, actions):
        _, icpt = jax.vmap(skills.intercept_all, in_axes=(0, None))(states, params)
        ctx = jax.vmap(lambda s, c: attack_context(s, c, params, sc))(states, icpt)
        direction = action_direction(actions)
        every = jax.vmap(lambda s, d, c, x: _agent2d_dribble(s, d, c, x, params, sc))(states, direction, icpt, ctx)
        return every, agent2d_dribble_lanes(states, actions, icpt, ctx, params, sc, (tier,)), ctx["kickable"]

    (active, kind, power, want), (active2, kind2, power2, want2), kickable = jax.jit(both)(states, actions)
    np.testing.assert_array_equal(active2, active)
    np.testing.assert_array_equal(kind2, kind)
    np.testing.assert_allclose(power2, power, rtol=0, atol=1e-5)
    # a dribble kick's velocity is used (the dribbler can kick the ball); a turn's or a dash's is not
    kicks = np.asarray(active & kickable & (kind == KICK))
    assert 4 < kicks.any(-1).sum() < 64  # more lanes kick than a 4-lane gather holds, fewer than 64
    np.testing.assert_allclose(np.asarray(want2)[kicks], np.asarray(want)[kicks], rtol=0, atol=1e-5)
