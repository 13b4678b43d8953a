"""agent2d-like skills and the high-level actions built on them."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from simtools import RESET

from dcdac_jax.soccer import deterministic, dribble, make_env
from dcdac_jax.soccer import physics as ph
from dcdac_jax.soccer import skills as sk

P = deterministic(make_env("2v2").default_params)
DEG = math.pi / 180.0
ENV2 = make_env("2v2")
INTERCEPT = jax.jit(sk.intercept)
INTERCEPT_ALL = jax.jit(sk.intercept_all)
SHOT_TARGET = jax.jit(sk.shot_target)


def f(*x):
    return jnp.asarray(x, jnp.float32) if len(x) > 1 else jnp.float32(x[0])


# ----------------------------------------------------------------------------- formation (6.3)
def test_formation_point_defender_hand_worked():
    # defense unum 2 (CB), ball at global (40, 5): team frame (-40, -5), defending half (bx <= 0):
    # x = -12.3 + 0.73 * (-40) = -41.5;  y = -6.45 - 0.07 * (-40) + 0.35 * (-5) = -6.45 + 2.8 - 1.75 = -5.4
    # -> global (41.5, 5.4)
    np.testing.assert_allclose(sk.formation_point(jnp.int32(2), f(40.0, 5.0), False, P), [41.5, 5.4], atol=1e-5)
    # unum 3 mirrors unum 2: y = +6.45 + 0.07 * (-40) + 0.35 * (-5) = 1.9 -> global (41.5, -1.9)
    np.testing.assert_allclose(sk.formation_point(jnp.int32(3), f(40.0, 5.0), False, P), [41.5, -1.9], atol=1e-5)
    # vectorised over unums
    out = sk.formation_point(jnp.array([2, 3]), f(40.0, 5.0), False, P)
    assert out.shape == (2, 2)
    np.testing.assert_allclose(out, [[41.5, 5.4], [41.5, -1.9]], atol=1e-5)


def test_formation_point_offense_hand_worked():
    # offense unum 11 (CF), ball (10, 5), attacking half: x = 14.7 + 0.61 * 10 = 20.8,
    # y = -0.25 + 0.56 * 5 = 2.55 (team frame = global for the left team)
    np.testing.assert_allclose(sk.formation_point(jnp.int32(11), f(10.0, 5.0), True, P), [20.8, 2.55], atol=1e-5)
    # unum 7 (OH), ball (-10, 4), defending half: x = -1.8 + 0.77 * (-10) + 0.05 * 4 = -9.3,
    # y = -12.5 - 0.07 * (-10) + 0.36 * 4 = -10.36
    np.testing.assert_allclose(sk.formation_point(jnp.int32(7), f(-10.0, 4.0), True, P), [-9.3, -10.36], atol=1e-5)
    # goalie slot (unum 1) is (-50, 0) in the file
    np.testing.assert_allclose(sk.formation_point(jnp.int32(1), f(10.0, 5.0), True, P), [-50.0, 0.0], atol=1e-6)


def test_offside_line():
    d = jnp.array([[52.5, 0.0], [45.0, 3.0], [40.0, -2.0]])
    assert float(sk.offside_line(d, jnp.array([True, True, True]), P)) == 45.0  # second deepest
    assert float(sk.offside_line(d, jnp.array([True, False, True]), P)) == 40.0
    assert float(sk.offside_line(d[:1], jnp.array([True]), P)) == 52.5  # fewer than two


# ----------------------------------------------------------------------------- ball path, intercept
def test_ball_path_closed_form():
    p0, v0 = np.array([10.0, 0.0]), np.array([2.0, 1.0])
    path = np.asarray(sk.ball_path(f(10.0, 0.0), f(2.0, 1.0), P, horizon=20))
    assert path.shape == (20, 2)
    t = np.arange(1, 21)[:, None]
    np.testing.assert_allclose(path, p0 + v0 * (1 - 0.94**t) / 0.06, atol=1e-5)
    # and the same as stepping the free ball with physics.move
    pos, vel = f(10.0, 0.0), f(2.0, 1.0)
    for n in range(20):
        pos, vel = ph.move(pos, vel, jnp.zeros(2), 2.7, 3.0, 0.0, 0.94, f(0.0), f(0.0))
        np.testing.assert_allclose(path[n], pos, atol=1e-5)


def test_intercept_ball_rolling_at_player():
    # ball (20, 0) rolling at (-2, 0) toward a standing player at (10, 0) facing it. Ball x after t
    # cycles: 20 - 2 (1 - 0.94^t)/0.06 = 18, 16.12, 14.3528, 12.69163; control radius 0.8 * 1.085 = 0.868,
    # run speed 1 m/cycle: t=3 needs 14.3528 - 10 - 0.868 = 3.48 > 3; t=4 needs 1.82 <= 4 -> 4 cycles
    point, cycles = INTERCEPT(f(10.0, 0.0), f(0.0, 0.0), f(0.0), f(20.0, 0.0), f(-2.0, 0.0), P)
    assert float(cycles) == 4.0
    np.testing.assert_allclose(point, [12.691632, 0.0], atol=1e-4)
    # already kickable: 0 cycles, at the ball
    point, cycles = INTERCEPT(f(10.0, 0.0), f(0.0, 0.0), f(0.0), f(10.9, 0.0), f(1.0, 0.0), P)
    assert float(cycles) == 0.0
    np.testing.assert_allclose(point, [10.9, 0.0])
    # a fast ball rolling away (3 m/cycle from 2 m ahead) is not caught within the 30-cycle
    # horizon: x_30 = 12 + 50 (1 - 0.94^30) = 54.187 and the player needs 54.187 - 10 - 0.868 > 30
    point, cycles = INTERCEPT(f(10.0, 0.0), f(0.0, 0.0), f(0.0), f(12.0, 0.0), f(3.0, 0.0), P)
    assert float(cycles) > 30.0
    np.testing.assert_allclose(point, [12.0 + 50.0 * (1 - 0.94**30), 0.0], atol=1e-3)


def test_reach_cycles():
    pts = jnp.array([[20.0, 0.0], [0.0, 0.0], [10.5, 0.0]])
    # 10 m ahead minus radius 1 at 1 m/cycle: 9; 10 m behind: 9 + 1 turn cycle; within radius: 0
    np.testing.assert_allclose(
        sk.reach_cycles(f(10.0, 0.0), f(0.0, 0.0), f(0.0), pts, 1.0, P), [9.0, 10.0, 0.0], atol=1e-5
    )


def test_intercept_all_shapes():
    _, s = RESET(ENV2, jax.random.PRNGKey(0), P)
    pts, cyc = INTERCEPT_ALL(s, P)
    assert pts.shape == (4, 2) and cyc.shape == (4,)
    assert bool(jnp.all(jnp.isfinite(pts))) and bool(jnp.all(cyc >= 0))


# ----------------------------------------------------------------------------- go to point
def gtp(pos, vel, body, target, thr=0.5, power=100.0):
    k, p, d = sk.go_to_point(f(*pos), f(*vel), f(body), f(1.0), f(*target), f(thr), f(power), P)
    return int(k), float(p), float(d)


def test_go_to_point_turns_when_facing_away_and_dashes_when_facing():
    kind, power, _ = gtp((0.0, 0.0), (0.0, 0.0), math.pi, (10.0, 0.0))
    assert kind == ph.TURN and abs(power) == pytest.approx(math.pi, abs=1e-5)  # 180 deg turn at rest
    kind, power, direction = gtp((0.0, 0.0), (0.0, 0.0), 0.0, (10.0, 0.0))
    assert (kind, direction) == (ph.DASH, 0.0) and power == pytest.approx(100.0)  # 1/0.006 = 167 -> 100
    kind, power, _ = gtp((0.0, 0.0), (0.0, 0.0), 0.0, (0.2, 0.0))
    assert (kind, power) == (ph.NONE, 0.0)  # within dist_thr 0.5
    # the angle tolerance is max(15 deg, asin(thr / dist)): 10 deg off -> dash, 20 deg off -> turn
    assert gtp((0.0, 0.0), (0.0, 0.0), 0.0, (10.0, 10.0 * math.tan(10 * DEG)))[0] == ph.DASH
    kind, power, _ = gtp((0.0, 0.0), (0.0, 0.0), 0.0, (10.0, 10.0 * math.tan(20 * DEG)))
    assert kind == ph.TURN and power == pytest.approx(20 * DEG, abs=1e-5)


def test_go_to_point_dash_power_lands_on_target():
    # target 0.5 m ahead (thr 0.1): want accel 0.5 -> power 0.5 / 0.006 = 83.33; one cycle lands on it
    kind, power, _ = gtp((0.0, 0.0), (0.0, 0.0), 0.0, (0.5, 0.0), thr=0.1)
    assert kind == ph.DASH and power == pytest.approx(0.5 / 0.006, rel=1e-5)
    a, _ = ph.dash_accel(f(power), f(0.0), f(0.0), f(8000.0), f(1.0), P)
    pos, _ = ph.move(f(0.0, 0.0), f(0.0, 0.0), a, 1.0, 1.05, 0.0, 0.4, f(0.0), f(0.0))
    np.testing.assert_allclose(pos, [0.5, 0.0], atol=1e-5)


def test_go_to_point_turn_compensates_inertia():
    # moving (0.1, 0): inertia end point (0.1/0.6, 0); target straight "down" from it: diff 90 deg;
    # moment 90 * (1 + 5 * 0.1) = 135 deg, which turn_body divides by 1.5 again -> exactly 90 deg
    kind, moment, _ = gtp((0.0, 0.0), (0.1, 0.0), 0.0, (0.1 / 0.6, 10.0))
    assert kind == ph.TURN and moment == pytest.approx(135 * DEG, abs=1e-5)
    body = ph.turn_body(f(0.0), f(moment), f(0.1), f(0.5), P)
    assert float(body) == pytest.approx(90 * DEG, abs=1e-5)


def test_face_point():
    kind, moment, _ = sk.face_point(f(0.0, 0.0), f(0.0), f(0.0, 5.0))
    assert int(kind) == ph.TURN and float(moment) == pytest.approx(90 * DEG, abs=1e-6)
    assert int(sk.face_point(f(0.0, 0.0), f(0.0), f(5.0, 0.5))[0]) == ph.NONE  # 5.7 deg < 10 deg


# ----------------------------------------------------------------------------- kicking
def test_kick_to_velocity_round_trip():
    # eff at (0.7, 0) ahead = 0.027 * (1 - 0.25 * 0.315/0.7) = 0.0239625 -> power 1/0.0239625 = 41.7319
    power, direction = sk.kick_to_velocity(f(0.0, 0.0), f(0.0), f(0.7, 0.0), f(0.0, 0.0), f(1.0, 0.0), P)
    assert float(power) == pytest.approx(1.0 / 0.0239625, rel=1e-5) and float(direction) == pytest.approx(0.0)
    acc = ph.kick_accel(power, direction, f(0.0, 0.0), f(0.0), f(0.7, 0.0), f(0.0, 0.0), f(0.0), f(0.0), P)
    np.testing.assert_allclose(acc, [1.0, 0.0], atol=1e-5)
    # redirect a moving ball: v (0.5, 0) -> (0.5, 1.0) needs a +90 deg kick of 1.0
    power, direction = sk.kick_to_velocity(f(0.0, 0.0), f(0.0), f(0.7, 0.0), f(0.5, 0.0), f(0.5, 1.0), P)
    assert float(direction) == pytest.approx(90 * DEG, abs=1e-5)
    assert float(power) == pytest.approx(1.0 / 0.0239625, rel=1e-5)
    # too much for one kick: power capped at 100 (accel 2.39625), direction kept
    power, direction = sk.kick_to_velocity(f(0.0, 0.0), f(0.0), f(0.7, 0.0), f(0.0, 0.0), f(5.0, 0.0), P)
    assert float(power) == 100.0


def test_ball_travel_cycles_and_pass_speed():
    # 10 m at 3 m/cycle: 1 - 10 * 0.06 / 3 = 0.8 -> ln 0.8 / ln 0.94 = 3.60635 cycles
    assert float(sk.ball_travel_cycles(f(10.0), f(3.0), P)) == pytest.approx(math.log(0.8) / math.log(0.94), rel=1e-5)
    assert float(sk.ball_travel_cycles(f(60.0), f(3.0), P)) == sk.NEVER  # a 3.0 ball stops after 50 m
    # first speed so the ball still has 1.5 on arrival: 1.5 + d (1 - 0.94), clipped to [0.5, 3.0]
    np.testing.assert_allclose(sk.pass_speed(jnp.array([0.0, 20.0, 40.0]), P), [1.5, 2.7, 3.0], atol=1e-6)


def test_dribble_velocity_and_rolling():
    # ball (0.5, 0.3) from a resting player, dribbling along +x: ahead 0.5, lateral 0.3 removed over
    # 3 cycles; along = max(1.0, 0.8 + 0 - 0.5) = 1.0 -> want (1.0, -0.1)
    np.testing.assert_allclose(
        sk.dribble_velocity(f(0.0, 0.0), f(0.0, 0.0), f(0.5, 0.3), f(0.0), P), [1.0, -0.1], atol=1e-6
    )
    # a running player (lead 0.6) with the ball 0.2 ahead: along = max(1.0, 0.8 + 0.6 - 0.2) = 1.2
    np.testing.assert_allclose(
        sk.dribble_velocity(f(0.0, 0.0), f(0.6, 0.0), f(0.2, 0.0), f(0.0), P), [1.2, 0.0], atol=1e-6
    )
    assert bool(sk.dribble_rolling(f(0.0, 0.0), f(0.5, 0.0), f(0.6, 0.0), f(0.0)))
    assert not bool(sk.dribble_rolling(f(0.0, 0.0), f(0.5, 0.0), f(0.4, 0.0), f(0.0)))
    assert not bool(sk.dribble_rolling(f(0.0, 0.0), f(-0.5, 0.0), f(0.6, 0.0), f(0.0)))
    # HFO's slower dribble (speed 0.7): along = max(0.7, 0.8 + 0 - 0.5) = 0.7, and a ball rolling
    # at 0.4 >= 0.5 x 0.7 is still left rolling
    np.testing.assert_allclose(
        sk.dribble_velocity(f(0.0, 0.0), f(0.0, 0.0), f(0.5, 0.3), f(0.0), P, speed=0.7), [0.7, -0.1], atol=1e-6
    )
    assert bool(sk.dribble_rolling(f(0.0, 0.0), f(0.5, 0.0), f(0.4, 0.0), f(0.0), min_speed=0.35))


def test_dodge_situation_hand_worked():
    # player at the origin dribbling along +x; two dashes reach 2 x min(1.05, 0.006 x 100 / 0.6) = 2.0 m
    opp = jnp.array([[1.8, 0.0], [2.5, 2.5], [2.0, 1.5], [-1.2, 0.0], [-0.9, 0.0]])
    one = lambda i, valid=True: bool(
        dribble.dodge_situation(f(0.0, 0.0)[None], f(0.0)[None], opp[i : i + 1], jnp.array([valid]), P)[0]
    )
    assert one(0)  # in the 40-degree sector 0.6-2.0 m ahead
    assert not one(1)  # 3.54 m > 1.5 x 2 x 1.05 = 3.15 m
    assert one(2)  # 2.5 m, 36.9 degrees < 60
    assert not one(3)  # 1.2 m but behind (180 > 120 degrees)
    assert one(4)  # within 1 m
    assert not one(0, valid=False)


def _dodge(pos, body, direction, opp):
    out = dribble.dodge_direction(f(*pos)[None], f(body)[None], f(direction)[None], jnp.asarray(opp, jnp.float32),
                             jnp.ones((len(opp),), bool), P)  # fmt: skip
    return float(out[0])


def test_dodge_direction_hand_worked():
    # a defender 2 m straight ahead (within 3 m): the body line forward is blocked (2 m, 0 degrees),
    # backward its point (-4.4, 5) is 6.4 m from the defender: dribble back
    a = _dodge((0.0, 5.0), 0.0, 0.0, [[2.0, 5.0]])
    assert math.cos(a) == pytest.approx(-1.0, abs=1e-6)
    # a defender at (3, 1) from the player (3.16 m, 18.4 degrees): +36, -36 and +72 pass within
    # 60 + 5.8 / 3.16 degrees of it; -72 does not and its point (1.36, -4.18) is 5.43 m from it
    assert _dodge((0.0, 5.0), 0.0, 0.0, [[3.0, 6.0]]) == pytest.approx(-72.0 * DEG, abs=1e-5)
    # the mirror image searches the other way first and finds the mirrored direction
    assert _dodge((0.0, -5.0), 0.0, 0.0, [[3.0, -6.0]]) == pytest.approx(72.0 * DEG, abs=1e-5)
    # near the side line (y = 31) the +36, +72 and +108 points (y 33.6, 35.2, 35.2) are outside
    # 34 - 1.285 m; -36 and -72 pass within 61.8 degrees of a defender at (3, -1); -108 is clear
    assert _dodge((0.0, 31.0), 0.0, 0.0, [[3.0, 30.0]]) == pytest.approx(-108.0 * DEG, abs=1e-5)


def test_dodge_direction_least_crowded_fallback_matches_float64_loop():
    # boxed in by four defenders 2.5 m away: no direction is clear, so the dribble heads for the
    # least crowded point of the grid (getAvoidAngle's last resort), checked against a float64 loop
    pos = np.array([35.0, 4.0])
    opp = pos + np.array([[2.5, 0.0], [0.0, 2.5], [-2.5, 0.0], [0.0, -2.5], [3.0, 3.0]])
    best, best_score = pos, np.inf
    x = min(0.0, max(-8.0, 30.0 - pos[0]))
    while x < 8.5:
        for y in np.arange(-8.0, 8.5, 1.0):
            c = pos + [x, y]
            if abs(c[0]) > 52.5 - 2.0 or abs(c[1]) > 34.0 - 2.0:
                continue
            d2 = np.sum((opp - c) ** 2, axis=1)
            with np.errstate(divide="ignore"):
                score = float(np.sum(np.where(d2 <= 225.0, 1.0 / d2, 0.0)))
            if score < best_score:
                best, best_score = c, score
        x += 1.0
    want = math.atan2(best[1] - pos[1], best[0] - pos[0])
    off_search = min(abs(math.remainder(want - k * 36.0 * DEG, 2 * math.pi)) for k in range(10))
    assert off_search > 1.0 * DEG  # not one of the searched directions: the fallback's
    got = _dodge(tuple(pos), 0.0, 0.0, opp.tolist())
    assert math.cos(got - want) == pytest.approx(1.0, abs=1e-9)


def test_shot_target_on_goal_mouth_away_from_goalie():
    # ball (40, 0), goalie at (50, -3): the chosen target is on the goal line inside the mouth,
    # on the far side from the goalie. Targets: y = k/3 * (7.01 - m), m = 0.6 + 0.042 * 14.3314
    target, margin, score = SHOT_TARGET(
        f(40.0, 0.0), jnp.array([[50.0, -3.0]]), jnp.zeros((1, 2)), jnp.array([True]), jnp.array([True]), P
    )
    m = 0.6 + 0.042 * math.hypot(12.5, 7.01)
    ys = np.linspace(-1, 1, 7) * (7.01 - m)
    assert float(target[0]) == 52.5
    assert np.min(np.abs(ys - float(target[1]))) < 1e-5
    assert float(target[1]) > 0.0
