"""HFO referee (``HFORef::analyse``): every outcome reached by a constructed situation.

Unit tests call ``referee.analyse`` on hand-built post-movement states; env-level tests roll a
constructed situation through ``Env.step`` (deterministic physics) and assert the exact cycle on
which the episode ends, derived by hand from the ball's closed-form motion and the referee rule.
"""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from simtools import STEP, place

from dcdac_jax.soccer import CAPTURED_BY_DEFENSE, GOAL, IN_PLAY, OUT_OF_BOUNDS, OUT_OF_TIME, deterministic, make_env
from dcdac_jax.soccer.observe import observe
from dcdac_jax.soccer.referee import analyse, crossed_goal

ANALYSE = jax.jit(analyse, static_argnums=2)
OBSERVE = jax.jit(observe, static_argnums=2)

ENV2 = make_env("2v2")  # static argument: always the default env, params passed explicitly
ENV1 = make_env("1v0")
DP2 = deterministic(ENV2.default_params)
DP1 = deterministic(ENV1.default_params)
IDLE2 = jnp.array([11, 11], jnp.int32)  # SHOOT without the ball: no command (kick fault)
IDLE1 = jnp.array([11], jnp.int32)
# 2v2 player order: attacker 0, attacker 1, goalkeeper, defender
FAR2 = [[1.0, -33.0], [1.0, 33.0], [52.0, -33.0], [52.0, 33.0]]


def run_until_done(env, params, s, actions, max_steps, key=0):
    """Step until an episode ends; returns (cycle, outcome, terminated, truncated, info, states)."""
    states = [s]
    for n in range(1, max_steps + 1):
        _, s, _, te, tr, info = STEP(env, jax.random.PRNGKey(key + n), s, actions, params)
        states.append(s)
        if bool(te) or bool(tr):
            return n, int(info["outcome"]), bool(te), bool(tr), info, states
        assert int(info["outcome"]) == IN_PLAY
    return None, IN_PLAY, False, False, info, states


# ----------------------------------------------------------------------------- analyse (unit)
def post(ball, prev, players=FAR2, time=1, **fields):
    """A 2v2 state as the referee sees it after a cycle: ball moved from prev to ball."""
    s = place(ENV2, DP2, ball, players=players, time=jnp.int32(time), **fields)
    return s.replace(prev_ball_pos=jnp.asarray(prev, jnp.float32))


def judge(s, params=DP2):
    s2, outcome, te, tr = ANALYSE(s, params, ENV2.scenario)
    return s2, int(outcome), bool(te), bool(tr)


def test_crossed_goal_line_geometry():
    # the line is x = 52.5 + 0.085 = 52.585; the crossing y must satisfy |y| <= 7.01 + 0.06 = 7.07
    cg = lambda prev, ball: bool(crossed_goal(jnp.array(prev), jnp.array(ball), DP2))
    assert cg([52.0, 0.0], [53.0, 0.0])
    assert not cg([52.0, 0.0], [52.58, 0.0])  # not fully over the line
    assert not cg([52.6, 0.0], [53.0, 0.0])  # already over: no new crossing
    # prev (52, 6.4) -> (53, 7.4): crossing at frac 0.585 -> y = 6.4 + 0.585 = 6.985 <= 7.07: goal,
    # although the ball ends at |y| = 7.4 beside the post
    assert cg([52.0, 6.4], [53.0, 7.4])
    # prev (52, 6.5) -> (53, 7.5): y = 7.085 > 7.07: wide
    assert not cg([52.0, 6.5], [53.0, 7.5])
    assert cg([52.0, -6.4], [53.0, -7.4])
    assert not cg([52.0, -6.5], [53.0, -7.5])


def test_goal_mouth_includes_the_post_radius():
    # crossings at |y| = 7.035, between the goal's half width 7.01 and 7.01 + post radius 0.06 = 7.07:
    # the ball passes inside the posts' outer edge, so it is a goal on both sides of the goal
    cg = lambda prev, ball, params=DP2: bool(crossed_goal(jnp.array(prev), jnp.array(ball), params))
    for sign in (1.0, -1.0):
        prev, ball = [52.0, sign * 6.45], [53.0, sign * 7.45]
        assert cg(prev, ball)
        assert judge(post(ball, prev))[1:] == (GOAL, True, False)
        # with posts of no radius the same crossing is wide: the radius decides it
        assert not cg(prev, ball, DP2.replace(goal_post_radius=0.0))


