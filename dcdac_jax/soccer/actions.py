"""The 12 high-level attacker actions, each executed for one cycle as agent2d would.

| id  | name        | with the ball in the kickable area        | without it                     |
|-----|-------------|--------------------------------------------|--------------------------------|
| 0-7 | MOVE_k      | dribble: short kick toward direction k     | run toward direction k         |
| 8   | AUTOPASS    | pass to the best open teammate (5.2)       | nothing (HFO: kick fault)      |
| 9   | MOVE        | ``Bhv_BasicMove``: intercept if first to the ball, else formation point |
| 10  | GO_TO_BALL  | ``Body_GoToPoint(ball, 0.25, 100)``                                     |
| 11  | SHOOT       | kick at 3.0 toward the best goal-mouth target (5.1) | nothing (kick fault)  |

Direction k is the global angle k * 45 degrees in field coordinates (x toward the goal, y as
rcssserver's y): 0 = +x, 2 = +y, 4 = -x, 6 = -y. Action values outside [0, 11] are clipped
into range (documented clipping; ``Env.step`` checks shape and dtype).
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp

from dcdac_jax.soccer import dribble, perception, skills
from dcdac_jax.soccer.lanes import where_map
from dcdac_jax.soccer.params import EnvParams, Scenario, unit
from dcdac_jax.soccer.physics import DASH, KICK, NONE, TURN, Command, length

NUM_ACTIONS = 12
AUTOPASS, MOVE, GO_TO_BALL, SHOOT = 8, 9, 10, 11
ACTION_NAMES = (
    "MOVE_E",
    "MOVE_NE",
    "MOVE_N",
    "MOVE_NW",
    "MOVE_W",
    "MOVE_SW",
    "MOVE_S",
    "MOVE_SE",
    "AUTOPASS",
    "MOVE",
    "GO_TO_BALL",
    "SHOOT",
)
KICK_ACTIONS = (AUTOPASS, SHOOT)


def _opponents(state, sc: Scenario):
    """The defenders seen by the attackers: (pos [O, 2], vel [O, 2], valid [O], is_goalie [O])."""
    a, o = sc.num_offense, sc.num_defense
    return state.player_pos[a:], state.player_vel[a:], jnp.ones((o,), bool), jnp.arange(o) == 0


def _passer(state, sc: Scenario):
    """int32 []: the attacker nearest the ball (the only one that can usually kick)."""
    return jnp.argmin(length(state.ball_pos - state.player_pos[: sc.num_offense]))


def kick_options(state, params: EnvParams, sc: Scenario):
    """The shot and pass search of a lane -> (shot, pass_), for the attacker nearest the ball.

    shot = (target [2], margin [], score []) of ``skills.shot_target``; pass_ = (receiver [],
    point [2], speed [], margin [], score []) of ``skills.pass_target``. Only the kick actions
    (dribble, AUTOPASS, SHOOT) of a kickable attacker read them, so a batched step may compute
    them for the lanes where an attacker can kick only (``Env.step_lanes``). With
    ``params.hfo_perception`` the search reads the other players where the passer sees them;
    with ``params.perception = "hfo"``, where the passer remembers them (``soccer.memory``).
    """
    a = sc.num_offense
    ball = state.ball_pos
    opp_pos, opp_vel, opp_valid, is_goalie = _opponents(state, sc)
    passer = _passer(state, sc)
    mate_pos = state.player_pos[:a]
    if params.hfo_perception:  # the players where the passer sees them (soccer.perception)
        seen = perception.seen_positions(
            jax.lax.dynamic_slice_in_dim(state.player_pos, passer, 1),
            jax.lax.dynamic_slice_in_dim(state.player_body, passer, 1),
            state.player_pos,
            params,
            jax.lax.dynamic_slice_in_dim(perception.sight_normals(state, a), passer, 1),
        )[0]
        mate_pos, opp_pos = seen[:a], seen[a:]
    mate_valid = jnp.arange(a) != passer
    if params.perception == "hfo":  # where the passer remembers them; forgotten ones are not there
        known = state.memory.count[passer] < params.player_pos_count_thr  # [P]
        remembered = state.memory.pos[passer]
        mate_pos, opp_pos = remembered[:a], remembered[a:]
        mate_valid, opp_valid = mate_valid & known[:a], opp_valid & known[a:]
    shot = skills.shot_target(ball, opp_pos, opp_vel, opp_valid, is_goalie, params)
    pas = skills.pass_target(
        ball, mate_pos, state.player_vel[:a], mate_valid, opp_pos, opp_vel, opp_valid, is_goalie, params
    )
    return shot, pas


def kickable_mask(state, params: EnvParams, sc: Scenario):
    """bool [A]: the ball is within each attacker's kickable area."""
    return length(state.ball_pos - state.player_pos[: sc.num_offense]) <= params.kickable_area


