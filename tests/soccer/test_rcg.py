"""Tests for dcdac_jax.soccer.rcg: RoboCup game logs (ULG5) of recorded episodes.

``parse_rcg`` below is a strict reader written from the text format's rules (rcssserver's log
version 5, as the monitors read it): the header line ``ULG5``; parameter lines
``(server_param|player_param|player_type (name value)...)`` before the first show; timed lines
``(playmode T MODE)``, ``(team T L R SL SR)`` and ``(show T ((b) x y vx vy) PLAYER*22)`` whose
times never decrease, the show times strictly increasing; every show has all 22 player slots in
rcssserver's order (l 1..11, r 1..11), each
``((side unum) type state x y vx vy body neck [px py] (v q w) (s stamina effort recovery
capacity) [(f side unum)] (c 11 counts))``. It rejects what breaks these rules.
"""

from __future__ import annotations

import dataclasses
import math
import re

import jax
import numpy as np
import pytest

from dcdac_jax.cli import main
from dcdac_jax.soccer import GOAL, OUT_OF_BOUNDS, make_env, rcg, render
from dcdac_jax.soccer.params import DEFENSE_UNUMS, OFFENSE_UNUMS, EnvParams

MAX_STEPS = 12
PLAYMODES = {
    "before_kick_off", "time_over", "play_on", "kick_off_l", "kick_off_r", "kick_in_l", "kick_in_r",
    "free_kick_l", "free_kick_r", "corner_kick_l", "corner_kick_r", "goal_kick_l", "goal_kick_r",
    "goal_l", "goal_r", "drop_ball", "offside_l", "offside_r", "penalty_kick_l", "penalty_kick_r",
    "first_half_over", "pause", "human_judge", "foul_charge_l", "foul_charge_r", "foul_push_l",
    "foul_push_r", "foul_multiple_attack_l", "foul_multiple_attack_r", "foul_ballout_l", "foul_ballout_r",
    "back_pass_l", "back_pass_r", "free_kick_fault_l", "free_kick_fault_r", "catch_fault_l", "catch_fault_r",
    "indirect_free_kick_l", "indirect_free_kick_r", "penalty_setup_l", "penalty_setup_r", "penalty_ready_l",
    "penalty_ready_r", "penalty_taken_l", "penalty_taken_r", "penalty_miss_l", "penalty_miss_r",
    "penalty_score_l", "penalty_score_r", "illegal_defense_l", "illegal_defense_r",
}  # fmt: skip
SLOTS = [("l", u) for u in range(1, 12)] + [("r", u) for u in range(1, 12)]


# ----------------------------------------------------------------------------------- reader


class RcgError(ValueError):
    pass


@dataclasses.dataclass
class Player:
    side: str
    unum: int
    type: int
    state: int
    pos: tuple[float, float]
    vel: tuple[float, float]
    body: float
    neck: float
    view: tuple[str, float]
    stamina: tuple[float, float, float, float]
    counts: tuple[int, ...]


@dataclasses.dataclass
class Log:
    params: dict[str, dict[str, str]]
    shows: list[tuple[int, tuple[float, ...], list[Player]]]
    playmodes: list[tuple[int, str]]
    teams: list[tuple[int, str, str, int, int]]


_TOKEN = re.compile(r'\s*(\(|\)|"[^"]*"|[^\s()"]+)')
_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")
_INT = re.compile(r"[-+]?\d+")


def sexp(line: str, n: int):
    """One s-expression filling the whole line, as nested lists of atom strings."""
    pos, stack, top = 0, [], None
    while pos < len(line):
        m = _TOKEN.match(line, pos)
        if m is None:
            if line[pos:].strip():
                raise RcgError(f"line {n}: bad character at {pos}")
            break
        pos, tok = m.end(), m.group(1)
        if top is not None:
            raise RcgError(f"line {n}: text after the closing parenthesis")
        if tok == "(":
            stack.append([])
        elif tok == ")":
            if not stack:
                raise RcgError(f"line {n}: unbalanced ')'")
            done = stack.pop()
            if stack:
                stack[-1].append(done)
            else:
                top = done
        else:
            if not stack:
                raise RcgError(f"line {n}: atom outside parentheses")
            stack[-1].append(tok)
    if stack or top is None:
        raise RcgError(f"line {n}: unbalanced parentheses")
    return top