def test_analyse_goal_terminates_and_beats_other_rules():
    s, outcome, te, tr = judge(post([53.0, 0.0], [52.0, 0.0]))
    assert (outcome, te, tr) == (GOAL, True, False)
    # goal is checked first: even with a pending capture and the untouched limit exceeded
    s, outcome, te, tr = judge(post([53.0, 0.0], [52.0, 0.0], turnover=jnp.int32(2), untouched=jnp.int32(150)))
    assert (outcome, te, tr) == (GOAL, True, False)
    # and on the 500th cycle a goal is a termination, not a truncation
    s, outcome, te, tr = judge(post([53.0, 0.0], [52.0, 0.0], time=500))
    assert (outcome, te, tr) == (GOAL, True, False)


def test_analyse_out_of_bounds_uses_previous_ball_position():
    # the ball has just left (y = 35) but prev is inside: play on (HFO's one-cycle lag)
    s, outcome, te, tr = judge(post([30.0, 35.0], [30.0, 33.9]))
    assert (outcome, te, tr) == (IN_PLAY, False, False)
    np.testing.assert_array_equal(s.prev_ball_pos, np.float32([30.0, 35.0]))  # memory advanced
    for prev in ([30.0, 34.5], [30.0, -34.5], [-0.1, 0.0], [52.6, 20.0]):
        s, outcome, te, tr = judge(post([30.0, 0.0], prev))
        assert (outcome, te, tr) == (OUT_OF_BOUNDS, True, False), prev
    # on the lines is still inside (0 <= x <= 52.5, |y| <= 34)
    for prev in ([0.0, 34.0], [52.5, -34.0]):
        assert judge(post([30.0, 0.0], prev))[1] == IN_PLAY


def test_analyse_capture_by_turnover_counter():
    # turnover >= turnover_cycles (2) ends the trial; 1 does not
    assert judge(post([30.0, 0.0], [30.0, 0.0], turnover=jnp.int32(2)))[1:] == (CAPTURED_BY_DEFENSE, True, False)
    s, outcome, _, _ = judge(post([30.0, 0.0], [30.0, 0.0], turnover=jnp.int32(1)))
    assert outcome == IN_PLAY and int(s.turnover) == 1  # nobody near: counter kept


def test_analyse_possession_update():
    # defender (index 3) within 1.085 of the ball, no attacker: turnover += 1, holder 3, untouched 0
    players = [[1.0, -33.0], [1.0, 33.0], [52.0, -33.0], [30.0, 1.0]]
    s, outcome, _, _ = judge(
        post([30.0, 0.0], [30.0, 0.0], players=players, untouched=jnp.int32(7), turnover=jnp.int32(0))
    )
    assert outcome == IN_PLAY
    assert (int(s.turnover), int(s.holder), int(s.untouched)) == (1, 3, 0)
    # an attacker near as well: offense possession resets the counter and takes the holder
    players = [[29.5, 0.0], [1.0, 33.0], [52.0, -33.0], [30.0, 1.0]]
    s, outcome, _, _ = judge(post([30.0, 0.0], [30.0, 0.0], players=players, turnover=jnp.int32(1)))
    assert outcome == IN_PLAY
    assert (int(s.turnover), int(s.holder), int(s.untouched)) == (0, 0, 0)
    # the nearest attacker within reach is the holder
    players = [[29.0, 0.0], [30.5, 0.0], [52.0, -33.0], [52.0, 33.0]]
    s, _, _, _ = judge(post([30.0, 0.0], [30.0, 0.0], players=players, holder=jnp.int32(0)))
    assert int(s.holder) == 1
    # 1.09 m is outside the kickable area 1.085: nothing changes but the untouched counter
    players = [[31.09, 0.0], [1.0, 33.0], [52.0, -33.0], [30.0, 1.09]]
    s, _, _, _ = judge(post([30.0, 0.0], [30.0, 0.0], players=players, untouched=jnp.int32(7), holder=jnp.int32(-1)))
    assert (int(s.turnover), int(s.holder), int(s.untouched)) == (0, -1, 8)


