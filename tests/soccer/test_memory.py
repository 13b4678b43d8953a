"""An HFO attacker's world model (``EnvParams.perception = "hfo"``, soccer.memory): hand-worked
cases of the view cone, the neck, the view width, memory aging and forgetting, and what the
observation shows of them."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dcdac_jax.soccer import make_env, memory, perception
from dcdac_jax.soccer.env import reset_state
from dcdac_jax.soccer.observe import observe

ENV = make_env("1v1", perception="hfo")
P = ENV.default_params
SC = ENV.scenario
LOOK = jax.jit(lambda mem, s: memory.look(mem, s, P, SC))  # one program for every cycle of every test
OBSERVE = jax.jit(lambda s: observe(s, P, SC))


def test_the_view_cone_and_the_visible_distance():
    me, face = jnp.array([[0.0, 0.0]]), jnp.array([0.0])
    width = jnp.array([60.0])  # a 60-degree cone: 30 degrees either side of the face
    at = lambda deg, d: [d * math.cos(math.radians(deg)), d * math.sin(math.radians(deg))]
    targets = jnp.array([at(180, 10), at(29, 10), at(31, 10), at(-29.5, 30), at(170, 2.9), at(170, 3.1)])
    got = np.asarray(memory.in_view(me, face, width, targets, P))[0]
    # behind: no; just inside: yes; just outside: no; inside on the other side: yes;
    # behind within visible_distance (3 m): sensed; behind just beyond it: no
    assert got.tolist() == [False, True, False, True, True, False]


def test_the_neck_turns_the_face_to_the_ball_within_90_degrees():
    me, body = jnp.zeros((2, 2)), jnp.zeros(2)
    ball = jnp.array([[10.0 * math.cos(math.radians(30)), 10.0 * math.sin(math.radians(30))],
                      [10.0 * math.cos(math.radians(120)), 10.0 * math.sin(math.radians(120))]])  # fmt: skip
    face = np.degrees(np.asarray(memory.face_direction(me, body, ball, P)))
    np.testing.assert_allclose(face, [30.0, 90.0], atol=1e-4)  # the second clipped at the neck's 90


def test_the_view_width_follows_the_believed_ball_distance():
    me = jnp.zeros((4, 2))
    ball = jnp.array([[25.0, 0.0], [15.0, 0.0], [5.0, 0.0], [5.0, 0.0]])
    count = jnp.array([0, 0, 0, P.ball_vel_count_thr])  # the last one has lost the ball
    width, period = memory.view_width(me, ball, count, P, time=1)
    assert np.asarray(width).tolist() == [180.0, 90.0, 45.0, 180.0]  # rcssserver's visible_angle 90 x 2, 1, 0.5
    assert np.asarray(period).tolist() == [3, 2, 1, 3]
    # near the ball: View_Synch's one normal cycle in three, the others narrow
    near = [float(memory.view_width(me[:1], ball[2:3], count[2:3], P, time=t)[0][0]) for t in range(6)]
    assert near == [90.0, 45.0, 45.0, 90.0, 45.0, 45.0]


def _scene(defender_xy, ball_xy=(20.0, 0.0)):
    """1v1: the attacker at (10, 0) facing +x, the ball ahead, the goalie at ``defender_xy``."""
    s = reset_state(jax.random.key(0), P, SC)
    s = s.replace(player_pos=jnp.array([[10.0, 0.0], defender_xy]), player_body=jnp.zeros(2),
                  ball_pos=jnp.array(ball_xy), ball_vel=jnp.zeros(2))  # fmt: skip
    s = s.replace(memory=memory.initial(s, P, SC))
    assert int(s.memory.count[0, 1]) > P.player_pos_count_thr and int(s.memory.ball_count[0]) == 0
    return s.replace(memory=LOOK(s.memory, s))  # time 0: a see cycle of every width


def test_a_player_seen_is_placed_where_rcssserver_quantises_it():
    s = _scene((22.0, 1.0))  # 12.04 m ahead, inside the narrow cone: seen at the first look
    want = perception.seen_positions(s.player_pos[:1], s.memory.face, s.player_pos, P)[0, 1]
    assert int(s.memory.count[0, 1]) == 0
    np.testing.assert_allclose(np.asarray(s.memory.pos[0, 1]), np.asarray(want), atol=1e-6)
    err = float(jnp.linalg.norm(s.memory.pos[0, 1] - s.player_pos[1]))
    assert 0.0 < err < 0.05 * 12.04  # quantised on a log scale: off, by at most ~5% of the distance


def test_a_player_behind_ages_and_is_forgotten_after_30_cycles():
    s = _scene((5.0, 0.5))  # 5 m behind the attacker, which faces the ball ahead
    assert int(s.memory.count[0, 1]) > P.player_pos_count_thr  # never seen
    # seen once: move it in front, look; then behind again, where it is not seen
    s = s.replace(player_pos=s.player_pos.at[1].set(jnp.array([15.0, 0.5])), time=jnp.int32(1))
    s = s.replace(memory=LOOK(s.memory, s))
    last_seen = np.asarray(s.memory.pos[0, 1])
    assert int(s.memory.count[0, 1]) == 0
    s = s.replace(player_pos=s.player_pos.at[1].set(jnp.array([5.0, 0.5])))
    counts, listed = [], []
    for t in range(2, 2 + P.player_pos_count_thr + 1):
        s = s.replace(time=jnp.int32(t), memory=LOOK(s.memory, s))
        counts.append(int(s.memory.count[0, 1]))
        obs = OBSERVE(s)[0]
        listed.append(float(obs[58 + 8]) != -1.0)  # the opponent's uniform-number slot (-1: none listed)
        np.testing.assert_array_equal(np.asarray(s.memory.pos[0, 1]), last_seen)  # kept where last seen
    assert counts == list(range(1, P.player_pos_count_thr + 2))
    # listed while its count is below 30, at the remembered position; forgotten from then on
    assert listed == [c < P.player_pos_count_thr for c in counts]


def test_an_unseen_ball_moves_on_and_its_features_turn_invalid():
    s = _scene((30.0, 0.0), ball_xy=(12.0, 0.0))
    s = s.replace(ball_vel=jnp.array([0.5, 0.0]))
    s = s.replace(time=jnp.int32(1), memory=LOOK(s.memory, s))  # seen: velocity known
    assert int(s.memory.ball_count[0]) == 0
    # the ball jumps behind the attacker (out of view, beyond 3 m): the picture dead-reckons
    s = s.replace(ball_pos=jnp.array([2.0, 0.0]))
    pos0, vel0 = np.asarray(s.memory.ball_pos[0]), np.asarray(s.memory.ball_vel[0])
    flags = []
    for t in range(2, 2 + P.ball_rpos_count_thr + 1):
        s = s.replace(time=jnp.int32(t), memory=LOOK(s.memory, s))
        flags.append(float(OBSERVE(s)[0, 50]))
    k = P.ball_rpos_count_thr + 1
    want = pos0 + vel0 * sum(0.94**i for i in range(k))  # each cycle pos += vel, vel *= ball_decay
    np.testing.assert_allclose(np.asarray(s.memory.ball_pos[0]), want, rtol=1e-5)
    # valid (+1) while the count is below 5, then -1 with zeros
    assert flags == [1.0] * (P.ball_rpos_count_thr - 1) + [-1.0, -1.0]
    assert np.all(np.asarray(OBSERVE(s)[0, 51:54]) == 0.0)


def test_the_step_keeps_the_memory_and_exact_perception_has_none():
    obs, s = ENV.reset(jax.random.key(3))
    assert s.memory is not None and make_env("1v1").reset(jax.random.key(3))[1].memory is None
    step = jax.jit(ENV.step)
    for i in range(5):
        obs, s, *_ = step(jax.random.key(i), s, jnp.array([10]))
    assert s.memory.pos.shape == (1, 2, 2) and int(s.memory.count[0, 0]) == 0  # itself: always known
    assert obs.shape == (1, ENV.obs_dim) and bool(jnp.all(jnp.abs(obs) <= 1.0))


def test_a_bad_perception_is_refused():
    with pytest.raises(ValueError, match="perception"):
        make_env("2v2", perception="fullstate")


def test_a_scanning_neck_looks_where_the_picture_is_oldest():
    me, body, width = jnp.zeros((1, 2)), jnp.zeros(1), jnp.array([60.0])
    at = lambda deg, d: [d * math.cos(math.radians(deg)), d * math.sin(math.radians(deg))]
    pos = jnp.array([[[0.0, 0.0], at(62, 10), at(-58, 10), at(-62, 10)]])
    # seen 20 cycles ago on the left of +60, 5 and 7 cycles ago near -60: the +60 view holds 20, the -60 one 12
    count = jnp.array([[0, 20, 5, 7]])
    face = float(np.degrees(memory.scan_direction(me, body, width, pos, count, P)[0]))
    assert face == pytest.approx(60.0, abs=1e-4)
    # a player within the visible distance is sensed anyway: it does not draw the neck
    near = pos.at[0, 1].set(jnp.array(at(62, 2.0)))
    face = float(np.degrees(memory.scan_direction(me, body, width, near, count, P)[0]))
    assert face == pytest.approx(-60.0, abs=1e-4)


def test_a_recorded_hfo_game_is_seen_as_hfos_agents_see_it_in_distribution():
    """A real HFO game (tests/fixtures/views/view_2v2.npz: where the offense agents of a 40-trial run
    without --fullstate looked, cycle by cycle, from the server's game log) replayed through the
    model with the server's true world and the agents' own bodies. Tolerances: each view width's
    share of the cycles within 0.06 of the recorded one, the mean neck angle within 10 degrees.
    Per cycle the neck's scan is not predicted (about a quarter of the faces within 30 degrees)."""
    import importlib.util
    import json
    from pathlib import Path

    root = Path(__file__).parents[2]
    spec = importlib.util.spec_from_file_location("view_fidelity", root / "experiments/hfo/view_fidelity.py")
    assert spec is not None and spec.loader is not None
    vf = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(vf)
    fixture = dict(np.load(root / "tests/fixtures/views/view_2v2.npz"))
    s = vf.summary(vf.replay(fixture))
    assert s["cycles"] == 3000
    for width, (real, model) in s["view_shares"].items():
        assert abs(real - model) <= 0.06, (width, real, model)
    real, model = s["neck_abs_mean"]
    assert abs(real - model) <= 10.0
    # the model's picture of the defenders against HFO's own, measured in the server (an agent's
    # features matched to the .rcg's truth, experiments/hfo/perception.py): how often each
    # defender is listed within 0.05, its median error within 0.3 m
    hfo = json.loads((root / "experiments/results/hfo/agent2d-dribble/perception/2v2-no-fullstate.json").read_text())
    for name in ("goalie", "field"):
        measured = hfo["defenders"][f"{name}, all"]
        assert abs(s[f"{name}_picture"]["listed_share"] - measured["sightings"] / hfo["matched"]) <= 0.05, name
        assert abs(s[f"{name}_picture"]["error_median_m"] - measured["error_median_m"]) <= 0.3, name
