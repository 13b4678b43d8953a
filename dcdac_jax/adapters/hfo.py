"""This simulator's policies in the real HFO server: HFO's low-level features in, HFO actions out.

An HFO offense agent (HFO's Python client, ``LOW_LEVEL_FEATURE_SET``) reads ``58 + 9 (T + O) + 1``
floats per cycle (``T`` teammates, ``O`` opponents); this simulator's observation
(:mod:`dcdac_jax.soccer.observe`) is the same vector without the last float, HFO's "last action
succeeded" flag. :func:`observation` takes it off. :func:`decode` reads the world back out of a
feature vector (self from the 11 landmarks, the ball, the listed players) and :func:`lane_state`
places that world in an :class:`~dcdac_jax.soccer.state.EnvState`, which the field-by-field check
(:func:`observation_error`) and the kick search (:func:`kick_targets`) run on.

The 12 actions (:mod:`dcdac_jax.soccer.actions`) as HFO commands (:func:`hfo_command`): the 8
directions as HFO's ``DRIBBLE_TO`` (kickable) or ``MOVE_TO`` (not) toward a point in that field
direction, AUTOPASS as ``PASS`` to the teammate this simulator's pass search picks, SHOOT as
``KICK_TO`` the goal-mouth point of this simulator's shot search at 3.0 m/cycle (HFO's own SHOOT
dereferences the best of an empty list of shot courses when it finds none, and the agent crashes),
MOVE and GO_TO_BALL as HFO's actions of those names, and a kick action without the ball as ``NOOP``
(the simulator's kick fault). Nothing here imports HFO; :mod:`dcdac_jax.hfo` starts the server
and plays through its client.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from dcdac_jax.soccer import skills
from dcdac_jax.soccer.actions import (
    AUTOPASS,
    GO_TO_BALL,
    MOVE,
    NUM_ACTIONS,
    SHOOT,
    attack_context,
    attacker_commands,
    kick_options,
)
from dcdac_jax.soccer.env import reset_state
from dcdac_jax.soccer.observe import landmarks, observe
from dcdac_jax.soccer.params import DEFENSE_UNUMS, OFFENSE_UNUMS, EnvParams, Scenario
from dcdac_jax.soccer.physics import DASH, KICK, TURN

__all__ = [
    "HFO_ACTIONS",
    "HFO_STATUS",
    "World",
    "decode",
    "feature_size",
    "hfo_command",
    "lane_state",
    "observation",
    "observation_error",
    "KickTargets",
    "simulator_command",
    "kick_targets",
    "roster_index",
]

# HFO's action enum (``hfo::action_t``, HFO's common.hpp), the ones this mapping sends
HFO_ACTIONS = {
    "DASH": 0,
    "TURN": 1,
    "KICK": 3,
    "KICK_TO": 4,
    "MOVE_TO": 5,
    "DRIBBLE_TO": 6,
    "MOVE": 8,
    "SHOOT": 9,
    "PASS": 10,
    "NOOP": 13,
    "QUIT": 14,
    "GO_TO_BALL": 18,
}
# HFO's game status (``hfo::status_t``) -> this simulator's outcome names (None: the trial goes on)
HFO_STATUS = {0: None, 1: "GOAL", 2: "CAPTURED_BY_DEFENSE", 3: "OUT_OF_BOUNDS", 4: "OUT_OF_TIME", 5: "SERVER_DOWN"}

NUM_BASIC = 58  # HFO's num_basic_features
PER_PLAYER = 8  # HFO's features_per_player
SELF_SPEED_MAX, BALL_SPEED_MAX, PLAYER_SPEED_MAX = 0.46, 5.0, 0.75  # HFO's observed*SpeedMax
# a speed HFO writes as 0 (normalised -1) still has a direction (of a vanishing velocity): decoded
# as this speed, which the observation treats as moving (> 1e-6 m/cycle), so the direction survives
TINY_SPEED = 2e-6
MOVE_REACH, DRIBBLE_REACH = 20.0, 10.0  # metres to the MOVE_TO / DRIBBLE_TO point of a direction


def feature_size(sc: Scenario) -> int:
    """Length of HFO's low-level feature vector for an attacker of ``sc``."""
    others = sc.num_offense - 1 + sc.num_defense
    return NUM_BASIC + (PER_PLAYER + 1) * others + 1


