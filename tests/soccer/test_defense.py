"""The scripted defense (dcdac_jax/soccer/defense.py): the goalkeeper's position rule and the
shot-on-goal test, hand-worked."""

import math

import jax.numpy as jnp
import numpy as np

from dcdac_jax.soccer import deterministic, make_env
from dcdac_jax.soccer.defense import goalie_position, shot_on_goal

P = deterministic(make_env("2v2").default_params)
DEG = math.pi / 180.0


def f(*x):
    return jnp.asarray(x, jnp.float32) if len(x) > 1 else jnp.float32(x[0])


def test_goalie_position_rule():
    # on x = 49.8 where the line from (59.5, 0) to the ball crosses it, |y| <= 7.01 - 0.5
    np.testing.assert_allclose(goalie_position(f(40.0, 0.0), P), [49.8, 0.0], atol=1e-6)
    # ball (40, 10): y = 10 * (59.5 - 49.8) / (59.5 - 40) = 4.974359
    np.testing.assert_allclose(goalie_position(f(40.0, 10.0), P), [49.8, 97.0 / 19.5], atol=1e-5)
    # ball (20, 30): y = 30 * 9.7 / 39.5 = 7.37 -> clamped to 6.51
    np.testing.assert_allclose(goalie_position(f(20.0, 30.0), P), [49.8, 6.51], atol=1e-5)
    # ball within 8 m of the goal line and wide (|y| > 9.01): near post at y = +-6.91
    np.testing.assert_allclose(goalie_position(f(48.0, -15.0), P), [49.8, -6.91], atol=1e-5)


def test_shot_on_goal():
    # ball (40, 0): with v (2.5, 0) it would stop at 40 + 2.5/0.06 = 81.7 >= 52.5 -> on goal;
    # v (0.5, 0) stops at 48.3 -> not; v (2.5, 1) crosses at y = 1/2.5 * 12.5 = 5 <= 7.51 -> on goal;
    # v (2.5, 2) at y = 10 -> wide; rolling backwards -> no
    for v, on in (
        ((2.5, 0.0), True),
        ((0.5, 0.0), False),
        ((2.5, 1.0), True),
        ((2.5, 2.0), False),
        ((-2.5, 0.0), False),
    ):
        assert bool(shot_on_goal(f(40.0, 0.0), f(*v), P)) == on, v


def test_goalie_holds_within_its_ball_distance_threshold():
    # the goalie 1.2 m from its line point (49.8, 0) with the ball 35 m away, 10 cycles of the
    # defense alone: agent2d's Bhv_GoalieBasicMove (rate 0.08: it moves once more than
    # max(0.5, 0.08 x 35) = 2.8 m away) stays put; the 0.5 m default walks back to the point
    import jax

    from dcdac_jax.soccer import skills
    from dcdac_jax.soccer.defense import defense_commands
    from dcdac_jax.soccer.physics import Command, concat_commands, simulate

    env = make_env("2v2", deterministic_mode=True)
    sc, a = env.scenario, env.scenario.num_offense
    _, state = env.reset(jax.random.key(0))
    ball = f(15.0, 0.0)
    start = goalie_position(ball, P) + f(0.0, 1.2)
    state = state.replace(ball_pos=ball, ball_vel=f(0.0, 0.0), player_pos=state.player_pos.at[a].set(start),
                          player_vel=jnp.zeros_like(state.player_vel))  # fmt: skip

    def cycle(state, params):
        pts, cyc = skills.intercept_all(state, params)
        cmd = concat_commands(Command.noop(a), defense_commands(state, pts, cyc, params, sc))
        return simulate(state, cmd, jax.random.key(1), params)

    cycle = jax.jit(cycle)
    left = {}
    for rate in (0.0, 0.08):
        params = env.default_params.replace(goalie_move_thr_rate=rate)
        s = state
        for _ in range(10):
            s = cycle(s, params)
        left[rate] = float(jnp.linalg.norm(s.player_pos[a] - goalie_position(ball, P)))
    assert left[0.0] < 0.5 and abs(left[0.08] - 1.2) < 0.05, left


def _state(scenario, ball, ball_vel, players):
    """A reset state of ``scenario`` with the ball and every player put at hand-chosen places."""
    import jax

    env = make_env(scenario, deterministic_mode=True)
    _, state = env.reset(jax.random.key(0))
    return state.replace(ball_pos=f(*ball), ball_vel=f(*ball_vel), player_pos=jnp.asarray(players, jnp.float32),
                         player_vel=jnp.zeros_like(state.player_vel))  # fmt: skip


