"""The jit-compiled trainer core: DCDAC, IMPALA, behaviour cloning and IPPO (SPEC section 3).

One call of :meth:`Trainer.run_chunk` is one compiled program: a ``lax.scan`` over
``updates_per_chunk`` *updates*, each of which is

1. a **rollout** (``lax.scan`` over ``rollout_len`` steps of all ``num_lanes`` auto-resetting
   lanes). The lanes are split into ``num_workers`` contiguous blocks; worker ``w`` acts with the
   parameter snapshot ``lag_w = w % policy_lag`` updates old (``worker_params`` on the policy-lag
   ring buffer) and records the behaviour log-probabilities ``log mu(a|s)``. ``policy_lag = 1``
   is synchronous (every worker acts with the current parameters).
2. a **learner update** on the trajectory ``[T, L, A, ...]`` (and, for DCDAC / BC, a batch of
   ``demo_batch`` demonstration rows), one Adam step (``optax.chain(clip_by_global_norm, adam)``)
   for DCDAC / IMPALA / BC, ``ppo_epochs x ppo_minibatches`` steps for IPPO;
3. ``lag_push`` of the new parameters.

DCDAC learner (paper eqs. 1-7):

* ``logits, V`` of the *current* parameters on the trajectory; ``log_rhos = log pi - log mu``;
* per-step discounts ``gamma (1 - done)``; a **truncated** step (time limit, not a terminal
  state) gets ``gamma * V(final_obs)`` (current parameters, stop-gradient) added to its reward and
  is otherwise treated as terminal (discount 0), which bootstraps the cut episode from the value
  of its real final observation instead of the reset observation that follows it;
  ``bootstrap = V(obs after the last step)``;
* V-trace (eq. 1) per attacker (trailing batch ``[L, A]``) with ``rho_bar``, ``c_bar``
  (``pg_rho_bar = rho_bar``);
* ``l_pg`` (eq. 2), ``l_v`` (eq. 5), entropy ``H`` (eq. 6), ``l_D`` (eq. 4) on the demo batch with
  ``A = G^D - V(s^D)`` from the same network (stop-gradient), combined by eq. (7)
  ``l = beta l_D + (1 - beta)(l_pg + c_v l_v - c_e H)``.

Beta. The beta controller (:mod:`dcdac_jax.learn.beta`) is stepped **once per chunk** (the
reporting window of ``updates_per_chunk`` updates, 40,960 env steps by default), with the goal
rate of the episodes that ended in that chunk (NaN if none: the controller then holds); the
resulting beta weights every update of the next chunk, and ``patience`` counts chunks.
(Stepping it per update, on ~40 episodes, switched beta off on noise within the first chunk.) With
``BetaConfig.per_worker`` each worker has its own controller fed by its own lanes' goal rate;
each lane's RL loss terms are then weighted by ``1 - beta_worker(lane)`` and the demo loss by the
mean beta over workers (which reduces to eq. 7 when all betas are equal).

``demo_mode``:

* ``"weight"`` (default, eq. 7): ``beta`` is the loss weight above;
* ``"sample"`` (Algorithm 1 read literally: "randomly select sampling from the demonstration data
  and the worker's data according to beta"): every update draws ``b ~ Bernoulli(beta)`` (one per
  worker with ``per_worker``) and uses ``l = b l_D + (1 - b)(l_pg + c_v l_v - c_e H)``, i.e. an
  update is a pure demonstration update with probability beta.

Algorithms (``algo``): ``"dcdac"`` as above (demo buffer required); ``"impala"`` = DCDAC with beta
forced to 0 (no demo buffer needed); ``"bc"``: cross-entropy on the demonstrations only, the
rollout still runs with the current policy to measure the goal rate; ``"ippo"``: independent PPO
per attacker on the same rollout, behaviour = current parameters (no lag, ``policy_lag`` and
``num_workers`` only split the statistics), GAE(``gae_lambda``), clipped ratio, per-minibatch
advantage normalisation, value and entropy terms.

State and determinism. :class:`TrainState` is a pure pytree of arrays (the PRNG key is kept as raw
``uint32`` key data), so it can be saved with any array checkpointer and restored; the same seed
gives bit-identical chunks on the same machine.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from dcdac_jax.demo.dataset import DemoBuffer, sample_demo
from dcdac_jax.learn import losses as L
from dcdac_jax.learn.beta import BetaConfig, BetaState, beta_init, beta_update, goal_rate_from_counts
from dcdac_jax.learn.networks import ActorCritic, apply_agents, log_prob_entropy, sample_actions
from dcdac_jax.learn.policy_lag import PolicyLag, lag_init, lag_push, worker_params
from dcdac_jax.soccer import GOAL, make_env, parse_scenario
from dcdac_jax.soccer.env import Env
from dcdac_jax.soccer.params import EnvParams
from dcdac_jax.vtrace import vtrace

__all__ = [
    "ALGOS",
    "DEMO_MODES",
    "NUM_OUTCOMES",
    "EpisodeStats",
    "TrainConfig",
    "TrainState",
    "Trainer",
    "Trajectory",
    "make_train",
    "vtrace_targets",
]

ALGOS = ("dcdac", "impala", "bc", "ippo")
DEMO_MODES = ("weight", "sample")
NUM_OUTCOMES = 5  # IN_PLAY, GOAL, CAPTURED_BY_DEFENSE, OUT_OF_BOUNDS, OUT_OF_TIME
# Default departures from the paper, measured on 2v2 over 6M steps (experiments/results/tune/2v2):
# the paper settings (lr 6e-4, A = G - V, patience 10) reach 0.330; clipped A and patience 30
# with lr 1e-3 reach 0.512, with lr 2e-3 0.597 (the demonstrator: 0.482). See README "Training".
DEFAULT_PATIENCE = 30

sg = jax.lax.stop_gradient


# ----------------------------------------------------------------------------------------------
# Configuration
# ----------------------------------------------------------------------------------------------


def _is_int(x) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, bool)


def _is_num(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Static configuration of a training run (JSON round-trip: :meth:`to_dict` / :meth:`from_dict`).

    Attributes:
        scenario: ``"<offense>v<defense>"``, e.g. ``"2v2"``.
        algo: ``"dcdac"``, ``"impala"``, ``"bc"`` or ``"ippo"``.
        env_steps: total lane-steps budget (the host loop runs :attr:`num_chunks` chunks).
        seed: run seed (the host loop's ``init(jax.random.PRNGKey(seed))``).
        num_lanes: parallel environment lanes ``L``.
        rollout_len: steps per rollout ``T``.
        num_workers: ``W``; lanes are split into ``W`` contiguous blocks of ``L / W``.
        policy_lag: ``K`` snapshots; worker ``w`` acts with the snapshot ``w % K`` updates old.
        hidden: torso widths.
        lr, max_grad_norm: Adam learning rate (default 2e-3; the paper's 6e-4 is ``lr=6e-4``),
            global-norm gradient clipping.
        gamma, c_v, c_e, rho_bar, c_bar: discount, value / entropy costs, V-trace truncations.
        beta: the beta controller's :class:`BetaConfig` (default: plateau, beta0 = 0.1,
            patience :data:`DEFAULT_PATIENCE` = 30 chunks = 1.2M env steps).
        demo_mode: ``"weight"`` (eq. 7) or ``"sample"`` (Bernoulli(beta) per update).
        demo_batch: demonstration rows per update.
        demo_advantage: ``"clipped_positive"`` (default, ``max(G - V, 0)``) or
            ``"return_minus_value"`` (paper, eq. 4 as written).
        share_params: one network shared by all attackers instead of independent learners.
        updates_per_chunk: updates fused in one compiled :meth:`Trainer.run_chunk` call.
        ppo_epochs, ppo_minibatches, ppo_clip, gae_lambda: IPPO only (minibatches split lanes).
        env_overrides: ``EnvParams`` field overrides passed to ``make_env``.
    """

    scenario: str = "2v2"
    algo: str = "dcdac"
    env_steps: int = 6_000_000
    seed: int = 0
    num_lanes: int = 256
    rollout_len: int = 16
    num_workers: int = 4
    policy_lag: int = 2
    hidden: tuple[int, ...] = (128, 128)
    lr: float = 2e-3
    max_grad_norm: float = 40.0
    gamma: float = 0.99
    c_v: float = 0.5
    c_e: float = 0.01
    rho_bar: float = 1.0
    c_bar: float = 1.0
    beta: BetaConfig = dataclasses.field(default_factory=lambda: BetaConfig(patience=DEFAULT_PATIENCE))
    demo_mode: str = "weight"
    demo_batch: int = 256
    demo_advantage: str = "clipped_positive"
    share_params: bool = False
    updates_per_chunk: int = 10
    ppo_epochs: int = 4
    ppo_minibatches: int = 4
    ppo_clip: float = 0.2
    gae_lambda: float = 0.95
    env_overrides: Mapping[str, Any] = dataclasses.field(default_factory=dict)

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

    __hash__ = None  # env_overrides is a dict; close over the config, never use it as a static arg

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

    @property
    def lanes_per_worker(self) -> int:
        return self.num_lanes // self.num_workers

    @property
    def uses_demo(self) -> bool:
        """Whether the algorithm needs a demonstration buffer (dcdac, bc)."""
        return self.algo in ("dcdac", "bc")

    @property
    def worker_lags(self) -> tuple[int, ...]:
        """``lag_w = w % policy_lag`` per worker (all 0 for bc / ippo, which act on-policy)."""
        if self.algo in ("bc", "ippo"):
            return (0,) * self.num_workers
        return tuple(w % self.policy_lag for w in range(self.num_workers))

    # --- validation ----------------------------------------------------------------------------
    def validate(self) -> "TrainConfig":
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
        for name in ("env_steps", "num_lanes", "rollout_len", "num_workers", "policy_lag",
                     "demo_batch", "updates_per_chunk", "ppo_epochs", "ppo_minibatches"):
            v = getattr(self, name)
            if not _is_int(v) or v < 1:
                bad(name, f"must be an integer >= 1, got {v!r}")
        if not _is_int(self.seed):
            bad("seed", f"must be an integer, got {self.seed!r}")
        if self.num_lanes % self.num_workers:
            bad("num_lanes", f"{self.num_lanes} lanes cannot be split evenly into "
                f"num_workers={self.num_workers} workers (num_lanes % num_workers must be 0)")
        if self.algo == "ippo" and self.num_lanes % self.ppo_minibatches:
            bad("ppo_minibatches", f"num_lanes={self.num_lanes} must be divisible by "
                f"ppo_minibatches={self.ppo_minibatches} (minibatches split the lanes)")
        if not isinstance(self.hidden, tuple) or not self.hidden or not all(
            _is_int(h) and h >= 1 for h in self.hidden
        ):
            bad("hidden", f"must be a non-empty tuple of positive integers, got {self.hidden!r}")
        for name in ("lr", "max_grad_norm", "rho_bar", "c_bar", "ppo_clip"):
            v = getattr(self, name)
            if not _is_num(v) or not math.isfinite(v) or v <= 0:
                bad(name, f"must be a finite number > 0, got {v!r}")
        for name in ("c_v", "c_e"):
            v = getattr(self, name)
            if not _is_num(v) or not math.isfinite(v) or v < 0:
                bad(name, f"must be a finite number >= 0, got {v!r}")
        for name in ("gamma", "gae_lambda"):
            v = getattr(self, name)
            if not _is_num(v) or not 0.0 <= v <= 1.0:
                bad(name, f"must be in [0, 1], got {v!r}")
        if not isinstance(self.beta, BetaConfig):
            bad("beta", f"must be a BetaConfig, got {type(self.beta).__name__}")
        if not 0.0 <= float(self.beta.beta0) <= 1.0:
            bad("beta", f"beta0 must be in [0, 1], got {self.beta.beta0}")
        if self.demo_mode not in DEMO_MODES:
            bad("demo_mode", f"unknown demo mode {self.demo_mode!r}; expected one of {DEMO_MODES}")
        if self.demo_advantage not in L.DEMO_ADVANTAGES:
            bad("demo_advantage", f"unknown demo advantage {self.demo_advantage!r}; "
                f"expected one of {L.DEMO_ADVANTAGES}")
        if not isinstance(self.share_params, bool):
            bad("share_params", f"must be a bool, got {self.share_params!r}")
        if not isinstance(self.env_overrides, dict) or not all(isinstance(k, str) for k in self.env_overrides):
            bad("env_overrides", f"must be a dict of EnvParams field names, got {self.env_overrides!r}")
        fields = {f.name for f in dataclasses.fields(EnvParams)}
        unknown = sorted(set(self.env_overrides) - fields)
        if unknown:
            bad("env_overrides", f"unknown EnvParams field(s) {unknown}")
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
    def from_dict(cls, d: Mapping[str, Any]) -> "TrainConfig":
        """Inverse of :meth:`to_dict` (missing keys take defaults; unknown keys are an error)."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"TrainConfig.from_dict: unknown key(s) {unknown}")
        kw = dict(d)
        if "beta" in kw and isinstance(kw["beta"], Mapping):
            bnames = {f.name for f in dataclasses.fields(BetaConfig)}
            bunknown = sorted(set(kw["beta"]) - bnames)
            if bunknown:
                raise ValueError(f"TrainConfig.from_dict: unknown beta key(s) {bunknown}")
            kw["beta"] = BetaConfig(**kw["beta"])
        if "hidden" in kw:
            kw["hidden"] = tuple(kw["hidden"])
        if "env_overrides" in kw:
            kw["env_overrides"] = dict(kw["env_overrides"] or {})
        return cls(**kw)


# ----------------------------------------------------------------------------------------------
# State
# ----------------------------------------------------------------------------------------------


@struct.dataclass
class EpisodeStats:
    """Counters over the current reporting window (one chunk; zeroed at the start of each chunk).

    Attributes:
        goals, episodes: int32 scalars, episodes ended / scored in the window.
        worker_goals, worker_episodes: int32 ``[W]``.
        return_sum: float32 ``[A]``, sum over ended episodes of each attacker's episode return.
        length_sum: int32, sum of the ended episodes' lengths (cycles).
        outcome_counts: int32 ``[5]``, ended episodes by outcome code.
    """

    goals: jax.Array
    episodes: jax.Array
    worker_goals: jax.Array
    worker_episodes: jax.Array
    return_sum: jax.Array
    length_sum: jax.Array
    outcome_counts: jax.Array

    @classmethod
    def zeros(cls, num_workers: int, num_agents: int) -> "EpisodeStats":
        return cls(
            goals=jnp.zeros((), jnp.int32),
            episodes=jnp.zeros((), jnp.int32),
            worker_goals=jnp.zeros((num_workers,), jnp.int32),
            worker_episodes=jnp.zeros((num_workers,), jnp.int32),
            return_sum=jnp.zeros((num_agents,), jnp.float32),
            length_sum=jnp.zeros((), jnp.int32),
            outcome_counts=jnp.zeros((NUM_OUTCOMES,), jnp.int32),
        )


@struct.dataclass
class TrainState:
    """Everything that evolves during training; a pure pytree of arrays.

    Attributes:
        params: network variables, leaves ``[P, ...]`` (``P = A``, or 1 with ``share_params``).
        opt_state: optax state of ``chain(clip_by_global_norm, adam)``.
        lag: :class:`PolicyLag` ring buffer of the last ``policy_lag`` parameter snapshots.
        beta: :class:`BetaState` (scalars, or ``[W]`` with ``BetaConfig.per_worker``).
        env_state: batched environment state, leaves ``[L, ...]``.
        obs: float32 ``[L, A, D]``, current observations.
        ep_return: float32 ``[L, A]``, return so far of each lane's running episode.
        key: uint32 raw PRNG key data (``jax.random.key_data`` layout).
        update: int32, updates done so far.
        env_steps: int32, lane-steps done so far.
        stats: :class:`EpisodeStats` of the last (current) reporting window.
    """

    params: Any
    opt_state: Any
    lag: PolicyLag
    beta: BetaState
    env_state: Any
    obs: jax.Array
    ep_return: jax.Array
    key: jax.Array
    update: jax.Array
    env_steps: jax.Array
    stats: EpisodeStats


@struct.dataclass
class Trajectory:
    """One rollout, time-major ``[T, L, ...]``.

    Attributes:
        obs: ``[T, L, A, D]`` observation before each step; ``last_obs`` ``[L, A, D]`` after the last.
        action: int32 ``[T, L, A]``; ``logp_mu`` ``[T, L, A]`` behaviour log-probabilities;
        value_mu: ``[T, L, A]`` behaviour values (used by IPPO, where behaviour = current).
        reward: ``[T, L, A]``; ``terminated``, ``truncated``: bool ``[T, L]``;
        final_obs: ``[T, L, A, D]`` pre-reset observation (bootstraps truncated steps).
    """

    obs: jax.Array
    action: jax.Array
    logp_mu: jax.Array
    value_mu: jax.Array
    reward: jax.Array
    terminated: jax.Array
    truncated: jax.Array
    final_obs: jax.Array
    last_obs: jax.Array


def _to_key_data(key) -> jax.Array:
    key = jnp.asarray(key) if not isinstance(key, jax.Array) else key
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        return jax.random.key_data(key)
    return key.astype(jnp.uint32)


def _global_norm(tree) -> jax.Array:
    tree_ns = getattr(optax, "tree", None)
    if tree_ns is not None and hasattr(tree_ns, "norm"):
        return tree_ns.norm(tree)
    return optax.global_norm(tree)  # older optax


def _bootstrapped_rewards(cfg: TrainConfig, traj: Trajectory, v_final: jax.Array):
    """Rewards and discounts ``[T, L, A]`` with truncated steps bootstrapped (see module doc)."""
    term = traj.terminated[..., None]
    trunc = (traj.truncated & ~traj.terminated)[..., None]
    rewards = traj.reward + jnp.where(trunc, cfg.gamma * sg(v_final), 0.0)
    discounts = cfg.gamma * (1.0 - (term | trunc).astype(jnp.float32))
    discounts = jnp.broadcast_to(discounts, rewards.shape)
    return rewards, discounts


def final_values(net: ActorCritic, params, traj: Trajectory) -> jax.Array:
    """``V(final_obs)`` ``[T, L, A]`` (stop-gradient) for :func:`_bootstrapped_rewards`.

    Only truncated steps read it, and a 16-step trajectory rarely holds one (2v2 episodes last
    ~75 of the 500 allowed cycles), so the forward pass runs under ``lax.cond`` only when some
    step is truncated and is zeros otherwise. (Measured: no visible change in training
    throughput, experiments/bench_train.py 34.7k -> 34.2k env-steps/s on 2v2.)
    """
    def run():
        return sg(apply_agents(net, params, traj.final_obs)[1])

    return jax.lax.cond(jnp.any(traj.truncated & ~traj.terminated), run,
                        lambda: jnp.zeros(traj.reward.shape, jnp.float32))


def vtrace_targets(cfg: TrainConfig, net: ActorCritic, params, traj: Trajectory):
    """V-trace of the current ``params`` on a trajectory (no gradient).

    Returns ``(vtrace_output, log_rhos [T, L, A], values [T, L, A])``.
    """
    obs_all = jnp.concatenate([traj.obs, traj.last_obs[None]], axis=0)
    logits_all, values_all = apply_agents(net, params, obs_all)
    logp, _ = log_prob_entropy(logits_all[:-1], traj.action)
    rewards, discounts = _bootstrapped_rewards(cfg, traj, final_values(net, params, traj))
    log_rhos = logp - traj.logp_mu
    out = vtrace(log_rhos, discounts, rewards, values_all[:-1], values_all[-1],
                 cfg.rho_bar, cfg.c_bar, cfg.rho_bar)
    return out, sg(log_rhos), sg(values_all[:-1])


# ----------------------------------------------------------------------------------------------
# Trainer
# ----------------------------------------------------------------------------------------------


class Trainer:
    """Built by :func:`make_train`. ``init(key) -> TrainState``; ``run_chunk(state) -> (state, metrics)``.

    Both are jitted; ``run_chunk`` is one compiled program per chunk. Attributes: ``config``,
    ``env``, ``env_params``, ``net``, ``optimizer``, ``demo_buffer``.
    """

    def __init__(self, config: TrainConfig, demo_buffer: DemoBuffer | None = None, *, donate: bool = False,
                 mesh=None):
        cfg = config.validate()
        self.mesh = mesh
        if mesh is not None:
            check_fits_devices(cfg, mesh.devices.size)
        self.config = cfg
        self.env = cfg.make_env()
        self.env_params = self.env.default_params
        A, D = self.env.num_agents, self.env.obs_dim
        if cfg.uses_demo:
            if demo_buffer is None:
                raise ValueError(f"algo={cfg.algo!r} needs a demonstration buffer (demo_buffer=None given)")
            if tuple(demo_buffer.obs.shape[1:]) != (A, D):
                raise ValueError(
                    f"demo buffer obs are [N, {demo_buffer.obs.shape[1]}, {demo_buffer.obs.shape[2]}] but "
                    f"scenario {cfg.scenario!r} needs [N, {A}, {D}] (wrong scenario's data?)"
                )
            self.demo_buffer = demo_buffer
        else:
            self.demo_buffer = None  # impala / ippo never read it
        self.net = ActorCritic(hidden=tuple(cfg.hidden), num_actions=self.env.num_actions)
        self.optimizer = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(cfg.lr))
        # impala is dcdac with beta forced to 0; ippo has no demo term (beta 0) and bc only the
        # demo term (beta 1): fixed controllers, so that the reported beta says so.
        if cfg.algo in ("impala", "ippo", "bc"):
            b0 = 1.0 if cfg.algo == "bc" else 0.0
            self.beta_cfg = BetaConfig(schedule="fixed", beta0=b0, per_worker=cfg.beta.per_worker)
        else:
            self.beta_cfg = cfg.beta
        self._step_env = jax.vmap(self.env.step, in_axes=(0, 0, 0, None))
        self._donate = donate
        self._init_jit = jax.jit(self._init)
        self._chunk_jit = jax.jit(self._run_chunk, donate_argnums=(0,) if donate else ())

    # --- sharding (data parallel over lanes) ---------------------------------------------------
    def state_shardings(self, state: TrainState):
        """Shardings of a TrainState on ``self.mesh``: the lane axis of the env lanes, their
        observations and running returns is split over the mesh's ``data`` axis; parameters,
        optimizer, policy-lag buffer, beta controller, RNG and counters are replicated. XLA's
        SPMD partitioner then averages the gradients across devices (the losses are means over
        lanes), so no hand-written all-reduce is needed."""
        from jax.sharding import NamedSharding, PartitionSpec

        lane = NamedSharding(self.mesh, PartitionSpec("data"))
        rep = NamedSharding(self.mesh, PartitionSpec())
        sh = jax.tree.map(lambda _: rep, state)
        return sh.replace(env_state=jax.tree.map(lambda _: lane, state.env_state), obs=lane, ep_return=lane)

    def shard(self, state: TrainState) -> TrainState:
        """Place a (fresh or restored) state on the mesh; a no-op without a mesh."""
        if self.mesh is None:
            return state
        sh = self.state_shardings(state)
        self._ensure_sharded_chunk(sh)
        return jax.device_put(state, sh)

    def _ensure_sharded_chunk(self, sh):
        if self._chunk_jit_sharded is None:
            from jax.sharding import NamedSharding, PartitionSpec

            rep = NamedSharding(self.mesh, PartitionSpec())
            self._chunk_jit_sharded = jax.jit(
                self._run_chunk, in_shardings=(sh, rep, rep), out_shardings=(sh, rep),
                donate_argnums=(0,) if self._donate else ())

    _chunk_jit_sharded = None

    # --- public API ----------------------------------------------------------------------------
    def init(self, key) -> TrainState:
        """Initial state from a PRNG key (typed key or raw ``uint32`` key data)."""
        key = _to_key_data(key)
        key, k_par = jax.random.split(key)
        params = self._init_params(k_par)
        if self.mesh is None:
            return self._init_jit(key, params, self.env_params)
        # built directly on the mesh (works across processes after jax.distributed.initialize:
        # every process runs the same program; host-side inputs are identical replicas)
        params = jax.tree.map(np.asarray, params)
        abstract = jax.eval_shape(self._init, key, params, self.env_params)
        sh = self.state_shardings(abstract)
        self._ensure_sharded_chunk(sh)
        init = jax.jit(self._init, out_shardings=sh)
        return init(np.asarray(key), params, self.env_params)

    def _init_params(self, key):
        """Same values as ``init_agent_params`` (one key per copy, stacked), but built one copy at a
        time, eagerly and outside any ``jit``.

        Why: the orthogonal initialiser calls LAPACK QR; jaxlib 0.10's CPU LAPACK kernels split a
        *batched* QR (``vmap`` over agents) across XLA's intra-op thread pool and block waiting for
        the pieces, so when the thunk executor runs as many such QRs concurrently as the pool has
        threads (one per layer inside one jitted program, 2 threads on a 2-core machine) every pool
        thread waits and the program deadlocks (observed here, intermittently). Unbatched QRs,
        dispatched one program at a time and waited for, avoid that.
        """
        cfg = self.config
        A, D = self.env.num_agents, self.env.obs_dim
        n = 1 if cfg.share_params else A
        dummy = jnp.zeros((1, D), jnp.float32)
        copies = []
        for k in jax.random.split(key, n):
            p = self.net.init(k, dummy)
            jax.block_until_ready(p)
            copies.append(p)
        return jax.tree.map(lambda *xs: jnp.stack(xs), *copies)

    def run_chunk(self, state: TrainState) -> tuple[TrainState, dict[str, jax.Array]]:
        """Run ``updates_per_chunk`` updates; returns the new state and the chunk's metrics."""
        if self.mesh is not None:
            return self._chunk_jit_sharded(state, self.env_params, self.demo_buffer)
        return self._chunk_jit(state, self.env_params, self.demo_buffer)

    # --- pieces --------------------------------------------------------------------------------
    def _init(self, key_data, params, env_params) -> TrainState:
        cfg = self.config
        A, Lanes = self.env.num_agents, cfg.num_lanes
        key, k_env = jax.random.split(key_data)
        obs, env_state = jax.vmap(self.env.reset, in_axes=(0, None))(jax.random.split(k_env, Lanes), env_params)
        state = TrainState(
            params=params,
            opt_state=self.optimizer.init(params),
            lag=lag_init(params, cfg.policy_lag),
            beta=beta_init(self.beta_cfg, cfg.num_workers),
            env_state=env_state,
            obs=obs,
            ep_return=jnp.zeros((Lanes, A), jnp.float32),
            key=key,
            update=jnp.zeros((), jnp.int32),
            env_steps=jnp.zeros((), jnp.int32),
            stats=EpisodeStats.zeros(cfg.num_workers, A),
        )
        # No weak types anywhere: a state restored from a checkpoint (numpy arrays) must have the
        # same avals as a fresh one, or run_chunk would recompile after every resume.
        return jax.tree.map(lambda x: jnp.asarray(x, dtype=x.dtype), state)

    def _behaviour(self, state: TrainState, obs):
        """Logits / values ``[L, A, ...]`` of each worker's snapshot on its lanes."""
        cfg = self.config
        lags = cfg.worker_lags
        if max(lags) == 0:  # everyone acts with the current parameters (== newest snapshot)
            return apply_agents(self.net, state.params, obs)
        W, Lw = cfg.num_workers, cfg.lanes_per_worker
        wparams = worker_params(state.lag, jnp.asarray(lags, jnp.int32))
        obs_w = obs.reshape((W, Lw) + obs.shape[1:])
        logits, values = jax.vmap(lambda p, o: apply_agents(self.net, p, o))(wparams, obs_w)
        return logits.reshape((cfg.num_lanes,) + logits.shape[2:]), values.reshape((cfg.num_lanes,) + values.shape[2:])

    def _rollout(self, state: TrainState, env_params, key):
        cfg = self.config
        W, Lw = cfg.num_workers, cfg.lanes_per_worker

        def step(carry, k):
            env_state, obs, ep_ret, stats = carry
            k_act, k_env = jax.random.split(k)
            logits, values = self._behaviour(state, obs)
            actions, logp = sample_actions(k_act, logits)
            nobs, nstate, reward, term, trunc, info = self._step_env(
                jax.random.split(k_env, cfg.num_lanes), env_state, actions, env_params)
            done = term | trunc
            ep_ret = ep_ret + reward
            goal = done & (info["outcome"] == GOAL)
            done_i, goal_i = done.astype(jnp.int32), goal.astype(jnp.int32)
            outcome = jnp.where(done, info["outcome"], 0)
            stats = EpisodeStats(
                goals=stats.goals + goal_i.sum(),
                episodes=stats.episodes + done_i.sum(),
                worker_goals=stats.worker_goals + goal_i.reshape(W, Lw).sum(1),
                worker_episodes=stats.worker_episodes + done_i.reshape(W, Lw).sum(1),
                return_sum=stats.return_sum + jnp.where(done[:, None], ep_ret, 0.0).sum(0),
                length_sum=stats.length_sum + jnp.where(done, info["episode_length"], 0).sum().astype(jnp.int32),
                outcome_counts=stats.outcome_counts
                + jnp.zeros((NUM_OUTCOMES,), jnp.int32).at[outcome].add(done_i),
            )
            ep_ret = jnp.where(done[:, None], 0.0, ep_ret)
            rec = dict(obs=obs, action=actions, logp_mu=logp, value_mu=values, reward=reward,
                       terminated=term, truncated=trunc, final_obs=info["final_obs"])
            return (nstate, nobs, ep_ret, stats), rec

        zero = EpisodeStats.zeros(W, self.env.num_agents)
        carry0 = (state.env_state, state.obs, state.ep_return, zero)
        (env_state, obs, ep_ret, roll_stats), rec = jax.lax.scan(
            step, carry0, jax.random.split(key, cfg.rollout_len))
        traj = Trajectory(last_obs=obs, **rec)
        return traj, env_state, obs, ep_ret, roll_stats

    def _demo_terms(self, params, demo):
        """(l_D, bc cross-entropy) on a demo batch."""
        d_obs, d_act, d_ret = demo
        logits_d, values_d = apply_agents(self.net, params, d_obs)
        logp_d, _ = log_prob_entropy(logits_d, d_act)
        l_d = L.demo_loss(logp_d, d_ret, values_d, advantage=self.config.demo_advantage)
        return l_d, -jnp.mean(logp_d)

    def _beta_weights(self, beta: jax.Array, key):
        """(weight of the demo loss [], per-lane weight of the RL loss [L])."""
        cfg = self.config
        b = beta
        if cfg.demo_mode == "sample":
            b = jax.random.bernoulli(key, jnp.clip(beta, 0.0, 1.0)).astype(jnp.float32)
        b = sg(b)
        if b.ndim == 0:
            return b, jnp.full((cfg.num_lanes,), 1.0 - b)
        lane_b = jnp.repeat(b, cfg.lanes_per_worker)
        return jnp.mean(b), 1.0 - lane_b

    def _learn_vtrace(self, state: TrainState, traj: Trajectory, demo, w_demo, w_lane):
        cfg = self.config
        rewards, discounts = _bootstrapped_rewards(cfg, traj, final_values(self.net, state.params, traj))
        obs_all = jnp.concatenate([traj.obs, traj.last_obs[None]], axis=0)
        use_demo = demo is not None

        def loss_fn(params):
            logits_all, values_all = apply_agents(self.net, params, obs_all)
            logits, values = logits_all[:-1], values_all[:-1]
            logp, ent = log_prob_entropy(logits, traj.action)
            log_rhos = sg(logp) - traj.logp_mu
            vt = vtrace(log_rhos, discounts, rewards, sg(values), sg(values_all[-1]),
                        cfg.rho_bar, cfg.c_bar, cfg.rho_bar)
            l_pg = L.policy_gradient_loss(logp, vt.pg_advantages)
            l_v = L.value_loss(vt.vs, values)
            h = L.entropy_bonus(ent)
            l_d = self._demo_terms(params, demo)[0] if use_demo else jnp.zeros((), jnp.float32)
            if cfg.beta.per_worker or cfg.demo_mode == "sample":
                # per-lane weights (1 - beta_worker(lane)); equals eq. 7 when the weights are equal
                elem = (-logp * vt.pg_advantages
                        + cfg.c_v * 0.5 * jnp.square(vt.vs - values) - cfg.c_e * ent)  # [T, L, A]
                total = w_demo * l_d + jnp.mean(w_lane[None, :, None] * elem)
            else:
                total = L.dcdac_loss(w_demo, l_d, l_pg, l_v, h, cfg.c_v, cfg.c_e)
            aux = dict(loss_total=total, loss_pg=l_pg, loss_value=l_v, entropy=h, loss_demo=l_d,
                       mean_abs_log_rho=jnp.mean(jnp.abs(log_rhos)),
                       max_abs_log_rho=jnp.max(jnp.abs(log_rhos)),
                       mean_rho=jnp.mean(jnp.exp(log_rhos)))
            return total, aux

        grads, aux = jax.grad(loss_fn, has_aux=True)(state.params)
        params, opt_state, gnorm = self._apply(state.params, state.opt_state, grads)
        aux["grad_norm"] = gnorm
        return params, opt_state, aux

    def _apply(self, params, opt_state, grads):
        updates, opt_state = self.optimizer.update(grads, opt_state, params)
        return optax.apply_updates(params, updates), opt_state, _global_norm(grads)

    def _learn_bc(self, state: TrainState, demo):
        def loss_fn(params):
            d_obs, d_act, _ = demo
            logits_d, _ = apply_agents(self.net, params, d_obs)
            l = L.bc_loss(logits_d, d_act)
            return l, l

        grads, l = jax.grad(loss_fn, has_aux=True)(state.params)
        params, opt_state, gnorm = self._apply(state.params, state.opt_state, grads)
        z = jnp.zeros((), jnp.float32)
        aux = dict(loss_total=l, loss_pg=z, loss_value=z, entropy=z, loss_demo=l,
                   mean_abs_log_rho=z, max_abs_log_rho=z, mean_rho=jnp.ones((), jnp.float32),
                   grad_norm=gnorm)
        return params, opt_state, aux

    def _learn_ppo(self, state: TrainState, traj: Trajectory, key):
        cfg = self.config
        _, v_last = apply_agents(self.net, state.params, traj.last_obs)
        rewards, discounts = _bootstrapped_rewards(cfg, traj, final_values(self.net, state.params, traj))
        adv, ret = L.gae(rewards, traj.value_mu, v_last, discounts, cfg.gae_lambda)
        M = cfg.ppo_minibatches
        Lm = cfg.num_lanes // M
        data = (traj.obs, traj.action, traj.logp_mu, adv, ret)

        def mb_step(carry, idx):
            params, opt_state = carry
            obs, act, logp_old, a, r = jax.tree.map(lambda x: jnp.take(x, idx, axis=1), data)
            a = (a - a.mean()) / (a.std() + 1e-8)

            def loss_fn(p):
                logits, values = apply_agents(self.net, p, obs)
                logp, ent = log_prob_entropy(logits, act)
                l_pg = L.ppo_clip_loss(logp, logp_old, a, cfg.ppo_clip)
                l_v = L.value_loss(r, values)
                h = L.entropy_bonus(ent)
                total = l_pg + cfg.c_v * l_v - cfg.c_e * h
                lr_ = sg(logp - logp_old)
                return total, dict(loss_total=total, loss_pg=l_pg, loss_value=l_v, entropy=h,
                                   mean_abs_log_rho=jnp.mean(jnp.abs(lr_)),
                                   max_abs_log_rho=jnp.max(jnp.abs(lr_)),
                                   mean_rho=jnp.mean(jnp.exp(lr_)))

            grads, aux = jax.grad(loss_fn, has_aux=True)(params)
            params, opt_state, gnorm = self._apply(params, opt_state, grads)
            aux["grad_norm"] = gnorm
            return (params, opt_state), aux

        perms = jax.vmap(lambda k: jax.random.permutation(k, cfg.num_lanes))(
            jax.random.split(key, cfg.ppo_epochs))
        idxs = perms.reshape(cfg.ppo_epochs * M, Lm)
        (params, opt_state), aux = jax.lax.scan(mb_step, (state.params, state.opt_state), idxs)
        aux = {k: (jnp.max(v) if k == "max_abs_log_rho" else jnp.mean(v)) for k, v in aux.items()}
        aux["loss_demo"] = jnp.zeros((), jnp.float32)
        return params, opt_state, aux

    def _update(self, state: TrainState, env_params, demo_buffer):
        cfg = self.config
        key, k_roll, k_demo, k_beta, k_ppo = jax.random.split(state.key, 5)
        traj, env_state, obs, ep_ret, roll = self._rollout(state, env_params, k_roll)

        # beta is held for the whole chunk; the controller runs once per chunk (``_run_chunk``)
        beta = state.beta

        demo = sample_demo(k_demo, demo_buffer, cfg.demo_batch) if cfg.uses_demo else None
        if cfg.algo in ("dcdac", "impala"):
            w_demo, w_lane = self._beta_weights(beta.beta, k_beta)
            params, opt_state, aux = self._learn_vtrace(state, traj, demo, w_demo, w_lane)
            aux["beta_weight"] = w_demo
        elif cfg.algo == "bc":
            params, opt_state, aux = self._learn_bc(state, demo)
            aux["beta_weight"] = jnp.ones((), jnp.float32)
        else:
            params, opt_state, aux = self._learn_ppo(state, traj, k_ppo)
            aux["beta_weight"] = jnp.zeros((), jnp.float32)
        aux["goal_rate"] = goal_rate_from_counts(roll.goals, roll.episodes)

        s = state.stats
        stats = EpisodeStats(*(a + b for a, b in zip(
            (s.goals, s.episodes, s.worker_goals, s.worker_episodes, s.return_sum, s.length_sum, s.outcome_counts),
            (roll.goals, roll.episodes, roll.worker_goals, roll.worker_episodes, roll.return_sum,
             roll.length_sum, roll.outcome_counts))))
        new = state.replace(
            params=params, opt_state=opt_state, lag=lag_push(state.lag, params), beta=beta,
            env_state=env_state, obs=obs, ep_return=ep_ret, key=key,
            update=state.update + 1, env_steps=state.env_steps + cfg.steps_per_update, stats=stats,
        )
        return new, aux

    def _run_chunk(self, state: TrainState, env_params, demo_buffer):
        cfg = self.config
        state = state.replace(stats=EpisodeStats.zeros(cfg.num_workers, self.env.num_agents))
        state, per = jax.lax.scan(lambda s, _: self._update(s, env_params, demo_buffer),
                                  state, None, length=cfg.updates_per_chunk)
        st = state.stats
        # beta controller: once per chunk (the reporting window, ~40 episodes per update x
        # updates_per_chunk), on the chunk's training goal rate; patience counts chunks.
        # Per update it would see ~40 episodes and switch beta off on noise within one chunk.
        if self.beta_cfg.per_worker:
            g = goal_rate_from_counts(st.worker_goals, st.worker_episodes)
        else:
            g = goal_rate_from_counts(st.goals, st.episodes)
        state = state.replace(beta=beta_update(self.beta_cfg, state.beta, g))
        eps = jnp.maximum(st.episodes, 1).astype(jnp.float32)
        nan = jnp.float32(jnp.nan)
        has = st.episodes > 0
        beta_now = jnp.mean(state.beta.beta)
        metrics = {
            "env_steps": state.env_steps,
            "update": state.update,
            "goals": st.goals,
            "episodes": st.episodes,
            "goal_rate": goal_rate_from_counts(st.goals, st.episodes),
            "worker_goals": st.worker_goals,
            "worker_episodes": st.worker_episodes,
            "worker_goal_rate": goal_rate_from_counts(st.worker_goals, st.worker_episodes),
            "beta": beta_now,
            "beta_workers": jnp.broadcast_to(state.beta.beta, (cfg.num_workers,)).astype(jnp.float32),
            "beta_weight": jnp.mean(per["beta_weight"]),
            "episode_return": jnp.where(has, st.return_sum / eps, nan),
            "episode_length": jnp.where(has, st.length_sum / eps, nan),
            "outcome_counts": st.outcome_counts,
        }
        for k in ("loss_total", "loss_pg", "loss_value", "entropy", "loss_demo", "grad_norm",
                  "mean_abs_log_rho", "mean_rho"):
            metrics[k] = jnp.mean(per[k])
        metrics["max_abs_log_rho"] = jnp.max(per["max_abs_log_rho"])
        # debug, per update of the chunk [updates_per_chunk]
        metrics["debug_mean_abs_log_rho"] = per["mean_abs_log_rho"]
        metrics["debug_loss_total"] = per["loss_total"]
        metrics["debug_goal_rate"] = per["goal_rate"]
        return state, metrics


