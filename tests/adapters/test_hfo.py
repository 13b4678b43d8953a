"""The mapping between the real HFO server and this simulator (dcdac_jax/adapters/hfo.py): HFO's
feature vectors recorded from real runs decode to worlds whose observation here is HFO's own
vector, field by field; decoding inverts this simulator's observation; the 12 actions become the
HFO commands the docs name (hand-worked targets); the pass goes to the teammate the pass search
picks."""

from __future__ import annotations

import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dcdac_jax.adapters import hfo as bridge
from dcdac_jax.soccer import make_env, skills
from dcdac_jax.soccer.actions import AUTOPASS, GO_TO_BALL, MOVE, SHOOT, attack_context, attacker_commands, kick_options
from dcdac_jax.soccer.observe import observe
from dcdac_jax.soccer.params import OFFENSE_UNUMS
from dcdac_jax.soccer.physics import DASH, KICK, NONE, TURN

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "hfo"


def _played_states(name: str, cycles: int, seed: int = 0):
    """States of one lane after ``cycles`` cycles of GO_TO_BALL / random moves (players spread out)."""
    env = make_env(name)
    obs, state = env.reset(jax.random.key(seed))
    step = jax.jit(env.step)
    out = []
    for t in range(cycles):
        k = jax.random.fold_in(jax.random.key(seed + 1), t)
        act = jnp.where(jax.random.uniform(k, (env.num_agents,)) < 0.5, GO_TO_BALL, t % 8).astype(jnp.int32)
        obs, state, *_ = step(k, state, act)
        out.append(state)
    return env, out


OBSERVE = jax.jit(observe, static_argnums=2)
KICK_OPTIONS = jax.jit(kick_options, static_argnums=2)


def _features(state, env, i: int) -> np.ndarray:
    """The HFO feature vector this simulator writes for attacker ``i`` (its observation + the flag)."""
    obs = np.asarray(OBSERVE(state, env.default_params, env.scenario))[i]
    return np.concatenate([obs, [-1.0]]).astype(np.float32)


def test_feature_size_and_observation_take_the_last_flag_off():
    sc = make_env("4v5").scenario
    assert bridge.feature_size(sc) == 58 + 9 * 8 + 1 == sc.obs_dim + 1
    f = np.arange(bridge.feature_size(sc), dtype=np.float32)
    np.testing.assert_array_equal(bridge.observation(f, sc), f[:-1])
    with pytest.raises(ValueError, match=r"expected \(131,\).*--defense-npcs 5"):
        bridge.observation(f[:-3], sc)


@pytest.mark.parametrize("name", ["2v2", pytest.param("4v5", marks=pytest.mark.slow)])  # 2v2 by default
def test_decoding_inverts_the_observation(name):
    env, states = _played_states(name, 12)
    sc, params = env.scenario, env.default_params
    worst = 0.0
    for state in states[4::4]:
        for i in range(sc.num_offense):
            err = bridge.observation_error(_features(state, env, i), OFFENSE_UNUMS[i], sc, params)
            worst = max(worst, float(err.max()))
            world = bridge.decode(_features(state, env, i), sc, params)
            np.testing.assert_allclose(world.self_pos, state.player_pos[i], atol=2e-3)
            np.testing.assert_allclose(world.ball_pos, state.ball_pos, atol=2e-3)
            assert abs(math.remainder(world.self_body - float(state.player_body[i]), 2 * math.pi)) < 1e-4
    assert worst < 1e-4


def test_roster_index_follows_hfo_uniform_numbers():
    sc = make_env("4v5").scenario
    assert [bridge.roster_index(u, sc) for u in (11, 7, 8, 9)] == [0, 1, 2, 3]
    with pytest.raises(ValueError, match="uniform number 5"):
        bridge.roster_index(5, sc)


