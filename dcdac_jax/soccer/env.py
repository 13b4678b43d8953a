"""Half-field offense environment: ``make_env``, ``reset``, ``step_env`` and ``step``.

One lane per call; vmap over lanes (``jax.vmap(env.step, in_axes=(0, 0, 0, None))``).
One ``step_env`` = one rcssserver cycle: attackers' high-level actions and the scripted defense
become low-level commands, physics moves the world, the HFO referee decides, observations and
rewards are computed. ``step`` is ``step_env`` plus auto-reset: a finished episode is replaced by
a fresh one (the terminal observation is kept in ``info["final_obs"]``). rcssserver simulates
one more cycle after an ending before it resets the field; here the reset is immediate.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
from jax.core import Tracer

from dcdac_jax.soccer import memory, skills, threefry
from dcdac_jax.soccer.actions import (
    NUM_ACTIONS,
    agent2d_dribble_lanes,
    attack_context,
    attacker_commands,
    kick_options,
    kickable_mask,
)
from dcdac_jax.soccer.defense import defense_commands
from dcdac_jax.soccer.eager import compiled_when_eager
from dcdac_jax.soccer.lanes import capacity_tiers, where_map
from dcdac_jax.soccer.observe import observe
from dcdac_jax.soccer.params import (
    START_OFFSETS,
    EnvParams,
    Scenario,
    check_env_overrides,
    deterministic,
    parse_scenario,
)
from dcdac_jax.soccer.physics import concat_commands, simulate
from dcdac_jax.soccer.referee import analyse
from dcdac_jax.soccer.reward import shaped_reward, shaping_features
from dcdac_jax.soccer.spaces import Box, Discrete
from dcdac_jax.soccer.state import EnvState, zeros_like_players

# Gather sizes of ``Env.step_lanes`` as fractions of the lanes: about 1 lane in 80 ends per cycle;
# with a random or early policy fewer than 1 lane in 100 has the ball (the 1/16 gather), with the
# demonstrator 12-14% (the 1/4 gather); more falls back to all lanes.
RESET_FRACTIONS = (1 / 32,)
KICK_SEARCH_FRACTIONS = (1 / 16, 1 / 4)
# a trained 2v2 team's dribbler kicks (librcsc's search) in 54 of 256 lanes a cycle on average (9
# in 10 cycles at most 68), and in fewer early in training
DRIBBLE_SEARCH_FRACTIONS = (1 / 8, 1 / 4)


def draw_distinct(u, n: int):
    """Indices [k] drawn uniformly without replacement from range(n), from k U(0, 1) draws.

    The j-th pick is the floor(u_j (n - j))-th still unused index: exactly HFO's shuffled-list
    draw for the first k entries, without a sort (``jax.random.permutation`` sorts, and costs
    more than the rest of a reset on CPU).
    """
    used = jnp.zeros((n,), bool)
    picks = []
    for j in range(u.shape[0]):
        rank = jnp.minimum(jnp.floor(u[j] * (n - j)), n - j - 1).astype(jnp.int32)
        free_rank = jnp.cumsum(~used) - 1  # rank of each free index among the free ones
        idx = jnp.argmax((~used) & (free_rank == rank))
        picks.append(idx)
        used = used.at[idx].set(True)
    return jnp.stack(picks).astype(jnp.int32)


def reset_state(key, params: EnvParams, sc: Scenario, body=None, episode=None) -> EnvState:
    """HFO's ``resetField`` (the HFO trainer's episode reset): ball, attackers at shuffled offsets, defense."""
    a, d, p = sc.num_offense, sc.num_defense, sc.num_players
    n_off = len(START_OFFSETS)
    u = threefry.uniform(key, (2 + 2 * a + 2 * max(d - 1, 0) + p + a,))
    ball = jnp.stack(
        [
            params.ball_x_min + (params.ball_x_max - params.ball_x_min) * u[0],
            params.ball_y_max * (2.0 * u[1] - 1.0),
        ]
    )
    offsets = jnp.asarray(np.array(START_OFFSETS, np.float32))[draw_distinct(u[-a:], n_off)]
    ua = u[2 : 2 + 2 * a].reshape(a, 2)
    att = ball + params.offense_offset_scale * (ua + offsets)
    att = jnp.stack([jnp.clip(att[:, 0], -0.1, params.pitch_half_length), jnp.clip(att[:, 1], -27.2, 27.2)], axis=-1)
    parts = [att]
    if d > 0:
        parts.append(jnp.array([[params.pitch_half_length, 0.0]]))
    if d > 1:
        ud = u[2 + 2 * a : 2 + 2 * a + 2 * (d - 1)].reshape(d - 1, 2)
        parts.append(
            jnp.stack(
                [
                    params.defender_x_min + (params.pitch_half_length - params.defender_x_min) * ud[:, 0],
                    params.ball_y_max * (2.0 * ud[:, 1] - 1.0),
                ],
                axis=-1,
            )
        )
    pos = jnp.concatenate(parts, axis=0)
    if body is None:
        body = math.pi * (2.0 * u[-p - a : -a] - 1.0)
    full = jnp.ones((p,), jnp.float32)
    state = EnvState(
        ball_pos=ball,
        ball_vel=jnp.zeros(2),
        player_pos=pos,
        player_vel=jnp.zeros((p, 2)),
        player_body=body,
        stamina=full * params.stamina_max,
        effort=full,
        recovery=full,
        capacity=full * params.stamina_capacity,
        prev_ball_pos=ball,
        prev_ball_prox=jnp.zeros((a,)),
        prev_kickable=-jnp.ones((a,)),
        prev_ball_goal=jnp.float32(0.0),
        episode=jnp.int32(0) if episode is None else episode,
        **zeros_like_players(p, a),
    )
    prox, kickable, ball_goal = shaping_features(state, params, sc)
    state = state.replace(prev_ball_prox=prox, prev_kickable=kickable, prev_ball_goal=ball_goal)
    if params.perception == "hfo":
        state = state.replace(memory=memory.initial(state, params, sc))
    return state


def _clip_host_actions(actions):
    """Host integer actions clipped into [0, 11] before any int32 cast could wrap (2**40 -> 0)."""
    if not isinstance(actions, Tracer):
        host = np.asarray(actions)
        if np.issubdtype(host.dtype, np.integer):
            return np.clip(host, 0, NUM_ACTIONS - 1).astype(np.int32)
    return actions


def _clip_action_argument(args, kwargs):
    """``compiled_when_eager``'s host step for ``(self, key(s), state(s), actions, ...)`` methods."""
    if "actions" in kwargs:
        return args, {**kwargs, "actions": _clip_host_actions(kwargs["actions"])}
    if len(args) > 3:
        args = (*args[:3], _clip_host_actions(args[3]), *args[4:])
    return args, kwargs