def num(atom, what: str, n: int) -> float:
    if not isinstance(atom, str) or not _NUMBER.fullmatch(atom):
        raise RcgError(f"line {n}: {what} must be a number, got {atom!r}")
    return float(atom)


def integer(atom, what: str, n: int) -> int:
    if not isinstance(atom, str) or not _INT.fullmatch(atom):
        raise RcgError(f"line {n}: {what} must be an integer, got {atom!r}")
    return int(atom)


def parse_player(e, slot, n: int) -> Player:
    if not isinstance(e, list) or len(e) < 12:
        raise RcgError(f"line {n}: player {slot}: too few fields")
    head = e[0]
    if not (isinstance(head, list) and len(head) == 2 and head[0] == slot[0] and head[1] == str(slot[1])):
        raise RcgError(f"line {n}: expected player slot {slot}, got {head!r}")
    ptype = integer(e[1], "player type", n)
    state_atom = e[2]
    if not isinstance(state_atom, str) or not re.fullmatch(r"0|0x[0-9a-f]+", state_atom):
        raise RcgError(f"line {n}: player {slot}: state must be 0 or 0x-hex, got {state_atom!r}")
    x, y, vx, vy, body, neck = (num(a, "player number", n) for a in e[3:9])
    rest = e[9:]
    if len(rest) >= 2 and all(isinstance(a, str) for a in rest[:2]):  # optional pointing target
        num(rest[0], "point x", n), num(rest[1], "point y", n)
        rest = rest[2:]
    if not rest or not (isinstance(rest[0], list) and len(rest[0]) == 3 and rest[0][0] == "v"):
        raise RcgError(f"line {n}: player {slot}: (v quality width) expected")
    v = rest[0]
    if v[1] not in ("h", "l"):
        raise RcgError(f"line {n}: player {slot}: view quality must be h or l")
    view = (v[1], num(v[2], "view width", n))
    if len(rest) < 2 or not (isinstance(rest[1], list) and len(rest[1]) == 5 and rest[1][0] == "s"):
        raise RcgError(f"line {n}: player {slot}: (s stamina effort recovery capacity) expected")
    stamina = tuple(num(a, "stamina", n) for a in rest[1][1:])
    rest = rest[2:]
    if rest and isinstance(rest[0], list) and rest[0] and rest[0][0] == "f":
        rest = rest[1:]
    if len(rest) != 1 or not (isinstance(rest[0], list) and len(rest[0]) == 12 and rest[0][0] == "c"):
        raise RcgError(f"line {n}: player {slot}: (c 11 counts) must end the player")
    counts = tuple(integer(a, "count", n) for a in rest[0][1:])
    return Player(slot[0], slot[1], ptype, int(state_atom, 16), (x, y), (vx, vy), body, neck, view, stamina, counts)