def _check(features, sc: Scenario) -> np.ndarray:
    f = np.asarray(features, np.float32)
    if f.shape != (feature_size(sc),):
        raise ValueError(
            f"HFO features of shape {f.shape} for {sc.num_offense}v{sc.num_defense}: expected ({feature_size(sc)},) "
            f"= 58 + 9 x ({sc.num_offense - 1} teammates + {sc.num_defense} opponents) + 1; was HFO started with "
            f"--offense-agents/--offense-npcs {sc.num_offense} and --defense-npcs {sc.num_defense}?"
        )
    return f


def observation(features, sc: Scenario) -> np.ndarray:
    """HFO's feature vector ``[58 + 9 (T + O) + 1]`` -> this simulator's observation ``[58 + 9 (T + O)]``."""
    return _check(features, sc)[:-1]


@dataclasses.dataclass(frozen=True)
class World:
    """One attacker's view, decoded from HFO features (metres, m/cycle, radians; the offense frame).

    ``mates`` / ``opps``: per listed slot (nearest first) ``pos [N, 2]``, ``body [N]``, ``vel [N, 2]``,
    ``unum [N]`` (int, -1 = empty slot), ``valid [N]``.
    """

    self_pos: np.ndarray
    self_body: float
    self_vel: np.ndarray
    stamina: float
    collided_ball: bool
    collided_player: bool
    kickable: bool
    ball_pos: np.ndarray
    ball_vel: np.ndarray
    mates: dict
    opps: dict


def _unnorm(x, lo, hi):
    return lo + (np.asarray(x, np.float64) + 1.0) * 0.5 * (hi - lo)


def _dist(prox, dmax):
    return (1.0 - np.asarray(prox, np.float64)) * 0.5 * dmax


def _unit(a):
    return np.stack([np.cos(a), np.sin(a)], axis=-1)


def decode(features, sc: Scenario, params: EnvParams) -> World:
    """The world an HFO feature vector describes (its valid parts; invalid ones as zeros).

    Self position: the mean over the landmarks nearer than HFO's maximum distance of
    ``landmark - d (cos, sin)(body + bearing)``; the ball and each listed player from their
    bearing and proximity; speeds from HFO's normalisers (0.46, 5, 0.75 m/cycle).
    """
    f = _check(features, sc).astype(np.float64)
    dmax = params.max_hfo_dist
    body = math.atan2(f[5], f[6])
    lm = np.asarray(landmarks(params), np.float64)
    blk = f[13:46].reshape(11, 3)
    near = blk[:, 2] > -1.0 + 1e-6
    bearing = np.arctan2(blk[:, 0], blk[:, 1])
    guesses = lm - _dist(blk[:, 2], dmax)[:, None] * _unit(body + bearing)
    self_pos = guesses[near].mean(axis=0) if near.any() else np.zeros(2)
    speed = max(_unnorm(f[4], 0.0, SELF_SPEED_MAX), TINY_SPEED)
    self_vel = speed * _unit(body - math.atan2(f[2], f[3])) if f[1] > 0 and (f[2] or f[3]) else np.zeros(2)
    ball_pos = self_pos + _dist(f[53], dmax) * _unit(body + math.atan2(f[51], f[52])) if f[50] > 0 else self_pos
    b_speed = max(_unnorm(f[55], 0.0, BALL_SPEED_MAX), TINY_SPEED)
    ball_vel = b_speed * _unit(math.atan2(f[56], f[57])) if f[54] > 0 and (f[56] or f[57]) else np.zeros(2)
    t, o = sc.num_offense - 1, sc.num_defense
    players = f[NUM_BASIC : NUM_BASIC + PER_PLAYER * (t + o)].reshape(t + o, PER_PLAYER)
    unums = f[NUM_BASIC + PER_PLAYER * (t + o) : -1]

    def group(rows, nums):
        unum = np.where(nums > 0, np.rint(nums * 100.0), -1).astype(int)
        valid = unum > 0
        pos = self_pos + _dist(rows[:, 2], dmax)[:, None] * _unit(body + np.arctan2(rows[:, 0], rows[:, 1]))
        p_body = np.arctan2(rows[:, 3], rows[:, 4])
        moving = (rows[:, 6] != 0) | (rows[:, 7] != 0)
        p_speed = np.where(moving, np.maximum(_unnorm(rows[:, 5], 0.0, PLAYER_SPEED_MAX), TINY_SPEED), 0.0)
        vel = p_speed[:, None] * _unit(np.arctan2(rows[:, 6], rows[:, 7]))
        z = lambda x: np.where(valid.reshape((-1,) + (1,) * (x.ndim - 1)), x, 0.0)
        return dict(pos=z(pos), body=z(p_body), vel=z(vel), unum=unum, valid=valid)

    return World(
        self_pos=self_pos,
        self_body=body,
        self_vel=self_vel,
        stamina=float(_unnorm(f[7], 0.0, params.stamina_max)),
        collided_ball=bool(f[9] > 0),
        collided_player=bool(f[10] > 0),
        kickable=bool(f[12] > 0),
        ball_pos=ball_pos,
        ball_vel=ball_vel,
        mates=group(players[:t], unums[:t]),
        opps=group(players[t:], unums[t:]),
    )


