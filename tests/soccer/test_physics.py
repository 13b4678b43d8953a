"""rcssserver physics: movement, dash, turn, kick, collisions, stamina.

Every expected number is worked out by hand from rcssserver's formulas (``MPObject::_inc``,
``Player::dash``, ``turn``, ``kick``, ``Stadium::collisions``, ``Player::updateStamina``), not
taken from the code under test.
"""

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from simtools import RESET, STEP

from dcdac_jax.soccer import EnvParams, EnvState, deterministic, make_env
from dcdac_jax.soccer import physics as ph
from dcdac_jax.soccer.state import zeros_like_players

P = EnvParams()  # rcssserver defaults
DP = deterministic(P)
DEG = math.pi / 180.0


SIM = jax.jit(ph.simulate)


def f32(x):
    return np.asarray(x, np.float32)


def move_ball(pos, vel, accel=(0.0, 0.0), params=DP, nr=0.0, na=0.0):
    return ph.move(
        jnp.asarray(pos, jnp.float32),
        jnp.asarray(vel, jnp.float32),
        jnp.asarray(accel, jnp.float32),
        params.ball_accel_max,
        params.ball_speed_max,
        params.ball_rand,
        params.ball_decay,
        jnp.float32(nr),
        jnp.float32(na),
    )


def move_player(pos, vel, accel, params=DP, nr=0.0, na=0.0):
    return ph.move(
        jnp.asarray(pos, jnp.float32),
        jnp.asarray(vel, jnp.float32),
        jnp.asarray(accel, jnp.float32),
        params.player_accel_max,
        params.player_speed_max,
        params.player_rand,
        params.player_decay,
        jnp.float32(nr),
        jnp.float32(na),
    )


def dash(power, direction_deg, body=0.0, stamina=8000.0, effort=1.0, params=DP):
    a, s = ph.dash_accel(
        jnp.float32(power),
        jnp.float32(direction_deg * DEG),
        jnp.float32(body),
        jnp.float32(stamina),
        jnp.float32(effort),
        params,
    )
    return np.asarray(a), float(s)


# ----------------------------------------------------------------------------- free motion
def test_free_ball_motion_matches_decay_closed_form():
    # p_n = p0 + v0 (1 - 0.94^n) / (1 - 0.94);  v_n (stored, post-decay) = v0 * 0.94^n
    p0, v0 = np.array([20.0, 0.0]), np.array([2.0, 0.5])
    pos, vel = jnp.asarray(p0, jnp.float32), jnp.asarray(v0, jnp.float32)
    p32, v32 = f32(p0), f32(v0)  # the same recurrence in numpy float32
    for n in range(1, 31):
        pos, vel = move_ball(pos, vel)
        p32 = p32 + v32
        v32 = v32 * np.float32(0.94)
        closed_p = p0 + v0 * (1 - 0.94**n) / (1 - 0.94)
        closed_v = v0 * 0.94**n
        np.testing.assert_allclose(pos, closed_p, rtol=0, atol=2e-5)  # float32 accumulation over n adds
        np.testing.assert_allclose(vel, closed_v, rtol=1e-6, atol=1e-7)
        np.testing.assert_array_equal(pos, p32)  # bit-exact float32 recurrence: no hidden term
        np.testing.assert_array_equal(vel, v32)
    # after 30 cycles: 0.94^30 = 0.15626 -> travelled 2 * (1 - 0.15626)/0.06 = 28.125 m in x
    assert float(pos[0]) == pytest.approx(20.0 + 2.0 * (1 - 0.94**30) / 0.06, abs=1e-4)
    assert float(pos[0]) == pytest.approx(48.1245, abs=1e-3)


def test_first_cycle_of_accelerated_object():
    # v = 0 + a = (1.5, 0); p = 0 + v = 1.5; stored v = 1.5 * 0.94 = 1.41
    pos, vel = move_ball([0.0, 0.0], [0.0, 0.0], [1.5, 0.0])
    np.testing.assert_allclose(pos, [1.5, 0.0], atol=1e-6)
    np.testing.assert_allclose(vel, [1.41, 0.0], atol=1e-6)


