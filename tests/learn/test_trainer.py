"""Tests of the jit-compiled trainer core (dcdac_jax/learn/trainer.py).

Compiles dominate the runtime (one program per config, ~30 s each on a small CPU), so the trainers
are module-scoped fixtures shared between tests, and the validate() tests never compile.
"""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dcdac_jax.demo import scripted_actions
from dcdac_jax.demo.dataset import DemoDataset, make_demo_buffer
from dcdac_jax.learn.beta import BetaConfig
from dcdac_jax.learn.networks import apply_agents, init_agent_params, log_prob_entropy
from dcdac_jax.learn.trainer import TrainConfig, TrainState, Trajectory, make_train, vtrace_targets

SCENARIO = "2v2"
ENV_OVR = {"max_trial_time": 20}  # short episodes so that a tiny chunk ends some


def tiny(**kw) -> TrainConfig:
    base = dict(scenario=SCENARIO, num_lanes=8, rollout_len=8, num_workers=2, policy_lag=1,
                hidden=(32,), updates_per_chunk=2, demo_batch=16, ppo_epochs=2, ppo_minibatches=2,
                env_overrides=dict(ENV_OVR))
    base.update(kw)
    return TrainConfig(**base)


def scripted_demo_buffer(cfg: TrainConfig, steps: int = 48, lanes: int = 4, seed: int = 1):
    """Roll the scripted demonstrator on a few lanes and build a DemoBuffer (test helper)."""
    env = cfg.make_env()
    p = env.default_params
    obs, st = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(jax.random.PRNGKey(seed), lanes), p)
    step = jax.vmap(env.step, in_axes=(0, 0, 0, None))

    @jax.jit
    def run(obs, st, key):
        def f(c, k):
            obs, st = c
            a = jax.vmap(lambda kk, s: scripted_actions(kk, s, p, env))(jax.random.split(k, lanes), st)
            nobs, nst, r, te, tr, info = step(jax.random.split(k, lanes), st, a, p)
            return (nobs, nst), (obs, a, r, te, tr, info["outcome"])

        return jax.lax.scan(f, (obs, st), jax.random.split(key, steps))[1]

    o, a, r, te, tr, oc = jax.device_get(run(obs, st, jax.random.PRNGKey(seed + 1)))
    ds = DemoDataset(obs=o, action=a, reward=r, terminated=te, truncated=tr, outcome=oc, meta={})
    return make_demo_buffer(ds, cfg.gamma)


# ----------------------------------------------------------------------------------------------
# config: validate (no compile) and JSON round trip
# ----------------------------------------------------------------------------------------------

BAD = [
    (dict(env_steps=0), "env_steps"),
    (dict(env_steps=-5), "env_steps"),
    (dict(num_lanes=10, num_workers=4), "num_lanes"),
    (dict(scenario="2x2"), "scenario"),
    (dict(algo="a3c"), "algo"),
    (dict(demo_mode="mix"), "demo_mode"),
    (dict(policy_lag=0), "policy_lag"),
    (dict(rollout_len=0), "rollout_len"),
    (dict(lr=0.0), "lr"),
    (dict(lr=-1e-3), "lr"),
    (dict(num_workers=0), "num_workers"),
    (dict(gamma=1.5), "gamma"),
    (dict(hidden=()), "hidden"),
    (dict(demo_batch=0), "demo_batch"),
    (dict(updates_per_chunk=0), "updates_per_chunk"),
    (dict(max_grad_norm=0.0), "max_grad_norm"),
    (dict(c_e=-0.1), "c_e"),
    (dict(demo_advantage="nope"), "demo_advantage"),
    (dict(algo="ippo", num_lanes=8, num_workers=2, ppo_minibatches=3), "ppo_minibatches"),
    (dict(env_overrides={"not_a_field": 1}), "env_overrides"),
    (dict(beta={"schedule": "plateau"}.get("x")), "beta"),
]


@pytest.mark.parametrize("kw,field", BAD)
def test_validate_rejects(kw, field):
    cfg = tiny(**kw)
    with pytest.raises(ValueError, match=rf"TrainConfig\.{field}"):
        cfg.validate()
    with pytest.raises(ValueError, match=rf"TrainConfig\.{field}"):
        make_train(cfg)  # rejected before any compile