def parse_rcg(text: str) -> Log:
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines = lines[:-1]
    if not lines or lines[0] != "ULG5":
        raise RcgError(f"header must be ULG5, got {lines[0] if lines else ''!r}")
    log = Log({}, [], [], [])
    last_time, last_show = -1, -1
    for n, line in enumerate(lines[1:], start=2):
        e = sexp(line, n)
        if not e or not isinstance(e[0], str):
            raise RcgError(f"line {n}: no line kind")
        kind = e[0]
        if kind in ("server_param", "player_param", "player_type"):
            if log.shows:
                raise RcgError(f"line {n}: {kind} after the first show")
            items = {}
            for item in e[1:]:
                if not (isinstance(item, list) and len(item) == 2 and all(isinstance(a, str) for a in item)):
                    raise RcgError(f"line {n}: {kind}: (name value) expected, got {item!r}")
                items[item[0]] = item[1]
            log.params[kind] = items
            continue
        if kind not in ("show", "playmode", "team"):
            raise RcgError(f"line {n}: unknown line kind {kind!r}")
        if len(e) < 2:
            raise RcgError(f"line {n}: {kind} without a time")
        time = integer(e[1], "time", n)
        if time < last_time or time < 0:
            raise RcgError(f"line {n}: time {time} after time {last_time}")
        last_time = time
        if kind == "playmode":
            if len(e) != 3 or e[2] not in PLAYMODES:
                raise RcgError(f"line {n}: (playmode T MODE) with a known mode expected")
            log.playmodes.append((time, e[2]))
        elif kind == "team":
            if len(e) not in (6, 10):
                raise RcgError(f"line {n}: (team T L R SL SR [penalties]) expected")
            log.teams.append((time, e[2], e[3], integer(e[4], "score", n), integer(e[5], "score", n)))
        else:
            if "server_param" not in log.params:
                raise RcgError(f"line {n}: show before the server_param line")
            if time <= last_show:
                raise RcgError(f"line {n}: show time {time} does not increase (last {last_show})")
            last_show = time
            if len(e) != 3 + len(SLOTS):
                raise RcgError(f"line {n}: a show needs the ball and {len(SLOTS)} player slots, has {len(e) - 3}")
            ball = e[2]
            if not (isinstance(ball, list) and len(ball) == 5 and ball[0] == ["b"]):
                raise RcgError(f"line {n}: ((b) x y vx vy) expected")
            ball_xy = tuple(num(a, "ball", n) for a in ball[1:])
            players = [parse_player(p, slot, n) for p, slot in zip(e[3:], SLOTS, strict=True)]
            log.shows.append((time, ball_xy, players))
    if "server_param" not in log.params:
        raise RcgError("no server_param line")
    return log


# ----------------------------------------------------------------------------------- episodes


@pytest.fixture(scope="module")
def episodes_2v2():
    env = make_env("2v2", max_trial_time=20)
    pol = render.random_policy(env.num_agents)
    return [render.rollout_episode(env, pol, jax.random.key(s), max_steps=MAX_STEPS) for s in (1, 2)]


@pytest.fixture(scope="module")
def episode_4v5():
    env = make_env("4v5", max_trial_time=20)
    return render.rollout_episode(env, render.random_policy(env.num_agents), jax.random.key(5), max_steps=8)


def write_and_parse(tmp_path, episodes, **kw):
    path = rcg.write_rcg(tmp_path / "e.rcg", episodes, **kw)
    return path, parse_rcg(path.read_text())


def enabled(players):
    return {(p.side, p.unum): p for p in players if p.state & rcg.STAND}


def test_rollout_records_the_show_state(episodes_2v2):
    ep = episodes_2v2[0]
    t1, p = ep.length + 1, ep.num_players
    assert ep.ball_vel.shape == (t1, 2) and ep.player_vel.shape == (t1, p, 2)
    for name in ("stamina", "effort", "recovery", "capacity", "collided_ball", "collided_player"):
        assert getattr(ep, name).shape == (t1, p), name
    assert ep.collided_ball.dtype == bool
    np.testing.assert_allclose(ep.stamina[0], EnvParams().stamina_max)


def test_recorded_velocity_is_the_stored_one():
    # rcssserver stores the velocity after the move's decay: pos[t+1] - pos[t] = vel[t+1] / decay
    env = make_env("1v0", max_trial_time=30)
    ep = render.rollout_episode(env, render.go_to_ball_and_shoot_policy(1), jax.random.key(0), max_steps=30)
    p = EnvParams()
    assert np.abs(ep.ball_vel).max() > 0.1 and np.abs(ep.player_vel).max() > 0.1
    np.testing.assert_allclose(np.diff(ep.ball, axis=0), ep.ball_vel[1:] / p.ball_decay, atol=1e-4)
    np.testing.assert_allclose(np.diff(ep.players, axis=0), ep.player_vel[1:] / p.player_decay, atol=1e-4)


