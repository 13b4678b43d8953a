"""``make_train``: the pure functions of a training run (DCDAC, IMPALA, behaviour cloning, IPPO,
DCDAC-PPO).

``learner = make_train(config, demo_buffer)`` gives ``learner.init(key) -> TrainState`` and
``learner.update_chunk(state, learner.inputs) -> (state, metrics)``. The caller jits, shards and
vmaps ``update_chunk``; one call is ``updates_per_chunk`` updates in a ``lax.scan``, each of them
(:func:`update`, top to bottom):

1. **rollout** of ``rollout_len`` cycles of all ``num_lanes`` auto-resetting lanes
   (:func:`dcdac_jax.rollout.rollout`). Lanes are split into ``num_workers`` contiguous blocks;
   worker ``w`` acts with the parameter snapshot ``w % policy_lag`` updates old on the policy-lag
   ring buffer and records its behaviour log-probabilities ``log mu(a|s)`` and values;
2. a **demonstration batch** of ``demo_batch`` rows (DCDAC and BC);
3. the **learner step** of the algorithm (:mod:`.dcdac` for DCDAC and IMPALA, :mod:`.bc`,
   :mod:`.ppo` for IPPO and DCDAC-PPO), weighted by beta;
4. **lag push** of the new parameters, and the episode counters of the rollout.

Beta. The controller (:mod:`.beta`) is stepped once per chunk with the goal rate of the
episodes that ended in the chunk (NaN if none: it holds); the resulting beta weights every
update of the next chunk, and ``patience`` counts chunks. With ``demo_mode="sample"``
(Algorithm 1 read literally) each update draws ``b ~ Bernoulli(beta)`` and is a pure
demonstration update with probability beta. IMPALA and IPPO run a fixed controller at 0, BC at 1.

Determinism: :class:`TrainState` is a pure pytree of arrays (the PRNG key as raw ``uint32`` key
data); the same seed gives bit-identical chunks on the same machine.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct
from jax.sharding import Mesh, PartitionSpec

from dcdac_jax.learn import bc, dcdac, ppo
from dcdac_jax.learn.beta import BetaConfig, beta_init, beta_update, goal_rate_from_counts, with_values
from dcdac_jax.learn.config import BETA_ALGOS, PPO_ALGOS, TrainConfig
from dcdac_jax.learn.demo_buffer import DemoBuffer, sample_demo
from dcdac_jax.learn.networks import ActorCritic, apply_agents, init_agent_params, sample_actions
from dcdac_jax.learn.optim import make_optimizer, set_hyperparams
from dcdac_jax.learn.policy_lag import lag_init, lag_push, worker_params
from dcdac_jax.learn.state import EpisodeStats, LearnBatch, TrainState, episode_stats
from dcdac_jax.rollout import rollout
from dcdac_jax.soccer.env import Env
from dcdac_jax.soccer.params import EnvParams

__all__ = [
    "LEARNERS",
    "ChunkInputs",
    "Learner",
    "abstract_state",
    "finite_checks",
    "first_nonfinite",
    "make_train",
    "to_key_data",
]

LEARNERS: dict[str, Callable] = {
    "dcdac": dcdac.make_step,
    "impala": dcdac.make_step,
    "bc": bc.make_step,
    "ippo": ppo.make_step,
    "dcdac-ppo": ppo.make_step,
    "dcdac-appo": ppo.make_step,
}
"""``algo -> make_step(cfg, net, optimizer)``, whose ``step(params, opt_state, batch: LearnBatch,
key) -> (params, opt_state, metrics)`` is one learner step."""


@struct.dataclass
class ChunkInputs:
    """What ``update_chunk`` reads besides the state: the environment parameters, the
    demonstration buffer (``None`` for IMPALA and IPPO) and the configuration's values
    (``TrainConfig.values()``; ``None`` = the learner's config). Arguments, not constants, so
    that the compiled program does not embed them and a ``vmap`` over stacked inputs and states
    trains several configurations at once."""

    env_params: EnvParams
    demo: DemoBuffer | None = None
    values: dict | None = None


def to_key_data(key) -> jax.Array:
    """Raw ``uint32`` key data of a typed PRNG key (raw key data passes through)."""
    key = jnp.asarray(key) if not isinstance(key, jax.Array) else key
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        return jax.random.key_data(key)
    return key.astype(jnp.uint32)


@dataclasses.dataclass(frozen=True, eq=False)
class Learner:
    """What :func:`make_train` returns: the run's static parts and its pure functions.

    Attributes: ``config``, ``env``, ``net``, ``optimizer``, ``beta_config``, ``inputs`` (the
    :class:`ChunkInputs` to pass to :meth:`update_chunk`) and ``mesh``: when the lanes are split
    over a device mesh (``learn.sharding``), each device steps its own lanes (``shard_map``), so
    ``Env.step_lanes`` gathers the lanes that need a reset or a kick search per device.
    """

    config: TrainConfig
    env: Env
    net: ActorCritic
    optimizer: optax.GradientTransformation
    beta_config: BetaConfig
    inputs: ChunkInputs
    mesh: Mesh | None = None

    # --- initial state -------------------------------------------------------------------------
    def init_params(self, key) -> Any:
        """Network variables ``[P, ...]`` (``P = A``, or 1 with ``share_params``), one key per copy.

        Built one copy at a time, eagerly, outside any ``jit``: the orthogonal initialiser calls
        LAPACK QR, and jaxlib 0.10's CPU LAPACK kernels split a *batched* QR across XLA's intra-op
        thread pool and block on the pieces, so several such QRs in one program can deadlock a
        2-core machine. Unbatched QRs, one program at a time, avoid that.
        """
        A, D = self.env.num_agents, self.env.obs_dim
        n = 1 if self.config.share_params else A
        dummy = jnp.zeros((1, D), jnp.float32)
        copies = []
        for k in jax.random.split(key, n):
            p = self.net.init(k, dummy)
            jax.block_until_ready(p)
            copies.append(p)
        return jax.tree.map(lambda *xs: jnp.stack(xs), *copies)

    def init_state(self, key_data, params, env_params: EnvParams) -> TrainState:
        """The initial :class:`TrainState` around ``params`` (pure; jit it, with shardings if any)."""
        cfg = self.config
        A, lanes = self.env.num_agents, cfg.num_lanes
        key, k_env = jax.random.split(key_data)
        obs, env_state = jax.vmap(self.env.reset, in_axes=(0, None))(jax.random.split(k_env, lanes), env_params)
        state = TrainState(
            params=params,
            opt_state=self.optimizer.init(params),
            lag=lag_init(params, cfg.policy_lag),
            beta=beta_init(self.beta_config),
            env_state=env_state,
            obs=obs,
            ep_return=jnp.zeros((lanes, A), jnp.float32),
            key=key,
            update=jnp.zeros((), jnp.int32),
            env_steps=jnp.zeros((), jnp.int32),
            stats=EpisodeStats.zeros(cfg.num_workers, A),
        )
        # no weak types: a state restored from a checkpoint must have the avals of a fresh one
        return jax.tree.map(lambda x: jnp.asarray(x, dtype=x.dtype), state)

    def init(self, key) -> TrainState:
        """Initial state from a PRNG key (typed key or raw ``uint32`` key data), on one device."""
        key, k_par = jax.random.split(to_key_data(key))
        return self._init_state_jit(key, self.init_params(k_par), self.inputs.env_params)

    @functools.cached_property
    def _init_state_jit(self):
        """``jax.jit(init_state)``, built once per learner, so repeated ``init`` calls compile once."""
        return jax.jit(self.init_state)

    # --- one chunk -----------------------------------------------------------------------------
    def behaviour_policy(self, state: TrainState):
        """The batched policy the workers act with: each worker's lag snapshot on its lanes;
        extras ``logp`` (``log mu``) and ``value``."""
        cfg, net = self.config, self.net
        lags = cfg.worker_lags
        W, Lw = cfg.num_workers, cfg.lanes_per_worker

        def forward(obs):
            if max(lags) == 0:  # everyone acts with the current parameters (== newest snapshot)
                return apply_agents(net, state.params, obs)
            wparams = worker_params(state.lag, jnp.asarray(lags, jnp.int32))
            obs_w = obs.reshape((W, Lw) + obs.shape[1:])
            logits, values = jax.vmap(lambda p, o: apply_agents(net, p, o))(wparams, obs_w)
            return (
                logits.reshape((cfg.num_lanes,) + logits.shape[2:]),
                values.reshape((cfg.num_lanes,) + values.shape[2:]),
            )

        def policy(key, env_state, obs):
            del env_state
            logits, values = forward(obs)
            actions, logp = sample_actions(key, logits)
            return actions, {"logp": logp, "value": values}

        return policy

    def beta_weight(self, beta: jax.Array, key) -> jax.Array:
        """The weight of the demonstration loss in eq. (7) for one update (stop-gradient)."""
        if self.config.demo_mode == "sample":
            beta = jax.random.bernoulli(key, jnp.clip(beta, 0.0, 1.0)).astype(jnp.float32)
        return jax.lax.stop_gradient(beta)

    def configs(self, inputs: ChunkInputs) -> tuple[TrainConfig, BetaConfig]:
        """The run's configuration and beta controller with the values of ``inputs`` (the config's
        own when it has none): what the update computes with."""
        values = inputs.values if inputs.values is not None else self.config.values()
        values = dict(values)
        beta = values.pop("beta")
        return with_values(self.config, values), with_values(self.beta_config, beta)

    def lane_step(self):
        """The batched env step of the rollout: ``env.step_lanes``, per device on a mesh."""
        if self.mesh is None:
            return self.env.step_lanes
        lane, rep = PartitionSpec("data"), PartitionSpec()
        return jax.shard_map(self.env.step_lanes, mesh=self.mesh, in_specs=(lane, lane, lane, rep), out_specs=lane)

    def update(self, state: TrainState, inputs: ChunkInputs) -> tuple[TrainState, dict]:
        """One update: rollout -> demonstration batch -> learner step -> lag push."""
        cfg, _ = self.configs(inputs)
        beta_controlled = self.config.algo in BETA_ALGOS
        demos_on = state.beta.beta > 0 if beta_controlled else False
        off = {  # the values once the demonstrations are off (beta 0)
            name: jnp.where(demos_on, getattr(cfg, name), getattr(cfg, f"{name}_off"))
            for name in ("c_e", "lr")
            if getattr(self.config, f"{name}_off") is not None and beta_controlled
        }
        cfg = with_values(cfg, off)
        key, k_roll, k_demo, k_beta, k_learn = jax.random.split(state.key, 5)
        (env_state, obs), traj = rollout(
            self.env,
            self.behaviour_policy(state),
            inputs.env_params,
            state.env_state,
            state.obs,
            k_roll,
            cfg.rollout_len,
            self.lane_step(),
        )
        roll, ep_return = episode_stats(traj, state.ep_return, cfg.num_workers)
        demo = None
        if cfg.uses_demo:
            assert inputs.demo is not None, "make_train checks that the demonstration buffer is there"
            demo = sample_demo(k_demo, inputs.demo, cfg.demo_batch * cfg.demo_draws)
            if cfg.algo in PPO_ALGOS:  # one batch per minibatch step, even a single one: [draws, demo_batch, ...]
                demo = jax.tree.map(lambda x: x.reshape((cfg.demo_draws, cfg.demo_batch) + x.shape[1:]), demo)
        step = LEARNERS[cfg.algo](cfg, self.net, self.optimizer)
        lr = cfg.lr * self.config.lr_scale(state.update, demos_on)
        opt_state = set_hyperparams(state.opt_state, lr, cfg.max_grad_norm)
        batch = LearnBatch(traj=traj, last_obs=obs, demo=demo, beta_weight=self.beta_weight(state.beta.beta, k_beta))
        params, opt_state, aux = step(state.params, opt_state, batch, k_learn)
        aux["goal_rate"] = goal_rate_from_counts(roll.goals, roll.episodes)
        if "c_e" in off:
            aux["entropy_cost"] = cfg.c_e
        if "lr" in off or self.config.lr_schedule != "constant":
            aux["learning_rate"] = lr
        new = state.replace(
            params=params,
            opt_state=opt_state,
            lag=lag_push(state.lag, params),
            env_state=env_state,
            obs=obs,
            ep_return=ep_return,
            key=key,
            update=state.update + 1,
            env_steps=state.env_steps + cfg.steps_per_update,
            stats=state.stats + roll,
        )
        return new, aux

    def update_chunk(self, state: TrainState, inputs: ChunkInputs) -> tuple[TrainState, dict[str, Any]]:
        """``updates_per_chunk`` updates, then one beta-controller step -> ``(state, metrics)``.

        Metrics: counters and rates of the episodes that ended in the chunk (``goal_rate`` NaN if
        none), the beta now in force, the learner's losses averaged over the chunk's updates
        (``max_abs_log_rho`` their max), ``per_update_*`` arrays ``[updates_per_chunk]`` and
        ``finite``, the dict of :func:`finite_checks`.
        """
        cfg = self.config
        state = state.replace(stats=EpisodeStats.zeros(cfg.num_workers, self.env.num_agents))
        state, per = jax.lax.scan(lambda s, _: self.update(s, inputs), state, None, length=cfg.updates_per_chunk)
        st = state.stats
        state = state.replace(
            beta=beta_update(
                self.configs(inputs)[1],
                state.beta,
                goal_rate_from_counts(st.goals, st.episodes),
                None if inputs.demo is None else inputs.demo.goal_rate,
            )
        )
        eps = jnp.maximum(st.episodes, 1).astype(jnp.float32)
        nan = jnp.float32(jnp.nan)
        has = st.episodes > 0
        metrics: dict[str, Any] = {
            "env_steps": state.env_steps,
            "update": state.update,
            "goals": st.goals,
            "episodes": st.episodes,
            "goal_rate": goal_rate_from_counts(st.goals, st.episodes),
            "worker_goals": st.worker_goals,
            "worker_episodes": st.worker_episodes,
            "worker_goal_rate": goal_rate_from_counts(st.worker_goals, st.worker_episodes),
            "beta": jnp.mean(state.beta.beta),
            "episode_return": jnp.where(has, st.return_sum / eps, nan),
            "episode_length": jnp.where(has, st.length_sum / eps, nan),
            "outcome_counts": st.outcome_counts,
        }
        for k, v in per.items():
            if k == "goal_rate":
                continue
            metrics[k] = jnp.max(v) if k == "max_abs_log_rho" else jnp.mean(v)
        for k in ("mean_abs_log_rho", "loss_total", "goal_rate"):
            if k in per:
                metrics[f"per_update_{k}"] = per[k]
        metrics["finite"] = finite_checks(per, state)
        return state, metrics


def _build(cfg: TrainConfig, demo_buffer: DemoBuffer | None) -> Learner:
    env = cfg.make_env()
    beta_config = cfg.controller
    return Learner(
        config=cfg,
        env=env,
        net=ActorCritic(hidden=tuple(cfg.hidden), num_actions=env.num_actions),
        optimizer=make_optimizer(cfg.lr, cfg.max_grad_norm),
        beta_config=beta_config,
        inputs=ChunkInputs(env_params=env.default_params, demo=demo_buffer, values=cfg.values()),
    )


def finite_checks(per_update: dict[str, jax.Array], state: TrainState) -> dict[str, jax.Array]:
    """bool scalars: every update's value of each learner metric (losses, gradient norm, ...) is
    finite, and so is every parameter after the chunk. The host stops a run on the first False."""
    checks = {k: jnp.all(jnp.isfinite(v)) for k, v in per_update.items() if k != "goal_rate"}
    checks["params"] = jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(state.params)]))
    return checks


def first_nonfinite(checks) -> str | None:
    """The name of the first failed :func:`finite_checks` entry (host values), or None."""
    for name, ok in checks.items():
        if not bool(ok):
            return name
    return None


def make_train(config: TrainConfig, demo_buffer: DemoBuffer | None = None) -> Learner:
    """Validate ``config`` and build its :class:`Learner` (nothing is compiled).

    ``demo_buffer`` is required for ``dcdac`` and ``bc`` (``ValueError`` otherwise, or when its
    observations are not ``[N, A, D]`` of the scenario) and ignored by ``impala`` / ``ippo``.
    """
    cfg = config.validate()
    env = cfg.make_env()
    A, D = env.num_agents, env.obs_dim
    if cfg.uses_demo:
        if demo_buffer is None:
            raise ValueError(f"algo={cfg.algo!r} needs a demonstration buffer (demo_buffer=None given)")
        if tuple(demo_buffer.obs.shape[1:]) != (A, D):
            raise ValueError(
                f"demo buffer obs are [N, {demo_buffer.obs.shape[1]}, {demo_buffer.obs.shape[2]}] but "
                f"scenario {cfg.scenario!r} needs [N, {A}, {D}] (wrong scenario's data?)"
            )
    return _build(cfg, demo_buffer if cfg.uses_demo else None)


def abstract_state(config: TrainConfig) -> TrainState:
    """The shapes and dtypes of a run's :class:`TrainState` (``jax.ShapeDtypeStruct`` leaves),
    without demonstrations and without running anything: what a checkpoint restores into."""
    learner = _build(config.validate(), None)
    env = learner.env
    key = jax.ShapeDtypeStruct((2,), jnp.uint32)
    params = jax.eval_shape(
        lambda k: init_agent_params(k, learner.net, env.num_agents, env.obs_dim, share=config.share_params), key
    )
    return jax.eval_shape(learner.init_state, key, params, learner.inputs.env_params)