@dataclasses.dataclass(frozen=True)
class Env:
    """A half-field-offense scenario. Static: sizes; dynamic: ``EnvParams`` passed to each call."""

    scenario: Scenario
    default_params: EnvParams

    @property
    def name(self) -> str:
        return self.scenario.name

    @property
    def num_agents(self) -> int:
        return self.scenario.num_offense

    @property
    def num_players(self) -> int:
        return self.scenario.num_players

    @property
    def obs_dim(self) -> int:
        return self.scenario.obs_dim

    @property
    def num_actions(self) -> int:
        return NUM_ACTIONS

    @property
    def agents(self) -> tuple[str, ...]:
        """Agent names, ``agent_0 ... agent_{A-1}`` (attacker order of the arrays)."""
        return tuple(f"agent_{i}" for i in range(self.num_agents))

    def observation_space(self, agent: str | None = None) -> Box:
        """Every attacker's observation: ``Box(-1, 1, (obs_dim,))`` (the same for all agents)."""
        self._check_agent(agent)
        return Box(-1.0, 1.0, (self.obs_dim,))

    def action_space(self, agent: str | None = None) -> Discrete:
        """Every attacker's action: ``Discrete(12)`` high-level actions."""
        self._check_agent(agent)
        return Discrete(NUM_ACTIONS)

    def _check_agent(self, agent) -> None:
        if agent is not None and agent not in self.agents:
            raise ValueError(f"{self.name}: unknown agent {agent!r}; agents are {list(self.agents)}")

    @compiled_when_eager(reuse_trace=True)
    def reset(self, key, params: EnvParams | None = None):
        """-> (obs [A, obs_dim] float32, state)."""
        params = self.default_params if params is None else params
        state = reset_state(key, params, self.scenario)
        return observe(state, params, self.scenario), state

    def _check_actions(self, actions, lanes: int | None = None):
        """Actions as a jax array of shape [A] (or [lanes, A]), host integers clipped first;
        ``ValueError`` / ``TypeError`` for a wrong shape or a non-integer dtype."""
        actions = jnp.asarray(_clip_host_actions(actions))
        a = self.num_agents
        if lanes is None and actions.shape != (a,):
            raise ValueError(
                f"{self.name}: actions must have shape ({a},) (one per attacker, per lane; vmap over lanes), "
                f"got {actions.shape}"
            )
        if lanes is not None and actions.shape != (lanes, a):
            raise ValueError(
                f"{self.name}: step_lanes actions must have shape (lanes, {a}) = ({lanes}, {a}), got {actions.shape}"
            )
        if not jnp.issubdtype(actions.dtype, jnp.integer):
            raise TypeError(
                f"{self.name}: actions must be integers in [0, {NUM_ACTIONS - 1}], got dtype {actions.dtype}"
            )
        return actions

    @compiled_when_eager(host_prepare=_clip_action_argument, reuse_trace=True)
    def step_env(self, key, state: EnvState, actions, params: EnvParams | None = None):
        """One rcssserver cycle without auto-reset -> (obs, state, reward [A], terminated [], truncated [], info).

        ``actions`` int32 [A]; values outside [0, 11] are clipped into range. After an ending
        step the returned state and observation are the terminal ones (the episode is not
        replaced). ``info``: ``terminated`` / ``truncated`` (as returned), ``outcome`` int32
        (0 IN_PLAY ... 4 OUT_OF_TIME),
        ``episode_length`` int32 (cycles of the episode so far, this step included),
        ``kick_fault`` [A] bool (a kick action without the ball).
        """
        params = self.default_params if params is None else params
        actions = self._check_actions(actions)
        icpt_pts, icpt_cyc = skills.intercept_all(state, params)
        ctx = attack_context(state, icpt_cyc, params, self.scenario)
        return self._advance(key, state, actions, icpt_pts, icpt_cyc, ctx, params)

    def _advance(self, key, state, actions, icpt_pts, icpt_cyc, ctx, params):
        """The rest of :meth:`step_env` once the intercepts and the attack context are known."""
        sc = self.scenario
        att_cmd, kick_fault = attacker_commands(state, actions, icpt_pts, icpt_cyc, ctx, params, sc)
        def_cmd = defense_commands(state, icpt_pts, icpt_cyc, params, sc)
        nxt = simulate(state, concat_commands(att_cmd, def_cmd), key, params)
        nxt = nxt.replace(time=nxt.time + 1)
        nxt, outcome, terminated, truncated = analyse(nxt, params, sc)
        done = terminated | truncated
        reward, nxt = shaped_reward(nxt, outcome, done, params, sc)
        if params.perception == "hfo":  # the attackers' world models see this cycle
            nxt = nxt.replace(memory=memory.look(nxt.memory, nxt, params, sc))
        obs = observe(nxt, params, sc)
        info = {
            "outcome": outcome,
            "episode_length": nxt.time,
            "kick_fault": kick_fault,
            "terminated": terminated,
            "truncated": truncated,
        }
        return obs, nxt, reward, terminated, truncated, info

    @compiled_when_eager(host_prepare=_clip_action_argument, reuse_trace=True)
    def step(self, key, state: EnvState, actions, params: EnvParams | None = None):
        """:meth:`step_env` plus auto-reset -> (obs, state, reward [A], terminated [], truncated [], info).

        A finished episode is replaced by a fresh one (the players keep their body directions
        and the episode counter advances); ``info`` is that of :meth:`step_env` plus
        ``final_obs`` [A, obs_dim], the observation before the reset (equal to ``obs`` on steps
        that did not end an episode; Gymnasium's same-step auto-reset calls it ``final_obs`` too).
        """
        params = self.default_params if params is None else params
        k_step, k_reset = threefry.split(key)
        obs, nxt, reward, terminated, truncated, info = self.step_env(k_step, state, actions, params)
        done = terminated | truncated
        fresh, fresh_obs = self._fresh(k_reset, nxt.player_body, nxt.episode, params)
        out = jax.tree.map(lambda f, s: jnp.where(done, f, s), fresh, nxt)
        obs_out = jnp.where(done, fresh_obs, obs)
        return obs_out, out, reward, terminated, truncated, {**info, "final_obs": obs}

    def _fresh(self, key, body, episode, params):
        """The episode that replaces an ended one -> (state, obs): HFO's reset, bodies kept, counter + 1."""
        fresh = reset_state(key, params, self.scenario, body=body, episode=episode + 1)
        return fresh, observe(fresh, params, self.scenario)

    @compiled_when_eager(host_prepare=_clip_action_argument, reuse_trace=True)
    def step_lanes(self, keys, states, actions, params: EnvParams | None = None):
        """:meth:`step` of ``L`` lanes at once: ``vmap(step, in_axes=(0, 0, 0, None))``.

        keys [L] (one per lane), states [L], actions int32 [L, A]. Returns (obs [L, A, D],
        states, reward [L, A], terminated [L], truncated [L], info with [L] leaves). Faster than
        the vmapped :meth:`step`: the shot and pass search runs only for the lanes where an
        attacker can kick, librcsc's dribble kick search (``agent2d_dribble``) only for those
        whose dribbler kicks, and the reset and its observation only for the lanes whose episode
        ended (:func:`dcdac_jax.soccer.lanes.where_map`). Every lane's state, reward and flags
        are exactly the vmapped step's; observations agree to float rounding (the same arithmetic,
        fused differently by XLA).
        """
        params = self.default_params if params is None else params
        sc = self.scenario
        lanes = keys.shape[0]
        actions = self._check_actions(actions, lanes)
        split = jax.vmap(threefry.split)(keys)
        k_step, k_reset = split[:, 0], split[:, 1]
        icpt_pts, icpt_cyc = jax.vmap(skills.intercept_all, in_axes=(0, None))(states, params)
        kickable = jnp.any(jax.vmap(kickable_mask, in_axes=(0, None, None))(states, params, sc), axis=-1)
        search = lambda s: kick_options(s, params, sc)
        one_lane = jax.eval_shape(search, jax.tree.map(lambda x: x[0], states))
        blank = jax.tree.map(lambda x: jnp.zeros((lanes,) + x.shape, x.dtype), one_lane)
        options = where_map(search, kickable, (states,), blank, capacity_tiers(lanes, KICK_SEARCH_FRACTIONS))
        ctx = jax.vmap(lambda s, c, o: attack_context(s, c, params, sc, options=o))(states, icpt_cyc, options)
        if params.agent2d_dribble:
            tiers = capacity_tiers(lanes, DRIBBLE_SEARCH_FRACTIONS)
            ctx = {**ctx, "dribble": agent2d_dribble_lanes(states, actions, icpt_cyc, ctx, params, sc, tiers)}
        obs, nxt, reward, terminated, truncated, info = jax.vmap(self._advance, in_axes=(0,) * 6 + (None,))(
            k_step, states, actions, icpt_pts, icpt_cyc, ctx, params
        )
        done = terminated | truncated
        fresh = lambda k, body, episode: self._fresh(k, body, episode, params)
        out, obs_out = where_map(
            fresh, done, (k_reset, nxt.player_body, nxt.episode), (nxt, obs), capacity_tiers(lanes, RESET_FRACTIONS)
        )
        return obs_out, out, reward, terminated, truncated, {**info, "final_obs": obs}


def make_env(name: str = "2v2", *, deterministic_mode: bool = False, **overrides) -> Env:
    """Build a scenario (``"1v0"``, ``"1v1"``, ``"2v2"``, ``"2v5"``, ``"4v5"`` or ``"<n>v<m>"``).

    ``overrides`` replace ``EnvParams`` fields (e.g. ``max_trial_time=200``,
    ``sparse_reward=True``); ``deterministic_mode=True`` zeroes the rcssserver noise
    (HFO's ``--deterministic``).
    """
    sc = parse_scenario(name)
    try:
        check_env_overrides(overrides)
    except TypeError as e:
        raise TypeError(f"make_env({name!r}): {e}") from None
    params = EnvParams(**overrides)
    if deterministic_mode:
        params = deterministic(params)
    return Env(sc, params)