def test_ball_accel_and_speed_caps():
    # accel (4, 0) is clipped to ball_accel_max 2.7: p = 2.7, v = 2.7 * 0.94 = 2.538
    pos, vel = move_ball([0.0, 0.0], [0.0, 0.0], [4.0, 0.0])
    np.testing.assert_allclose(pos, [2.7, 0.0], atol=1e-6)
    np.testing.assert_allclose(vel, [2.538, 0.0], atol=1e-6)
    # v = (2.5, 0) + (2.7, 0) = 5.2 -> speed clipped to 3.0: p = 3.0, v = 3.0 * 0.94 = 2.82
    pos, vel = move_ball([0.0, 0.0], [2.5, 0.0], [2.7, 0.0])
    np.testing.assert_allclose(pos, [3.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(vel, [2.82, 0.0], atol=1e-6)


def test_player_accel_cap_direction_kept():
    # accel (3, 4), |a| = 5 > player_accel_max 1.0 -> (0.6, 0.8); from rest p = (0.6, 0.8), v = 0.4 p
    pos, vel = move_player([0.0, 0.0], [0.0, 0.0], [3.0, 4.0])
    np.testing.assert_allclose(pos, [0.6, 0.8], atol=1e-6)
    np.testing.assert_allclose(vel, [0.24, 0.32], atol=1e-6)


def test_player_top_speed_is_1_05():
    # v = (1.0, 0) + (0.5, 0) = 1.5 > 1.05 -> clipped: displacement 1.05, stored v = 1.05 * 0.4 = 0.42
    pos, vel = move_player([0.0, 0.0], [1.0, 0.0], [0.5, 0.0])
    np.testing.assert_allclose(pos, [1.05, 0.0], atol=1e-6)
    np.testing.assert_allclose(vel, [0.42, 0.0], atol=1e-6)
    # diagonal: v = (0.9, 0.9) (|v| = 1.2728) -> 1.05 along 45 deg: (0.74246, 0.74246)
    pos, _ = move_player([0.0, 0.0], [0.5, 0.5], [0.4, 0.4])
    np.testing.assert_allclose(pos, [1.05 / math.sqrt(2)] * 2, atol=1e-6)
    # with a dash power rate big enough for accel 1.0 (0.01 * 100), terminal speed would be
    # 1.0/(1-0.4) = 1.667, so the displacement per cycle saturates at exactly 1.05
    fast = DP.replace(dash_power_rate=0.01)
    pos, vel = jnp.zeros(2), jnp.zeros(2)
    steps = []
    for _ in range(12):
        a, _ = dash(100, 0, params=fast)
        new_pos, vel = move_player(pos, vel, a, params=fast)
        steps.append(float(new_pos[0] - pos[0]))
        pos = new_pos
    # cycle 1: 1.0; cycle 2: 0.4 + 1.0 = 1.4 -> 1.05; then 0.42 + 1.0 -> 1.05 forever
    assert steps[0] == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_allclose(steps[1:], 1.05, atol=1e-5)


def test_full_forward_dash_settles_at_one_metre_per_cycle():
    # a = 100 * 0.006 * effort 1 * rate 1 = 0.6 per cycle; speed after n cycles (= displacement of
    # cycle n) = 0.6 (1 + 0.4 + ... + 0.4^(n-1)) = 1 - 0.4^n -> 100*0.006/(1-0.4) = 1.0
    pos, vel, stamina = jnp.zeros(2), jnp.zeros(2), 8000.0
    disp = []
    for _ in range(20):
        a, stamina = dash(100, 0, stamina=stamina)
        new_pos, vel = move_player(pos, vel, a)
        disp.append(float(new_pos[0] - pos[0]))
        assert float(new_pos[1]) == 0.0
        pos = new_pos
    expect = [1 - 0.4**n for n in range(1, 21)]
    np.testing.assert_allclose(disp, expect, atol=2e-6)
    assert disp[0] == pytest.approx(0.6, abs=1e-6)
    assert disp[1] == pytest.approx(0.84, abs=1e-6)
    assert all(abs(d - 1.0) < 1e-3 for d in disp[7:])  # 0.4^8 = 6.6e-4
    assert abs(disp[14] - 1.0) < 1e-5  # 0.4^15 = 1.1e-6
    assert max(disp) <= 1.0 + 1e-6 < P.player_speed_max
    assert stamina == pytest.approx(8000.0 - 20 * 100.0)  # no recovery in this bare loop


# ----------------------------------------------------------------------------- dash
@pytest.mark.parametrize(
    "power,dir_deg,accel,stamina_after",
    [
        (100, 0, (0.6, 0.0), 7900.0),  # forward: rate 1.0, cost 100
        (100, 90, (0.0, 0.24), 7900.0),  # side: rate 0.4 -> 0.24, +90 deg = +y (to the right)
        (100, -90, (0.0, -0.24), 7900.0),
        (100, 180, (-0.36, 0.0), 7900.0),  # straight back: back_dash_rate 0.6 -> 0.36 along 180 deg
        (100, 45, (0.42 / math.sqrt(2), 0.42 / math.sqrt(2)), 7900.0),  # rate 0.4+0.6*(1-45/90)=0.7
        (100, 135, (-0.3 / math.sqrt(2), 0.3 / math.sqrt(2)), 7900.0),  # rate 0.6-0.2*(1-45/90)=0.5
        # negative power: cost 2 * 100 = 200; direction dir + 180 deg; rate from |dir| (0 -> 1.0)
        (-100, 0, (-0.6, 0.0), 7800.0),
        (-50, 0, (-0.3, 0.0), 7900.0),  # cost 2 * 50
        (-100, 180, (0.36, 0.0), 7800.0),  # rate 0.6 at 180 deg, +180 deg for the back dash: forward
        (250, 0, (0.6, 0.0), 7900.0),  # power clipped to 100
    ],
)
def test_dash_rates_and_stamina(power, dir_deg, accel, stamina_after):
    a, s = dash(power, dir_deg)
    np.testing.assert_allclose(a, accel, atol=1e-6)
    assert s == pytest.approx(stamina_after)


def test_dash_direction_snaps_to_45_degrees():
    a45, _ = dash(100, 45)
    for d in (30, 40, 60):  # round(d/45) = 1
        np.testing.assert_allclose(dash(100, d)[0], a45, atol=1e-6)
    a0, _ = dash(100, 0)
    for d in (10, 20, -20):  # round(d/45) = 0
        np.testing.assert_allclose(dash(100, d)[0], a0, atol=1e-6)
    a90, _ = dash(100, 90)
    np.testing.assert_allclose(dash(100, 100)[0], a90, atol=1e-6)  # 100/45 = 2.2 -> 90
    np.testing.assert_allclose(dash(100, 30)[0], [0.29698485, 0.29698485], atol=1e-6)


def test_dash_relative_to_body_and_effort():
    # body 90 deg (facing +y), forward dash: a = 0.6 along +y
    a, _ = dash(100, 0, body=math.pi / 2)
    np.testing.assert_allclose(a, [0.0, 0.6], atol=1e-6)
    # effort 0.8: 0.8 * 100 * 0.006 = 0.48
    a, _ = dash(100, 0, effort=0.8)
    np.testing.assert_allclose(a, [0.48, 0.0], atol=1e-6)


def test_dash_limited_by_stamina_plus_extra():
    # stamina 30: need = min(100, 30 + extra_stamina 50) = 80 -> stamina 0, power 80 -> a = 0.48
    a, s = dash(100, 0, stamina=30.0)
    np.testing.assert_allclose(a, [0.48, 0.0], atol=1e-6)
    assert s == 0.0
    # back dash with stamina 30: need = min(200, 80) = 80 -> power -40 -> a = 0.24 backwards
    a, s = dash(-100, 0, stamina=30.0)
    np.testing.assert_allclose(a, [-0.24, 0.0], atol=1e-6)
    assert s == 0.0


# ----------------------------------------------------------------------------- turn
def test_turn_with_inertia():
    # 90 deg at speed 0.5: 90 / (1 + 5 * 0.5) = 25.714 deg (noise off: player_rand 0)
    for u in (0.0, 0.3, 1.0):
        b = ph.turn_body(jnp.float32(0.0), jnp.float32(90 * DEG), jnp.float32(0.5), jnp.float32(u), DP)
        assert float(b) == pytest.approx(90 / 3.5 * DEG, abs=1e-6)
    # at rest the full moment; at 1.0 m/cycle a 180 deg moment gives only 180/6 = 30 deg
    b = ph.turn_body(jnp.float32(0.0), jnp.float32(-60 * DEG), jnp.float32(0.0), jnp.float32(0.5), DP)
    assert float(b) == pytest.approx(-60 * DEG, abs=1e-6)
    b = ph.turn_body(jnp.float32(0.0), jnp.float32(270 * DEG), jnp.float32(1.0), jnp.float32(0.5), DP)
    assert float(b) == pytest.approx(30 * DEG, abs=1e-6)  # moment clipped to 180 first
    # noise: moment * (1 + U(-0.1, 0.1)); u = 1 -> factor 1.1: 90 * 1.1 = 99 deg at rest
    b = ph.turn_body(jnp.float32(0.0), jnp.float32(90 * DEG), jnp.float32(0.0), jnp.float32(1.0), P)
    assert float(b) == pytest.approx(99 * DEG, abs=1e-5)
    # result wraps into [-pi, pi): 170 + 20 = 190 deg -> -170 deg
    b = ph.turn_body(jnp.float32(170 * DEG), jnp.float32(20 * DEG), jnp.float32(0.0), jnp.float32(0.5), DP)
    assert float(b) == pytest.approx(-170 * DEG, abs=1e-5)


# ----------------------------------------------------------------------------- kick
def kick(power, dir_deg, player=(0.0, 0.0), body=0.0, ball=(0.7, 0.0), ball_vel=(0.0, 0.0), params=DP, nr=0.0, na=0.0):
    return np.asarray(
        ph.kick_accel(
            jnp.float32(power),
            jnp.float32(dir_deg * DEG),
            jnp.asarray(player, jnp.float32),
            jnp.float32(body),
            jnp.asarray(ball, jnp.float32),
            jnp.asarray(ball_vel, jnp.float32),
            jnp.float32(nr),
            jnp.float32(na),
            params,
        )
    )


def test_kick_efficiency_hand_worked():
    # player at origin, body 0, ball at (0.7, 0): dir_diff = 0, dist_ball = 0.7 - 0.3 - 0.085 = 0.315
    # eff = 80 * 0.027 * (1 - 0.25 * 0 - 0.25 * 0.315 / 0.7) = 2.16 * (1 - 0.1125) = 2.16 * 0.8875 = 1.917
    np.testing.assert_allclose(kick(80, 0), [1.917, 0.0], atol=1e-6)
    # direction is relative to the body: dir 90 deg -> along +y
    np.testing.assert_allclose(kick(80, 90), [0.0, 1.917], atol=1e-6)
    # ball at (0, 0.7) (90 deg off the body): dir_diff = pi/2 -> extra 0.25 * 0.5 = 0.125
    # eff = 100 * 0.027 * (1 - 0.125 - 0.1125) = 2.7 * 0.7625 = 2.05875
    np.testing.assert_allclose(kick(100, 0, ball=(0.0, 0.7)), [2.05875, 0.0], atol=1e-6)
    # best case: ball touching (distance 0.385) straight ahead, power 100 -> 2.7 = ball_accel_max
    np.testing.assert_allclose(kick(100, 0, ball=(0.385, 0.0)), [2.7, 0.0], atol=1e-6)
    # power clipped to 100
    np.testing.assert_allclose(kick(150, 0, ball=(0.385, 0.0)), [2.7, 0.0], atol=1e-6)


def test_kick_noise_radius():
    # kick_rand 0.1: max_rand = 0.1 * (80/100) * (pos_rate + speed_rate) with
    # pos_rate = 0.5 + 0.25 * (0 + 0.315/0.7) = 0.6125, speed_rate = 0.5 (ball at rest) -> 0.089
    # noise_r = 1 (full radius), noise_a = 0.5 -> angle (2*0.5-1)*pi = 0: along +x
    np.testing.assert_allclose(kick(80, 0, params=P, nr=1.0, na=0.5), [1.917 + 0.089, 0.0], atol=1e-6)
    np.testing.assert_allclose(kick(80, 0, params=P, nr=0.0, na=0.3), [1.917, 0.0], atol=1e-6)


def test_kick_out_of_reach_is_noop():
    # kickable area = 0.3 + 0.7 + 0.085 = 1.085
    np.testing.assert_array_equal(kick(100, 0, ball=(1.2, 0.0)), [0.0, 0.0])
    np.testing.assert_array_equal(kick(100, 0, ball=(1.09, 0.0), params=P, nr=1.0), [0.0, 0.0])
    assert np.linalg.norm(kick(100, 0, ball=(1.08, 0.0))) > 0


def make_state(ball, ball_vel, players, vel=None, body=None, num_offense=1):
    n = len(players)
    vel = np.zeros((n, 2)) if vel is None else np.asarray(vel)
    body = np.zeros(n) if body is None else np.asarray(body)
    full = jnp.ones((n,), jnp.float32)
    return EnvState(
        ball_pos=jnp.asarray(ball, jnp.float32),
        ball_vel=jnp.asarray(ball_vel, jnp.float32),
        player_pos=jnp.asarray(players, jnp.float32),
        player_vel=jnp.asarray(vel, jnp.float32),
        player_body=jnp.asarray(body, jnp.float32),
        stamina=8000.0 * full,
        effort=full,
        recovery=full,
        capacity=130600.0 * full,
        prev_ball_pos=jnp.asarray(ball, jnp.float32),
        prev_ball_prox=jnp.zeros((num_offense,)),
        prev_kickable=-jnp.ones((num_offense,)),
        prev_ball_goal=jnp.float32(0.0),
        episode=jnp.int32(0),
        **zeros_like_players(n, num_offense),
    )


def cmd(kinds, powers, dirs):
    return ph.Command(jnp.asarray(kinds, jnp.int32), jnp.asarray(powers, jnp.float32), jnp.asarray(dirs, jnp.float32))


def test_simulated_kick_moves_ball_by_the_kick_accel():
    # one cycle of simulate: ball accel 1.917 (hand-worked above) -> ball at 0.7 + 1.917 = 2.617,
    # stored velocity 1.917 * 0.94 = 1.80198
    s = make_state([0.7, 0.0], [0.0, 0.0], [[0.0, 0.0]])
    out = SIM(s, cmd([ph.KICK], [80.0], [0.0]), jax.random.PRNGKey(0), DP)
    np.testing.assert_allclose(out.ball_pos, [2.617, 0.0], atol=1e-5)
    np.testing.assert_allclose(out.ball_vel, [1.80198, 0.0], atol=1e-5)
    np.testing.assert_allclose(out.player_pos, [[0.0, 0.0]], atol=0)  # a kick does not move the kicker
    # the same kick from 1.2 m is a kick fault: the ball stays at rest
    s = make_state([1.2, 0.0], [0.0, 0.0], [[0.0, 0.0]])
    out = SIM(s, cmd([ph.KICK], [100.0], [0.0]), jax.random.PRNGKey(0), DP)
    np.testing.assert_array_equal(out.ball_pos, f32([1.2, 0.0]))
    np.testing.assert_array_equal(out.ball_vel, [0.0, 0.0])


def test_two_kicks_are_capped_at_ball_accel_max():
    # Two players kick the touching ball at 2.7 each along +x: summed accel 5.4 -> clipped to 2.7.
    # Player A at (-0.385, 0) body 0; player B at (0, -0.385) body +90 deg (facing the ball), kick
    # direction -90 deg relative -> global +x. Each: dir_diff 0, dist_ball 0 -> 100 * 0.027 = 2.7.
    s = make_state([0.0, 0.0], [0.0, 0.0], [[-0.385, 0.0], [0.0, -0.385]], body=[0.0, math.pi / 2], num_offense=2)
    out = SIM(s, cmd([ph.KICK, ph.KICK], [100.0, 100.0], [0.0, -math.pi / 2]), jax.random.PRNGKey(0), DP)
    np.testing.assert_allclose(out.ball_pos, [2.7, 0.0], atol=1e-5)
    np.testing.assert_allclose(out.ball_vel, [2.7 * 0.94, 0.0], atol=1e-5)


def test_simulate_turn_uses_current_speed_and_dash_stamina():
    # player 0 moving at (0.5, 0) turns 90 deg: body += 90/(1 + 2.5) = 25.714 deg; it drifts 0.5 m
    # (no accel), stored v = 0.2. Player 1 dashes: stamina 8000 - 100 + recovery 45 = 7945.
    s = make_state([30.0, 30.0], [0.0, 0.0], [[0.0, 0.0], [10.0, 0.0]], vel=[[0.5, 0.0], [0.0, 0.0]], num_offense=2)
    out = SIM(s, cmd([ph.TURN, ph.DASH], [math.pi / 2, 100.0], [0.0, 0.0]), jax.random.PRNGKey(0), DP)
    assert float(out.player_body[0]) == pytest.approx(90 / 3.5 * DEG, abs=1e-6)
    np.testing.assert_allclose(out.player_pos, [[0.5, 0.0], [10.6, 0.0]], atol=1e-6)
    np.testing.assert_allclose(out.player_vel, [[0.2, 0.0], [0.24, 0.0]], atol=1e-6)
    np.testing.assert_allclose(out.stamina, [8000.0, 7945.0])


def test_deterministic_simulate_ignores_the_key_and_noise_is_bounded():
    s = make_state([10.0, 0.0], [2.0, 0.0], [[0.0, 0.0]], vel=[[0.5, 0.0]])
    c = cmd([ph.DASH], [100.0], [0.0])
    a = SIM(s, c, jax.random.PRNGKey(1), DP)
    b = SIM(s, c, jax.random.PRNGKey(2), DP)
    chex.assert_trees_all_equal(a, b)
    # with noise: ball speed after accel 2.0 -> noise radius <= 0.05 * 2.0 = 0.1 before decay
    for k in range(5):
        n = SIM(s, c, jax.random.PRNGKey(k), P)
        assert float(jnp.linalg.norm(n.ball_pos - jnp.array([12.0, 0.0]))) <= 0.1 + 1e-5
        # player: v = 0.5 + 0.6 = 1.1 -> clipped 1.05 -> noise radius <= 0.1 * 1.05
        assert float(jnp.linalg.norm(n.player_pos[0] - jnp.array([1.05, 0.0]))) <= 0.105 + 1e-5
    assert not np.allclose(SIM(s, c, jax.random.PRNGKey(0), P).ball_pos, [12.0, 0.0])


def test_move_noise_is_a_disc_of_radius_rand_times_speed():
    # v = (1, 0), rand 0.1, noise_r = 1, noise_a = 0.75 -> angle (1.5 - 1) pi = +90 deg: + (0, 0.1)
    pos, vel = move_player([0.0, 0.0], [1.0, 0.0], [0.0, 0.0], params=P, nr=1.0, na=0.75)
    np.testing.assert_allclose(pos, [1.0, 0.1], atol=1e-6)
    np.testing.assert_allclose(vel, [0.4, 0.04], atol=1e-6)


# ----------------------------------------------------------------------------- collisions
def test_player_player_collision_separates_and_reverses():
    # players 0.4 apart (< 0.6): each pushed half the overlap (0.1) apart; v -> -0.1 v
    bp, bv, pp, pv, hb, hp = ph.collide(
        jnp.array([10.0, 10.0]),
        jnp.array([1.0, 0.0]),
        jnp.array([[0.0, 0.0], [0.4, 0.0]]),
        jnp.array([[0.5, 0.0], [-0.3, 0.1]]),
        DP,
    )
    np.testing.assert_allclose(pp, [[-0.1, 0.0], [0.5, 0.0]], atol=1e-6)
    assert float(jnp.linalg.norm(pp[1] - pp[0])) == pytest.approx(0.6, abs=1e-6)
    np.testing.assert_allclose(pv, [[-0.05, 0.0], [0.03, -0.01]], atol=1e-7)
    np.testing.assert_array_equal(hp, [True, True])
    np.testing.assert_array_equal(hb, [False, False])
    np.testing.assert_array_equal(bp, f32([10.0, 10.0]))  # the far ball is untouched
    np.testing.assert_array_equal(bv, [1.0, 0.0])


def test_ball_player_collision():
    # ball 0.3 from a player (< 0.385): separated to 0.385, both velocities -> -0.1 v
    bp, bv, pp, pv, hb, hp = ph.collide(
        jnp.array([0.3, 0.0]),
        jnp.array([-1.0, 0.5]),
        jnp.array([[0.0, 0.0], [5.0, 5.0]]),
        jnp.array([[0.4, 0.0], [0.2, 0.0]]),
        DP,
    )
    assert float(jnp.linalg.norm(bp - pp[0])) == pytest.approx(0.385, abs=1e-6)
    np.testing.assert_allclose(bv, [0.1, -0.05], atol=1e-7)
    np.testing.assert_allclose(pv, [[-0.04, 0.0], [0.2, 0.0]], atol=1e-7)
    np.testing.assert_array_equal(hb, [True, False])
    np.testing.assert_array_equal(hp, [False, False])
    np.testing.assert_array_equal(pp[1], [5.0, 5.0])


def test_no_collision_when_apart():
    args = (
        jnp.array([-0.39, 0.0]),
        jnp.array([1.0, 0.0]),
        jnp.array([[0.0, 0.0], [0.61, 0.0]]),
        jnp.array([[0.4, 0.0], [0.2, 0.0]]),
    )
    bp, bv, pp, pv, hb, hp = ph.collide(*args, DP)
    for x, y in zip((bp, bv, pp, pv), args):
        np.testing.assert_array_equal(x, y)
    assert not bool(jnp.any(hb)) and not bool(jnp.any(hp))


# ----------------------------------------------------------------------------- stamina
@pytest.mark.parametrize(
    "stamina,effort,recovery,capacity,expect",
    [
        # full recovery 45/cycle
        (7800.0, 1.0, 1.0, 130600.0, (7845.0, 1.0, 1.0, 130555.0)),
        # capped at stamina_max: inc = 8000 - 7990 = 10
        (7990.0, 1.0, 1.0, 130600.0, (8000.0, 1.0, 1.0, 130590.0)),
        # below 0.3 * 8000 = 2400: recovery 1 -> 0.998, effort 1 -> 0.995, inc = 0.998 * 45 = 44.91
        (2000.0, 1.0, 1.0, 130600.0, (2044.91, 0.995, 0.998, 130555.09)),
        # at or above 0.6 * 8000 = 4800 effort recovers by 0.01
        (5000.0, 0.9, 1.0, 130600.0, (5045.0, 0.91, 1.0, 130555.0)),
        # floors: effort_min 0.6, recover_min 0.5 -> inc = 0.5 * 45 = 22.5
        (100.0, 0.6, 0.5, 130600.0, (122.5, 0.6, 0.5, 130577.5)),
        # the capacity limits the recovery
        (7000.0, 1.0, 1.0, 20.0, (7020.0, 1.0, 1.0, 0.0)),
    ],
)
def test_update_stamina(stamina, effort, recovery, capacity, expect):
    out = ph.update_stamina(jnp.float32(stamina), jnp.float32(effort), jnp.float32(recovery), jnp.float32(capacity), DP)
    np.testing.assert_allclose([float(x) for x in out], expect, rtol=1e-6, atol=1e-4)


# ----------------------------------------------------------------------------- env level
def test_env_free_ball_matches_closed_form():
    """Through the whole env (2v2, deterministic): a ball rolling far from every player."""
    env = make_env("2v2")
    params = deterministic(env.default_params)
    _, s = RESET(env, jax.random.PRNGKey(0), params)
    far = jnp.array([[1.0, -33.0], [1.0, 33.0], [52.0, -33.0], [52.0, 33.0]])
    p0, v0 = np.array([20.0, 0.0]), np.array([2.0, 0.5])
    s = s.replace(
        ball_pos=jnp.asarray(p0, jnp.float32),
        prev_ball_pos=jnp.asarray(p0, jnp.float32),
        ball_vel=jnp.asarray(v0, jnp.float32),
        player_pos=far,
        player_vel=jnp.zeros((4, 2)),
    )
    idle = jnp.array([11, 11], jnp.int32)  # SHOOT without the ball: no command
    for n in range(1, 11):
        _, s, _, te, tr, info = STEP(env, jax.random.PRNGKey(n), s, idle, params)
        assert int(info["outcome"]) == 0 and not bool(te) and not bool(tr)
        np.testing.assert_allclose(s.ball_pos, p0 + v0 * (1 - 0.94**n) / 0.06, rtol=0, atol=2e-5)
        np.testing.assert_allclose(s.ball_vel, v0 * 0.94**n, rtol=1e-6, atol=1e-7)
        np.testing.assert_array_equal(s.player_pos[:2], far[:2])  # idle attackers do not move
        assert int(s.time) == n
    chex.assert_shape(s.ball_pos, (2,))


def test_atan2_against_float64_everywhere_and_at_the_signs_edges():
    """The polynomial arctangent: within 4e-7 rad of float64's over random, tiny and huge
    vectors and every octant boundary; arctan2's signs at the axes and signed zeros."""
    rng = np.random.default_rng(3)
    y = rng.normal(size=200_000) * np.exp(rng.uniform(-20, 20, size=200_000))
    x = rng.normal(size=200_000) * np.exp(rng.uniform(-20, 20, size=200_000))
    t = rng.uniform(-math.pi, math.pi, size=20_000)
    diag = np.array([1.0, -1.0, 1e-30, 3.0, -7.5], np.float64)
    y = np.concatenate([y, np.sin(t), diag, diag, -diag]).astype(np.float32)
    x = np.concatenate([x, np.cos(t), diag, -diag, diag]).astype(np.float32)
    got = np.asarray(jax.jit(ph.atan2)(y, x), np.float64)
    ref = np.arctan2(y.astype(np.float64), x.astype(np.float64))
    assert np.max(np.abs(got - ref)) < 4e-7
    edges = [(0.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, -1.0, math.pi), (-0.0, -1.0, -math.pi),
             (1.0, 0.0, math.pi / 2), (-1.0, 0.0, -math.pi / 2), (2.0, -2.0, 3 * math.pi / 4)]  # fmt: skip
    for yy, xx, want in edges:
        assert float(ph.atan2(jnp.float32(yy), jnp.float32(xx))) == pytest.approx(want, abs=3e-7), (yy, xx)
    assert float(ph.angle_of(jnp.array([0.0, 0.0]))) == 0.0


@pytest.mark.parametrize("axis", [0, 1, -1])
def test_sum_axis_and_any_axis_are_the_reductions(axis):
    x = jax.random.normal(jax.random.key(0), (5, 9, 2))
    np.testing.assert_allclose(ph.sum_axis(x, axis), jnp.sum(x, axis), rtol=1e-6, atol=1e-6)
    chex.assert_shape(ph.sum_axis(x, axis), jnp.sum(x, axis).shape)
    b = x > 1.0
    np.testing.assert_array_equal(ph.any_axis(b, axis), jnp.any(b, axis))