def test_analyse_untouched_limit():
    # the check reads the counter before this cycle's increment: 101 > 100 ends, 100 does not
    s, outcome, te, tr = judge(post([30.0, 0.0], [30.0, 0.0], untouched=jnp.int32(101), time=102))
    assert (outcome, te, tr) == (OUT_OF_TIME, True, False)  # untouched timeout is a termination
    s, outcome, te, tr = judge(post([30.0, 0.0], [30.0, 0.0], untouched=jnp.int32(100), time=101))
    assert (outcome, te, tr) == (IN_PLAY, False, False)
    assert int(s.untouched) == 101


def test_analyse_goalkeeper_capture():
    # goalkeeper (index 2) within the kickable area 1.085 of the ball: captured at once
    players = [[1.0, -33.0], [1.0, 33.0], [50.0, 0.0], [52.0, 33.0]]
    assert judge(post([49.0, 0.0], [49.0, 0.0], players=players))[1:] == (CAPTURED_BY_DEFENSE, True, False)
    # 1.2 m away: beyond the kickable area, so with catch_dist = kickable area (HFO rule only)
    # play goes on ...
    hfo_only = DP2.replace(catch_dist=1.085)
    assert judge(post([48.8, 0.0], [48.8, 0.0], players=players), hfo_only)[1] == IN_PLAY
    # ... but with agent2d's catch reach (catch_dist 1.25) and the ball inside the box shrunk by 1 m
    # (x >= 37, |y| <= 19.16) it is captured
    catch = DP2.replace(catch_dist=1.25)
    assert judge(post([48.8, 0.0], [48.8, 0.0], players=players), catch)[1] == CAPTURED_BY_DEFENSE
    # 1.3 m away: out of catch reach
    assert judge(post([48.7, 0.0], [48.7, 0.0], players=players), catch)[1] == IN_PLAY
    # 1.2 m away with the ball outside the shrunk box: no catch
    players = [[1.0, -33.0], [1.0, 33.0], [36.0, 0.0], [52.0, 33.0]]
    assert judge(post([34.8, 0.0], [34.8, 0.0], players=players), catch)[1] == IN_PLAY
    assert judge(post([35.0, 0.0], [35.0, 0.0], players=players), catch)[1] == CAPTURED_BY_DEFENSE  # 1.0 m
    # a field defender within reach is not an immediate capture
    players = [[1.0, -33.0], [1.0, 33.0], [52.0, -33.0], [49.0, 1.0]]
    assert judge(post([49.0, 0.0], [49.0, 0.0], players=players))[1] == IN_PLAY


def test_analyse_clock_truncates_at_max_trial_time():
    s, outcome, te, tr = judge(post([30.0, 0.0], [30.0, 0.0], time=500))
    assert (outcome, te, tr) == (OUT_OF_TIME, False, True)
    assert judge(post([30.0, 0.0], [30.0, 0.0], time=499))[1:] == (IN_PLAY, False, False)
    # a termination on the last cycle wins over the truncation
    s, outcome, te, tr = judge(post([30.0, 0.0], [30.0, 0.0], time=500, turnover=jnp.int32(2)))
    assert (outcome, te, tr) == (CAPTURED_BY_DEFENSE, True, False)
    s, outcome, te, tr = judge(post([30.0, 0.0], [30.0, 0.0], time=500, untouched=jnp.int32(101)))
    assert (outcome, te, tr) == (OUT_OF_TIME, True, False)