def test_validate_beta0_and_messages():
    with pytest.raises(ValueError, match="beta0"):
        tiny(beta=BetaConfig(beta0=1.5))  # BetaConfig rejects it itself
    bad = BetaConfig()
    object.__setattr__(bad, "beta0", -0.5)  # sneak past BetaConfig's own check
    with pytest.raises(ValueError, match=r"TrainConfig\.beta: beta0 must be in \[0, 1\]"):
        tiny(beta=bad).validate()
    with pytest.raises(ValueError, match="cannot be split evenly"):
        tiny(num_lanes=10, num_workers=4).validate()
    with pytest.raises(ValueError, match="unknown scenario"):
        tiny(scenario="abc").validate()
    assert tiny().validate() is not None


def test_demo_buffer_required():
    with pytest.raises(ValueError, match="demonstration buffer"):
        make_train(tiny(algo="dcdac"))
    with pytest.raises(ValueError, match="demonstration buffer"):
        make_train(tiny(algo="bc"))


def test_derived_sizes():
    cfg = TrainConfig(env_steps=1_000_000, num_lanes=256, rollout_len=16, num_workers=4, updates_per_chunk=10)
    assert cfg.steps_per_update == 4096
    assert cfg.num_updates == 245  # ceil(1e6 / 4096)
    assert cfg.num_chunks == 25
    assert cfg.lanes_per_worker == 64
    assert TrainConfig(num_workers=4, policy_lag=2).worker_lags == (0, 1, 0, 1)
    assert TrainConfig(algo="ippo", num_workers=4, policy_lag=2).worker_lags == (0, 0, 0, 0)


def test_dict_round_trip():
    cfg = TrainConfig(
        scenario="4v5", algo="ippo", env_steps=123_456, seed=7, hidden=(64, 32), lr=3.3e-4,
        beta=BetaConfig(schedule="smooth", beta0=0.25, patience=3, per_worker=True),
        demo_mode="sample", share_params=True, env_overrides={"max_trial_time": 200, "sparse_reward": True},
    )
    d = cfg.to_dict()
    back = TrainConfig.from_dict(json.loads(json.dumps(d)))
    assert back == cfg
    assert back.to_dict() == d
    assert isinstance(back.hidden, tuple) and isinstance(back.beta, BetaConfig)
    assert TrainConfig.from_dict(TrainConfig().to_dict()) == TrainConfig()
    with pytest.raises(ValueError, match="unknown key"):
        TrainConfig.from_dict({**d, "bogus": 1})


# ----------------------------------------------------------------------------------------------
# running chunks (module-scoped trainers: one compile each)
# ----------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def demo_buf():
    return scripted_demo_buffer(tiny())


@pytest.fixture(scope="module")
def trainers(demo_buf):
    cache = {}

    def get(name):
        if name not in cache:
            cfg = {
                "dcdac_lag3": tiny(algo="dcdac", num_lanes=12, num_workers=3, policy_lag=3),
                "impala_sync": tiny(algo="impala", policy_lag=1),
                "bc": tiny(algo="bc"),
                "ippo": tiny(algo="ippo"),
                # three switches in one compile: per-worker beta, Bernoulli demo sampling, shared net
                "dcdac_pw_sample": tiny(algo="dcdac", beta=BetaConfig(beta0=0.5, per_worker=True),
                                        demo_mode="sample", share_params=True),
            }[name]
            cache[name] = make_train(cfg, demo_buf if cfg.uses_demo else None)
        return cache[name]

    return get


