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
