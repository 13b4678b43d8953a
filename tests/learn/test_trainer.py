"""make_train (dcdac_jax/learn/trainer.py): chunks of every algorithm, policy lag, determinism.

Compiles dominate the runtime (one program per config), so the learners and their jitted
update_chunk are module-scoped fixtures shared between tests.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from learnhelpers import scripted_demo_buffer, tiny

from dcdac_jax.learn.beta import BetaConfig
from dcdac_jax.learn.config import TrainConfig
from dcdac_jax.learn.networks import init_agent_params
from dcdac_jax.learn.state import TrainState
from dcdac_jax.learn.trainer import abstract_state, make_train
from dcdac_jax.soccer import NUM_OUTCOMES


def test_demo_buffer_required():
    with pytest.raises(ValueError, match="demonstration buffer"):
        make_train(tiny(algo="dcdac"))
    with pytest.raises(ValueError, match="demonstration buffer"):
        make_train(tiny(algo="bc"))


def test_demo_buffer_of_another_scenario_refused(demo_buf):
    with pytest.raises(ValueError, match="wrong scenario"):
        make_train(tiny(algo="dcdac", scenario="4v5"), demo_buf)


@pytest.fixture(scope="module")
def demo_buf():
    return scripted_demo_buffer(tiny())


class Run:
    """A learner and its jitted update_chunk (one compile per config)."""

    def __init__(self, cfg, demo):
        self.learner = make_train(cfg, demo if cfg.uses_demo else None)
        self.config = self.learner.config
        self.step = jax.jit(self.learner.update_chunk)

    def init(self, key):
        return self.learner.init(key)

    def chunk(self, state):
        return self.step(state, self.learner.inputs)


@pytest.fixture(scope="module")
def runs(demo_buf):
    cache = {}

    def get(name):
        if name not in cache:
            cfg = {
                "dcdac_lag3": tiny(algo="dcdac", num_lanes=12, num_workers=3, policy_lag=3),
                "impala_sync": tiny(algo="impala", policy_lag=1),
                "bc": tiny(algo="bc"),
                "ippo": tiny(algo="ippo"),
                "dcdac_ppo": tiny(algo="dcdac-ppo", beta=BetaConfig(schedule="fixed", beta0=0.25)),
                "dcdac_appo_lag3": tiny(
                    algo="dcdac-appo", num_lanes=12, num_workers=3, policy_lag=3, ppo_minibatches=3
                ),
                # two switches in one compile: Bernoulli demo sampling, shared net
                "dcdac_sample_shared": tiny(
                    algo="dcdac", beta=BetaConfig(beta0=0.5), demo_mode="sample", share_params=True
                ),
            }[name]
            cache[name] = Run(cfg, demo_buf)
        return cache[name]

    return get


RL_METRICS = (
    "loss_total",
    "loss_pg",
    "loss_value",
    "entropy",
    "grad_norm",
    "mean_abs_log_rho",
    "mean_rho",
    "max_abs_log_rho",
)


def _check_metrics(m, cfg, chunks):
    assert int(m["env_steps"]) == chunks * cfg.updates_per_chunk * cfg.steps_per_update
    assert int(m["update"]) == chunks * cfg.updates_per_chunk
    expected = {
        "bc": ("loss_total", "loss_demo", "grad_norm"),
        "impala": RL_METRICS + ("beta_weight",),
        "dcdac": RL_METRICS + ("beta_weight", "loss_demo"),
        "ippo": RL_METRICS,
        "dcdac-ppo": RL_METRICS + ("beta_weight", "loss_demo"),
        "dcdac-appo": RL_METRICS + ("beta_weight", "loss_demo", "lag_abs_log_rho", "lag_clipped_rho"),
    }[cfg.algo]
    learner_keys = set(RL_METRICS) | {"beta_weight", "loss_demo", "lag_abs_log_rho", "lag_clipped_rho"}
    assert set(expected) == learner_keys & set(m), sorted(m)  # no placeholder for what it does not have
    for k in expected + ("beta",):
        assert np.isfinite(np.asarray(m[k])).all(), k
    assert np.asarray(m["outcome_counts"]).shape == (NUM_OUTCOMES,)
    assert int(np.asarray(m["outcome_counts"]).sum()) == int(m["episodes"])
    assert int(np.asarray(m["worker_episodes"]).sum()) == int(m["episodes"])
    assert int(np.asarray(m["worker_goals"]).sum()) == int(m["goals"])
    assert np.asarray(m["episode_return"]).shape == (2,)
    if int(m["episodes"]) > 0:
        assert np.isfinite(float(m["goal_rate"]))
        assert np.isfinite(np.asarray(m["episode_return"])).all()
    else:
        assert np.isnan(float(m["goal_rate"]))


SLOW = pytest.mark.slow  # a learner compiled for these tests alone: its chunk is one more program
# (the default tier runs the default learner, the paper's and IMPALA, which the lag tests need;
# BC, IPPO and DCDAC-PPO keep their loss tests in tests/learn/test_bc.py and test_ppo.py)


@pytest.mark.parametrize(
    "name",
    [
        "dcdac_lag3",
        "dcdac_appo_lag3",
        "impala_sync",
        pytest.param("dcdac_ppo", marks=SLOW),
        pytest.param("bc", marks=SLOW),
        pytest.param("ippo", marks=SLOW),
        pytest.param("dcdac_sample_shared", marks=SLOW),
    ],
)
def test_chunk_runs(runs, name):
    r = runs(name)
    cfg = r.config
    s = r.init(jax.random.PRNGKey(0))
    s1, m1 = r.chunk(s)
    _check_metrics(m1, cfg, 1)
    s2, m2 = r.chunk(s1)
    _check_metrics(m2, cfg, 2)
    assert int(m1["episodes"]) + int(m2["episodes"]) > 0  # max_trial_time=20 over 16 steps x 2 chunks
    moved = jax.tree.map(lambda a, b: float(jnp.max(jnp.abs(a - b))), s.params, s2.params)
    assert max(jax.tree.leaves(moved)) > 0
    if name == "impala_sync":
        assert float(m2["beta"]) == 0.0 and float(m2["beta_weight"]) == 0.0
    if name == "dcdac_lag3":
        assert abs(float(m1["beta"]) - 0.1) < 1e-6  # plateau: patience 30 not reached in 2 chunks
    if name == "dcdac_appo_lag3":
        assert r.config.worker_lags == (0, 1, 2)  # the workers act on lagged snapshots
        assert float(m2["loss_demo"]) != 0.0
    if name == "dcdac_ppo":
        assert float(m2["beta"]) == float(m2["beta_weight"]) == 0.25  # the run's controller, not IPPO's 0
        assert float(m2["loss_demo"]) != 0.0
    if name == "bc":
        assert float(m2["loss_demo"]) == float(m2["loss_total"]) > 0 and float(m2["beta"]) == 1.0
    if name == "dcdac_sample_shared":
        # sampled demo weight: the mean over the chunk's 2 updates of Bernoulli(0.5) draws
        assert float(m2["beta_weight"]) in (0.0, 0.5, 1.0)
        assert jax.tree.leaves(s2.params)[0].shape[0] == 1  # shared parameters


@pytest.mark.slow
def test_dcdac_ppo_with_a_single_minibatch_step(demo_buf):
    # 1 epoch x 1 minibatch: one demonstration batch per update, still laid out per learner step
    r = Run(tiny(algo="dcdac-ppo", ppo_epochs=1, ppo_minibatches=1), demo_buf)
    s, m = r.chunk(r.init(jax.random.PRNGKey(0)))
    _check_metrics(m, r.config, 1)
    assert r.config.demo_draws == 1 and float(m["loss_demo"]) != 0.0


@pytest.mark.slow
def test_entropy_cost_and_lr_once_beta_is_zero(demo_buf):
    # c_e_off / lr_off replace c_e / lr exactly when the controller's beta is 0: a run with beta 0
    # throughout and (c_e 0.003, c_e_off 0.05, lr 2e-3, lr_off 5e-4) trains as one with c_e 0.05,
    # lr 5e-4; with beta > 0 it keeps c_e and lr
    zero = BetaConfig(schedule="fixed", beta0=0.0)
    off = Run(tiny(algo="dcdac-ppo", beta=zero, c_e_off=0.05, lr_off=5e-4), demo_buf)
    plain = Run(tiny(algo="dcdac-ppo", beta=zero, c_e=0.05, lr=5e-4, lr_off=None), demo_buf)
    assert off.config.c_e == 0.003 and off.config.lr == 2e-3
    s0 = off.init(jax.random.PRNGKey(3))
    s_off, m_off = off.chunk(s0)
    s_plain, m_plain = plain.chunk(plain.init(jax.random.PRNGKey(3)))
    np.testing.assert_allclose(np.asarray(m_off["entropy_cost"]), 0.05, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(m_off["learning_rate"]), 5e-4, rtol=1e-6)
    assert "entropy_cost" not in m_plain and "learning_rate" not in m_plain
    for a, b in zip(jax.tree.leaves(s_off.params), jax.tree.leaves(s_plain.params), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-7)
    on = s0.replace(beta=s0.beta.replace(beta=jnp.float32(0.25)))  # same program, beta > 0
    _, m_on = off.chunk(on)
    np.testing.assert_allclose(np.asarray(m_on["entropy_cost"]), 0.003, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(m_on["learning_rate"]), 2e-3, rtol=1e-6)
    assert float(jnp.mean(m_on["beta_weight"])) == pytest.approx(0.25)


@pytest.mark.slow  # a program of its own; the linear decay is checked by the linear_off test below
def test_linear_schedule_logs_the_learning_rate_it_applies(demo_buf):
    # 4 updates of 64 env steps, 2 per chunk: the scales are 1, 0.75 | 0.5, 0.25, and each
    # chunk's learning_rate is the mean of lr times them
    r = Run(tiny(env_steps=256, lr_schedule="linear", lr_off=None), demo_buf)
    assert r.config.num_updates == 4
    s1, m1 = r.chunk(r.init(jax.random.PRNGKey(0)))
    _, m2 = r.chunk(s1)
    np.testing.assert_allclose(float(m1["learning_rate"]), 2e-3 * 0.875, rtol=1e-6)
    np.testing.assert_allclose(float(m2["learning_rate"]), 2e-3 * 0.375, rtol=1e-6)


def test_linear_off_schedule_decays_only_once_beta_is_zero(demo_buf):
    # 4 updates of 64 env steps, 2 per chunk: with beta > 0 the rate stays lr; the same program
    # with beta 0 applies lr times 1, 0.75 (mean 0.875)
    fixed = BetaConfig(schedule="fixed", beta0=0.25)
    r = Run(tiny(env_steps=256, lr_schedule="linear_off", lr_off=None, beta=fixed), demo_buf)
    s0 = r.init(jax.random.PRNGKey(0))
    _, m_on = r.chunk(s0)
    _, m_off = r.chunk(s0.replace(beta=s0.beta.replace(beta=jnp.float32(0.0))))
    np.testing.assert_allclose(float(m_on["learning_rate"]), 2e-3, rtol=1e-6)
    np.testing.assert_allclose(float(m_off["learning_rate"]), 2e-3 * 0.875, rtol=1e-6)


@pytest.mark.parametrize("name", [pytest.param("bc", marks=SLOW), pytest.param("ippo", marks=SLOW), "impala_sync"])
def test_lr_off_is_for_the_beta_controlled_algorithms_only(runs, name):
    # the default lr_off (5e-4) never applies to BC (beta fixed at 1) nor to IPPO / IMPALA (fixed
    # at 0, which would otherwise read as "demonstrations off" from the first update)
    r = runs(name)
    assert r.config.lr_off == 5e-4
    _, m = r.chunk(r.init(jax.random.PRNGKey(0)))
    assert "learning_rate" not in m and "entropy_cost" not in m


def test_sampled_demo_weight_is_bernoulli_of_beta(runs):
    learner = runs("dcdac_sample_shared").learner
    draws = jax.vmap(lambda k: learner.beta_weight(jnp.float32(0.5), k))(jax.random.split(jax.random.key(0), 4000))
    assert set(np.unique(np.asarray(draws)).tolist()) == {0.0, 1.0}
    assert abs(float(draws.mean()) - 0.5) < 0.03  # 4000 draws: std 0.008
    assert (
        float(
            jnp.max(
                jax.vmap(lambda k: learner.beta_weight(jnp.float32(0.0), k))(jax.random.split(jax.random.key(1), 100))
            )
        )
        == 0.0
    )
    weight = runs("dcdac_lag3").learner.beta_weight(jnp.float32(0.3), jax.random.key(0))
    assert float(weight) == pytest.approx(0.3)  # weight mode: beta itself


def test_policy_lag_log_rhos(runs):
    # K = 1: every worker acts with the current parameters, so pi == mu up to float rounding (the
    # learner's forward runs on [T + 1, L] at once, the workers' one step at a time: on some CPUs
    # XLA's kernels for the two shapes differ in the last bit)
    ROUNDING = 1e-5
    r = runs("impala_sync")
    s = r.init(jax.random.PRNGKey(3))
    for _ in range(2):
        s, m = r.chunk(s)
        assert float(m["max_abs_log_rho"]) < ROUNDING
        assert np.all(np.asarray(m["per_update_mean_abs_log_rho"]) < ROUNDING)
        np.testing.assert_allclose(float(m["mean_rho"]), 1.0, atol=ROUNDING)

    # K = 3 with 3 workers (lags 0, 1, 2): first update all snapshots are the initial params
    # (rho == 1); afterwards workers 1 and 2 act with stale parameters.
    r = runs("dcdac_lag3")
    s = r.init(jax.random.PRNGKey(3))
    s, m1 = r.chunk(s)
    s, m2 = r.chunk(s)
    per = np.concatenate([np.asarray(m1["per_update_mean_abs_log_rho"]), np.asarray(m2["per_update_mean_abs_log_rho"])])
    assert per[0] < ROUNDING
    assert (per[1:] > 1e-3).all(), per
    snaps = jax.tree.leaves(s.lag.snapshots)[0]
    assert snaps.shape[0] == 3
    assert float(jnp.max(jnp.abs(snaps[0] - snaps[1]))) > 0


def test_determinism_and_pure_pytree(runs):
    r = runs("dcdac_lag3")

    def run():
        s = r.init(jax.random.PRNGKey(42))
        ms = []
        for _ in range(2):
            s, m = r.chunk(s)
            ms.append(jax.device_get(m))
        return s, ms

    s_a, ms_a = run()
    s_b, ms_b = run()
    for ma, mb in zip(ms_a, ms_b):
        assert ma.keys() == mb.keys()
        for k in ma:
            np.testing.assert_array_equal(np.asarray(ma[k]), np.asarray(mb[k]), err_msg=k)
    s_c, m_c = r.chunk(r.init(jax.random.PRNGKey(43)))
    assert float(m_c["loss_total"]) != float(ms_a[0]["loss_total"])

    # pure pytree of arrays (key as raw uint32 data) -> numpy save / restore -> identical continuation
    leaves, treedef = jax.tree.flatten(s_a)
    assert all(isinstance(x, jax.Array) for x in leaves)
    assert s_a.key.dtype == jnp.uint32
    restored = jax.tree.unflatten(treedef, [jnp.asarray(np.asarray(x)) for x in leaves])
    assert isinstance(restored, TrainState)
    _, m1 = r.chunk(s_a)
    n_compiled = r.step._cache_size()
    _, m2 = r.chunk(restored)
    assert r.step._cache_size() == n_compiled  # same avals: no recompile after a restore
    for k in m1:
        np.testing.assert_array_equal(np.asarray(m1[k]), np.asarray(m2[k]), err_msg=k)
    # typed keys are accepted too
    s_t = r.init(jax.random.key(42))
    np.testing.assert_array_equal(np.asarray(s_t.key), np.asarray(r.init(jax.random.PRNGKey(42)).key))


def test_eager_param_init_has_init_agent_params_layout(runs):
    # not executed batched: a batched QR can deadlock jaxlib's CPU LAPACK (Learner.init_params)
    learner = runs("impala_sync").learner
    k = jax.random.PRNGKey(9)
    ref = jax.eval_shape(lambda kk: init_agent_params(kk, learner.net, learner.env.num_agents, learner.env.obs_dim), k)
    got = learner.init_params(k)
    assert jax.tree.structure(ref) == jax.tree.structure(got)
    assert [x.shape for x in jax.tree.leaves(ref)] == [x.shape for x in jax.tree.leaves(got)]
    w = got["params"]["torso_0"]["kernel"]
    assert float(jnp.max(jnp.abs(w[0] - w[1]))) > 0  # independent copies per attacker


def test_abstract_state_matches_a_real_state(runs):
    r = runs("dcdac_lag3")
    real = r.init(jax.random.key(0))
    like = abstract_state(r.config)  # no demonstrations needed, nothing executed
    assert jax.tree.structure(like) == jax.tree.structure(real)
    for a, b in zip(jax.tree.leaves(like), jax.tree.leaves(real)):
        assert (a.shape, a.dtype) == (b.shape, b.dtype)


# ----------------------------------------------------------------------------------------------
# tiny learning test: 1 attacker, no defense
# ----------------------------------------------------------------------------------------------


def _learn_1v0(algo, chunks, demo=None, seed=0):
    cfg = TrainConfig(
        scenario="1v0",
        algo=algo,
        num_lanes=32,
        rollout_len=16,
        num_workers=2,
        policy_lag=2,
        hidden=(64,),
        lr=2e-3,
        updates_per_chunk=10,
        demo_batch=64,
        env_overrides={"max_trial_time": 100},
    )
    learner = make_train(cfg, demo)
    step = jax.jit(learner.update_chunk)
    s = learner.init(jax.random.PRNGKey(seed))
    rates = []
    for _ in range(chunks):
        s, m = step(s, learner.inputs)
        rates.append(float(m["goal_rate"]))
    return np.array(rates), m


@pytest.mark.slow
def test_impala_learns_1v0():
    """1 attacker, no defense: the random policy (almost) never scores; IMPALA with 2 workers and
    policy lag 2 scores in most episodes after 60-230k env-steps (seeds 0-3)."""
    rates, m = _learn_1v0("impala", 80)
    assert np.nanmean(rates[:2]) < 0.1, rates
    assert np.nanmean(rates[-5:]) > 0.5, rates
    assert int(m["env_steps"]) == 80 * 10 * 32 * 16


@pytest.mark.slow
def test_dcdac_learns_1v0():
    cfg1v0 = TrainConfig(scenario="1v0", gamma=0.99, env_overrides={"max_trial_time": 100})
    demo = scripted_demo_buffer(cfg1v0, steps=400, lanes=8)
    rates, _ = _learn_1v0("dcdac", 80, demo)
    assert np.nanmean(rates[-5:]) > 0.5, rates


@pytest.mark.slow
def test_beta_gate_reads_the_demonstrators_rate_from_the_buffer(demo_buf):
    # min_delta 1: no window after the first improves, so every later window is stalled; with
    # patience 1 the plateau rule fires at once unless the gate holds it back
    cfg = tiny(algo="dcdac", beta=BetaConfig(patience=1, min_delta=1.0, gate="demonstrator"))
    run = Run(cfg, demo_buf)
    assert demo_buf.goal_rate is not None and 0.0 <= float(demo_buf.goal_rate) <= 1.0

    def chunks(rate):
        inputs = run.learner.inputs.replace(demo=run.learner.inputs.demo.replace(goal_rate=jnp.float32(rate)))
        state, out = run.init(jax.random.key(0)), []
        for _ in range(4):
            state, m = run.step(state, inputs)
            out.append((float(m["beta"]), float(m["goal_rate"])))
        return out

    below, above = chunks(-1.0), chunks(2.0)  # a demonstrator every learner beats / none can
    assert sum(np.isfinite(g) for _, g in below) >= 2  # episodes ended: the controller saw windows
    assert below[-1][0] == 0.0
    assert [b for b, _ in above] == pytest.approx([0.1] * 4)
