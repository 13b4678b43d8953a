"""The scripted demonstrator: an agent2d-style rule policy over the 12 high-level actions.

Per attacker, each cycle (built from ``dcdac_jax.soccer.skills`` through the same attack context
the actions use, so no rule is written twice):
- with the ball in the kickable area:
  1. SHOOT when a safe course exists (no defender reaches the ball first) within ``shoot_range``
     (agent2d's strict check: 30 m), or when close to goal (``force_shot_range``) with any course;
  2. AUTOPASS when pressed (a defender within ``press_dist`` m) and a teammate is open (safe lane)
     and not farther from goal than ``pass_slack`` m beyond the holder;
  3. otherwise dribble (actions 0-7) in the direction that best combines "toward the goal
     centre" and "away from nearby defenders", never straight out of the field;
- without the ball: GO_TO_BALL when it is the attacker fastest to the ball and the ball is slow,
  MOVE (intercept / formation point, ``Bhv_BasicMove``) otherwise.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp

from dcdac_jax.soccer import skills
from dcdac_jax.soccer.actions import AUTOPASS, GO_TO_BALL, MOVE, SHOOT, attack_context
from dcdac_jax.soccer.params import unit
from dcdac_jax.soccer.physics import length


@dataclasses.dataclass(frozen=True)
class DemoRules:
    """Thresholds of the rule policy (metres)."""

    shoot_range: float = 30.0
    force_shot_range: float = 14.0
    press_dist: float = 6.0
    pass_slack: float = 3.0
    avoid_dist: float = 8.0
    avoid_weight: float = 2.0


def scripted_actions(key, state, params, env, rules: DemoRules = DemoRules()):
    """Actions int32 [num_agents] of the demonstrator for one lane (vmap over lanes).

    ``key`` is accepted for API symmetry with learned policies; the rules are deterministic.
    """
    del key
    sc = env.scenario
    a = sc.num_offense
    _, icpt_cyc = skills.intercept_all(state, params)
    ctx = attack_context(state, icpt_cyc, params, sc)
    pos = state.player_pos[:a]
    ball = state.ball_pos
    goal = jnp.array([params.pitch_half_length, 0.0])
    kickable = ctx["kickable"]

    # 1. shot
    _, s_margin, _ = ctx["shot"]
    goal_dist = length(ball - goal)
    shoot = ((s_margin > 0) & (goal_dist <= rules.shoot_range)) | (goal_dist <= rules.force_shot_range)

    # 2. pass when pressed and a teammate is open
    opp = ctx["opp_pos"]
    if opp.shape[0] > 0:
        opp_d = jnp.min(length(pos[:, None, :] - opp[None, :, :]), axis=1)  # [A]
    else:
        opp_d = jnp.full((a,), jnp.inf)
    receiver, r_point, _, p_margin, p_score = ctx["pass_"]
    open_mate = jnp.isfinite(p_score) & (p_margin > 0)
    mate_better = length(r_point - goal) <= goal_dist + rules.pass_slack
    pass_ = (opp_d <= rules.press_dist) & open_mate & mate_better

    # 3. dribble direction: toward goal, away from nearby defenders, not out of the field
    dirs = unit(jnp.arange(8, dtype=jnp.float32) * (math.pi / 4))  # [8, 2]
    to_goal = (goal - pos) / jnp.maximum(length(goal - pos), 1e-6)[:, None]  # [A, 2]
    score = dirs @ to_goal.T  # [8, A]
    if opp.shape[0] > 0:
        rel = opp[None, :, :] - pos[:, None, :]  # [A, O, 2]
        d = length(rel)
        u = rel / jnp.maximum(d, 1e-6)[..., None]
        closeness = jnp.maximum(0.0, rules.avoid_dist - d) / rules.avoid_dist  # [A, O]
        toward = jnp.maximum(0.0, jnp.einsum("kc,aoc->kao", dirs, u))  # [8, A, O]
        score = score - rules.avoid_weight * jnp.sum(toward * closeness[None], axis=-1)
    ahead = pos[None, :, :] + 4.0 * dirs[:, None, :]  # [8, A, 2]
    inside = (ahead[..., 0] >= 0.5) & (jnp.abs(ahead[..., 1]) <= params.pitch_half_width - 1.0)
    score = jnp.where(inside, score, -jnp.inf)
    dribble = jnp.argmax(score, axis=0).astype(jnp.int32)  # [A]

    with_ball = jnp.where(shoot, SHOOT, jnp.where(pass_, AUTOPASS, dribble))
    # without the ball
    fastest = icpt_cyc[:a] <= jnp.min(icpt_cyc[:a])
    slow_ball = length(state.ball_vel) < 0.5
    no_one_has = ~jnp.any(kickable)
    without = jnp.where(fastest & slow_ball & no_one_has, GO_TO_BALL, MOVE)
    return jnp.where(kickable, with_ball, without).astype(jnp.int32)
