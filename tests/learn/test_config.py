"""TrainConfig (dcdac_jax/learn/config.py): validation before any compile, JSON round trip, --set."""

from __future__ import annotations

import json

import pytest
from learnhelpers import tiny

from dcdac_jax.learn.beta import DEFAULT_PATIENCE, BetaConfig
from dcdac_jax.learn.config import TrainConfig
from dcdac_jax.learn.overrides import apply_overrides, override_pairs
from dcdac_jax.learn.trainer import make_train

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
    (dict(vtrace_lambda=1.5), "vtrace_lambda"),
    (dict(vtrace_lambda=-0.1), "vtrace_lambda"),
    (dict(hidden=()), "hidden"),
    (dict(demo_batch=0), "demo_batch"),
    (dict(updates_per_chunk=0), "updates_per_chunk"),
    (dict(max_grad_norm=0.0), "max_grad_norm"),
    (dict(c_e=-0.1), "c_e"),
    (dict(c_e_off=-0.1), "c_e_off"),
    (dict(c_e_off=float("nan")), "c_e_off"),
    (dict(c_e_off="0"), "c_e_off"),
    (dict(lr_off=0.0), "lr_off"),
    (dict(lr_off=-1e-3), "lr_off"),
    (dict(demo_advantage="nope"), "demo_advantage"),
    (dict(algo="ippo", num_lanes=8, num_workers=2, ppo_minibatches=3), "ppo_minibatches"),
    (dict(algo="dcdac-ppo", num_lanes=8, num_workers=2, ppo_minibatches=3), "ppo_minibatches"),
    (dict(algo="ppo-dcdac"), "algo"),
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
    assert TrainConfig(algo="dcdac", num_workers=4, policy_lag=2).worker_lags == (0, 1, 0, 1)
    d = TrainConfig()  # the paper's system: V-trace against workers acting on lagged snapshots
    assert (d.algo, d.policy_lag, d.worker_lags) == ("dcdac-appo", 2, (0, 1, 0, 1))
    assert d.lag_correction and (d.ppo_epochs, d.ppo_minibatches) == (4, 4)
    assert TrainConfig(algo="dcdac-ppo", num_workers=4).worker_lags == (0, 0, 0, 0)
    b = TrainConfig().beta  # the adaptive rule from 0.1, judged above the demonstrator
    assert (b.schedule, b.beta0, b.patience, b.gate) == ("plateau", 0.1, 30, "demonstrator")
    d = TrainConfig()  # a quarter of the learning rate once beta is 0; the entropy cost kept
    assert (d.lr, d.lr_off, d.c_e, d.c_e_off) == (2e-3, 5e-4, 0.003, None)
    assert TrainConfig(algo="ippo", num_workers=4, policy_lag=2).worker_lags == (0, 0, 0, 0)
    dp = TrainConfig(algo="dcdac-ppo", num_workers=4, policy_lag=2, ppo_epochs=3, ppo_minibatches=2)
    assert dp.worker_lags == (0, 0, 0, 0)  # on-policy, as PPO's ratio needs
    assert dp.uses_demo and dp.demo_draws == 6  # one demonstration batch per minibatch step
    assert TrainConfig(algo="dcdac", ppo_epochs=3, ppo_minibatches=2).demo_draws == 1


def test_dict_round_trip():
    cfg = TrainConfig(
        scenario="4v5",
        algo="ippo",
        env_steps=123_456,
        seed=7,
        hidden=(64, 32),
        lr=3.3e-4,
        beta=BetaConfig(schedule="smooth", beta0=0.25, patience=3),
        demo_mode="sample",
        share_params=True,
        env_overrides={"max_trial_time": 200, "sparse_reward": True},
    )
    d = cfg.to_dict()
    back = TrainConfig.from_dict(json.loads(json.dumps(d)))
    assert back == cfg
    assert back.to_dict() == d
    assert isinstance(back.hidden, tuple) and isinstance(back.beta, BetaConfig)
    assert TrainConfig.from_dict(TrainConfig().to_dict()) == TrainConfig()
    with pytest.raises(ValueError, match="unknown key"):
        TrainConfig.from_dict({**d, "bogus": 1})


