"""One recorded episode of one lane: every frame's state, for pictures and replay files.

:func:`rollout_episode` plays one episode from a fresh reset with ``Env.step_env`` (no
auto-reset, so the last frame is the terminal state) inside one jitted ``lax.while_loop`` that
stops at the first done or after ``max_steps`` cycles, writing each frame into buffers of
``MAX_RENDER_STEPS + 1`` frames; the host then cuts them to the episode's length.
:mod:`dcdac_jax.soccer.render` draws an :class:`Episode`, :mod:`dcdac_jax.soccer.rcg` writes it
as a RoboCup game log.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from dcdac_jax.soccer.actions import GO_TO_BALL, SHOOT
from dcdac_jax.soccer.params import EnvParams
from dcdac_jax.soccer.referee import OUTCOME_NAMES

__all__ = ["MAX_RENDER_STEPS", "Episode", "episodes_program", "go_to_ball_and_shoot_policy", "rollout_episode"]

MAX_RENDER_STEPS = 500
"""Hard cap on the cycles ``rollout_episode`` runs (HFO's default trial length)."""

Policy = Callable[[jax.Array, object, jax.Array], jax.Array]
"""``policy(key, state, obs) -> int32 [num_agents]`` high-level actions for one lane (``obs``
``[num_agents, obs_dim]``), traceable by jax; the same signature as :mod:`dcdac_jax.evaluate`'s
policies."""

FRAME_FIELDS = {
    "ball": "ball_pos",
    "players": "player_pos",
    "body": "player_body",
    "ball_vel": "ball_vel",
    "player_vel": "player_vel",
    "stamina": "stamina",
    "effort": "effort",
    "recovery": "recovery",
    "capacity": "capacity",
    "collided_ball": "collided_ball",
    "collided_player": "collided_player",
}
"""``Episode`` field <- ``EnvState`` field, recorded once per frame."""


@dataclasses.dataclass(frozen=True)
class Episode:
    """One recorded episode (numpy arrays; T = ``length`` cycles, P players, A attackers).

    ``ball`` [T+1, 2], ``players`` [T+1, P, 2] and ``body`` [T+1, P] (radians) hold the state
    before each of the T steps plus the final (terminal, pre-auto-reset) state at index T.
    ``actions`` [T, A] int32 and ``rewards`` [T, A] float32 are those of each step.
    Players are ordered attackers (``num_offense``), then the goalkeeper, then the other
    defenders (``num_defense`` counts the goalkeeper). ``outcome`` is the referee's code
    (``OUTCOME_NAMES``; 0 IN_PLAY when the rollout hit ``max_steps`` before the episode ended).

    Per-frame state for replay files (:mod:`dcdac_jax.soccer.rcg`), None when not recorded (an
    ``Episode`` built by hand): ``ball_vel`` [T+1, 2] and ``player_vel`` [T+1, P, 2] in m/cycle,
    ``stamina``, ``effort``, ``recovery`` and ``capacity`` [T+1, P] (rcssserver's stamina model
    units), ``collided_ball`` and ``collided_player`` [T+1, P] bool (collisions of the cycle that
    led to the frame).
    """

    scenario: str
    ball: np.ndarray
    players: np.ndarray
    body: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    outcome: int
    length: int
    num_offense: int
    num_defense: int
    ball_vel: np.ndarray | None = None
    player_vel: np.ndarray | None = None
    stamina: np.ndarray | None = None
    effort: np.ndarray | None = None
    recovery: np.ndarray | None = None
    capacity: np.ndarray | None = None
    collided_ball: np.ndarray | None = None
    collided_player: np.ndarray | None = None

    @property
    def outcome_name(self) -> str:
        return OUTCOME_NAMES[self.outcome]

    @property
    def num_players(self) -> int:
        return self.num_offense + self.num_defense


def go_to_ball_and_shoot_policy(num_agents: int, kickable_area: float | None = None) -> Policy:
    """Scripted attackers: GO_TO_BALL (10) unless the ball is kickable, then SHOOT (11).

    Kickable means attacker-to-ball distance <= ``kickable_area`` (default
    ``EnvParams().kickable_area`` = 1.085 m). ``policy(key, state, obs) -> int32 [num_agents]``.
    """
    reach = float(EnvParams().kickable_area if kickable_area is None else kickable_area)

    def policy(key, state, obs):
        del key, obs
        dist = jnp.linalg.norm(state.player_pos[:num_agents] - state.ball_pos[None, :], axis=-1)
        return jnp.where(dist <= reach, SHOOT, GO_TO_BALL).astype(jnp.int32)

    return jax.jit(policy)


def _episode_fn(env, policy: Policy):
    """``(key, params, max_steps) -> (T, frames [N+1, ...], actions [N, A], rewards [N, A],
    outcome)`` with N = ``MAX_RENDER_STEPS``; rows past T (frames past T + 1) are zeros."""
    a, n = env.num_agents, MAX_RENDER_STEPS

    def frame(state):
        return {name: getattr(state, f) for name, f in FRAME_FIELDS.items()}

    def run(key, params, max_steps):
        key, k_reset = jax.random.split(key)
        obs, state = env.reset(k_reset, params)
        frames = jax.tree.map(lambda x: jnp.zeros((n + 1, *x.shape), x.dtype), frame(state))
        actions = jnp.zeros((n, a), jnp.int32)
        rewards = jnp.zeros((n, a), jnp.float32)

        def unfinished(c):
            t, done = c[0], c[-2]
            return (t < max_steps) & ~done

        def cycle(c):
            t, key, state, obs, frames, actions, rewards, _, _ = c
            key, k_pol, k_step = jax.random.split(key, 3)
            act = jnp.asarray(policy(k_pol, state, obs), jnp.int32).reshape(a)
            frames = jax.tree.map(lambda buf, x: buf.at[t].set(x), frames, frame(state))
            # the first half of split(k_step), as Env.step uses it
            obs, state, reward, term, trunc, info = env.step_env(jax.random.split(k_step)[0], state, act, params)
            done = term | trunc
            outcome = jnp.where(done, info["outcome"], 0).astype(jnp.int32)
            return (t + 1, key, state, obs, frames, actions.at[t].set(act), rewards.at[t].set(reward), done, outcome)

        start = (jnp.int32(0), key, state, obs, frames, actions, rewards, jnp.bool_(False), jnp.int32(0))
        t, _, state, _, frames, actions, rewards, _, outcome = jax.lax.while_loop(unfinished, cycle, start)
        frames = jax.tree.map(lambda buf, x: buf.at[t].set(x), frames, frame(state))
        return t, frames, actions, rewards, outcome

    return run


def _episode_program(env, policy: Policy):
    """jit of :func:`_episode_fn`: one episode."""
    return jax.jit(_episode_fn(env, policy))


def episodes_program(env, policy: Policy):
    """jit: ``(keys [E], params, max_steps) -> (T [E], frames [E, N+1, ...], actions [E, N, A],
    rewards [E, N, A], outcome [E])``: :func:`rollout_episode`'s episodes for ``E`` keys at once
    (the same episode per key), as arrays; rows past each episode's T are zeros."""
    return jax.jit(jax.vmap(_episode_fn(env, policy), in_axes=(0, None, None)))


def rollout_episode(env, policy: Policy, key, params: EnvParams | None = None, max_steps: int | None = None) -> Episode:
    """Run one episode of ``env`` (a ``make_env`` result) from a fresh reset.

    Args:
      env: the scenario's ``Env``.
      policy: ``policy(key, state, obs) -> int32 [env.num_agents]`` (jax-traceable), called on the
        state and observations before each step, e.g. ``random_policy(env.num_agents)``.
      key: PRNG key for the reset, the policy and the environment noise.
      params: ``EnvParams`` (default ``env.default_params``).
      max_steps: stop after this many cycles even if the episode has not ended (default and cap:
        ``min(params.max_trial_time, MAX_RENDER_STEPS)``).

    Returns an ``Episode`` with T = number of steps run: ``ball`` [T+1, 2], ``players``
    [T+1, P, 2], ``body`` [T+1, P], ``actions`` [T, A], ``rewards`` [T, A], and per frame the
    velocities, stamina model and collision flags the replay files need. Stops at the first
    done (terminated | truncated); the last frame is the terminal state (``Env.step_env`` does
    not reset). Each cycle splits ``key`` into (key, policy key, step key) and steps with the
    first half of ``split(step key)``, as ``Env.step`` does, so the episode is the one the
    auto-resetting lanes of training and evaluation would play.
    """
    params = env.default_params if params is None else params
    cap = min(int(params.max_trial_time), MAX_RENDER_STEPS)
    max_steps = cap if max_steps is None else max(1, min(int(max_steps), MAX_RENDER_STEPS))
    t, frames, actions, rewards, outcome = jax.device_get(_episode_program(env, policy)(key, params, max_steps))
    t = int(t)
    stacked = {
        name: np.asarray(v[: t + 1]).astype(bool if name.startswith("collided") else np.float32)
        for name, v in frames.items()
    }
    return Episode(
        scenario=env.name,
        actions=np.asarray(actions[:t], np.int32),
        rewards=np.asarray(rewards[:t], np.float32),
        outcome=int(outcome),
        length=t,
        num_offense=env.scenario.num_offense,
        num_defense=env.scenario.num_defense,
        **stacked,
    )
