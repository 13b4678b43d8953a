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
