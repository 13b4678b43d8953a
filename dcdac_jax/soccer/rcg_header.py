"""The parameter lines of a RoboCup game log (``.rcg`` version 5) and rcssserver's number format.

``server_param``, ``player_param`` and ``player_type`` (type 0 only) as rcssserver's logger writes
them (``InitSenderLoggerV5``): the simulator's ``EnvParams`` values where it has the parameter,
rcssserver's defaults otherwise. Numbers are printed like rcssserver's: optionally quantised,
then C++'s default stream format (6 significant digits).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from dcdac_jax.soccer.params import EnvParams

LOG_VERSION = 5
"""``game_log_version`` of the files written (text format ``ULG5``)."""
VIEW_ANGLE = 90.0
"""rcssserver's ``visible_angle`` (degrees), a player's default view width."""


# ----------------------------------------------------------------------------------- numbers


def format_number(value, quantum: float | None = None) -> str:
    """``value`` as rcssserver prints it: optionally ``rint(value / quantum) * quantum``, then
    6 significant digits (C++'s default ``ostream`` format, ``%g``); never ``-0``."""
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"rcg: cannot write the non-finite number {v!r}")
    if quantum is not None:
        v = float(np.rint(v / quantum)) * quantum
    return f"{v + 0.0:.6g}"


def degrees(angle_rad) -> float:
    """Radians -> degrees in (-180, 180] (rcssserver normalises directions to one turn)."""
    a = float(angle_rad)
    return math.degrees(math.atan2(math.sin(a), math.cos(a)))


def _value(v) -> str:
    if isinstance(v, bool):
        return "1" if v else "0"  # C++ streams print bools as 0/1
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return f'"{v}"'
    return format_number(v)


# ----------------------------------------------------------------------------------- parameters


def server_params(params: EnvParams | None = None) -> list[tuple[str, object]]:
    """``(name, value)`` of the ``server_param`` line: ``params`` (default ``EnvParams()``) where
    the simulator has the parameter, rcssserver's defaults otherwise."""
    p = EnvParams() if params is None else params
    f = float
    return [
        ("goal_width", 2.0 * f(p.goal_half_width)),
        ("inertia_moment", f(p.inertia_moment)),
        ("player_size", f(p.player_size)),
        ("player_decay", f(p.player_decay)),
        ("player_rand", f(p.player_rand)),
        ("player_weight", 60.0),
        ("player_speed_max", f(p.player_speed_max)),
        ("player_accel_max", f(p.player_accel_max)),
        ("stamina_max", f(p.stamina_max)),
        ("stamina_inc_max", f(p.stamina_inc_max)),
        ("recover_init", 1.0),
        ("recover_dec_thr", f(p.recover_dec_thr)),
        ("recover_min", f(p.recover_min)),
        ("recover_dec", f(p.recover_dec)),
        ("effort_init", 1.0),
        ("effort_dec_thr", f(p.effort_dec_thr)),
        ("effort_min", f(p.effort_min)),
        ("effort_dec", f(p.effort_dec)),
        ("effort_inc_thr", f(p.effort_inc_thr)),
        ("effort_inc", f(p.effort_inc)),
        ("kick_rand", f(p.kick_rand)),
        ("team_actuator_noise", False),
        ("prand_factor_l", 1.0),
        ("prand_factor_r", 1.0),
        ("kick_rand_factor_l", 1.0),
        ("kick_rand_factor_r", 1.0),
        ("ball_size", f(p.ball_size)),
        ("ball_decay", f(p.ball_decay)),
        ("ball_rand", f(p.ball_rand)),
        ("ball_weight", 0.2),
        ("ball_speed_max", f(p.ball_speed_max)),
        ("ball_accel_max", f(p.ball_accel_max)),
        ("dash_power_rate", f(p.dash_power_rate)),
        ("kick_power_rate", f(p.kick_power_rate)),
        ("kickable_margin", f(p.kickable_margin)),
        ("control_radius", 2.0),
        ("catch_probability", 1.0),
        ("catchable_area_l", 1.2),
        ("catchable_area_w", 1.0),
        ("goalie_max_moves", 2),
        ("maxpower", f(p.max_power)),
        ("minpower", -f(p.max_power)),
        ("maxmoment", 180.0),
        ("minmoment", -180.0),
        ("maxneckmoment", 180.0),
        ("minneckmoment", -180.0),
        ("maxneckang", 90.0),
        ("minneckang", -90.0),
        ("visible_angle", VIEW_ANGLE),
        ("visible_distance", 3.0),
        ("ckick_margin", 1.0),
        ("half_time", 300),
        ("drop_ball_time", 100),
        ("simulator_step", 100),
        ("send_step", 150),
        ("recv_step", 10),
        ("sense_body_step", 100),
        ("catch_ban_cycle", 5),
        ("game_logging", True),
        ("game_log_version", LOG_VERSION),
        ("tackle_dist", 2.0),
        ("tackle_back_dist", 0.0),
        ("tackle_width", 1.25),
        ("tackle_exponent", 6.0),
        ("tackle_cycles", 10),
        ("tackle_power_rate", 0.027),
        ("ball_stuck_area", 3.0),
        ("max_tackle_power", 100.0),
        ("max_back_tackle_power", 0.0),
        ("player_speed_max_min", 0.75),
        ("extra_stamina", f(p.extra_stamina)),
        ("stamina_capacity", f(p.stamina_capacity)),
        ("max_dash_angle", 180.0),
        ("min_dash_angle", -180.0),
        ("dash_angle_step", f(p.dash_angle_step)),
        ("side_dash_rate", f(p.side_dash_rate)),
        ("back_dash_rate", f(p.back_dash_rate)),
        ("max_dash_power", f(p.max_power)),
        ("min_dash_power", -f(p.max_power)),
        ("foul_detect_probability", 0.5),
        ("foul_exponent", 10.0),
        ("foul_cycles", 5),
        ("golden_goal", False),
        ("red_card_probability", 0.0),
    ]


def player_params() -> list[tuple[str, object]]:
    """``(name, value)`` of the ``player_param`` line: one player type (every player is type 0)."""
    return [
        ("player_types", 1),
        ("subs_max", 3),
        ("pt_max", 1),
        ("allow_mult_default_type", True),
        ("random_seed", -1),
    ]


def player_type(params: EnvParams | None = None) -> list[tuple[str, object]]:
    """``(name, value)`` of the ``player_type`` line of type 0, the simulator's player."""
    p = EnvParams() if params is None else params
    f = float
    return [
        ("id", 0),
        ("player_speed_max", f(p.player_speed_max)),
        ("stamina_inc_max", f(p.stamina_inc_max)),
        ("player_decay", f(p.player_decay)),
        ("inertia_moment", f(p.inertia_moment)),
        ("dash_power_rate", f(p.dash_power_rate)),
        ("player_size", f(p.player_size)),
        ("kickable_margin", f(p.kickable_margin)),
        ("kick_rand", f(p.kick_rand)),
        ("extra_stamina", f(p.extra_stamina)),
        ("effort_max", 1.0),
        ("effort_min", f(p.effort_min)),
        ("kick_power_rate", f(p.kick_power_rate)),
        ("foul_detect_probability", 0.5),
        ("catchable_area_l_stretch", 1.0),
    ]


def param_line(kind: str, items: Iterable[tuple[str, object]]) -> str:
    """``(KIND (name value)(name value)...)``, rcssserver's parameter line (strings quoted)."""
    return f"({kind} " + "".join(f"({name} {_value(v)})" for name, v in items) + ")"