def _check_metrics(m, cfg, chunks):
    assert int(m["env_steps"]) == chunks * cfg.updates_per_chunk * cfg.steps_per_update
    assert int(m["update"]) == chunks * cfg.updates_per_chunk
    for k in ("loss_total", "loss_pg", "loss_value", "entropy", "loss_demo", "beta", "grad_norm",
              "mean_abs_log_rho", "mean_rho"):
        assert np.isfinite(np.asarray(m[k])).all(), k
    assert np.asarray(m["outcome_counts"]).shape == (5,)
    assert int(np.asarray(m["outcome_counts"]).sum()) == int(m["episodes"])
    assert int(np.asarray(m["worker_episodes"]).sum()) == int(m["episodes"])
    assert int(np.asarray(m["worker_goals"]).sum()) == int(m["goals"])
    assert np.asarray(m["episode_return"]).shape == (2,)
    if int(m["episodes"]) > 0:
        assert np.isfinite(float(m["goal_rate"]))
        assert np.isfinite(np.asarray(m["episode_return"])).all()
    else:
        assert np.isnan(float(m["goal_rate"]))


@pytest.mark.parametrize("name", ["dcdac_lag3", "impala_sync", "bc", "ippo", "dcdac_pw_sample"])
def test_chunk_runs(trainers, name):
    tr = trainers(name)
    cfg = tr.config
    s = tr.init(jax.random.PRNGKey(0))
    s1, m1 = tr.run_chunk(s)
    _check_metrics(m1, cfg, 1)
    s2, m2 = tr.run_chunk(s1)
    _check_metrics(m2, cfg, 2)
    assert int(m1["episodes"]) + int(m2["episodes"]) > 0  # max_trial_time=20 over 16 steps x 2 chunks
    # the parameters moved
    moved = jax.tree.map(lambda a, b: float(jnp.max(jnp.abs(a - b))), s.params, s2.params)
    assert max(jax.tree.leaves(moved)) > 0
    if name == "impala_sync":
        assert float(m2["beta"]) == 0.0 and float(m2["loss_demo"]) == 0.0
    if name == "dcdac_lag3":
        assert abs(float(m1["beta"]) - 0.1) < 1e-6  # plateau: patience 30 not reached in 2 chunks
    if name == "bc":
        assert float(m2["loss_demo"]) == float(m2["loss_total"]) > 0
    if name == "dcdac_pw_sample":
        assert np.asarray(m2["beta_workers"]).shape == (cfg.num_workers,)
        assert np.asarray(s2.beta.beta).shape == (cfg.num_workers,)
        # sampled demo weight: mean over workers of Bernoulli(beta) draws
        assert float(m2["beta_weight"]) in (0.0, 0.25, 0.5, 0.75, 1.0)
        assert jax.tree.leaves(s2.params)[0].shape[0] == 1  # shared parameters


def test_policy_lag_log_rhos(trainers):
    # K = 1: every worker acts with the current parameters, so pi == mu exactly.
    tr = trainers("impala_sync")
    s = tr.init(jax.random.PRNGKey(3))
    for _ in range(2):
        s, m = tr.run_chunk(s)
        assert float(m["max_abs_log_rho"]) == 0.0
        np.testing.assert_array_equal(np.asarray(m["debug_mean_abs_log_rho"]), 0.0)
        np.testing.assert_allclose(float(m["mean_rho"]), 1.0)

    # K = 3 with 3 workers (lags 0, 1, 2): first update all snapshots are the initial params
    # (rho == 1); afterwards workers 1 and 2 act with stale parameters.
    tr = trainers("dcdac_lag3")
    s = tr.init(jax.random.PRNGKey(3))
    s, m1 = tr.run_chunk(s)
    s, m2 = tr.run_chunk(s)
    per = np.concatenate([np.asarray(m1["debug_mean_abs_log_rho"]), np.asarray(m2["debug_mean_abs_log_rho"])])
    assert per[0] == 0.0
    assert (per[1:] > 1e-6).all(), per
    # the lag buffer holds K distinct snapshots after K - 1 pushes
    snaps = jax.tree.leaves(s.lag.snapshots)[0]
    assert snaps.shape[0] == 3
    assert float(jnp.max(jnp.abs(snaps[0] - snaps[1]))) > 0