def test_one_patience_default():
    assert BetaConfig().patience == DEFAULT_PATIENCE == TrainConfig().beta.patience == 30


def test_default_reward_pays_every_attacker_the_scorer_reward_on_a_goal():
    from dcdac_jax.soccer.env import make_env

    hfo = make_env("2v2").default_params
    team = TrainConfig().make_env().default_params
    assert (hfo.reward_goal_scorer, hfo.reward_goal_teammate) == (5.0, 1.0)  # the simulator keeps HFO's
    assert team.reward_goal_teammate == team.reward_goal_scorer == 5.0
    assert team.replace(reward_goal_teammate=1.0) == hfo  # the one change


def test_run_config_written_before_env_overrides_loads_with_hfo_reward():
    d = TrainConfig().to_dict()
    del d["env_overrides"]
    assert TrainConfig.from_dict(d).env_overrides == {}


def test_run_config_written_before_lr_off_loads_with_one_learning_rate():
    d = TrainConfig().to_dict()
    assert d["lr_off"] == 5e-4
    del d["lr_off"]  # runs written before the field trained with lr throughout
    assert TrainConfig.from_dict(d).lr_off is None
    assert TrainConfig.from_dict({**d, "lr_off": None}).lr_off is None
    assert TrainConfig.from_dict({**d, "lr_off": 1e-3}).lr_off == 1e-3


def test_scenario_defaults_sit_over_the_field_defaults():
    from dcdac_jax.learn.config import SCENARIO_DEFAULTS

    assert TrainConfig.for_scenario() == TrainConfig() == TrainConfig.for_scenario("2v2")
    assert TrainConfig.for_scenario("1v1") == TrainConfig(scenario="1v1")  # not listed: the field defaults
    c = TrainConfig.for_scenario("4v5")
    assert (c.scenario, c.env_steps, c.lr_schedule, c.lr_off) == ("4v5", 15_000_000, "linear", None)
    assert TrainConfig.for_scenario("2v5").lr_schedule == "constant"
    assert TrainConfig.for_scenario("4v5", env_steps=40960, lr_off=1e-3).to_dict() == {
        **c.to_dict(),
        "env_steps": 40960,
        "lr_off": 1e-3,
    }  # the fields given win
    assert SCENARIO_DEFAULTS["4v5"]["env_steps"] == 15_000_000  # not changed by the call
    for name in SCENARIO_DEFAULTS:
        TrainConfig.for_scenario(name).validate()


def test_run_config_written_before_lr_schedule_loads_with_a_constant_rate():
    d = TrainConfig().to_dict()
    assert d["lr_schedule"] == "linear_off"
    del d["lr_schedule"]
    assert TrainConfig.from_dict(d).lr_schedule == "constant"


def test_run_config_written_before_vtrace_lambda_loads_with_eq1_traces():
    d = TrainConfig(vtrace_lambda=0.9).to_dict()
    del d["vtrace_lambda"]  # runs written before the field computed eq. 1 (lambda = 1)
    assert TrainConfig.from_dict(d).vtrace_lambda == 1.0
    assert TrainConfig.from_dict({**d, "vtrace_lambda": 0.9}).vtrace_lambda == 0.9


def test_old_run_config_with_per_worker_false_still_loads():
    d = TrainConfig().to_dict()
    d["beta"] = {**d["beta"], "per_worker": False}  # what runs written before its removal hold
    assert TrainConfig.from_dict(d) == TrainConfig()
    d["beta"]["per_worker"] = True
    with pytest.raises(ValueError, match="per_worker"):
        TrainConfig.from_dict(d)


