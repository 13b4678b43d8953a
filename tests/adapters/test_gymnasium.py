"""The Gymnasium adapters (dcdac_jax/adapters/gymnasium.py): ``check_env`` on the single-agent env,
the vector env's spaces, same-step auto-reset and seeding, both against the simulator."""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402
from gymnasium.vector import AutoresetMode  # noqa: E402

from dcdac_jax.adapters.gymnasium import (  # noqa: E402
    HFOSingleAgentEnv,
    HFOVectorEnv,
    make_single_agent_env,
    make_vector_env,
    register_gymnasium,
)
from dcdac_jax.soccer import make  # noqa: E402
from dcdac_jax.soccer.observe import observe  # noqa: E402

SHORT = dict(max_trial_time=40, max_untouched_time=15)  # random attackers end episodes within tens of cycles
LANES = 4


def no_warnings(fn, *args, **kwargs):
    """``fn(...)``, asserting it warned about nothing."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = fn(*args, **kwargs)
    assert [str(w.message) for w in caught] == []
    return out


# ------------------------------------------------------------------------------ single agent


@pytest.mark.parametrize("scenario", ["HFO-1v0-v0", "HFO-1v1-v0"])
def test_check_env_passes_without_warnings(scenario):
    ids = register_gymnasium()
    gid = f"dcdac/{scenario}"
    assert gid in ids and register_gymnasium() == ids  # a second call is harmless
    env = no_warnings(gymnasium.make, gid, render_mode="rgb_array", **SHORT)
    assert isinstance(env.unwrapped, HFOSingleAgentEnv) and env.unwrapped.metadata["name"] == scenario
    no_warnings(check_env, env.unwrapped)  # the spec lets it check render modes and close too


def test_single_agent_episode_equals_the_simulator():
    """Terminated / truncated / rewards / infos as ``Env.step_env`` returns them, under the
    documented key schedule; the episode does not auto-reset."""
    env = make_single_agent_env("HFO-1v1-v0", **SHORT)
    assert env.observation_space == gymnasium.spaces.Box(-1, 1, (env.hfo.obs_dim,), np.float32)
    assert env.action_space == gymnasium.spaces.Discrete(12)
    sim = make("1v1", **SHORT)
    ref_step = jax.jit(lambda k, s, a: sim.step_env(k, s, a))
    rng = np.random.default_rng(1)
    ended = {"terminated": 0, "truncated": 0}
    for seed in range(6):
        obs, info = env.reset(seed=seed)
        key, k = jax.random.split(jax.random.key(seed))
        ref_obs, state = sim.reset(k)
        np.testing.assert_allclose(obs, ref_obs[0], rtol=1e-6, atol=1e-6)
        for t in range(1, SHORT["max_trial_time"] + 1):
            a = int(rng.integers(12))
            obs, rew, term, trunc, info = env.step(a)
            key, k = jax.random.split(key)
            ref_obs, state, ref_rew, ref_term, ref_trunc, ref_info = ref_step(k, state, jnp.array([a], jnp.int32))
            np.testing.assert_allclose(obs, ref_obs[0], rtol=1e-5, atol=1e-6)
            assert obs.dtype == np.float32 and obs in env.observation_space
            assert rew == pytest.approx(float(ref_rew[0]), rel=1e-6, abs=1e-6)
            assert (term, trunc) == (bool(ref_term), bool(ref_trunc))
            assert info == {
                "outcome": int(ref_info["outcome"]),
                "episode_length": t,
                "kick_fault": bool(ref_info["kick_fault"][0]),
            }
            if term or trunc:
                ended["terminated" if term else "truncated"] += 1
                break
        assert term or trunc
        with pytest.raises(gymnasium.error.ResetNeeded):
            env.step(0)
    assert ended["terminated"] > 0  # (max_untouched_time and the other referee outcomes)


def test_single_agent_env_refuses_teams_and_bad_actions():
    with pytest.raises(ValueError, match="one"):
        HFOSingleAgentEnv("HFO-2v2-v0")
    env = HFOSingleAgentEnv("1v0", **SHORT)
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step(0)
    env.reset(seed=0)
    for bad in (12, -1, 1.5):
        with pytest.raises(ValueError):
            env.step(bad)


def test_truncation_by_the_clock():
    env = make_single_agent_env("HFO-1v0-v0", max_trial_time=5, max_untouched_time=100)
    env.reset(seed=3)
    out = [env.step(9)[2:4] for _ in range(5)]  # MOVE: the attacker goes for the ball
    assert out == [(False, False)] * 4 + [(False, True)]


# ------------------------------------------------------------------------------------ vector


@pytest.fixture(scope="module")
def venv():
    return make_vector_env("HFO-2v2-v0", LANES, deterministic_mode=True, **SHORT)


def test_vector_spaces_and_metadata(venv):
    assert venv.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    assert venv.metadata["name"] == "HFO-2v2-v0" and venv.num_envs == LANES
    d = venv.hfo.obs_dim
    assert venv.single_observation_space == gymnasium.spaces.Box(-1, 1, (2, d), np.float32)
    assert venv.single_action_space == gymnasium.spaces.MultiDiscrete([12, 12])
    assert venv.observation_space.shape == (LANES, 2, d) and venv.observation_space.dtype == np.float32
    assert venv.action_space.shape == (LANES, 2)


def test_vector_same_step_autoreset(venv):
    """Every output in its space; a lane that ends returns its fresh episode's first observation,
    ``final_obs`` the terminal one (the simulator's ``step_env`` from the same state: in
    deterministic mode the step does not depend on its key), and its next step is cycle 1."""
    sim = venv.hfo
    ref_step = jax.jit(jax.vmap(lambda k, s, a: sim.step_env(k, s, a)))
    ref_obs_of = jax.jit(jax.vmap(lambda s: observe(s, sim.default_params, sim.scenario)))
    obs, info = venv.reset(seed=0)
    assert info == {} and obs in venv.observation_space
    venv.action_space.seed(0)
    ended, fresh_lanes = 0, np.zeros(LANES, bool)
    for _ in range(3 * SHORT["max_trial_time"]):
        before = venv.sim_state
        actions = venv.action_space.sample()
        obs, rew, term, trunc, info = venv.step(actions)
        assert obs.dtype == np.float32 and obs in venv.observation_space
        assert rew.shape == (LANES,) and rew.dtype == np.float32
        assert term.dtype == np.bool_ and trunc.dtype == np.bool_ and term.shape == trunc.shape == (LANES,)
        ref_obs, _, ref_rew, ref_term, ref_trunc, _ = ref_step(
            jax.random.split(jax.random.key(99), LANES), before, jnp.asarray(actions, jnp.int32)
        )
        done = term | trunc
        np.testing.assert_array_equal(info["_final_obs"], done)
        np.testing.assert_array_equal(term, ref_term)
        np.testing.assert_array_equal(trunc, ref_trunc)
        np.testing.assert_allclose(info["attacker_rewards"], ref_rew, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(rew, ref_rew.sum(-1), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(info["final_obs"], ref_obs, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(obs[~done], ref_obs[~done], rtol=1e-5, atol=1e-6)
        for name in ("outcome", "episode_length", "kick_fault", "attacker_rewards"):
            assert info[f"_{name}"].all()
        np.testing.assert_array_equal(info["episode_length"][fresh_lanes], 1)  # lanes reset by the last step
        state = venv.sim_state
        np.testing.assert_array_equal(np.asarray(state.time)[done], 0)
        np.testing.assert_allclose(obs[done], np.asarray(ref_obs_of(state))[done], atol=1e-6)
        for i in np.flatnonzero(done):
            assert info["final_obs"][i] in venv.single_observation_space
            assert not np.array_equal(info["final_obs"][i], obs[i])
        ended += int(done.sum())
        fresh_lanes = done
    assert ended >= LANES  # every lane ends at least once under the short clock


def test_vector_seeding_and_partial_reset(venv):
    other = HFOVectorEnv("HFO-2v2-v0", LANES, deterministic_mode=True, **SHORT)
    assert other._step_fn is venv._step_fn  # compiled once per scenario and parameters
    actions = np.random.default_rng(3).integers(0, 12, size=(30, LANES, 2))
    runs = []
    for env, seed in ((venv, 7), (other, 7), (other, 8)):
        obs, _ = env.reset(seed=seed)
        runs.append([obs] + [env.step(a)[0] for a in actions])
    np.testing.assert_array_equal(np.stack(runs[0]), np.stack(runs[1]))
    assert not np.array_equal(runs[0][0], runs[2][0])
    obs, _ = venv.reset(seed=1)
    mask = np.array([True, False, True, False])
    obs2, _ = venv.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(obs2[~mask], obs[~mask])
    assert not np.array_equal(obs2[mask], obs[mask])
    with pytest.raises(ValueError, match=r"\[0, 11\]"):
        venv.step(np.full((LANES, 2), 12))
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((2 * LANES,), int))


def test_make_vec_and_episode_statistics():
    register_gymnasium()
    envs = no_warnings(gymnasium.make_vec, "dcdac/HFO-1v0-v0", num_envs=3, **SHORT)
    assert isinstance(envs.unwrapped, HFOVectorEnv) and envs.num_envs == 3
    assert envs.single_action_space == gymnasium.spaces.MultiDiscrete([12])
    stats = gymnasium.wrappers.vector.RecordEpisodeStatistics(envs)
    stats.reset(seed=0)
    stats.action_space.seed(0)
    lengths = []
    for _ in range(2 * SHORT["max_trial_time"]):
        _, _, term, trunc, info = stats.step(stats.action_space.sample())
        if "episode" in info:
            lengths += list(info["episode"]["l"][info["_episode"]])
            np.testing.assert_array_equal(info["_episode"], term | trunc)
    assert lengths and all(1 <= n <= SHORT["max_trial_time"] for n in lengths)


def test_render_frames():
    env = HFOVectorEnv("1v1", 2, render_mode="rgb_array", **SHORT)
    env.reset(seed=0)
    frames = env.render()
    assert frames is not None and len(frames) == 2
    assert all(f.dtype == np.uint8 and f.ndim == 3 and f.shape[2] == 3 for f in frames)
    assert not np.array_equal(frames[0], frames[1])


def test_device_option_places_the_lane():
    cpu = jax.devices("cpu")[0]
    env = HFOSingleAgentEnv("1v0", device=cpu, **SHORT)
    obs, _ = env.reset(seed=4)
    np.testing.assert_array_equal(obs, HFOSingleAgentEnv("1v0", **SHORT).reset(seed=4)[0])
    env.step(10)
    assert env.sim_state is not None and env.sim_state.ball_pos.devices() == {cpu}