def _slots(unums, table, taken):
    """Roster index for each uniform number (its place in ``table``; unknown ones the first free)."""
    out = []
    for u in unums:
        i = table.index(u) if u in table and table.index(u) not in taken else min(set(range(len(table))) - taken)
        taken.add(i)
        out.append(i)
    return out


def roster_index(unum: int, sc: Scenario) -> int:
    """The attacker index of HFO's offense player ``unum`` in this simulator's roster
    (:data:`OFFENSE_UNUMS`); ``ValueError`` for a number the scenario's offense does not use."""
    table = OFFENSE_UNUMS[: sc.num_offense]
    if unum not in table:
        raise ValueError(f"uniform number {unum} is not one of the {sc.name} offense's {table}")
    return table.index(unum)


_TEMPLATES: dict = {}


def _template(sc: Scenario, params: EnvParams):
    """A fresh lane of ``sc`` (its bookkeeping fields; :func:`lane_state` replaces the world), made once."""
    if (sc, params) not in _TEMPLATES:
        _TEMPLATES[sc, params] = jax.device_get(reset_state(jax.random.key(0), params, sc))
    return _TEMPLATES[sc, params]


def lane_state(world: World, self_unum: int, sc: Scenario, params: EnvParams):
    """``(EnvState, self_index)``: ``world`` in one lane of this simulator, every player at the
    roster index of its uniform number (attackers :data:`OFFENSE_UNUMS`, defenders
    :data:`DEFENSE_UNUMS`); players the features do not list wait behind the half line (x < 0)."""
    a, d = sc.num_offense, sc.num_defense
    offense, defense = list(OFFENSE_UNUMS[:a]), list(DEFENSE_UNUMS[:d])
    state = _template(sc, params)
    pos = np.zeros((a + d, 2))
    pos[:, 0] = -20.0
    pos[:, 1] = np.linspace(-30.0, 30.0, a + d)
    vel, body = np.zeros((a + d, 2)), np.zeros(a + d)
    me = roster_index(self_unum, sc)
    taken = {me}
    pos[me], vel[me], body[me] = world.self_pos, world.self_vel, world.self_body
    for grp, table, base in ((world.mates, offense, 0), (world.opps, defense, a)):
        ok = grp["valid"]
        for row, i in zip(np.flatnonzero(ok), _slots(list(grp["unum"][ok]), table, taken if base == 0 else set())):
            pos[base + i], vel[base + i], body[base + i] = grp["pos"][row], grp["vel"][row], grp["body"][row]
    stamina = np.asarray(state.stamina).copy()
    stamina[me] = world.stamina
    collided = lambda flag: (np.arange(a + d) == me) & flag
    f32 = lambda x: np.asarray(x, np.float32)
    state = state.replace(
        ball_pos=f32(world.ball_pos),
        ball_vel=f32(world.ball_vel),
        player_pos=f32(pos),
        player_vel=f32(vel),
        player_body=f32(body),
        stamina=f32(stamina),
        collided_ball=collided(world.collided_ball),
        collided_player=collided(world.collided_player),
    )
    return state, me


