"""Simulator constants (rcssserver 15.2.2 / HFO defaults) and scenario presets.

Every number carries the rcssserver parameter name (``SRV:src/serverparam.cpp``) or the HFO
flag it comes from (``SRV:`` rcssserver sources, ``HFO:`` the HFO sources). Units: metres,
cycles (100 ms), m/cycle, degrees where rcssserver's protocol uses degrees.

``EnvParams`` is a pytree (``flax.struct.dataclass``): every field may be changed per call or
vmapped over. ``Scenario`` is static (array sizes depend on it).
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np
from flax import struct

# Roster orders (HFO:bin/Teams.py, bin/Trainer.py): offense 11, 7, 8, 9, 10, ...;
# defense 1 (goalie), 2, 3, 4, 5, 6, 7, 8, 11, 9, 10.
OFFENSE_UNUMS = (11, 7, 8, 9, 10, 6, 3, 2, 4, 5)
DEFENSE_UNUMS = (1, 2, 3, 4, 5, 6, 7, 8, 11, 9, 10)

# HFO's shuffled attacker offset list (HFORef::resetField), in units of 0.1 pitch length.
START_OFFSETS = ((-1, -1), (-1, 1), (1, 1), (1, -1), (0, 2), (0, -2), (-2, -2), (-2, 2), (2, 2), (2, -2))


class EnvParams(struct.PyTreeNode):
    """All simulator constants. Defaults are rcssserver 15.2.2 / HFO values."""

    # --- field (SRV serverparam.cpp, HFO feature_extractor.cpp) ---
    pitch_half_length: float = 52.5
    pitch_half_width: float = 34.0
    goal_half_width: float = 7.01  # goal_width 14.02 / 2
    goal_post_radius: float = 0.06
    penalty_area_x: float = 36.0  # 52.5 - penalty_area_length 16.5
    penalty_area_half_width: float = 20.16
    max_hfo_dist: float = 85.91  # sqrt(52.5^2 + 68^2), HFO feature normaliser
    # --- objects ---
    ball_size: float = 0.085
    ball_decay: float = 0.94
    ball_rand: float = 0.05
    ball_speed_max: float = 3.0
    ball_accel_max: float = 2.7
    player_size: float = 0.3
    player_decay: float = 0.4
    player_rand: float = 0.1
    player_speed_max: float = 1.05
    player_accel_max: float = 1.0
    kickable_margin: float = 0.7
    # --- commands ---
    kick_power_rate: float = 0.027
    dash_power_rate: float = 0.006
    max_power: float = 100.0
    kick_rand: float = 0.1
    inertia_moment: float = 5.0
    dash_angle_step: float = 45.0  # degrees (UPS 19.0 uses 1)
    side_dash_rate: float = 0.4
    back_dash_rate: float = 0.6
    # --- stamina (SRV player.cpp updateStamina) ---
    stamina_max: float = 8000.0
    stamina_inc_max: float = 45.0
    extra_stamina: float = 50.0
    stamina_capacity: float = 130600.0
    recover_dec_thr: float = 0.3
    recover_dec: float = 0.002
    recover_min: float = 0.5
    effort_dec_thr: float = 0.3
    effort_dec: float = 0.005
    effort_min: float = 0.6
    effort_inc_thr: float = 0.6
    effort_inc: float = 0.01
    # --- goalie: the HFO referee captures at kickable_area (1.085); agent2d's catch would reach
    # 1.3 - 0.05 = 1.25 inside the box. 1.085 (HFO rule only) is the calibrated default.
    catch_dist: float = 1.085
    # --- HFO referee (HFO:bin/HFO, dqn-hfo uses --frames-per-trial 500) ---
    max_untouched_time: int = 100
    max_trial_time: int = 500
    turnover_cycles: int = 2
    # --- episode start (HFO --ball-x-min 0 --ball-x-max 0.2 --ball-y-min -0.8 --ball-y-max 0.8) ---
    ball_x_min: float = 0.0
    ball_x_max: float = 10.5
    ball_y_max: float = 27.2
    offense_offset_scale: float = 10.5  # 0.1 * pitch length
    defender_x_min: float = 42.0
    # --- reward (Hausknecht & Stone 2016, dqn-hfo HFOGameState) ---
    sparse_reward: bool = False
    reward_kickable_bonus: float = 1.0
    reward_ball_goal: float = 3.0
    reward_goal_scorer: float = 5.0
    reward_goal_teammate: float = 1.0
    # --- scripted defense (agent2d-like). Calibrated so the scripted demonstrator scores near the
    # paper's Table 2 (52% 2v2, 20.5% 4v5). ---
    defense_dash_power: float = 100.0
    intercept_slack: float = 0.0  # the fastest defender chases if not more than this many cycles slower
    mark_radius: float = 12.0  # a defender marks an attacker this close to its formation point
    goalie_chase_slack: float = 0.0
    goalie_line_x: float = 49.8  # 52.5 - 2.7 (bhv_goalie_basic_move)
    # the goalie moves to its line point once it is more than max(0.5, rate x ball distance)
    # away (agent2d's Bhv_GoalieBasicMove: rate 0.08); 0 keeps the 0.5 m threshold
    goalie_move_thr_rate: float = 0.0
    # agent2d's own rules for HFO's defense NPCs, each False by default (the calibrated defense):
    # home positions from its formation file by Delaunay triangulation, at the ball's position when
    # the first player reaches it (Strategy; else the linear fit of skills.FORMATION at the ball);
    # a field defender intercepts as Bhv_BasicMove decides (within 3 cycles, or first of its team
    # and less than 3 cycles after the attackers) rather than the fastest one within
    # intercept_slack; the goalie chases as Bhv_GoalieChaseBall::is_ball_chase_situation decides
    agent2d_formation: bool = False
    agent2d_chase: bool = False
    agent2d_goalie: bool = False
    # the dribble kick's ball speed along the dribble direction (m/cycle; skills.dribble_velocity)
    dribble_speed: float = 1.0
    # a dribble as librcsc's Body_Dribble2008 (HFO's DRIBBLE_TO): it turns away from a defender
    # in its way (dribble.dodge_situation / dodge_direction) and turns to its direction before it
    # kicks (dribble.dribble_turn); False: one kick along the action's direction. Static (a
    # Python bool in the pytree's structure): changing it compiles another program
    agent2d_dribble: bool = struct.field(pytree_node=False, default=False)
    # the attackers see the other players as rcssserver's sight reports them without HFO's
    # --fullstate (soccer.perception: distances quantised on a log scale, directions to a whole
    # degree), in their observation and in the shot and pass search; static (a Python bool in
    # the pytree's structure): changing it compiles another program, and it is not vmapped over
    hfo_perception: bool = struct.field(pytree_node=False, default=False)
    dist_quantize_step: float = 0.1  # quantize_step
    # with hfo_perception, a Gaussian error on each seen player's position on top of the
    # quantisation: its standard deviation per axis in metres per metre of distance
    sight_noise: float = 0.0
    # what the attackers know of the world: "exact" (HFO's --fullstate) or "hfo" (an HFO agent's
    # world model without it, soccer.memory: a view cone turned to the ball, objects outside it
    # remembered where last seen and forgotten as librcsc forgets them, rcssserver's quantised
    # sight); static (a Python string in the pytree's structure)
    perception: str = struct.field(pytree_node=False, default="exact")
    visible_distance: float = 3.0  # objects this close are sensed outside the view cone
    max_neck_angle: float = 90.0  # degrees either side of the body
    # the neck scans the field when the ball was just seen (Neck_TurnToBallOrScan), else it
    # always turns to the ball
    neck_scan: bool = True
    # View_Tactical's view widths (degrees; rcssserver's visible_angle 90 times 0.5 / 1 / 2) by
    # the believed ball distance: wide beyond view_wide_dist or with the ball forgotten, normal
    # beyond view_normal_dist, else View_Synch's normal-narrow-narrow (fitted to a recorded game)
    view_narrow: float = 45.0
    view_normal: float = 90.0
    view_wide: float = 180.0
    view_wide_dist: float = 20.0
    view_normal_dist: float = 10.0
    view_synch_cycle: int = 3  # nearer than view_normal_dist: one normal cycle in this many, else narrow
    # cycles between see messages at each width (rcssserver: 75, 150, 300 ms of 100 ms cycles)
    see_period_narrow: int = 1
    see_period_normal: int = 2
    see_period_wide: int = 3
    # librcsc's count thresholds: a player is forgotten at player_pos_count_thr cycles unseen,
    # the ball's relative position is valid below ball_rpos_count_thr, its velocity below
    # ball_vel_count_thr, a player's velocity below player_vel_count_thr
    player_pos_count_thr: int = 30
    ball_rpos_count_thr: int = 5
    ball_vel_count_thr: int = 10
    player_vel_count_thr: int = 5

    @property
    def kickable_area(self):
        """player_size + kickable_margin + ball_size = 1.085."""
        return self.player_size + self.kickable_margin + self.ball_size


PERCEPTIONS = ("exact", "hfo")
"""``EnvParams.perception``: the exact world (HFO's ``--fullstate``) or an HFO agent's own."""

AGENT2D = {
    "agent2d_formation": True,
    "agent2d_chase": True,
    "agent2d_goalie": True,
    "mark_radius": 0.0,
    "goalie_move_thr_rate": 0.08,
    "catch_dist": 1.25,
    "dribble_speed": 0.7,
    "agent2d_dribble": True,
}
"""``EnvParams`` overrides of the simulator closest to the real HFO server against its agent2d
defense NPCs: the defense's decisions as agent2d makes them (its formation, interception and
goalie rules, no marking, the goalie's 0.08 step threshold of ``Bhv_GoalieBasicMove``), the
goalie's catch at agent2d's reach inside the box (``catchable_area`` 1.3 m less its 0.05 margin)
and the attackers' dribble as HFO's ``DRIBBLE_TO`` plays it (librcsc's ``Body_Dribble2008``: its
dodge, its turn before the kick, the ball kept at the feet, a kick ahead at 0.7 m/cycle when no
such kick exists)."""

SERVER = {**AGENT2D, "perception": "hfo"}
"""``EnvParams`` overrides of :data:`AGENT2D` with the attackers perceiving as HFO's agents do
without ``--fullstate`` (``soccer.memory``): the simulator of what ``dcdac hfo eval`` plays."""

SIMULATORS = {"calibrated": {}, "agent2d": AGENT2D, "server": SERVER}
"""The named simulators (``--sim`` of the ``dcdac`` commands) as ``EnvParams`` overrides:
``calibrated`` (``EnvParams``' own defaults: the scripted defense calibrated to the paper's
demonstrator rates), ``agent2d`` (:data:`AGENT2D`, the simulator closest to real HFO against
agent2d's NPCs, the attackers seeing the exact world as with HFO's ``--fullstate``) and ``server``
(:data:`SERVER`: ``agent2d`` with HFO's own perception)."""

DEFAULT_SIMULATOR = "server"
"""The simulator of the ``dcdac`` commands when ``--sim`` is not given: the real server's model
(:data:`SERVER`), so that a default run trains a team for the server it will play in."""


def simulator_of(env_overrides) -> str:
    """The name of the largest simulator of :data:`SIMULATORS` whose overrides ``env_overrides``
    (a mapping of ``EnvParams`` fields) all contain: ``"calibrated"`` when none does."""
    held = lambda o: all(k in env_overrides and env_overrides[k] == v for k, v in o.items())
    matches = [n for n, o in SIMULATORS.items() if held(o)]
    return max(matches, key=lambda n: len(SIMULATORS[n]))


def simulator_overrides(name: str) -> dict:
    """The ``EnvParams`` overrides of the simulator ``name`` (:data:`SIMULATORS`; ``ValueError``
    naming the known ones)."""
    if name not in SIMULATORS:
        raise ValueError(f"--sim {name!r}: no such simulator; known: {', '.join(SIMULATORS)}")
    return dict(SIMULATORS[name])


def check_env_overrides(overrides) -> None:
    """The one check of ``make_env(**overrides)`` and ``TrainConfig.env_overrides``: every key an
    :class:`EnvParams` field (``TypeError`` naming the unknown ones), every value of the field's
    kind (bool / integer / finite number) and the clocks ``max_*_time`` at least 1 cycle
    (``ValueError``)."""
    fields = {f.name: f for f in dataclasses.fields(EnvParams)}
    unknown = sorted(set(overrides) - set(fields))
    if unknown:
        raise TypeError(f"unknown EnvParams field(s) {unknown}; known: {sorted(fields)}")
    defaults = EnvParams()
    for name, value in overrides.items():
        default = getattr(defaults, name)
        if hasattr(value, "shape") and getattr(value, "ndim", 0) > 0:
            continue  # per-lane arrays (vmapped parameters) are the caller's business
        if isinstance(default, str):
            ok = isinstance(value, str) and (name != "perception" or value in PERCEPTIONS)
            kind = f"one of {PERCEPTIONS}" if name == "perception" else "a string"
        elif isinstance(default, bool):
            ok = isinstance(value, (bool, np.bool_))
            kind = "a bool"
        elif isinstance(default, int):
            ok = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
            kind = "an integer"
        else:
            ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
            ok = ok and math.isfinite(float(value))
            kind = "a finite number"
        if not ok:
            raise ValueError(f"EnvParams.{name} must be {kind} (default {default!r}), got {value!r}")
        if name.startswith("max_") and name.endswith("_time") and not isinstance(value, str) and value < 1:
            raise ValueError(f"EnvParams.{name} must be at least 1 cycle, got {value!r}")


def deterministic(params: EnvParams) -> EnvParams:
    """HFO's ``--deterministic``: player_rand = ball_rand = kick_rand = 0."""
    return params.replace(player_rand=0.0, ball_rand=0.0, kick_rand=0.0)


@dataclasses.dataclass(frozen=True)
class Scenario:
    """Static team sizes. ``num_defense`` counts the goalkeeper (paper naming)."""

    name: str
    num_offense: int
    num_defense: int

    def __post_init__(self):
        if not 1 <= self.num_offense <= 10:
            raise ValueError(f"scenario {self.name!r}: num_offense must be in [1, 10], got {self.num_offense}")
        if not 0 <= self.num_defense <= 11:
            raise ValueError(f"scenario {self.name!r}: num_defense must be in [0, 11], got {self.num_defense}")

    @property
    def num_players(self) -> int:
        return self.num_offense + self.num_defense

    @property
    def has_goalie(self) -> bool:
        return self.num_defense >= 1

    @property
    def offense_unums(self) -> tuple[int, ...]:
        return OFFENSE_UNUMS[: self.num_offense]

    @property
    def defense_unums(self) -> tuple[int, ...]:
        return DEFENSE_UNUMS[: self.num_defense]

    @property
    def obs_dim(self) -> int:
        """HFO low-level features without the last-action flag: 58 + 9 (T + O)."""
        return 58 + 9 * ((self.num_offense - 1) + self.num_defense)


SCENARIOS = {
    "1v0": Scenario("1v0", 1, 0),
    "1v1": Scenario("1v1", 1, 1),
    "2v2": Scenario("2v2", 2, 2),
    "2v5": Scenario("2v5", 2, 5),
    "4v5": Scenario("4v5", 4, 5),
}


def parse_scenario(name: str) -> Scenario:
    """``"<offense>v<defense>"`` (defense counts the goalkeeper), e.g. ``"2v2"``, ``"3v4"``."""
    if not isinstance(name, str):
        raise TypeError(f"scenario name must be a string like '2v2', got {type(name).__name__}")
    if name in SCENARIOS:
        return SCENARIOS[name]
    parts = name.lower().split("v")
    if len(parts) == 2 and all(p.isdigit() for p in parts):
        return Scenario(name, int(parts[0]), int(parts[1]))
    raise ValueError(
        f"unknown scenario {name!r}: expected one of {sorted(SCENARIOS)} or '<offense>v<defense>' "
        "such as '3v3' (defense counts the goalkeeper)"
    )


DEG = math.pi / 180.0
GOAL_DEPTH = 2.44
"""Depth of the goal behind the goal line, metres (rcssserver's ``GOAL_DEPTH``; pictures only)."""


def unit(angle):
    """Unit vector [..., 2] for angles [...] in radians."""
    return jnp.stack([jnp.cos(angle), jnp.sin(angle)], axis=-1)
