"""Static configuration of a training run: :class:`TrainConfig` and ``--set`` overrides.

A ``TrainConfig`` is a frozen dataclass (JSON round trip through :meth:`TrainConfig.to_dict` /
:meth:`TrainConfig.from_dict`); :meth:`TrainConfig.validate` checks every field with a message
that names it, before anything is compiled.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Mapping
from typing import Any

import jax.numpy as jnp
import numpy as np

from dcdac_jax.learn.algos import ALGOS, BETA_ALGOS, DEMO_ALGOS, DEMO_MODES, LR_SCHEDULES, ON_POLICY_ALGOS, PPO_ALGOS
from dcdac_jax.learn.beta import BetaConfig, value_fields
from dcdac_jax.learn.config_checks import check_train_config
from dcdac_jax.soccer import make_env
from dcdac_jax.soccer.env import Env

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
``lr``, decayed linearly from the start). :meth:`TrainConfig.for_scenario` applies them."""
VALUE = {"value": True}
"""Field metadata of a *value*: a number the compiled update reads as an argument, not a constant,
so configurations that differ only in values (and the seed) share one compiled program and can
be trained together under ``jax.vmap`` (:meth:`TrainConfig.values`)."""


def value_field(default):
    """A dataclass field holding a value (:data:`VALUE`)."""
    return dataclasses.field(default=default, metadata=VALUE)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Static configuration of a training run: every field below, each documented where it is
    declared. JSON round trip through :meth:`to_dict` / :meth:`from_dict`; :meth:`validate`
    checks every field; :meth:`for_scenario` gives ``dcdac train --scenario``'s defaults."""

    scenario: str = "2v2"
    """``"<offense>v<defense>"``, e.g. ``"2v2"`` (the defense counts the goalie)."""
    algo: str = "dcdac-appo"
    """The learner (:data:`ALGOS`): ``"dcdac-appo"``, eq. 7's fused loss with V-trace (eqs. 1-3)
    against workers acting on lagged snapshots, ``ppo_epochs x ppo_minibatches`` clipped passes
    per batch; ``"dcdac"``, the same with one gradient step per batch; ``"dcdac-ppo"``, the
    demonstration term on IPPO's on-policy clipped surrogate and GAE; ``"impala"`` (beta = 0),
    ``"bc"`` (demonstrations only), ``"ippo"``."""
    env_steps: int = 6_000_000
    """Budget in lane-steps; the host loop runs :attr:`num_chunks` whole chunks (4v5's default is
    15M: :data:`SCENARIO_DEFAULTS`)."""
    seed: int = 0
    """The run's seed: ``init(jax.random.key(seed))`` and its demonstration dataset's."""
    num_lanes: int = 256
    """Parallel environment lanes ``L``."""
    rollout_len: int = 16
    """Steps per rollout ``T``."""
    num_workers: int = 4
    """Workers ``W``; the lanes are split into ``W`` contiguous blocks of ``L / W``."""
    policy_lag: int = 2
    """Snapshots ``K``; worker ``w`` acts with the parameters ``w % K`` updates old."""
    hidden: tuple[int, ...] = (128, 128)
    """Widths of the network's hidden layers."""
    lr: float = value_field(2e-3)
    """Adam's learning rate (the paper's is 6e-4)."""
    lr_off: float | None = value_field(5e-4)
    """The learning rate once the beta controller's beta is 0 (:data:`BETA_ALGOS`); ``None``:
    ``lr`` throughout (4v5's default)."""
    lr_schedule: str = "linear_off"
    """:data:`LR_SCHEDULES`: ``"constant"`` (the paper); ``"linear"``, the rate in use times
    ``1 - update / num_updates``, 0 at the end of the budget (a run extended by ``--resume``
    recomputes it); ``"linear_off"``, constant while beta > 0 and that factor once beta is 0
    (algorithms without beta decay from the start). 2v5 uses ``"constant"``, 4v5 ``"linear"``."""
    max_grad_norm: float = value_field(40.0)
    """Global-norm gradient clipping."""
    gamma: float = value_field(0.99)
    """The discount factor."""
    c_v: float = value_field(0.5)
    """Value-loss cost (eq. 7)."""
    c_e: float = value_field(0.003)
    """Entropy cost (eq. 7)."""
    c_e_off: float | None = value_field(None)
    """The entropy cost once beta is 0; ``None``: ``c_e`` throughout."""
    rho_bar: float = value_field(1.0)
    """V-trace's truncation of the importance ratio in the targets (eq. 1)."""
    c_bar: float = value_field(1.0)
    """V-trace's truncation of the trace coefficients (eq. 1)."""
    vtrace_lambda: float = value_field(0.95)
    """V-trace's ``lambda`` (trace coefficients ``lambda min(c_bar, rho)``; 1 is eq. 1 as written)."""
    beta: BetaConfig = dataclasses.field(default_factory=BetaConfig)
    """The beta controller (:class:`~dcdac_jax.learn.beta.BetaConfig`): by default the adaptive
    plateau rule from beta0 = 0.1, gated on the demonstrator's goal rate."""
    demo_mode: str = "weight"
    """``"weight"`` (eq. 7's weight beta) or ``"sample"`` (the demonstration term on with
    probability beta per update, Algorithm 1)."""
    demo_batch: int = 256
    """Demonstration rows per learner step."""
    demo_advantage: str = "clipped_positive"
    """The demonstration advantage: ``"clipped_positive"``, ``max(G - V, 0)``;
    ``"normalised_positive"``, that over its batch mean; ``"return_minus_value"``, eq. 4 as written."""
    share_params: bool = True
    """One network shared by all attackers; ``False``: one learner per attacker (the paper's)."""
    updates_per_chunk: int = 10
    """Updates fused in one compiled ``update_chunk`` call."""
    ppo_epochs: int = 4
    """Passes over each batch (:data:`PPO_ALGOS`)."""
    ppo_minibatches: int = 4
    """Minibatches of lanes per pass; DCDAC-PPO and DCDAC-APPO draw ``demo_batch`` fresh
    demonstration rows for each."""
    ppo_clip: float = value_field(0.2)
    """The clipping range of the clipped surrogate."""
    gae_lambda: float = value_field(0.95)
    """GAE's ``lambda`` (IPPO, DCDAC-PPO)."""
    lag_correction: bool = True
    """V-trace's importance ratios ``pi_old / mu`` against the lagged behaviour; ``False`` sets
    them to 1."""
    env_overrides: Mapping[str, Any] = dataclasses.field(default_factory=lambda: dict(TEAM_GOAL_REWARD))
    """``EnvParams`` fields given to ``make_env`` (default :data:`TEAM_GOAL_REWARD`; HFO's own
    reward is ``{}``)."""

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
        """Raise ``ValueError`` naming the field on any bad value (cheap: no compile) -> self."""
        check_train_config(self)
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