def attack_context(state, icpt_cyc, params: EnvParams, sc: Scenario, options=None) -> dict[str, Any]:
    """Shared per-lane quantities for attacker decisions (actions and demonstrator).

    Returns a dict: kickable [A], opp_pos/opp_vel [O, 2], opp_valid/is_goalie [O], passer [],
    shot and pass_ (:func:`kick_options`, computed here unless ``options`` = (shot, pass_) is
    given), att_cyc [A].
    """
    opp_pos, opp_vel, opp_valid, is_goalie = _opponents(state, sc)
    shot, pas = kick_options(state, params, sc) if options is None else options
    return dict(
        kickable=kickable_mask(state, params, sc),
        opp_pos=opp_pos,
        opp_vel=opp_vel,
        opp_valid=opp_valid,
        is_goalie=is_goalie,
        passer=_passer(state, sc),
        shot=shot,
        pass_=pas,
        att_cyc=icpt_cyc[: sc.num_offense],
    )


def formation_targets(state, params: EnvParams, sc: Scenario):
    """Attackers' agent2d formation points [A, 2], x capped at max(offside line, ball x) - 1."""
    a = sc.num_offense
    form = skills.formation_point(jnp.asarray(sc.offense_unums), state.ball_pos, True, params)
    line = skills.offside_line(state.player_pos[a:], jnp.ones((sc.num_defense,), bool), params)
    cap = jnp.maximum(line, state.ball_pos[0]) - 1.0
    return form.at[:, 0].set(jnp.minimum(form[:, 0], cap))


def _agent2d_dribble(state, direction, icpt_cyc, ctx, params: EnvParams, sc: Scenario):
    """librcsc's ``Body_Dribble2008`` (HFO's ``DRIBBLE_TO``) along ``direction`` [A] for the
    attacker nearest the ball (``agent2d_dribble``; the one that can kick) -> (active [A]: that
    attacker, kind [A], power [A], kick velocity [A, 2]).

    Turned away from a defender in its way (:func:`dribble.dodge_direction`), a dribbler not
    facing its direction turns, or kicks the ball to keep it while it turns
    (:func:`dribble.dribble_turn`); facing it, it dashes when the ball stays kickable after the
    dash (:func:`dribble.dash_keeps_ball`), else kicks the ball to stay at its feet for the most
    dashes (:func:`dribble.keep_dribble`), else (none found) kicks it ahead along its body
    (:func:`skills.dribble_velocity`). ``power`` is the TURN's moment or the DASH's power.
    """
    plan = _dribble_plan(state, direction, icpt_cyc, ctx, params, sc)
    found, keep_vel = dribble.keep_dribble(*plan["keep"], params=params)
    return _dribble_finish(plan, found, keep_vel, sc)


def _dribble_plan(state, direction, icpt_cyc, ctx, params: EnvParams, sc: Scenario) -> dict[str, Any]:
    """:func:`_agent2d_dribble` but for its kick search: the passer's dodge, turn and dash, and
    the arguments of :func:`dribble.keep_dribble` (``keep``), whose kick it takes when it
    neither turns nor dashes."""
    a = sc.num_offense
    i = ctx["passer"]
    one = lambda x: jax.lax.dynamic_slice_in_dim(x[:a], i, 1)
    pos, vel, body, effort = one(state.player_pos), one(state.player_vel), one(state.player_body), one(state.effort)
    direction = one(direction)
    ball, ball_vel = state.ball_pos, state.ball_vel
    opp_pos, opp_vel, opp_valid = ctx["opp_pos"], ctx["opp_vel"], ctx["opp_valid"]
    dodge = dribble.dodge_situation(pos, direction, opp_pos, opp_valid, params)
    drib_dir = jnp.where(dodge, dribble.dodge_direction(pos, body, direction, opp_pos, opp_valid, params), direction)
    opp_reach = jnp.min(icpt_cyc[a:], initial=jnp.inf)
    turn, turn_only, moment, hold_vel = dribble.dribble_turn(
        pos, vel, body, ball, ball_vel, drib_dir, opp_pos, opp_vel, state.player_body[a:], opp_reach, params
    )
    dash = ~turn & dribble.dash_keeps_ball(
        pos, vel, body, effort, ball, ball_vel, opp_pos, opp_vel, opp_valid, opp_reach, params
    )
    ahead = skills.dribble_velocity(pos, vel, ball, body, params, speed=params.dribble_speed)
    return dict(
        passer=i,
        turn=turn,
        turn_only=turn_only,
        moment=jnp.where(turn_only, moment, params.max_power),
        hold_vel=hold_vel,
        dash=dash,
        ahead=ahead,
        keep=(pos, vel, body, effort, ball, ball_vel, opp_pos, opp_valid),
    )