def test_vtrace_target_from_lagged_policy_differs(trainers):
    tr = trainers("impala_sync")
    cfg, net, env = tr.config, tr.net, tr.env
    A, D = env.num_agents, env.obs_dim
    T, Lanes = cfg.rollout_len, cfg.num_lanes
    k = jax.random.split(jax.random.PRNGKey(11), 8)
    p_new = tr._init_params(k[0])
    p_old = tr._init_params(k[1])
    obs = jax.random.normal(k[2], (T, Lanes, A, D))
    last = jax.random.normal(k[3], (Lanes, A, D))
    action = jax.random.randint(k[4], (T, Lanes, A), 0, 12)
    reward = jax.random.normal(k[5], (T, Lanes, A))

    @jax.jit
    def logp_of(params, scale):
        logits, _ = apply_agents(net, params, obs)
        return log_prob_entropy(logits * scale, action)[0]

    logp_old = logp_of(p_old, 300.0)  # a sharply different (stale) behaviour policy
    logp_new = logp_of(p_new, 1.0)
    base = dict(obs=obs, action=action, value_mu=jnp.zeros((T, Lanes, A)), reward=reward,
                terminated=jnp.zeros((T, Lanes), bool), truncated=jnp.zeros((T, Lanes), bool),
                final_obs=obs, last_obs=last)
    targets = jax.jit(lambda p, traj: vtrace_targets(cfg, net, p, traj))
    out_l, rho_l, _ = targets(p_new, Trajectory(logp_mu=logp_old, **base))
    out_o, rho_o, _ = targets(p_new, Trajectory(logp_mu=logp_new, **base))
    np.testing.assert_allclose(np.asarray(rho_o), 0.0, atol=1e-6)
    assert float(jnp.mean(jnp.abs(rho_l))) > 0.1
    assert float(jnp.mean(jnp.abs(out_l.vs - out_o.vs))) > 1e-3
    assert float(jnp.mean(jnp.abs(out_l.pg_advantages - out_o.pg_advantages))) > 1e-3


def test_truncation_bootstraps_final_obs(trainers):
    """A truncated step bootstraps from V(final_obs) (discount 0 after it), a terminal one does not."""
    tr = trainers("impala_sync")
    cfg, net, env = tr.config, tr.net, tr.env
    A, D = env.num_agents, env.obs_dim
    T, Lanes = 3, 2
    k = jax.random.split(jax.random.PRNGKey(5), 4)
    params = tr._init_params(k[0])
    obs = jax.random.normal(k[1], (T, Lanes, A, D))
    final = jax.random.normal(k[2], (T, Lanes, A, D))
    last = jax.random.normal(k[3], (Lanes, A, D))
    trunc = jnp.zeros((T, Lanes), bool).at[1, 0].set(True)
    term = jnp.zeros((T, Lanes), bool).at[1, 1].set(True)
    action = jnp.zeros((T, Lanes, A), jnp.int32)

    @jax.jit
    def run(params):
        logits, _ = apply_agents(net, params, obs)
        logp, _ = log_prob_entropy(logits, action)  # pi == mu: rho = 1, vs = n-step return
        traj = Trajectory(obs=obs, action=action, logp_mu=logp, value_mu=jnp.zeros((T, Lanes, A)),
                          reward=jnp.zeros((T, Lanes, A)), terminated=term, truncated=trunc,
                          final_obs=final, last_obs=last)
        out, _, _ = vtrace_targets(cfg, net, params, traj)
        return out.vs, apply_agents(net, params, final)[1]

    vs, v_final = run(params)
    np.testing.assert_allclose(np.asarray(vs[1, 0]), np.asarray(cfg.gamma * v_final[1, 0]), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(vs[1, 1]), 0.0, atol=1e-6)
    np.testing.assert_allclose(np.asarray(vs[0, 0]), np.asarray(cfg.gamma**2 * v_final[1, 0]), rtol=1e-5, atol=1e-6)

    # final_obs only matters at truncated steps: with none, NaN final observations change nothing
    def targets(final_obs):
        traj = Trajectory(obs=obs, action=action, logp_mu=jnp.zeros((T, Lanes, A)), value_mu=jnp.zeros((T, Lanes, A)),
                          reward=jnp.ones((T, Lanes, A)), terminated=term, truncated=jnp.zeros((T, Lanes), bool),
                          final_obs=final_obs, last_obs=last)
        return vtrace_targets(cfg, net, params, traj)[0].vs

    vs_nan = jax.jit(targets)(jnp.full_like(final, jnp.nan))
    assert np.all(np.isfinite(np.asarray(vs_nan)))
    np.testing.assert_array_equal(np.asarray(vs_nan), np.asarray(jax.jit(targets)(final)))


