"""Static configuration of a training run: :class:`TrainConfig` and ``--set`` overrides.

A ``TrainConfig`` is a frozen dataclass (JSON round trip through :meth:`TrainConfig.to_dict` /
:meth:`TrainConfig.from_dict`); :meth:`TrainConfig.validate` checks every field with a message
that names it, before anything is compiled.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import jax.numpy as jnp
import numpy as np

from dcdac_jax.learn.algos import ALGOS, BETA_ALGOS, DEMO_ALGOS, DEMO_MODES, LR_SCHEDULES, ON_POLICY_ALGOS, PPO_ALGOS
from dcdac_jax.learn.beta import BetaConfig, value_fields
from dcdac_jax.learn.losses import DEMO_ADVANTAGES
from dcdac_jax.soccer import make_env, parse_scenario
from dcdac_jax.soccer.env import Env
from dcdac_jax.soccer.params import check_env_overrides

__all__ = [
    "ALGOS",
    "BETA_ALGOS",
    "DEMO_ALGOS",
    "ON_POLICY_ALGOS",
    "PPO_ALGOS",
    "DEMO_MODES",
    "LR_SCHEDULES",
    "VALUE_FIELDS",
    "VALUE_KEYS",
    "SCENARIO_DEFAULTS",
    "TrainConfig",
]

SINCE_V1 = {"beta.gate": "none", "env_overrides": {}, "lr_off": None, "lr_schedule": "constant", "vtrace_lambda": 1.0}
"""Fields added after the first run directories were written, with the value those runs had:
:meth:`TrainConfig.from_dict` gives it to a dict that lacks the key (not the new default)."""
TEAM_GOAL_REWARD = {"reward_goal_teammate": 5.0}
"""The defaults' ``env_overrides``: on a goal every attacker is paid HFO's scorer reward (5), not
only the last holder (HFO pays the teammates 1); the paper's reward is ``env_overrides={}``."""
SCENARIO_DEFAULTS: dict[str, dict[str, Any]] = {
    "2v5": {"lr_schedule": "constant"},
    "4v5": {"env_steps": 15_000_000, "lr_schedule": "linear", "lr_off": None},
}
"""The defaults that depend on the scenario, over the field defaults (2v2's, and every scenario's
not named here): 4v5's budget is the paper's 15M env steps, and the learning rate once beta is
0 differs by scenario (2v2: ``lr_off`` decayed linearly; 2v5: ``lr_off`` held; 4v5: one rate,
``lr``, decayed linearly from the start). :meth:`TrainConfig.for_scenario` applies them; measured
in docs/training.md."""
VALUE = {"value": True}
"""Field metadata of a *value*: a number the compiled update reads as an argument, not a constant,
so configurations that differ only in values (and the seed) share one compiled program and can
be trained together under ``jax.vmap`` (:meth:`TrainConfig.values`)."""


def value_field(default):
    """A dataclass field holding a value (:data:`VALUE`)."""
    return dataclasses.field(default=default, metadata=VALUE)


MAX_ENV_STEPS = 2**31
"""The step counters on device are int32: a run's budget, in whole chunks, stays below this."""


def _is_int(x) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, bool)