# ----------------------------------------------------------------------------- env level
def test_ball_rolls_into_goal():
    # ball (40, 0), v (2.5, 0), nobody near. x_n = 40 + 2.5 (1 - 0.94^n)/0.06:
    # 42.5, 44.85, 47.059, 49.1355, 51.0873, 52.9221 -> crosses 52.585 on cycle 6
    s = place(ENV2, DP2, [40.0, 0.0], [2.5, 0.0], players=FAR2)
    n, outcome, te, tr, info, states = run_until_done(ENV2, DP2, s, IDLE2, 10)
    assert (n, outcome, te, tr) == (6, GOAL, True, False)
    assert int(info["episode_length"]) == 6
    xs = [float(st.ball_pos[0]) for st in states[1:6]]
    np.testing.assert_allclose(xs, [40 + 2.5 * (1 - 0.94**k) / 0.06 for k in range(1, 6)], atol=1e-4)
    # auto-reset: the returned state is a fresh episode; the terminal observation is in final_obs
    fresh = states[-1]
    assert int(fresh.time) == 0 and int(fresh.untouched) == 0 and int(fresh.holder) == -1
    assert int(fresh.episode) == int(s.episode) + 1
    assert 0.0 <= float(fresh.ball_pos[0]) <= 10.5
    # final_obs: attacker 0 at (1, -33) sees the ball at (52.9221, 0):
    # d = sqrt(51.9221^2 + 33^2) = 61.522 -> proximity 1 - 2 * 61.522 / 85.91 = -0.43224
    d = float(np.hypot(52.92209 - 1.0, 33.0))
    assert float(info["final_obs"][0, 53]) == pytest.approx(1 - 2 * d / 85.91, abs=1e-4)


def test_ball_wide_of_the_post_is_out_of_bounds_a_cycle_later():
    # ball (51, 10), v (2.5, 0): cycle 1 at (53.5, 10), |y| > 7.07 so no goal and prev (51, 10) is
    # inside; cycle 2: prev (53.5, 10) is outside -> OUT_OF_BOUNDS on cycle 2
    s = place(ENV2, DP2, [51.0, 10.0], [2.5, 0.0], players=FAR2)
    n, outcome, te, tr, info, states = run_until_done(ENV2, DP2, s, IDLE2, 5)
    assert (n, outcome, te, tr) == (2, OUT_OF_BOUNDS, True, False)
    np.testing.assert_allclose(states[1].ball_pos, [53.5, 10.0], atol=1e-5)


def test_ball_over_the_touch_line_is_out_of_bounds_with_one_cycle_lag():
    # ball (30, 33), v (0, 2): cycle 1 at (30, 35) (prev inside: play on); cycle 2 -> OUT_OF_BOUNDS
    s = place(ENV2, DP2, [30.0, 33.0], [0.0, 2.0], players=FAR2)
    n, outcome, te, tr, info, states = run_until_done(ENV2, DP2, s, IDLE2, 5)
    assert (n, outcome, te, tr) == (2, OUT_OF_BOUNDS, True, False)
    np.testing.assert_allclose(states[1].ball_pos, [30.0, 35.0], atol=1e-5)
    # backwards over x = 0: ball (1, 0), v (-2, 0) -> (-1, 0) on cycle 1, out on cycle 2
    s = place(ENV2, DP2, [1.0, 0.0], [-2.0, 0.0], players=[[10.0, -33.0], [10.0, 33.0], [52.0, -33.0], [52.0, 33.0]])
    n, outcome, te, tr, info, _ = run_until_done(ENV2, DP2, s, IDLE2, 5)
    assert (n, outcome, te, tr) == (2, OUT_OF_BOUNDS, True, False)


def test_ball_at_the_goalkeeper_is_captured():
    # ball at rest 0.9 m in front of the goalkeeper at (52.5, 0): within 1.085 after the cycle
    players = [[1.0, -33.0], [1.0, 33.0], [52.5, 0.0], [52.0, 33.0]]
    s = place(ENV2, DP2, [51.6, 0.0], players=players, body=[0.0, 0.0, np.pi, 0.0])
    n, outcome, te, tr, info, _ = run_until_done(ENV2, DP2, s, IDLE2, 3)
    assert (n, outcome, te, tr) == (1, CAPTURED_BY_DEFENSE, True, False)