def observation_error(features, self_unum: int, sc: Scenario, params: EnvParams) -> np.ndarray:
    """``|observe(lane_state(decode(features))) - observation(features)|`` per field ``[58 + 9 (T + O)]``:
    this simulator's observation of the decoded world against HFO's own vector."""
    state, me = lane_state(decode(features, sc, params), self_unum, sc, params)
    ours = np.asarray(_observe(sc)(state, params))[me]
    return np.abs(ours.astype(np.float64) - observation(features, sc))


@dataclasses.dataclass(frozen=True)
class KickTargets:
    """What this simulator's kick search picks for a kickable attacker: ``shot`` the goal-mouth
    point [2] of SHOOT, ``receiver`` the uniform number AUTOPASS passes to (None: no pass)."""

    shot: np.ndarray
    receiver: int | None


def kick_targets(world: World, self_unum: int, sc: Scenario, params: EnvParams) -> KickTargets:
    """The shot and pass search of this simulator (:func:`dcdac_jax.soccer.actions.kick_options`)
    on the decoded world."""
    state, _ = lane_state(world, self_unum, sc, params)
    shot, receiver, ok = _kick_search(sc)(state, params)
    return KickTargets(np.asarray(shot, np.float64), int(OFFENSE_UNUMS[int(receiver)]) if bool(ok) else None)


@functools.cache
def _observe(sc: Scenario):
    """jit: ``(state, params) -> observation [A, obs_dim]`` (:func:`dcdac_jax.soccer.observe.observe`)."""
    return jax.jit(lambda state, params: observe(state, params, sc))


@functools.cache
def _kick_search(sc: Scenario):
    """jit: ``(state, params) -> (shot target [2], receiver index, a pass found)``."""

    def search(state, params):
        (target, _, _), (receiver, _, _, _, score) = kick_options(state, params, sc)
        return target, receiver, jnp.isfinite(score)

    return jax.jit(search)


@functools.cache
def _commands(sc: Scenario):
    """jit: ``(state, actions [A], params) -> (kind, power, direction)`` [A] of the attackers' skills."""

    def commands(state, actions, params):
        icpt_pts, icpt_cyc = skills.intercept_all(state, params)
        ctx = attack_context(state, icpt_cyc, params, sc)
        cmd, _ = attacker_commands(state, actions, icpt_pts, icpt_cyc, ctx, params, sc)
        return cmd.kind, cmd.power, cmd.direction

    return jax.jit(commands)