def _is_num(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Static configuration of a training run (JSON round-trip: :meth:`to_dict` / :meth:`from_dict`).

    Attributes:
        scenario: ``"<offense>v<defense>"``, e.g. ``"2v2"``.
        algo: ``"dcdac-appo"`` (default: DCDAC's fused loss, eq. 7, with V-trace against
            workers acting on lagged snapshots, eqs. 1-3, and ``ppo_epochs x ppo_minibatches``
            clipped passes per batch: :mod:`dcdac_jax.learn.ppo`), ``"dcdac"`` (the same V-trace
            learner with one gradient step per batch), ``"dcdac-ppo"`` (the demonstration term
            on IPPO's on-policy clipped surrogate and GAE; not in the paper), ``"impala"``,
            ``"bc"`` or ``"ippo"``.
        env_steps: total lane-steps budget (the host loop runs :attr:`num_chunks` chunks;
            default 6M, 4v5 15M: :data:`SCENARIO_DEFAULTS`).
        seed: run seed (the host loop's ``init(jax.random.PRNGKey(seed))``).
        num_lanes: parallel environment lanes ``L``.
        rollout_len: steps per rollout ``T``.
        num_workers: ``W``; lanes are split into ``W`` contiguous blocks of ``L / W``.
        policy_lag: ``K`` snapshots; worker ``w`` acts with the snapshot ``w % K`` updates old.
        hidden: torso widths.
        lr, max_grad_norm: Adam learning rate (default 2e-3; the paper's 6e-4 is ``lr=6e-4``),
            global-norm gradient clipping.
        lr_schedule: ``"constant"`` (paper), ``"linear"``: the learning rate in use (``lr``, or
            ``lr_off`` once beta is 0) times ``1 - update / num_updates``, 0 at the end of the
            run's :attr:`num_updates` (a run extended with ``--resume`` recomputes the horizon), or
            ``"linear_off"`` (default; 2v5 ``"constant"``, 4v5 ``"linear"``: :data:`SCENARIO_DEFAULTS`):
            constant while the beta controller's beta is above 0, the same factor once it is 0
            (the algorithms of :data:`BETA_ALGOS`; the others decay from the start).
        gamma, c_v, c_e, rho_bar, c_bar: discount, value / entropy costs (default c_e 0.003),
            V-trace truncations.
        vtrace_lambda: V-trace's ``lambda`` (trace coefficients ``lambda min(c_bar, rho)``; 1 is
            eq. 1; default 0.95) for the V-trace learners; on-policy its value targets are
            GAE(lambda)'s.
        c_e_off, lr_off: the entropy cost and the learning rate once the beta controller's beta
            is 0 (the demonstrations switched off), for DCDAC and DCDAC-PPO (:data:`BETA_ALGOS`);
            ``None``: ``c_e`` / ``lr`` throughout (``lr_schedule`` scales either learning rate).
            Defaults: ``c_e_off=None``, ``lr_off=5e-4`` (a quarter of ``lr``; 4v5 ``null``; the
            paper keeps one learning rate: ``lr_off=null``). Not in the paper; measured in
            docs/training.md.
        beta: the beta controller's :class:`BetaConfig` (default: the adaptive rule,
            ``schedule="plateau"`` from beta0 = 0.1: beta drops to 0 after patience 30 chunks =
            1.2M env steps without a gain, counted once the learner is above the demonstrator,
            ``gate="demonstrator"``; ``beta.schedule=fixed`` keeps beta0; measured in
            docs/training.md).
        demo_mode: ``"weight"`` (eq. 7) or ``"sample"`` (Bernoulli(beta) per update).
        demo_batch: demonstration rows per update.
        demo_advantage: ``"clipped_positive"`` (default, ``max(G - V, 0)``),
            ``"normalised_positive"`` (the same divided by its batch mean; docs/training.md) or
            ``"return_minus_value"`` (paper, eq. 4 as written).
        share_params: one network shared by all attackers (default) instead of one learner per
            attacker (the paper's, ``share_params=false``).
        updates_per_chunk: updates fused in one ``update_chunk`` call (one compiled program).
        ppo_epochs, ppo_minibatches, ppo_clip: the passes of :data:`PPO_ALGOS` (minibatches split
            lanes; DCDAC-PPO and DCDAC-APPO draw a fresh ``demo_batch`` for every minibatch step).
        gae_lambda: IPPO and DCDAC-PPO's GAE.
        lag_correction: DCDAC-APPO's V-trace importance ratios ``pi_old / mu`` against the
            lagged behaviour (default); ``False`` sets them to 1 (the ablation without correction).
        env_overrides: ``EnvParams`` field overrides passed to ``make_env`` (default
            :data:`TEAM_GOAL_REWARD`, the team goal reward; HFO's own reward is ``{}``).
    """

    scenario: str = "2v2"
    algo: str = "dcdac-appo"
    env_steps: int = 6_000_000
    seed: int = 0
    num_lanes: int = 256
    rollout_len: int = 16
    num_workers: int = 4
    policy_lag: int = 2
    hidden: tuple[int, ...] = (128, 128)
    lr: float = value_field(2e-3)
    lr_off: float | None = value_field(5e-4)
    lr_schedule: str = "linear_off"
    max_grad_norm: float = value_field(40.0)
    gamma: float = value_field(0.99)
    c_v: float = value_field(0.5)
    c_e: float = value_field(0.003)
    c_e_off: float | None = value_field(None)
    rho_bar: float = value_field(1.0)
    c_bar: float = value_field(1.0)
    vtrace_lambda: float = value_field(0.95)
    beta: BetaConfig = dataclasses.field(default_factory=BetaConfig)
    demo_mode: str = "weight"
    demo_batch: int = 256
    demo_advantage: str = "clipped_positive"
    share_params: bool = True
    updates_per_chunk: int = 10
    ppo_epochs: int = 4
    ppo_minibatches: int = 4
    ppo_clip: float = value_field(0.2)
    gae_lambda: float = value_field(0.95)
    lag_correction: bool = True
    env_overrides: Mapping[str, Any] = dataclasses.field(default_factory=lambda: dict(TEAM_GOAL_REWARD))

    def __post_init__(self):
        # Normalise JSON-ish inputs so that from_dict(to_dict(c)) == c.
        if isinstance(self.hidden, list):
            object.__setattr__(self, "hidden", tuple(self.hidden))
        if isinstance(self.beta, Mapping):
            object.__setattr__(self, "beta", BetaConfig(**self.beta))
        if self.env_overrides is None:
            object.__setattr__(self, "env_overrides", {})
        elif isinstance(self.env_overrides, Mapping) and not isinstance(self.env_overrides, dict):
            object.__setattr__(self, "env_overrides", dict(self.env_overrides))

    @classmethod
    def for_scenario(cls, scenario: str = "2v2", **fields) -> TrainConfig:
        """The defaults of ``scenario`` (the field defaults with :data:`SCENARIO_DEFAULTS`'s entry
        for it) with ``fields`` over them: the run ``dcdac train --scenario`` starts from."""
        kw: dict[str, Any] = {"scenario": scenario, **copy.deepcopy(SCENARIO_DEFAULTS.get(scenario, {})), **fields}
        return cls(**kw)

    # env_overrides is a dict: close over the config, never use it as a static argument
    __hash__ = None  # pyright: ignore[reportAssignmentType]

    # --- derived sizes -------------------------------------------------------------------------
    @property
    def steps_per_update(self) -> int:
        """Lane-steps per update: ``num_lanes * rollout_len``."""
        return self.num_lanes * self.rollout_len

    @property
    def num_updates(self) -> int:
        """``ceil(env_steps / steps_per_update)``."""
        return -(-self.env_steps // self.steps_per_update)

    @property
    def num_chunks(self) -> int:
        """``ceil(num_updates / updates_per_chunk)`` (the last chunk may overshoot env_steps)."""
        return -(-self.num_updates // self.updates_per_chunk)

    def lr_scale(self, update, demos_on: Any = False):
        """The factor of the learning rate at ``update`` (0-based, int32 scalar) -> float32: 1, or
        ``1 - update / num_updates`` under ``lr_schedule="linear"``, and under ``"linear_off"``
        where ``demos_on`` (bool scalar: the beta controller's beta > 0) is false."""
        if self.lr_schedule == "constant":
            return 1.0
        linear = jnp.clip(1.0 - update.astype(jnp.float32) / self.num_updates, 0.0, 1.0)
        if self.lr_schedule == "linear_off":
            return jnp.where(demos_on, jnp.float32(1.0), linear)
        return linear

    @property
    def lanes_per_worker(self) -> int:
        return self.num_lanes // self.num_workers

    @property
    def uses_demo(self) -> bool:
        """Whether the algorithm trains on a demonstration buffer (:data:`DEMO_ALGOS`)."""
        return self.algo in DEMO_ALGOS

    @property
    def demo_draws(self) -> int:
        """Demonstration batches of ``demo_batch`` rows drawn per update: one per learner step
        (``ppo_epochs * ppo_minibatches`` for DCDAC-PPO and DCDAC-APPO, else 1)."""
        return self.ppo_epochs * self.ppo_minibatches if self.algo in PPO_ALGOS and self.uses_demo else 1

    @property
    def worker_lags(self) -> tuple[int, ...]:
        """``lag_w = w % policy_lag`` per worker (all 0 for :data:`ON_POLICY_ALGOS`)."""
        if self.algo in ON_POLICY_ALGOS:
            return (0,) * self.num_workers
        return tuple(w % self.policy_lag for w in range(self.num_workers))

    @property
    def controller(self) -> BetaConfig:
        """The beta controller a run uses: :attr:`beta` for DCDAC and DCDAC-PPO; fixed at 0 for
        IMPALA and IPPO (no demonstration term) and at 1 for BC (only the demonstration term)."""
        if self.algo in BETA_ALGOS:
            return self.beta
        return BetaConfig(schedule="fixed", beta0=1.0 if self.algo == "bc" else 0.0)

    # --- values --------------------------------------------------------------------------------
    def values(self) -> dict[str, Any]:
        """The values a compiled update reads as arguments: every :data:`VALUE_FIELDS` field that is
        not None as a float32 scalar, and under ``"beta"`` the controller's (:attr:`controller`)
        ``BetaConfig.values()``. Stacked over runs, the argument of a vmapped group."""
        vals: dict[str, Any] = {f: jnp.asarray(np.float32(v)) for f in VALUE_FIELDS for v in [getattr(self, f)]
                                if v is not None}  # fmt: skip
        vals["beta"] = self.controller.values()
        return vals

    def program_key(self) -> dict[str, Any]:
        """:meth:`to_dict` without what does not shape the compiled program (the seed, ``env_steps``
        and the values; an optional value keeps whether it is set): equal for configurations that
        share one program."""
        d = self.to_dict()
        for f in ("seed", "env_steps", *VALUE_FIELDS):
            d[f] = None if d[f] is None else "value"
        d["beta"] = {k: "value" if k in BETA_VALUE_FIELDS else v for k, v in d["beta"].items()}
        return d

    # --- validation ----------------------------------------------------------------------------
    def validate(self) -> TrainConfig:
        """Raise ``ValueError`` with a clear message on any bad field (cheap: no compile)."""

        def bad(field, msg):
            raise ValueError(f"TrainConfig.{field}: {msg}")

        if not isinstance(self.scenario, str):
            bad("scenario", f"must be a string like '2v2', got {self.scenario!r}")
        try:
            parse_scenario(self.scenario)
        except (ValueError, TypeError) as e:
            bad("scenario", str(e))
        if self.algo not in ALGOS:
            bad("algo", f"unknown algorithm {self.algo!r}; expected one of {ALGOS}")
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
            v = getattr(self, name)
            if not _is_int(v) or v < 1:
                bad(name, f"must be an integer >= 1, got {v!r}")
        if not _is_int(self.seed):
            bad("seed", f"must be an integer, got {self.seed!r}")
        if self.num_lanes % self.num_workers:
            bad(
                "num_lanes",
                f"{self.num_lanes} lanes cannot be split evenly into "
                f"num_workers={self.num_workers} workers (num_lanes % num_workers must be 0)",
            )
        if self.algo in PPO_ALGOS and self.num_lanes % self.ppo_minibatches:
            bad(
                "ppo_minibatches",
                f"num_lanes={self.num_lanes} must be divisible by "
                f"ppo_minibatches={self.ppo_minibatches} (minibatches split the lanes)",
            )
        if not isinstance(self.hidden, tuple) or not self.hidden or not all(_is_int(h) and h >= 1 for h in self.hidden):
            bad("hidden", f"must be a non-empty tuple of positive integers, got {self.hidden!r}")
        for name in ("lr", "max_grad_norm", "rho_bar", "c_bar", "ppo_clip"):
            v = getattr(self, name)
            if not _is_num(v) or not math.isfinite(v) or v <= 0:
                bad(name, f"must be a finite number > 0, got {v!r}")
        for name in ("c_v", "c_e"):
            v = getattr(self, name)
            if not _is_num(v) or not math.isfinite(v) or v < 0:
                bad(name, f"must be a finite number >= 0, got {v!r}")
        for name, low, op in (("c_e_off", "c_e", ">= 0"), ("lr_off", "lr", "> 0")):
            v = getattr(self, name)
            if v is not None and (not _is_num(v) or not math.isfinite(v) or v < 0 or (op == "> 0" and v == 0)):
                bad(name, f"must be null ({low} throughout) or a finite number {op}, got {v!r}")
        for name in ("gamma", "gae_lambda", "vtrace_lambda"):
            v = getattr(self, name)
            if not _is_num(v) or not 0.0 <= v <= 1.0:
                bad(name, f"must be in [0, 1], got {v!r}")
        if not isinstance(self.beta, BetaConfig):
            bad("beta", f"must be a BetaConfig, got {type(self.beta).__name__}")
        if not 0.0 <= float(self.beta.beta0) <= 1.0:
            bad("beta", f"beta0 must be in [0, 1], got {self.beta.beta0}")
        if self.lr_schedule not in LR_SCHEDULES:
            bad("lr_schedule", f"unknown schedule {self.lr_schedule!r}; expected one of {LR_SCHEDULES}")
        if self.demo_mode not in DEMO_MODES:
            bad("demo_mode", f"unknown demo mode {self.demo_mode!r}; expected one of {DEMO_MODES}")
        if self.demo_advantage not in DEMO_ADVANTAGES:
            bad("demo_advantage", f"unknown demo advantage {self.demo_advantage!r}; expected one of {DEMO_ADVANTAGES}")
        for name in ("share_params", "lag_correction"):
            if not isinstance(getattr(self, name), bool):
                bad(name, f"must be a bool, got {getattr(self, name)!r}")
        if not isinstance(self.env_overrides, dict) or not all(isinstance(k, str) for k in self.env_overrides):
            bad("env_overrides", f"must be a dict of EnvParams field names, got {self.env_overrides!r}")
        try:
            check_env_overrides(self.env_overrides)
        except (TypeError, ValueError) as e:
            bad("env_overrides", str(e))
        if not -(2**63) <= self.seed < 2**63:
            bad("seed", f"must fit a signed 64-bit integer (the PRNG seed), got {self.seed}")
        last = self.num_chunks * self.updates_per_chunk * self.steps_per_update
        if last >= MAX_ENV_STEPS:
            bad(
                "env_steps",
                f"{self.env_steps:,} rounds up to {last:,} env steps in whole chunks; the on-device "
                f"counter (int32) holds at most {MAX_ENV_STEPS - 1:,}",
            )
        return self

    def make_env(self) -> Env:
        """The environment of this config (``make_env(scenario, **env_overrides)``)."""
        return make_env(self.scenario, **self.env_overrides)

    # --- JSON ----------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable dict (``hidden`` as a list, ``beta`` as a dict)."""
        d = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "beta":
                v = dataclasses.asdict(v)
            elif f.name == "hidden":
                v = list(v)
            elif f.name == "env_overrides":
                v = dict(v)
            d[f.name] = v
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> TrainConfig:
        """Inverse of :meth:`to_dict` (missing keys take defaults, but those of :data:`SINCE_V1`
        the value of the runs written before them; unknown keys are an error)."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"TrainConfig.from_dict: unknown key(s) {unknown}")
        kw = dict(d)
        for name, value in SINCE_V1.items():  # the top-level fields; beta's below
            if "." not in name:
                kw.setdefault(name, copy.deepcopy(value))
        if "beta" in kw and not isinstance(kw["beta"], Mapping):
            raise ValueError(f"TrainConfig.beta: must be a JSON object of BetaConfig fields, got {kw['beta']!r}")
        if "beta" in kw:
            beta = dict(kw["beta"])
            # runs written before per-worker controllers were removed say per_worker: false
            if beta.get("per_worker", False) is not False:
                raise ValueError(
                    "TrainConfig.from_dict: beta.per_worker is no longer supported (one beta controller per run)"
                )
            beta.pop("per_worker", None)
            beta.setdefault("gate", SINCE_V1["beta.gate"])
            bnames = {f.name for f in dataclasses.fields(BetaConfig)}
            bunknown = sorted(set(beta) - bnames)
            if bunknown:
                raise ValueError(f"TrainConfig.from_dict: unknown beta key(s) {bunknown}")
            try:
                kw["beta"] = BetaConfig(**beta)
            except (TypeError, ValueError) as e:
                raise ValueError(f"TrainConfig.beta: {e}") from None
        if "hidden" in kw:
            if not isinstance(kw["hidden"], (list, tuple)):
                raise ValueError(f"TrainConfig.hidden: must be a list of positive integers, got {kw['hidden']!r}")
            kw["hidden"] = tuple(kw["hidden"])
        if "env_overrides" in kw:
            if kw["env_overrides"] is not None and not isinstance(kw["env_overrides"], Mapping):
                raise ValueError(
                    f"TrainConfig.env_overrides: must be a JSON object of EnvParams fields, got {kw['env_overrides']!r}"
                )
            kw["env_overrides"] = dict(kw["env_overrides"] or {})
        return cls(**kw)


VALUE_FIELDS = value_fields(TrainConfig)
"""``TrainConfig`` fields that are values (:data:`VALUE`)."""
BETA_VALUE_FIELDS = value_fields(BetaConfig)
"""``BetaConfig`` fields that are values."""
VALUE_KEYS = ("seed", *VALUE_FIELDS, *(f"beta.{f}" for f in BETA_VALUE_FIELDS))
"""Dotted ``--set`` / ``--grid`` keys whose values a vmapped group may vary (the seed too)."""