def _world(**kw):
    base = dict(self_pos=np.array([10.0, 0.0]), self_body=0.0, self_vel=np.zeros(2), stamina=8000.0,
                collided_ball=False, collided_player=False, kickable=False, ball_pos=np.array([12.0, 0.0]),
                ball_vel=np.zeros(2), mates={}, opps={})  # fmt: skip
    return bridge.World(**{**base, **kw})


def test_directions_become_move_to_or_dribble_to_points_in_hfo_coordinates():
    params = make_env("2v2").default_params
    norm = lambda x, y: (2 * (x + 5.25) / 63.0 - 1, 2 * (y + 37.4) / 74.8 - 1)  # HFO's normalizedX/YPos
    cmd, args = bridge.hfo_command(0, _world(), None, params)  # east, no ball: run 20 m
    assert cmd == bridge.HFO_ACTIONS["MOVE_TO"]
    np.testing.assert_allclose(args, norm(30.0, 0.0), atol=1e-6)
    cmd, args = bridge.hfo_command(3, _world(kickable=True), None, params)  # north-west with the ball: dribble 10 m
    assert cmd == bridge.HFO_ACTIONS["DRIBBLE_TO"]
    np.testing.assert_allclose(args, norm(10.0 - 10 / math.sqrt(2), 10 / math.sqrt(2)), atol=1e-6)
    # south (-y) from y = -30: only 7.4 m to HFO's edge at -37.4, the direction kept
    cmd, args = bridge.hfo_command(6, _world(self_pos=np.array([40.0, -30.0])), None, params)
    np.testing.assert_allclose(args, norm(40.0, -37.4), atol=1e-6)
    # north-east from near the corner: the nearer edge (x = 57.75) shortens both components alike
    _, args = bridge.hfo_command(1, _world(self_pos=np.array([55.0, 0.0])), None, params)
    np.testing.assert_allclose(args, norm(57.75, 2.75), atol=1e-6)


def test_kicks_passes_and_the_named_actions():
    params = make_env("2v2").default_params
    A = bridge.HFO_ACTIONS
    kick = bridge.KickTargets(shot=np.array([52.5, -6.0]), receiver=7)
    assert bridge.hfo_command(AUTOPASS, _world(kickable=True), kick, params) == (A["PASS"], (7.0,))
    no_mate = bridge.KickTargets(shot=kick.shot, receiver=None)
    assert bridge.hfo_command(AUTOPASS, _world(kickable=True), no_mate, params) == (A["NOOP"], ())
    assert bridge.hfo_command(AUTOPASS, _world(), kick, params) == (A["NOOP"], ())  # the simulator's kick fault
    # SHOOT: HFO's KICK_TO the shot search's goal-mouth point at 3 m/cycle (x 52.5 -> 2 * 57.75 / 63 - 1)
    cmd, args = bridge.hfo_command(SHOOT, _world(kickable=True), kick, params)
    assert cmd == A["KICK_TO"]
    np.testing.assert_allclose(args, (2 * 57.75 / 63 - 1, 2 * 31.4 / 74.8 - 1, 3.0), atol=1e-6)
    assert bridge.hfo_command(SHOOT, _world(), kick, params) == (A["NOOP"], ())
    assert bridge.hfo_command(MOVE, _world(), None, params) == (A["MOVE"], ())
    assert bridge.hfo_command(GO_TO_BALL, _world(), None, params) == (A["GO_TO_BALL"], ())
    with pytest.raises(ValueError, match="12 high-level actions"):
        bridge.hfo_command(12, _world(), None, params)


def test_the_kick_targets_are_the_simulators_shot_and_pass_search():
    env, states = _played_states("4v5", 30, seed=3)
    sc, params = env.scenario, env.default_params
    checked = 0
    for state in states:
        near = np.asarray(state.player_pos[: sc.num_offense] - state.ball_pos)
        passer = int(np.argmin(np.linalg.norm(near, axis=-1)))
        (shot, _, _), (receiver, _, _, _, score) = KICK_OPTIONS(state, params, sc)
        world = bridge.decode(_features(state, env, passer), sc, params)
        got = bridge.kick_targets(world, OFFENSE_UNUMS[passer], sc, params)
        # the decoded world lists only players with x > 0: compare where every player is listed
        if bool(np.all(np.asarray(state.player_pos)[:, 0] > 0)):
            assert got.receiver == (OFFENSE_UNUMS[int(receiver)] if bool(np.isfinite(score)) else None)
            np.testing.assert_allclose(got.shot, shot, atol=0.05)
            checked += 1
    assert checked >= 10