def simulator_command(action: int, world: World, self_unum: int, sc: Scenario, params: EnvParams) -> tuple[int, tuple]:
    """The low-level command this simulator's skills give ``action`` on the decoded world, as HFO's
    ``DASH(power, direction)``, ``TURN(angle)`` or ``KICK(power, direction)`` (degrees, relative
    to the body; ``NOOP`` for none). HFO's TURN takes the angle the body is to turn, from which
    librcsc's ``doTurn`` computes rcssserver's moment (times ``1 + inertia_moment * speed``);
    this simulator's TURN is that moment, so it is sent as the angle it turns. The alternative to
    :func:`hfo_command`'s agent2d behaviours that makes the real server execute exactly what this
    simulator's attacker would send."""
    k = _action(action)
    state, me = lane_state(world, self_unum, sc, params)
    out = _commands(sc)(state, np.full(sc.num_offense, k, np.int32), params)
    kind, power, direction = (np.asarray(x)[me] for x in out)
    if int(kind) == DASH:
        return HFO_ACTIONS["DASH"], (float(power), math.degrees(direction))
    if int(kind) == TURN:  # HFO's TURN is the angle to turn (librcsc's doTurn puts the inertia back in)
        moment = float(np.clip(power, -math.pi, math.pi))
        speed = float(np.hypot(*world.self_vel))
        return HFO_ACTIONS["TURN"], (math.degrees(moment / (1.0 + params.inertia_moment * speed)),)
    if int(kind) == KICK:
        return HFO_ACTIONS["KICK"], (float(power), math.degrees(direction))
    return HFO_ACTIONS["NOOP"], ()


def _hfo_area(params: EnvParams) -> tuple[np.ndarray, np.ndarray]:
    """The corners (lo, hi) of the area HFO's offense normalises positions over (its
    ``normalizedXPos`` / ``normalizedYPos``: x over [-0.1, 1.1] x 52.5 m, y over +-1.1 x 34 m)."""
    hl, hw = params.pitch_half_length, params.pitch_half_width
    return np.array([-0.1 * hl, -1.1 * hw]), np.array([1.1 * hl, 1.1 * hw])


def _toward(pos, direction: float, reach: float, params: EnvParams) -> tuple[float, float]:
    """The point ``reach`` metres (fewer at the edge) from ``pos`` in field direction ``direction``,
    inside the area HFO's MOVE_TO / DRIBBLE_TO accept, as HFO's normalised (x, y) in [-1, 1]."""
    lo, hi = _hfo_area(params)
    p = np.clip(np.asarray(pos, np.float64), lo, hi)
    u = _unit(direction)
    room = [((hi[i] if u[i] > 0 else lo[i]) - p[i]) / u[i] for i in range(2) if abs(u[i]) > 1e-9]
    t = min([reach] + room)
    return _normalised(p + max(t, 0.0) * u, params)


def _normalised(point, params: EnvParams) -> tuple[float, float]:
    """A field point as HFO's normalised (x, y) of MOVE_TO / DRIBBLE_TO / KICK_TO (:func:`_hfo_area`)."""
    lo, hi = _hfo_area(params)
    norm = np.clip(2.0 * (np.asarray(point, np.float64) - lo) / (hi - lo) - 1.0, -1.0, 1.0)
    return float(norm[0]), float(norm[1])


def _action(action) -> int:
    k = int(action)
    if not 0 <= k < NUM_ACTIONS:
        raise ValueError(f"action {k} is not one of the {NUM_ACTIONS} high-level actions")
    return k


def hfo_command(action: int, world: World, kick: KickTargets | None, params: EnvParams) -> tuple[int, tuple]:
    """HFO's ``(action id, parameters)`` for one of the 12 actions (see the module docstring);
    ``kick``: :func:`kick_targets` of a kickable attacker (unused otherwise)."""
    k = _action(action)
    if k < 8:
        name, reach = ("DRIBBLE_TO", DRIBBLE_REACH) if world.kickable else ("MOVE_TO", MOVE_REACH)
        return HFO_ACTIONS[name], _toward(world.self_pos, k * math.pi / 4, reach, params)
    if k == AUTOPASS:
        if world.kickable and kick is not None and kick.receiver is not None:
            return HFO_ACTIONS["PASS"], (float(kick.receiver),)
        return HFO_ACTIONS["NOOP"], ()
    if k == SHOOT:
        if world.kickable and kick is not None:
            return HFO_ACTIONS["KICK_TO"], (*_normalised(kick.shot, params), float(params.ball_speed_max))
        return HFO_ACTIONS["NOOP"], ()
    return HFO_ACTIONS[{MOVE: "MOVE", GO_TO_BALL: "GO_TO_BALL"}[k]], ()