def check_fits_devices(cfg: TrainConfig, n: int) -> None:
    """``ValueError`` unless the lanes (and workers) of ``cfg`` split evenly over ``n`` devices."""
    if cfg.num_lanes % n or cfg.num_workers % n and n % cfg.num_workers:
        raise ValueError(
            f"num_lanes={cfg.num_lanes} must be divisible by the {n} devices of the mesh "
            f"(and num_workers={cfg.num_workers} by the devices or the devices by the workers)")


def make_mesh(num_devices: int | None = None):
    """A 1-D ``Mesh`` with axis ``data`` over the first ``num_devices`` devices (all by default,
    across every process after ``jax.distributed.initialize``)."""
    from jax.sharding import Mesh

    devices = jax.devices()
    n = len(devices) if num_devices is None else int(num_devices)
    if not 1 <= n <= len(devices):
        raise ValueError(f"asked for {n} devices, {len(devices)} available ({devices[0].platform})")
    return Mesh(np.array(devices[:n]), ("data",))


def make_train(config: TrainConfig, demo_buffer: DemoBuffer | None = None, *, donate: bool = False,
               mesh=None) -> Trainer:
    """Validate ``config`` and build the jitted :class:`Trainer` (nothing is compiled yet).

    ``demo_buffer`` is required for ``dcdac`` and ``bc`` (``ValueError`` otherwise) and ignored
    by ``impala`` / ``ippo``. ``donate=True`` donates the input state's buffers to
    ``run_chunk`` (saves memory on accelerators; the passed-in state is then invalid).
    """
    return Trainer(config, demo_buffer, donate=donate, mesh=mesh)
