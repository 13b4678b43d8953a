"""The checks of :meth:`dcdac_jax.learn.config.TrainConfig.validate`: every field of a training
configuration, with a message that names it, before anything is compiled."""

from __future__ import annotations

import math

import numpy as np

from dcdac_jax.learn.algos import ALGOS, DEMO_MODES, LR_SCHEDULES, PPO_ALGOS
from dcdac_jax.learn.beta import BetaConfig
from dcdac_jax.learn.losses import DEMO_ADVANTAGES
from dcdac_jax.soccer import parse_scenario
from dcdac_jax.soccer.params import check_env_overrides

__all__ = ["MAX_ENV_STEPS", "check_train_config"]

MAX_ENV_STEPS = 2**31
"""The step counters on device are int32: a run's budget, in whole chunks, stays below this."""


def _is_int(x) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, bool)


def _is_num(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)


def check_train_config(config) -> None:
    """``ValueError`` ``"TrainConfig.<field>: ..."`` on the first bad field of ``config`` (a
    :class:`~dcdac_jax.learn.config.TrainConfig`)."""

    def bad(field, msg):
        raise ValueError(f"TrainConfig.{field}: {msg}")

    if not isinstance(config.scenario, str):
        bad("scenario", f"must be a string like '2v2', got {config.scenario!r}")
    try:
        parse_scenario(config.scenario)
    except (ValueError, TypeError) as e:
        bad("scenario", str(e))
    if config.algo not in ALGOS:
        bad("algo", f"unknown algorithm {config.algo!r}; expected one of {ALGOS}")
    for name in (
        "env_steps",
        "num_lanes",
        "rollout_len",
        "num_workers",
        "policy_lag",
        "demo_batch",
        "updates_per_chunk",
        "ppo_epochs",
        "ppo_minibatches",
    ):
        v = getattr(config, name)
        if not _is_int(v) or v < 1:
            bad(name, f"must be an integer >= 1, got {v!r}")
    if not _is_int(config.seed):
        bad("seed", f"must be an integer, got {config.seed!r}")
    if config.num_lanes % config.num_workers:
        bad(
            "num_lanes",
            f"{config.num_lanes} lanes cannot be split evenly into "
            f"num_workers={config.num_workers} workers (num_lanes % num_workers must be 0)",
        )
    if config.algo in PPO_ALGOS and config.num_lanes % config.ppo_minibatches:
        bad(
            "ppo_minibatches",
            f"num_lanes={config.num_lanes} must be divisible by "
            f"ppo_minibatches={config.ppo_minibatches} (minibatches split the lanes)",
        )
    hidden = config.hidden
    if not isinstance(hidden, tuple) or not hidden or not all(_is_int(h) and h >= 1 for h in hidden):
        bad("hidden", f"must be a non-empty tuple of positive integers, got {config.hidden!r}")
    for name in ("lr", "max_grad_norm", "rho_bar", "c_bar", "ppo_clip"):
        v = getattr(config, name)
        if not _is_num(v) or not math.isfinite(v) or v <= 0:
            bad(name, f"must be a finite number > 0, got {v!r}")
    for name in ("c_v", "c_e"):
        v = getattr(config, name)
        if not _is_num(v) or not math.isfinite(v) or v < 0:
            bad(name, f"must be a finite number >= 0, got {v!r}")
    for name, low, op in (("c_e_off", "c_e", ">= 0"), ("lr_off", "lr", "> 0")):
        v = getattr(config, name)
        if v is not None and (not _is_num(v) or not math.isfinite(v) or v < 0 or (op == "> 0" and v == 0)):
            bad(name, f"must be null ({low} throughout) or a finite number {op}, got {v!r}")
    for name in ("gamma", "gae_lambda", "vtrace_lambda"):
        v = getattr(config, name)
        if not _is_num(v) or not 0.0 <= v <= 1.0:
            bad(name, f"must be in [0, 1], got {v!r}")
    if not isinstance(config.beta, BetaConfig):
        bad("beta", f"must be a BetaConfig, got {type(config.beta).__name__}")
    if not 0.0 <= float(config.beta.beta0) <= 1.0:
        bad("beta", f"beta0 must be in [0, 1], got {config.beta.beta0}")
    if config.lr_schedule not in LR_SCHEDULES:
        bad("lr_schedule", f"unknown schedule {config.lr_schedule!r}; expected one of {LR_SCHEDULES}")
    if config.demo_mode not in DEMO_MODES:
        bad("demo_mode", f"unknown demo mode {config.demo_mode!r}; expected one of {DEMO_MODES}")
    if config.demo_advantage not in DEMO_ADVANTAGES:
        bad("demo_advantage", f"unknown demo advantage {config.demo_advantage!r}; expected one of {DEMO_ADVANTAGES}")
    for name in ("share_params", "lag_correction"):
        if not isinstance(getattr(config, name), bool):
            bad(name, f"must be a bool, got {getattr(config, name)!r}")
    if not isinstance(config.env_overrides, dict) or not all(isinstance(k, str) for k in config.env_overrides):
        bad("env_overrides", f"must be a dict of EnvParams field names, got {config.env_overrides!r}")
    try:
        check_env_overrides(config.env_overrides)
    except (TypeError, ValueError) as e:
        bad("env_overrides", str(e))
    if not -(2**63) <= config.seed < 2**63:
        bad("seed", f"must fit a signed 64-bit integer (the PRNG seed), got {config.seed}")
    last = config.num_chunks * config.updates_per_chunk * config.steps_per_update
    if last >= MAX_ENV_STEPS:
        bad(
            "env_steps",
            f"{config.env_steps:,} rounds up to {last:,} env steps in whole chunks; the on-device "
            f"counter (int32) holds at most {MAX_ENV_STEPS - 1:,}",
        )