@pytest.mark.parametrize("scenario", ["2v2", "4v5"])
def test_monitor_rules_accept_the_output(scenario, episodes_2v2, episode_4v5, tmp_path):
    episodes = episodes_2v2 if scenario == "2v2" else [episode_4v5]
    _, log = write_and_parse(tmp_path, episodes)
    a, d = episodes[0].num_offense, episodes[0].num_defense
    want = {("l", u) for u in OFFENSE_UNUMS[:a]} | {("r", u) for u in DEFENSE_UNUMS[:d]}
    assert len(log.shows) == sum(ep.length + 1 for ep in episodes)
    for _, _, players in log.shows:
        assert set(enabled(players)) == want
        for pl in players:
            assert pl.type == 0 and pl.neck == 0.0 and pl.view == ("h", 90.0) and pl.counts == (0,) * 11
            if (pl.side, pl.unum) not in want:  # rcssserver's Player::disable placement, at rest
                sign = 1 if pl.side == "l" else -1
                assert pl.state == rcg.DISABLE
                assert pl.pos == (-3.0 * pl.unum * sign, -37.0) and pl.vel == (0.0, 0.0) and pl.body == 0.0
                assert pl.stamina == (8000.0, 1.0, 1.0, 130600.0)
    sp = log.params["server_param"]
    assert float(sp["goal_width"]) == pytest.approx(14.02) and float(sp["ball_size"]) == 0.085
    assert sp["game_log_version"] == "5" and log.params["player_type"]["id"] == "0"


def test_round_trip_positions_goalie_and_counter(episodes_2v2, tmp_path):
    _, log = write_and_parse(tmp_path, episodes_2v2)
    frames = [(ep, f) for ep in episodes_2v2 for f in range(ep.length + 1)]
    times = [t for t, _, _ in log.shows]
    assert times == list(range(len(frames)))  # one counter, +1 per cycle, across both episodes
    pos_tol = rcg.POS_PREC / 2 + 1e-5
    order = [("l", u) for u in OFFENSE_UNUMS[:2]] + [("r", u) for u in DEFENSE_UNUMS[:2]]  # episode player order
    for (_, ball, players), (ep, f) in zip(log.shows, frames, strict=True):
        np.testing.assert_allclose(ball[:2], ep.ball[f], atol=pos_tol, rtol=0)
        np.testing.assert_allclose(ball[2:], ep.ball_vel[f], atol=pos_tol, rtol=0)
        on = enabled(players)
        for i, slot in enumerate(order):
            pl = on[slot]
            np.testing.assert_allclose(pl.pos, ep.players[f, i], atol=pos_tol, rtol=0)
            np.testing.assert_allclose(pl.vel, ep.player_vel[f, i], atol=pos_tol, rtol=0)
            diff = (pl.body - math.degrees(float(ep.body[f, i])) + 180.0) % 360.0 - 180.0
            assert abs(diff) <= rcg.DIR_PREC / 2 + 1e-3 and -180.0 <= pl.body <= 180.0
            want = (ep.stamina[f, i], ep.effort[f, i], ep.recovery[f, i], ep.capacity[f, i])
            np.testing.assert_allclose(pl.stamina, want, rtol=1e-5)
            assert bool(pl.state & rcg.GOALIE) == (slot == ("r", 1)), slot  # the goalkeeper only
            assert bool(pl.state & rcg.BALL_COLLIDE) == bool(ep.collided_ball[f, i])
            assert bool(pl.state & rcg.PLAYER_COLLIDE) == bool(ep.collided_player[f, i])
    # play_on at each episode's first frame, its outcome's mode at its last
    first, want_modes = 0, []
    for ep in episodes_2v2:
        last = first + ep.length
        want_modes += [(first, "play_on"), (last, rcg.end_playmode(ep))]
        first = last + 1
    assert log.playmodes == want_modes
    assert log.teams == [(0, "HFO_offense", "HFO_defense", 0, 0)]


