"""RoboCup game logs (``.rcg``, text format version 5, ``ULG5``) of recorded episodes.

The RoboCup monitors (soccerwindow2, rcssmonitor, rcssmonitor-web) replay these files. The
layout follows what rcssserver's logger writes for ``game_log_version`` 5 (its ``Logger``,
``InitSenderLoggerV5``, ``DispSenderLoggerV4`` and ``SerializerMonitorStdv4``):

* the header line ``ULG5``;
* one ``(server_param (name value)...)``, one ``(player_param ...)`` and one ``(player_type ...)``
  line (type 0 only): the simulator's ``EnvParams`` values where it has them, rcssserver's
  defaults otherwise;
* ``(playmode TIME MODE)`` and ``(team TIME LEFT RIGHT SCORE_L SCORE_R)`` lines when they change;
* one ``(show TIME ((b) X Y VX VY) PLAYER*22)`` line per cycle, the 22 player slots in
  rcssserver's order (left 1..11, then right 1..11), each
  ``((SIDE UNUM) TYPE STATE X Y VX VY BODY NECK (v h 90) (s STAMINA EFFORT RECOVERY CAPACITY)
  (c KICK DASH TURN CATCH MOVE TURN_NECK CHANGE_VIEW SAY TACKLE POINTTO ATTENTIONTO))``.

Conventions: the attackers are the left team (unums ``OFFENSE_UNUMS``), the defense the right
team (``DEFENSE_UNUMS``, unum 1 the goalkeeper, flagged ``GOALIE`` in its state). The simulator's
frame is rcssserver's global frame (metres, y grows downward), so positions and velocities
(m/cycle) are written as they are; body directions are radians in ``EnvState`` and degrees in
the log, normalised to (-180, 180]. A slot no player uses is written as rcssserver writes a
player that is not on the field: state 0, at x = -3 unum (left) or +3 unum (right),
y = -(pitch_half_width + 3), at rest, with full stamina. The neck angle is 0, the view is
(high, 90 degrees), and the command counters are 0 (the simulator keeps none of them).

Numbers are printed like rcssserver's: positions and velocities quantised to 0.0001, angles to
0.001 degree, then C++'s default stream format (6 significant digits). One cycle counter runs
across all the episodes of a file; each episode begins with ``play_on`` and its last frame
carries a mode for its outcome (``END_PLAYMODES``).
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from dcdac_jax.files import atomic_file
from dcdac_jax.soccer.params import DEFENSE_UNUMS, OFFENSE_UNUMS, EnvParams
from dcdac_jax.soccer.rcg_header import (  # noqa: F401  (format_number, degrees: part of this module's API)
    LOG_VERSION,
    VIEW_ANGLE,
    degrees,
    format_number,
    param_line,
    player_params,
    player_type,
    server_params,
)
from dcdac_jax.soccer.referee import CAPTURED_BY_DEFENSE, GOAL, IN_PLAY, OUT_OF_BOUNDS, OUT_OF_TIME

HEADER = "ULG5"
MAX_PLAYER = 11
"""Player slots per team in every show line (rcssserver's ``MAX_PLAYER``)."""

# player state bits (rcssserver's PlayerState)
DISABLE = 0x0
STAND = 0x1
GOALIE = 0x8
BALL_COLLIDE = 0x400
PLAYER_COLLIDE = 0x800

POS_PREC = 0.0001
"""Quantum of positions and velocities in the log (rcssserver's ``SerializerMonitorStdv3::PREC``)."""
DIR_PREC = 0.001
"""Quantum of angles in degrees (rcssserver's ``DPREC``)."""

DEFAULT_TEAM_NAMES = ("HFO_offense", "HFO_defense")
"""(left, right) team names: the attackers play on the left."""

END_PLAYMODES = {
    GOAL: "goal_l",
    CAPTURED_BY_DEFENSE: "free_kick_r",
    OUT_OF_TIME: "time_over",
    IN_PLAY: "time_over",
}
"""Play mode of an episode's last frame per referee outcome. OUT_OF_BOUNDS depends on where the
ball left the half field (``end_playmode``). IN_PLAY: the rollout stopped before an outcome."""

_TEAM_NAME = re.compile(r"[-_a-zA-Z0-9]{1,31}")  # rcssserver's characters; the monitors read at most 31


# ----------------------------------------------------------------------------------- show lines


def team_line(time: int, names: Sequence[str], score_l: int, score_r: int) -> str:
    """``(team TIME LEFT RIGHT SCORE_L SCORE_R)``."""
    return f"(team {int(time)} {names[0]} {names[1]} {int(score_l)} {int(score_r)})"


def playmode_line(time: int, mode: str) -> str:
    """``(playmode TIME MODE)``."""
    return f"(playmode {int(time)} {mode})"


def _stamina(stamina, effort, recovery, capacity) -> str:
    return f"(s {format_number(stamina)} {format_number(effort)} {format_number(recovery)} {format_number(capacity)})"


_COUNTS = "(c 0 0 0 0 0 0 0 0 0 0 0)"
_VIEW = f"(v h {format_number(VIEW_ANGLE, DIR_PREC)})"


def _state_text(state: int) -> str:
    # C++ hex with showbase: 0x-prefixed, except zero which prints as plain 0
    return f"{state:#x}" if state else "0"


def disabled_player(side: str, unum: int, params: EnvParams | None = None) -> str:
    """The slot of a player not on the field, as rcssserver writes it (``Player::disable``):
    state 0 at (-3 unum * side_sign, -(pitch_half_width + 3)), at rest, body 0, full stamina."""
    p = EnvParams() if params is None else params
    sign = 1 if side == "l" else -1
    x, y = -3.0 * unum * sign, -(float(p.pitch_half_width) + 3.0)
    pos = " ".join(format_number(v, POS_PREC) for v in (x, y, 0.0, 0.0))
    stamina = _stamina(float(p.stamina_max), 1.0, 1.0, float(p.stamina_capacity))
    return f"(({side} {unum}) 0 {_state_text(DISABLE)} {pos} 0 0 {_VIEW} {stamina} {_COUNTS})"


def _player(side: str, unum: int, state: int, pos, vel, body_rad, stamina) -> str:
    xy = " ".join(format_number(v, POS_PREC) for v in (pos[0], pos[1], vel[0], vel[1]))
    body = format_number(degrees(body_rad), DIR_PREC)
    return f"(({side} {unum}) 0 {_state_text(state)} {xy} {body} 0 {_VIEW} {_stamina(*stamina)} {_COUNTS})"


def slot_map(num_offense: int, num_defense: int) -> dict[tuple[str, int], int]:
    """``{(side, unum): player index}`` of an episode's players (attackers left, defense right)."""
    if not 0 <= num_offense <= len(OFFENSE_UNUMS) or not 0 <= num_defense <= len(DEFENSE_UNUMS):
        raise ValueError(f"rcg: {num_offense} attackers / {num_defense} defenders do not fit two teams of {MAX_PLAYER}")
    slots = {("l", u): i for i, u in enumerate(OFFENSE_UNUMS[:num_offense])}
    slots.update({("r", u): num_offense + j for j, u in enumerate(DEFENSE_UNUMS[:num_defense])})
    return slots


def show_line(time: int, episode, frame: int, params: EnvParams | None = None) -> str:
    """``(show TIME ((b) X Y VX VY) PLAYER*22)`` of ``episode``'s frame ``frame`` (0..T).

    Velocities, stamina model and collision flags the episode did not record are written as
    at rest / full stamina / none.
    """
    p = EnvParams() if params is None else params
    a = episode.num_offense
    n = episode.num_players
    zeros2 = np.zeros((n, 2), np.float32)
    ball_vel = (0.0, 0.0) if episode.ball_vel is None else episode.ball_vel[frame]
    player_vel = zeros2 if episode.player_vel is None else episode.player_vel[frame]

    def per_player(arr, default):
        return np.full((n,), default, np.float32) if arr is None else arr[frame]

    stamina = per_player(episode.stamina, float(p.stamina_max))
    effort = per_player(episode.effort, 1.0)
    recovery = per_player(episode.recovery, 1.0)
    capacity = per_player(episode.capacity, float(p.stamina_capacity))
    hit_ball = per_player(episode.collided_ball, False)
    hit_player = per_player(episode.collided_player, False)

    ball = episode.ball[frame]
    parts = [f"(show {int(time)} ((b) " + " ".join(format_number(v, POS_PREC) for v in (*ball, *ball_vel)) + ")"]
    slots = slot_map(a, episode.num_defense)
    for side in ("l", "r"):
        for unum in range(1, MAX_PLAYER + 1):
            i = slots.get((side, unum))
            if i is None:
                parts.append(disabled_player(side, unum, p))
                continue
            state = STAND
            state |= GOALIE if (side == "r" and i == a) else 0  # the goalkeeper follows the attackers
            state |= BALL_COLLIDE if bool(hit_ball[i]) else 0
            state |= PLAYER_COLLIDE if bool(hit_player[i]) else 0
            quad = (stamina[i], effort[i], recovery[i], capacity[i])
            pos, body = episode.players[frame, i], episode.body[frame, i]
            parts.append(_player(side, unum, state, pos, player_vel[i], body, quad))
    return " ".join(parts) + ")"


def end_playmode(episode, params: EnvParams | None = None) -> str:
    """Play mode of the episode's last frame: ``END_PLAYMODES``, and for OUT_OF_BOUNDS where the
    ball the referee judged (one cycle before the end) left the half field: ``goal_kick_r``
    behind the goal line, ``kick_in_r`` over a touch line, ``free_kick_r`` over the halfway line."""
    if episode.outcome != OUT_OF_BOUNDS:
        return END_PLAYMODES.get(episode.outcome, "time_over")
    p = EnvParams() if params is None else params
    x, y = episode.ball[max(len(episode.ball) - 2, 0)]
    if x > float(p.pitch_half_length):
        return "goal_kick_r"
    if abs(y) > float(p.pitch_half_width):
        return "kick_in_r"
    return "free_kick_r"


def _check_episode(episode, k: int) -> None:
    frames = episode.length + 1
    shapes = {"ball": (frames, 2), "players": (frames, episode.num_players, 2), "body": (frames, episode.num_players)}
    for name, shape in shapes.items():
        arr = np.asarray(getattr(episode, name))
        if arr.shape != shape:
            raise ValueError(f"rcg: episode {k}: {name} has shape {arr.shape}, expected {shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"rcg: episode {k}: {name} is not finite")
    slot_map(episode.num_offense, episode.num_defense)


def check_team_names(team_names: Sequence[str]) -> tuple[str, str]:
    """``(left, right)``: two different names of at most 31 letters, digits, ``-`` and ``_``."""
    names = tuple(team_names)
    if len(names) != 2 or any(not isinstance(s, str) or not _TEAM_NAME.fullmatch(s) or s == "null" for s in names):
        raise ValueError(f"rcg: team_names must be two names of 1-31 [-_a-zA-Z0-9], not 'null'; got {team_names!r}")
    if names[0] == names[1]:
        raise ValueError(f"rcg: the two teams need different names, got {names[0]!r} twice")
    return names[0], names[1]


def rcg_lines(
    episodes: Sequence,
    team_names: Sequence[str] = DEFAULT_TEAM_NAMES,
    params: EnvParams | None = None,
    start_time: int = 0,
) -> Iterator[str]:
    """The lines (without newlines) of a ``ULG5`` log of ``episodes`` (``render.Episode``).

    Frame f of the k-th episode is shown at ``start_time`` + (frames of the episodes before it)
    + f: one counter, +1 per cycle, across the episodes. Each episode starts with
    ``(playmode TIME play_on)``; its last frame gets ``end_playmode``, and a goal raises the left
    team's score in a ``team`` line.
    """
    names = check_team_names(team_names)
    if len(episodes) == 0:
        raise ValueError("rcg: no episodes to write")
    for k, ep in enumerate(episodes):
        _check_episode(ep, k)
    if int(start_time) < 0:
        raise ValueError(f"rcg: start_time must be >= 0, got {start_time}")
    yield HEADER
    yield param_line("server_param", server_params(params))
    yield param_line("player_param", player_params())
    yield param_line("player_type", player_type(params))
    time, score = int(start_time), 0
    for k, ep in enumerate(episodes):
        yield playmode_line(time, "play_on")
        if k == 0:
            yield team_line(time, names, score, 0)
        last = ep.length
        for frame in range(last + 1):
            if frame == last:
                yield playmode_line(time, end_playmode(ep, params))
                if ep.outcome == GOAL:
                    score += 1
                    yield team_line(time, names, score, 0)
            yield show_line(time, ep, frame, params)
            time += 1


def describe(episodes: Sequence, start_time: int = 0) -> str:
    """One line on what ``rcg_lines`` writes for ``episodes``: the count, the outcomes, the
    cycles and the show times, e.g. ``2 episodes (GOAL 1, OUT_OF_TIME 1), 120 cycles, show 0..119``."""
    outcomes: dict[str, int] = {}
    for ep in episodes:
        outcomes[ep.outcome_name] = outcomes.get(ep.outcome_name, 0) + 1
    cycles = sum(ep.length + 1 for ep in episodes)
    counts = ", ".join(f"{name} {n}" for name, n in outcomes.items())
    plural = "" if len(episodes) == 1 else "s"
    return f"{len(episodes)} episode{plural} ({counts}), {cycles} cycles, show {start_time}..{start_time + cycles - 1}"


def write_rcg(
    path,
    episodes: Sequence,
    team_names: Sequence[str] = DEFAULT_TEAM_NAMES,
    params: EnvParams | None = None,
    start_time: int = 0,
) -> Path:
    """Write ``episodes`` to ``path`` as a ``ULG5`` game log (``rcg_lines``); atomic: a temporary
    file beside ``path`` replaces it once complete. Returns ``path``."""
    out = Path(path)
    text = "".join(line + "\n" for line in rcg_lines(episodes, team_names, params, start_time))
    with atomic_file(out, "w", encoding="ascii", newline="\n") as fh:
        fh.write(text)
    return out


__all__ = [
    "LOG_VERSION",
    "HEADER",
    "MAX_PLAYER",
    "STAND",
    "GOALIE",
    "DISABLE",
    "BALL_COLLIDE",
    "PLAYER_COLLIDE",
    "POS_PREC",
    "DIR_PREC",
    "DEFAULT_TEAM_NAMES",
    "END_PLAYMODES",
    "format_number",
    "degrees",
    "server_params",
    "player_params",
    "player_type",
    "param_line",
    "team_line",
    "playmode_line",
    "disabled_player",
    "slot_map",
    "show_line",
    "end_playmode",
    "check_team_names",
    "rcg_lines",
    "describe",
    "write_rcg",
]