def test_override_pairs_turn_the_base_into_the_config():
    base = TrainConfig.for_scenario("4v5")
    cfg = apply_overrides(base, ["lr_off=5e-4", "beta.patience=7", "hidden=[64,32]", "algo=dcdac", "c_e=0.01"])
    pairs = override_pairs(cfg, base)
    assert pairs == ["algo=dcdac", "hidden=[64, 32]", "lr_off=0.0005", "c_e=0.01", "beta.patience=7"]  # field order
    assert apply_overrides(base, pairs) == cfg
    assert override_pairs(cfg, base, skip=("hidden", "beta")) == ["algo=dcdac", "lr_off=0.0005", "c_e=0.01"]
    assert override_pairs(base, base) == []
    # a dict field the base has more of than the config is written whole
    hfo = apply_overrides(base, ["env_overrides={}"])
    assert override_pairs(hfo, base) == ["env_overrides={}"] and apply_overrides(base, ["env_overrides={}"]) == hfo
    more = apply_overrides(base, ["env_overrides.max_trial_time=200"])
    assert override_pairs(more, base) == ["env_overrides.max_trial_time=200"]


def test_apply_overrides():
    cfg = apply_overrides(
        TrainConfig(),
        ["c_e=0.03", "beta.patience=20", "hidden=[64,64]", "env_overrides.max_trial_time=200", "demo_mode=sample"],
    )
    assert cfg.c_e == 0.03 and cfg.beta.patience == 20 and cfg.hidden == (64, 64)
    # a sub-field joins the default overrides (the team goal reward) rather than replacing them
    assert cfg.env_overrides == {"reward_goal_teammate": 5.0, "max_trial_time": 200} and cfg.demo_mode == "sample"
    assert apply_overrides(TrainConfig(), ["env_overrides={}"]).env_overrides == {}  # HFO's own reward
    for bad, match in (
        ("c_e", "KEY=VALUE"),
        ("bogus=1", "no field 'bogus'"),
        ("lr.x=1", "no sub-fields"),
        ("beta.bogus=1", "unknown beta key"),
    ):
        with pytest.raises(ValueError, match=match):
            apply_overrides(TrainConfig(), [bad])
    with pytest.raises(ValueError, match=r"TrainConfig\.env_overrides: unknown EnvParams field\(s\) \['bogus'\]"):
        apply_overrides(TrainConfig(), ["env_overrides.bogus=1"]).validate()


def test_lr_schedule_scales_the_learning_rate_linearly_to_zero():
    import jax.numpy as jnp

    cfg = TrainConfig(env_steps=40960, num_lanes=256, rollout_len=16, lr_schedule="constant")  # 10 updates
    assert cfg.num_updates == 10 and cfg.lr_scale(jnp.int32(7)) == 1.0
    lin = TrainConfig(env_steps=40960, num_lanes=256, rollout_len=16, lr_schedule="linear")
    got = [float(lin.lr_scale(jnp.int32(u))) for u in (0, 1, 5, 9, 10, 12)]
    assert got == pytest.approx([1.0, 0.9, 0.5, 0.1, 0.0, 0.0])
    off = TrainConfig(env_steps=40960, num_lanes=256, rollout_len=16, lr_schedule="linear_off")
    assert [float(off.lr_scale(jnp.int32(u), jnp.bool_(True))) for u in (0, 5, 9)] == [1.0, 1.0, 1.0]
    got = [float(off.lr_scale(jnp.int32(u), jnp.bool_(False))) for u in (0, 5, 9)]
    assert got == pytest.approx([1.0, 0.5, 0.1])  # once the demonstrations are off: the linear factor
    with pytest.raises(ValueError, match="TrainConfig.lr_schedule: unknown schedule 'cosine'"):
        TrainConfig(lr_schedule="cosine").validate()


def _field_docstrings(cls) -> dict[str, str | None]:
    """Each annotated field of ``cls``'s body and the string literal right after it (or None)."""
    import ast
    import inspect
    import textwrap

    body = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0].body  # pyright: ignore[reportAttributeAccessIssue]
    out: dict[str, str | None] = {}
    for node, nxt in zip(body, [*body[1:], None]):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            doc = nxt.value.value if isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant) else None
            out[node.target.id] = doc if isinstance(doc, str) else None
    return out


def test_every_field_is_documented_where_it_is_declared():
    import dataclasses

    docs = _field_docstrings(TrainConfig)
    assert set(docs) == {f.name for f in dataclasses.fields(TrainConfig)}
    assert not [name for name, doc in docs.items() if not doc or len(doc.split()) < 2], docs
    assert len((TrainConfig.__doc__ or "").splitlines()) <= 6  # the class docstring stays short