def test_agent2d_field_chasers_hand_worked():
    from dcdac_jax.soccer.defense import field_chasers

    pos = jnp.asarray([[50.0, 0.0], [30.0, 5.0], [30.0, -5.0], [25.0, 10.0], [20.0, -10.0]], jnp.float32)
    ball = f(10.0, 0.0)  # nobody's kickable area
    cases = (
        # within 3 cycles: both chase, the goalie never
        ((1.0, 2.0, 2.0, 6.0, 9.0), 5.0, [0, 1, 1, 0, 0]),
        # first of the team (5 <= 6) and less than 3 cycles after the attackers (5 < 4 + 3)
        ((8.0, 5.0, 6.0, 7.0, 9.0), 4.0, [0, 1, 0, 0, 0]),
        # first, but not less than 3 cycles after them (5 < 2 + 3 fails)
        ((8.0, 5.0, 6.0, 7.0, 9.0), 2.0, [0, 0, 0, 0, 0]),
        # ties are first too
        ((8.0, 5.0, 5.0, 7.0, 9.0), 4.0, [0, 1, 1, 0, 0]),
    )
    for d_cyc, att_best, want in cases:
        got = field_chasers(pos, f(*d_cyc), f(att_best), ball, P)
        assert np.asarray(got).astype(int).tolist() == want, (d_cyc, att_best)
    # a defender with the ball in its kickable area: the others leave it to him
    held = pos.at[2].set(f(10.5, 0.0))
    got = field_chasers(held, f(1.0, 2.0, 0.0, 6.0, 9.0), f(5.0), ball, P)
    assert np.asarray(got).astype(int).tolist() == [0, 0, 1, 0, 0]


def test_agent2d_goalie_chase_rule_hand_worked():
    from dcdac_jax.soccer.defense import goalie_chases

    far_attackers = [[10.0, 20.0], [10.0, -20.0]]

    def chases(ball, vel, field, g_pt, g_cyc, att_best, attackers=far_attackers):
        s = _state("2v2", ball, vel, attackers + [[51.0, 0.0], field])
        return bool(goalie_chases(s, s.player_pos[2:], f(*g_pt), f(g_cyc), f(att_best), P, 2))

    # near the goal (next ball x 48 > 44.5, |y| 2 < 10.01): chase ...
    assert chases((48.0, 2.0), (0.0, 0.0), [30.0, 20.0], (48.5, 2.0), 2.0, 5.0)
    # ... unless the field defender has it
    assert not chases((48.0, 2.0), (0.0, 0.0), [48.5, 2.0], (48.5, 2.0), 2.0, 5.0)
    # ... or the attackers are more than 3 cycles faster and within 7 (10 > 2 + 3)
    assert not chases((48.0, 2.0), (0.0, 0.0), [30.0, 20.0], (47.0, 2.0), 10.0, 2.0)
    # elsewhere: the intercept point must lie inside the box shrunk by 1 + 0.1 x 21 = 3.1 m
    # (x >= 36 + 3.1), which (38, 0) does not and (40, 0) does
    assert not chases((30.0, 0.0), (0.0, 0.0), [20.0, 30.0], (38.0, 0.0), 4.0, 9.0)
    assert chases((30.0, 0.0), (0.0, 0.0), [20.0, 30.0], (40.0, 0.0), 4.0, 9.0)
    # ... not when the attackers get there 2 cycles sooner (9 <= 11 - 2) ...
    assert not chases((30.0, 0.0), (0.0, 0.0), [20.0, 30.0], (40.0, 0.0), 11.0, 9.0)
    # ... nor with an attacker more than 2 m nearer to it than the goalie (11 m away)
    near = [[39.0, 0.5], [10.0, -20.0]]
    assert not chases((30.0, 0.0), (0.0, 0.0), [20.0, 30.0], (40.0, 0.0), 4.0, 9.0, attackers=near)
    # a shot on goal it reaches first: chase, wherever the point
    assert chases((30.0, 0.0), (2.5, 0.0), [20.0, 30.0], (38.0, 0.0), 4.0, 9.0)
    assert not chases((30.0, 0.0), (2.5, 0.0), [20.0, 30.0], (38.0, 0.0), 9.0, 4.0)


def test_agent2d_preset_is_valid_and_plays():
    import jax

    from dcdac_jax.soccer.params import AGENT2D, check_env_overrides

    check_env_overrides(AGENT2D)
    env = make_env("4v5", **AGENT2D)
    assert all(getattr(env.default_params, k) == v for k, v in AGENT2D.items())
    obs, state = env.reset(jax.random.key(0))
    step = jax.jit(env.step)
    for i in range(20):
        obs, state, reward, term, trunc, info = step(jax.random.key(i), state, jnp.zeros((4,), jnp.int32))
    assert np.isfinite(np.asarray(obs)).all() and np.isfinite(np.asarray(state.player_pos)).all()
