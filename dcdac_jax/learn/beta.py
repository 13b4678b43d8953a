"""The adaptive demonstration weight beta (paper section 3).

A small controller, jittable end to end, that watches the training goal rate once per
*reporting window* and sets the weight ``beta`` of the demonstration loss in eq. (7).

Bookkeeping shared by every schedule, on each :func:`beta_update` call with a finite goal rate
``g``:

* *improvement* means ``g > best + min_delta`` (strict, as Keras' early stopping); then
  ``best <- g`` and ``since_best <- 0``;
* otherwise ``since_best <- since_best + 1`` and ``best`` is kept (a gain smaller than
  ``min_delta`` does not move ``best``, so slow creep cannot postpone the switch forever).

With ``gate="demonstrator"`` (plateau and smooth schedules) a stalled window counts towards
``patience`` only once ``best`` exceeds the demonstrator's goal rate in the demonstration buffer
(``DemoBuffer.goal_rate``): the rule judges the plateau of a learner that has overtaken its
demonstrator, not of one still catching up (ours; the paper's rule is ``gate="none"``).

``best`` starts at ``-inf`` so the first finite window is always an improvement. A NaN goal rate
means no episode ended in the window: ``best`` and ``since_best`` (and hence beta, except under
the clock-driven ``"linear"`` schedule) are left unchanged. ``steps`` counts every call,
NaN windows included.

Schedules (``BetaConfig.schedule``):

* ``"fixed"``: ``beta = beta0`` forever (the ablation, Fig. 7; ``beta0 = 0`` is IMPALA).
* ``"plateau"`` (paper): ``beta = beta0`` until the goal rate has failed to improve by
  ``min_delta`` for ``patience`` consecutive (valid) updates, then ``beta = 0`` forever.
* ``"smooth"`` (ours): once ``since_best >= max(1, patience // 2)``, beta is multiplied by
  ``decay_rate`` on every further non-improving update; an improvement resets ``since_best`` and
  so *pauses* the decay, but beta never grows back. When beta falls below ``floor`` it becomes
  0 forever. This phases the demonstrations out gradually instead of in one step.
* ``"linear"``: ``beta = beta0 * max(0, 1 - steps / horizon)``, i.e. beta0 -> 0 linearly over
  ``horizon`` controller updates, regardless of the goal rate.

The state is scalars and the goal rate a scalar (aggregate goals / episodes over workers first,
e.g. with :func:`goal_rate_from_counts`).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import numbers

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

SCHEDULES = ("fixed", "plateau", "smooth", "linear")
GATES = ("none", "demonstrator")
DEFAULT_PATIENCE = 30
"""Reporting windows without improvement before the plateau switch (the paper's is 10)."""


def value_fields(cls) -> tuple[str, ...]:
    """The fields of a configuration dataclass marked as values (metadata ``{"value": True}``)."""
    return tuple(f.name for f in dataclasses.fields(cls) if f.metadata.get("value"))


def with_values(config, values: dict):
    """A copy of ``config`` whose value fields hold ``values`` (traced arrays inside a compiled
    update), set without validation: what the learners and the controller compute with."""
    new = copy.copy(config)
    for name, v in values.items():
        object.__setattr__(new, name, v)
    return new


_VALUE = {"value": True}
_INT_VALUES = ("patience", "horizon")


@dataclasses.dataclass(frozen=True)
class BetaConfig:
    """Static (hashable) configuration of the beta controller; see the module docstring.

    Attributes:
        schedule: one of ``"fixed"``, ``"plateau"``, ``"smooth"``, ``"linear"``.
        beta0: initial weight, in [0, 1] (paper: 0.1).
        patience: non-improving updates before the plateau switch (>= 1; default
            :data:`DEFAULT_PATIENCE`); ``"smooth"`` starts decaying after ``max(1, patience // 2)``.
        min_delta: the least goal-rate gain that counts as an improvement (>= 0).
        decay_rate: ``"smooth"``: factor per non-improving update, in (0, 1].
        floor: ``"smooth"``: beta below this becomes 0 for good (>= 0).
        horizon: ``"linear"``: number of updates to reach 0 (>= 1).
        gate: ``"demonstrator"`` (default) or ``"none"`` (paper): stalled windows count towards
            ``patience`` only once the best goal rate exceeds the demonstrator's.
    """

    schedule: str = "plateau"
    beta0: float = dataclasses.field(default=0.1, metadata=_VALUE)
    patience: int = dataclasses.field(default=DEFAULT_PATIENCE, metadata=_VALUE)
    min_delta: float = dataclasses.field(default=0.01, metadata=_VALUE)
    decay_rate: float = dataclasses.field(default=0.5, metadata=_VALUE)
    floor: float = dataclasses.field(default=1e-3, metadata=_VALUE)
    horizon: int = dataclasses.field(default=1000, metadata=_VALUE)
    gate: str = "demonstrator"

    def __post_init__(self):
        def is_int(x):
            return isinstance(x, numbers.Integral) and not isinstance(x, bool)

        def is_num(x):
            return isinstance(x, numbers.Real) and not isinstance(x, bool) and math.isfinite(x)

        if self.schedule not in SCHEDULES:
            raise ValueError(f"BetaConfig.schedule: unknown schedule {self.schedule!r}; expected one of {SCHEDULES}")
        if self.gate not in GATES:
            raise ValueError(f"BetaConfig.gate: unknown gate {self.gate!r}; expected one of {GATES}")
        for name in ("beta0", "min_delta", "decay_rate", "floor"):
            if not is_num(getattr(self, name)):
                raise ValueError(f"BetaConfig.{name} must be a finite number, got {getattr(self, name)!r}")
        for name in ("patience", "horizon"):
            if not is_int(getattr(self, name)) or getattr(self, name) < 1:
                raise ValueError(f"BetaConfig.{name} must be an integer >= 1, got {getattr(self, name)!r}")
        if not (0.0 <= float(self.beta0) <= 1.0):
            raise ValueError(f"BetaConfig.beta0 must be in [0, 1], got {self.beta0}")
        if not (float(self.min_delta) >= 0.0):
            raise ValueError(f"BetaConfig.min_delta must be >= 0, got {self.min_delta}")
        if not (0.0 < float(self.decay_rate) <= 1.0):
            raise ValueError(f"BetaConfig.decay_rate must be in (0, 1], got {self.decay_rate}")
        if not (float(self.floor) >= 0.0):
            raise ValueError(f"BetaConfig.floor must be >= 0, got {self.floor}")

    def values(self) -> dict[str, jax.Array]:
        """The value fields as scalars (``patience``, ``horizon`` int32, the rest float32)."""
        return {f: jnp.asarray(np.int32(v) if f in _INT_VALUES else np.float32(v))
                for f in value_fields(BetaConfig) for v in [getattr(self, f)]}  # fmt: skip


@struct.dataclass
class BetaState:
    """Controller state (float32 / int32 scalars).

    Attributes:
        beta: current weight of the demonstration loss (float32).
        best: best goal rate seen so far (float32, ``-inf`` before the first valid window).
        since_best: valid reporting windows since the last improvement (int32).
        steps: number of :func:`beta_update` calls so far (int32).
    """

    beta: jax.Array
    best: jax.Array
    since_best: jax.Array
    steps: jax.Array


def beta_init(cfg: BetaConfig) -> BetaState:
    """Initial state: ``beta = beta0``, ``best = -inf``, counters 0."""
    shape = ()
    return BetaState(
        beta=jnp.full(shape, cfg.beta0, jnp.float32),
        best=jnp.full(shape, -jnp.inf, jnp.float32),
        since_best=jnp.zeros(shape, jnp.int32),
        steps=jnp.zeros(shape, jnp.int32),
    )


def beta_update(
    cfg: BetaConfig, state: BetaState, goal_rate: jax.Array | float, demo_rate: jax.Array | float | None = None
) -> BetaState:
    """Advance the controller by one reporting window with the window's goal rate.

    Args:
        cfg: configuration; its value fields may hold arrays (:func:`with_values`), the schedule
            and the gate are static.
        state: current :class:`BetaState`.
        goal_rate: goals / episodes over the window (scalar).
            NaN (no episode ended) leaves ``best`` / ``since_best`` / beta unchanged.
        demo_rate: the demonstrator's goal rate (scalar); required by ``gate="demonstrator"``.

    Returns:
        The new :class:`BetaState`.
    """
    g = jnp.asarray(goal_rate, jnp.float32)
    if g.ndim != 0:
        raise ValueError(
            f"beta_update: expects a scalar goal rate, got shape {g.shape}; aggregate over "
            "workers first (goal_rate_from_counts of the summed counts)"
        )

    valid = jnp.isfinite(g)
    improved = valid & (g > state.best + cfg.min_delta)
    best = jnp.where(improved, g, state.best)
    if cfg.gate == "demonstrator" and cfg.schedule in ("plateau", "smooth"):
        if demo_rate is None:
            raise ValueError("beta_update: gate='demonstrator' needs the demonstrator's goal rate (demo_rate)")
        stalled = valid & ~improved & (best > jnp.asarray(demo_rate, jnp.float32))
    else:
        stalled = valid & ~improved
    since_best = jnp.where(improved, 0, jnp.where(stalled, state.since_best + 1, state.since_best))
    since_best = since_best.astype(jnp.int32)
    steps = state.steps + 1
    beta = state.beta
    off = beta <= 0.0  # 0 is absorbing for the adaptive schedules

    if cfg.schedule == "fixed":
        beta = jnp.full_like(beta, cfg.beta0)
    elif cfg.schedule == "plateau":
        beta = jnp.where(off | (since_best >= cfg.patience), 0.0, beta)
    elif cfg.schedule == "smooth":
        start = jnp.maximum(1, cfg.patience // 2)  # patience may be an array (with_values)
        decayed = jnp.where(stalled & (since_best >= start), beta * cfg.decay_rate, beta)
        beta = jnp.where(off | (decayed < cfg.floor), 0.0, decayed)
    elif cfg.schedule == "linear":
        frac = jnp.clip(1.0 - steps.astype(jnp.float32) / cfg.horizon, 0.0, 1.0)
        beta = cfg.beta0 * frac
    else:  # pragma: no cover - rejected in BetaConfig.__post_init__
        raise ValueError(f"unknown schedule {cfg.schedule!r}")

    return BetaState(beta=beta.astype(jnp.float32), best=best, since_best=since_best, steps=steps)


def goal_rate_from_counts(goals: jax.Array, episodes: jax.Array) -> jax.Array:
    """``goals / episodes`` over a window, NaN where no episode ended (``episodes == 0``)."""
    goals = jnp.asarray(goals, jnp.float32)
    episodes = jnp.asarray(episodes, jnp.float32)
    return jnp.where(episodes > 0, goals / jnp.maximum(episodes, 1.0), jnp.nan)