def test_defender_holding_the_ball_two_cycles_is_captured():
    # defender (index 3) with the ball at its feet, attackers 30 m away. The referee counts a
    # defender-control cycle on cycles 1 and 2 (turnover 1, 2); the check at the start of the
    # analysis sees turnover >= 2 on cycle 3 -> CAPTURED_BY_DEFENSE, episode length 3.
    players = [[1.0, -30.0], [1.0, 30.0], [52.5, 0.0], [30.0, 0.0]]
    s = place(ENV2, DP2, [30.5, 0.0], players=players, body=[0.0, 0.0, np.pi, np.pi])
    n, outcome, te, tr, info, states = run_until_done(ENV2, DP2, s, IDLE2, 6)
    assert [int(st.turnover) for st in states[1:3]] == [1, 2]
    assert [int(st.holder) for st in states[1:3]] == [3, 3]
    assert (n, outcome, te, tr) == (3, CAPTURED_BY_DEFENSE, True, False)


def test_untouched_ball_runs_out_of_time():
    # 1v0, resting ball at (30, 0), the attacker 26 m away and idle. The untouched counter is 0 at
    # the start and is incremented after the check, so cycle n checks n - 1 > 100: n = 102.
    s = place(ENV1, DP1, [30.0, 0.0], players=[[5.0, 14.0]])
    n, outcome, te, tr, info, states = run_until_done(ENV1, DP1, s, IDLE1, 150)
    assert (n, outcome, te, tr) == (102, OUT_OF_TIME, True, False)
    assert int(info["episode_length"]) == 102
    assert int(states[101].untouched) == 101 and int(states[101].time) == 101
    np.testing.assert_array_equal(states[101].player_pos, s.player_pos)  # idle attacker never moved
    # the limit is a parameter: max_untouched_time 10 -> ends on cycle 12
    n, outcome, te, tr, _, _ = run_until_done(ENV1, DP1.replace(max_untouched_time=10), s, IDLE1, 20)
    assert (n, outcome, te, tr) == (12, OUT_OF_TIME, True, False)


def test_clock_truncates_at_500():
    # 1v0 with the untouched limit lifted, attacker idle: cycles 1..499 in play, cycle 500 is a
    # truncation with outcome OUT_OF_TIME (4)
    params = DP1.replace(max_untouched_time=10**6)
    s = place(ENV1, params, [30.0, 0.0], players=[[5.0, 14.0]])
    n, outcome, te, tr, info, states = run_until_done(ENV1, params, s, IDLE1, 600)
    assert (n, outcome, te, tr) == (500, OUT_OF_TIME, False, True)
    assert int(info["episode_length"]) == 500
    assert int(states[499].time) == 499 and int(states[-1].time) == 0  # reset after the truncation
    # max_trial_time is a parameter too
    n, outcome, te, tr, info, _ = run_until_done(ENV1, params.replace(max_trial_time=20), s, IDLE1, 30)
    assert (n, outcome, te, tr) == (20, OUT_OF_TIME, False, True)


def test_goal_on_the_last_cycle_is_a_termination():
    # time 499 and the ball (51, 0) with v (2.5, 0) crosses on this cycle: GOAL, not truncation
    s = place(ENV2, DP2, [51.0, 0.0], [2.5, 0.0], players=FAR2, time=jnp.int32(499))
    _, _, _, te, tr, info = STEP(ENV2, jax.random.PRNGKey(0), s, IDLE2, DP2)
    assert (int(info["outcome"]), bool(te), bool(tr), int(info["episode_length"])) == (GOAL, True, False, 500)
    # the same cycle without the goal is the truncation
    s = place(ENV2, DP2, [30.0, 0.0], [0.0, 0.0], players=FAR2, time=jnp.int32(499))
    _, _, _, te, tr, info = STEP(ENV2, jax.random.PRNGKey(0), s, IDLE2, DP2)
    assert (int(info["outcome"]), bool(te), bool(tr), int(info["episode_length"])) == (OUT_OF_TIME, False, True, 500)


def test_final_obs_equals_obs_while_in_play():
    s = place(ENV2, DP2, [30.0, 0.0], [1.0, 0.0], players=FAR2)
    obs, s2, _, te, tr, info = STEP(ENV2, jax.random.PRNGKey(0), s, IDLE2, DP2)
    assert not bool(te | tr)
    chex.assert_shape(obs, (2, 85))
    np.testing.assert_array_equal(obs, info["final_obs"])
    np.testing.assert_array_equal(obs, OBSERVE(s2, DP2, ENV2.scenario))
    assert int(info["episode_length"]) == int(s2.time) == 1