def test_determinism_and_pure_pytree(trainers):
    tr = trainers("dcdac_lag3")

    def run():
        s = tr.init(jax.random.PRNGKey(42))
        ms = []
        for _ in range(2):
            s, m = tr.run_chunk(s)
            ms.append(jax.device_get(m))
        return s, ms

    s_a, ms_a = run()
    s_b, ms_b = run()
    for ma, mb in zip(ms_a, ms_b):
        assert ma.keys() == mb.keys()
        for k in ma:
            np.testing.assert_array_equal(np.asarray(ma[k]), np.asarray(mb[k]), err_msg=k)
    # different seed -> different run
    s_c, m_c = tr.run_chunk(tr.init(jax.random.PRNGKey(43)))
    assert float(m_c["loss_total"]) != float(ms_a[0]["loss_total"])

    # pure pytree of arrays (key as raw uint32 data) -> numpy save / restore -> identical continuation
    leaves, treedef = jax.tree.flatten(s_a)
    assert all(isinstance(x, jax.Array) for x in leaves)
    assert s_a.key.dtype == jnp.uint32
    host = [np.asarray(x) for x in leaves]
    restored = jax.tree.unflatten(treedef, [jnp.asarray(x) for x in host])
    assert isinstance(restored, TrainState)
    _, m1 = tr.run_chunk(s_a)
    n_compiled = tr._chunk_jit._cache_size()
    _, m2 = tr.run_chunk(restored)
    assert tr._chunk_jit._cache_size() == n_compiled  # same avals: no recompile after a restore
    for k in m1:
        np.testing.assert_array_equal(np.asarray(m1[k]), np.asarray(m2[k]), err_msg=k)
    # the eager, one-copy-at-a-time parameter init has init_agent_params' layout (not executed:
    # a batched QR can deadlock jaxlib's CPU LAPACK, see Trainer._init_params)
    k = jax.random.PRNGKey(9)
    ref = jax.eval_shape(lambda kk: init_agent_params(kk, tr.net, tr.env.num_agents, tr.env.obs_dim), k)
    got = tr._init_params(k)
    assert jax.tree.structure(ref) == jax.tree.structure(got)
    assert [x.shape for x in jax.tree.leaves(ref)] == [x.shape for x in jax.tree.leaves(got)]
    w = got["params"]["torso_0"]["kernel"]
    assert float(jnp.max(jnp.abs(w[0] - w[1]))) > 0  # independent copies per attacker
    # typed keys are accepted too
    s_t = tr.init(jax.random.key(42))
    np.testing.assert_array_equal(np.asarray(s_t.key), np.asarray(tr.init(jax.random.PRNGKey(42)).key))


# ----------------------------------------------------------------------------------------------
# tiny learning test: 1 attacker, no defense
# ----------------------------------------------------------------------------------------------


def _learn_1v0(algo, chunks, demo=None, seed=0):
    cfg = TrainConfig(scenario="1v0", algo=algo, num_lanes=32, rollout_len=16, num_workers=2, policy_lag=2,
                      hidden=(64,), lr=2e-3, updates_per_chunk=10, demo_batch=64,
                      env_overrides={"max_trial_time": 100})
    tr = make_train(cfg, demo)
    s = tr.init(jax.random.PRNGKey(seed))
    rates = []
    for _ in range(chunks):
        s, m = tr.run_chunk(s)
        rates.append(float(m["goal_rate"]))
    return np.array(rates), m


def test_impala_learns_1v0():
    """1 attacker, no defense: the random policy (almost) never scores; IMPALA with 2 workers and
    policy lag 2 scores in most episodes after 60-230k env-steps (seeds 0-3; compile ~25 s, then
    ~4 s for the 410k env-steps here)."""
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