def test_goal_raises_the_left_score_and_names_are_checked(episodes_2v2, tmp_path):
    goal = dataclasses.replace(episodes_2v2[0], outcome=GOAL)
    _, log = write_and_parse(tmp_path, [goal, goal], team_names=("blue", "red"), start_time=7)
    assert log.shows[0][0] == 7
    end1, end2 = 7 + goal.length, 7 + 2 * goal.length + 1
    assert log.teams == [(7, "blue", "red", 0, 0), (end1, "blue", "red", 1, 0), (end2, "blue", "red", 2, 0)]
    assert (end1, "goal_l") in log.playmodes and (end1 + 1, "play_on") in log.playmodes
    for bad in [("a b", "c"), ("same", "same"), ("x",), ("null", "y")]:
        with pytest.raises(ValueError, match="team"):
            rcg.write_rcg(tmp_path / "bad.rcg", [goal], team_names=bad)
    assert not (tmp_path / "bad.rcg").exists()


def test_end_playmodes(episodes_2v2):
    ep = episodes_2v2[0]
    assert rcg.end_playmode(dataclasses.replace(ep, outcome=GOAL)) == "goal_l"
    for ball, mode in [((53.0, 0.0), "goal_kick_r"), ((30.0, -34.5), "kick_in_r"), ((-0.5, 3.0), "free_kick_r")]:
        b = ep.ball.copy()
        b[-2] = ball
        assert rcg.end_playmode(dataclasses.replace(ep, outcome=OUT_OF_BOUNDS, ball=b)) == mode


def test_old_episodes_without_the_new_fields_still_write(episodes_2v2, tmp_path):
    ep = episodes_2v2[0]
    old = render.Episode(
        scenario=ep.scenario, ball=ep.ball, players=ep.players, body=ep.body, actions=ep.actions,
        rewards=ep.rewards, outcome=ep.outcome, length=ep.length, num_offense=ep.num_offense,
        num_defense=ep.num_defense,
    )  # fmt: skip
    _, log = write_and_parse(tmp_path, [old])
    pl = enabled(log.shows[-1][2])[("l", 11)]
    assert pl.vel == (0.0, 0.0) and pl.stamina == (8000.0, 1.0, 1.0, 130600.0)


def test_bad_input_is_refused(episodes_2v2, tmp_path):
    with pytest.raises(ValueError, match="no episodes"):
        rcg.write_rcg(tmp_path / "e.rcg", [])
    nan = dataclasses.replace(episodes_2v2[0], ball=episodes_2v2[0].ball * np.nan)
    with pytest.raises(ValueError, match="not finite"):
        rcg.write_rcg(tmp_path / "e.rcg", [nan])
    with pytest.raises(ValueError, match="non-finite"):
        rcg.format_number(float("inf"))
    assert rcg.format_number(-0.00004, rcg.POS_PREC) == "0" and rcg.format_number(12.34567, rcg.POS_PREC) == "12.3457"


def test_write_is_atomic(episodes_2v2, tmp_path):
    path = tmp_path / "e.rcg"
    path.write_text("old")
    rcg.write_rcg(path, episodes_2v2[:1])
    assert path.read_text().startswith("ULG5\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.rcg"]  # no temporary file left


# ----------------------------------------------------------------------------------- reader rejects


@pytest.fixture(scope="module")
def good_text(episodes_2v2, tmp_path_factory):
    path = rcg.write_rcg(tmp_path_factory.mktemp("rcg") / "good.rcg", episodes_2v2)
    return path.read_text()