def _dribble_finish(plan: dict[str, Any], found, keep_vel, sc: Scenario):
    """:func:`_agent2d_dribble`'s result from its plan and the kick search's (found [1], kick
    velocity [1, 2])."""
    turn, dash, turn_only = plan["turn"], plan["dash"], plan["turn_only"]
    want = jnp.where(turn[:, None], plan["hold_vel"], jnp.where(found[:, None], keep_vel, plan["ahead"]))
    kind = jnp.where(turn_only, TURN, jnp.where(dash, DASH, KICK)).astype(jnp.int32)
    active = jnp.arange(sc.num_offense) == plan["passer"]
    return (
        active,
        jnp.where(active, kind, KICK),
        jnp.where(active, plan["moment"], 0.0),
        jnp.where(active[:, None], want, 0.0),
    )


def action_direction(k):
    """The direction (radians, float32) of the RUN / DRIBBLE actions ``k`` (int32 in [0, 11], any
    shape): action ``k % 8`` heads 45 degrees times it from the +x axis."""
    return (k % 8).astype(jnp.float32) * (math.pi / 4)


def agent2d_dribble_lanes(states, actions, icpt_cyc, ctx, params: EnvParams, sc: Scenario, tiers=()):
    """:func:`_agent2d_dribble` of ``L`` lanes for their actions [L, A] (``ctx`` the lanes'
    :func:`attack_context`), librcsc's kick search run only for the lanes whose dribbler kicks:
    it can kick the ball, takes a DRIBBLE action and neither turns nor dashes
    (:func:`dcdac_jax.soccer.lanes.where_map` with gather sizes ``tiers``). Every lane's commands
    are the ones the search on all lanes gives; the other lanes' search results go unused."""
    k = jnp.clip(actions.astype(jnp.int32), 0, NUM_ACTIONS - 1)
    plan_of = lambda s, d, c, x: _dribble_plan(s, d, c, x, params, sc)
    plan = jax.vmap(plan_of)(states, action_direction(k), icpt_cyc, ctx)
    take = lambda x: jnp.take_along_axis(x, ctx["passer"][:, None], axis=1)[:, 0]
    kicks = take(ctx["kickable"]) & (take(k) < 8) & ~plan["turn"][:, 0] & ~plan["dash"][:, 0]
    lanes = actions.shape[0]
    blank = (jnp.zeros((lanes, 1), bool), jnp.zeros((lanes, 1, 2), states.ball_pos.dtype))
    found, keep_vel = where_map(lambda *x: dribble.keep_dribble(*x, params=params), kicks, plan["keep"], blank, tiers)
    return jax.vmap(lambda p, f, v: _dribble_finish(p, f, v, sc))(plan, found, keep_vel)


def _plain_dribble(direction):
    no = jnp.zeros(direction.shape, bool)
    return no, jnp.full(direction.shape, KICK, jnp.int32), jnp.zeros_like(direction), jnp.zeros(direction.shape + (2,))