@pytest.mark.parametrize("path", sorted(FIXTURES.glob("*.npz")), ids=lambda p: p.stem)
def test_real_hfo_features_are_this_simulators_observation_of_the_world_they_describe(path):
    """Recorded from real HFO runs (``experiments/hfo/transfer.py --record``): agent 0's first cycles."""
    rec = np.load(path)
    env = make_env(str(rec["scenario"]))
    sc, params = env.scenario, env.default_params
    unum = int(rec["unum"])
    errs = np.stack([bridge.observation_error(f, unum, sc, params) for f in rec["features"]])
    assert len(errs) >= 50
    kick = 12  # HFO's own kickable test (its world model), compared apart
    if bool(rec["fullstate"]):
        # every field of every cycle: the self position (over-determined by 11 landmarks), the ball and
        # every listed player decoded, then observed here, give HFO's own vector back
        checked = np.delete(errs, kick, axis=1)
    else:
        # HFO's partial view marks what it has not seen (ball, players, velocities) as invalid, which
        # this fully observed simulator never does: the self-localisation fields (self, 11 landmarks,
        # the four lines) are compared
        checked = np.delete(errs[:, :50], kick, axis=1)
    assert float(checked.max()) < 1e-3, np.unravel_index(np.argmax(checked), checked.shape)
    assert float(np.mean(errs[:, kick] > 0)) < 0.05
    # the recorded commands are those of the mapping for the recorded actions
    for f, a, c in zip(rec["features"], rec["action"], rec["command"], strict=True):
        if int(a) not in (AUTOPASS, SHOOT):
            assert bridge.hfo_command(int(a), bridge.decode(f, sc, params), None, params)[0] == int(c)


@pytest.mark.slow  # transfer.py --actions simulator, an experiment mode; the default --actions hfo is tested above
def test_simulator_commands_are_the_skills_low_level_commands_in_hfo_units():
    env, states = _played_states("2v2", 16, seed=5)
    sc, params = env.scenario, env.default_params
    kinds = {bridge.HFO_ACTIONS["DASH"]: DASH, bridge.HFO_ACTIONS["TURN"]: TURN, bridge.HFO_ACTIONS["KICK"]: KICK}
    seen = set()
    for state in states[::3]:
        icpt_pts, icpt_cyc = skills.intercept_all(state, params)
        ctx = attack_context(state, icpt_cyc, params, sc)
        for action in (0, 3, MOVE, GO_TO_BALL, SHOOT):
            want, _ = attacker_commands(state, jnp.full((2,), action), icpt_pts, icpt_cyc, ctx, params, sc)
            for i in range(sc.num_offense):
                world = bridge.decode(_features(state, env, i), sc, params)
                cmd, args = bridge.simulator_command(action, world, OFFENSE_UNUMS[i], sc, params)
                kind = kinds.get(cmd, NONE)
                assert kind == int(want.kind[i])
                seen.add(kind)
                if kind == TURN:  # HFO's TURN is the angle turned: this simulator's moment over the inertia
                    speed = float(jnp.linalg.norm(state.player_vel[i]))
                    turned = float(jnp.clip(want.power[i], -math.pi, math.pi)) / (1 + params.inertia_moment * speed)
                    np.testing.assert_allclose(args, [math.degrees(turned)], atol=0.05)
                elif kind in (DASH, KICK):
                    np.testing.assert_allclose(args, [float(want.power[i]), math.degrees(float(want.direction[i]))],
                                               atol=0.05)  # fmt: skip
    assert {DASH, TURN} <= seen