BAD_HEADERS = ("ULG4", "ULG", "ulg5", "ULG5 ")
MUTATIONS = (
    "missing player slot",
    "non-increasing time",
    "field out of place",
    "wrong field count",
    "stamina without capacity",
    "unknown playmode",
    "missing parameters",
    *(f"bad header {h!r}" for h in BAD_HEADERS),
)


def mutate(text: str, case: str) -> str:
    """``text`` (a good log) broken in one way the monitors do not accept."""
    lines = text.split("\n")
    i = next(k for k, line in enumerate(lines) if line.startswith("(show "))
    show = lines[i]
    if case.startswith("bad header"):
        return "\n".join([BAD_HEADERS[[f"bad header {h!r}" for h in BAD_HEADERS].index(case)], *lines[1:]])
    if case == "unknown playmode":
        return text.replace("play_on", "playing", 1)
    if case == "missing parameters":
        return "\n".join([lines[0], *lines[i - 2 :]])
    if case == "non-increasing time":
        return "\n".join([*lines[: i + 1], lines[i + 1].replace("(show 1 ", "(show 0 ", 1), *lines[i + 2 :]])
    if case == "missing player slot":
        slot = re.search(r" \(\(l 3\)[^()]*(\([^()]*\) ?)*\)", show)
        assert slot is not None
        broken = show.replace(slot.group(0), "", 1)
    elif case == "field out of place":
        broken = re.sub(r"(\(v h 90\)) (\(s [^()]*\))", r"\2 \1", show, count=1)
    elif case == "wrong field count":
        broken = re.sub(r"(\(\(l 1\) \S+ \S+) \S+", r"\1", show, count=1)  # one number fewer
    else:  # stamina without capacity (the v4 form)
        broken = re.sub(r"\(s (\S+) (\S+) (\S+) \S+\)", r"(s \1 \2 \3)", show, count=1)
    assert broken != show
    return "\n".join([*lines[:i], broken, *lines[i + 1 :]])


def test_reader_accepts_the_good_file(good_text):
    log = parse_rcg(good_text)
    assert len(log.shows) > 2


@pytest.mark.parametrize("case", MUTATIONS)
def test_reader_rejects(case, good_text):
    with pytest.raises(RcgError):
        parse_rcg(mutate(good_text, case))


# ----------------------------------------------------------------------------------- command line


def test_render_rcg_alone_draws_no_picture(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    main(["render", "--scenario", "1v0", "--sim", "calibrated", "--policy", "random", "--rcg", "out.rcg"])
    assert "wrote out.rcg" in capsys.readouterr().out
    log = parse_rcg((tmp_path / "out.rcg").read_text())
    assert set(enabled(log.shows[0][2])) == {("l", 11)}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.rcg"]  # no episode.png


def test_rcg_paths_checked_before_the_work(tmp_path):
    for argv in (
        ["render", "--scenario", "1v0", "--rcg", str(tmp_path / "out.txt")],
        ["eval", "--scenario", "1v0", "--episodes", "2", "--rcg", str(tmp_path / "replay")],
    ):
        with pytest.raises(SystemExit, match=r"must end in \.rcg"):
            main(argv)
    with pytest.raises(SystemExit, match="rcg-episodes"):
        main(["eval", "--scenario", "1v0", "--rcg", str(tmp_path / "r.rcg"), "--rcg-episodes", "0"])


def test_eval_writes_replays_of_the_policy(tmp_path, capsys):
    out = tmp_path / "replay.rcg"
    main(["eval", "--scenario", "1v0", "--sim", "calibrated", "--policy", "random", "--episodes", "2", "--lanes", "2",
          "--rcg", str(out), "--rcg-episodes", "2"])  # fmt: skip
    assert f"wrote {out}: 1v0 random, 2 episodes" in capsys.readouterr().out
    log = parse_rcg(out.read_text())
    assert [t for t, _, _ in log.shows] == list(range(len(log.shows)))
    assert [m for _, m in log.playmodes].count("play_on") == 2