def attacker_commands(state, actions, icpt_pts, icpt_cyc, ctx, params: EnvParams, sc: Scenario):
    """Low-level commands [A] for high-level actions [A] int32; also the kick-fault mask [A]."""
    a = sc.num_offense
    k = jnp.clip(actions.astype(jnp.int32), 0, NUM_ACTIONS - 1)
    pos, vel = state.player_pos[:a], state.player_vel[:a]
    body, effort = state.player_body[:a], state.effort[:a]
    ball, ball_vel = state.ball_pos, state.ball_vel
    kickable = ctx["kickable"]
    full = jnp.full((a,), params.max_power)

    direction = action_direction(k)
    run = skills.go_to_point(pos, vel, body, effort, pos + 20.0 * unit(direction), 0.5, full, params)
    drib_want = skills.dribble_velocity(pos, vel, ball, direction, params, speed=params.dribble_speed)
    rolling = skills.dribble_rolling(pos, ball, ball_vel, direction, min_speed=0.5 * params.dribble_speed)
    if params.agent2d_dribble and "dribble" in ctx:  # Env.step_lanes: agent2d_dribble_lanes
        a2d, a2d_kind, a2d_power, a2d_want = ctx["dribble"]
    elif params.agent2d_dribble:
        a2d, a2d_kind, a2d_power, a2d_want = _agent2d_dribble(state, direction, icpt_cyc, ctx, params, sc)
    else:
        a2d, a2d_kind, a2d_power, a2d_want = _plain_dribble(direction)
    drib_want = jnp.where(a2d[:, None], a2d_want, drib_want)
    rolling = rolling & ~a2d
    drib = skills.kick_to_velocity(pos, body, ball, ball_vel, drib_want, params)

    _, p_point, p_speed, _, p_score = ctx["pass_"]
    has_mate = jnp.isfinite(p_score)
    p_dir = p_point - ball
    pass_want = p_speed * p_dir / jnp.maximum(length(p_dir), 1e-6)
    pas = skills.kick_to_velocity(pos, body, ball, ball_vel, pass_want, params)

    s_target = ctx["shot"][0]
    s_dir = s_target - ball
    shot_want = params.ball_speed_max * s_dir / jnp.maximum(length(s_dir), 1e-6)
    shot = skills.kick_to_velocity(pos, body, ball, ball_vel, shot_want, params)

    # MOVE (Bhv_BasicMove): intercept if nobody can kick and self is first (or within 3 cycles)
    mate_kick = jnp.any(kickable)
    first = icpt_cyc[:a] <= jnp.min(icpt_cyc[:a])
    go_icpt = (~mate_kick) & (first | (icpt_cyc[:a] <= 3.0))
    form = formation_targets(state, params, sc)
    m_target = jnp.where(go_icpt[:, None], icpt_pts[:a], form)
    m_thr = jnp.where(go_icpt, 0.3, jnp.maximum(1.0, 0.1 * length(ball - pos)))
    basic = skills.go_to_point(pos, vel, body, effort, m_target, m_thr, full, params)
    to_ball = skills.go_to_point(pos, vel, body, effort, jnp.broadcast_to(ball, pos.shape), 0.25, full, params)

    # option index per attacker: 0 run, 1 dribble, 2 pass, 3 shoot, 4 basic move, 5 to ball, 6 noop
    can_pass = kickable & has_mate
    opt = jnp.select(
        [k < 8, k == AUTOPASS, k == MOVE, k == GO_TO_BALL],
        [jnp.where(kickable & ~rolling, 1, 0), jnp.where(can_pass, 2, 6), jnp.full_like(k, 4), jnp.full_like(k, 5)],
        jnp.where(kickable, 3, 6),
    )
    zeros = jnp.zeros((a,))
    kick = jnp.full((a,), KICK, jnp.int32)
    drib_kind = jnp.where(a2d, a2d_kind, KICK).astype(jnp.int32)
    drib_power = jnp.where(drib_kind == KICK, drib[0], a2d_power)
    drib_dir_cmd = jnp.where(drib_kind == KICK, drib[1], 0.0)
    kinds = jnp.stack([run[0], drib_kind, kick, kick, basic[0], to_ball[0], jnp.full((a,), NONE, jnp.int32)])
    powers = jnp.stack([run[1], drib_power, pas[0], shot[0], basic[1], to_ball[1], zeros])
    dirs = jnp.stack([run[2], drib_dir_cmd, pas[1], shot[1], basic[2], to_ball[2], zeros])
    pick = lambda x: jnp.take_along_axis(x, opt[None, :], axis=0)[0]
    kick_fault = ((k == AUTOPASS) | (k == SHOOT)) & (opt == 6)
    return Command(pick(kinds).astype(jnp.int32), pick(powers), pick(dirs)), kick_fault


def random_policy(num_agents: int | None = None):
    """Uniformly random high-level actions: ``policy(key, state, obs) -> int32 obs.shape[:-1]``,
    so one lane's ``obs [A, D]`` gets ``[A]`` actions (the policy signature of
    :mod:`dcdac_jax.evaluate` and :mod:`dcdac_jax.soccer.render`) and ``L`` lanes' ``[L, A, D]``
    get ``[L, A]`` from the one key. ``num_agents``, when given, must be ``obs.shape[-2]``."""

    def policy(key, state, obs):
        del state
        if num_agents is not None and obs.shape[-2] != num_agents:
            raise ValueError(f"random_policy({num_agents}): observations {obs.shape} are not [..., {num_agents}, D]")
        return jax.random.randint(key, obs.shape[:-1], 0, NUM_ACTIONS, dtype=jnp.int32)

    return jax.jit(policy)
