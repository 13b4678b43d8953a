"""Per-lane simulator state (one environment copy; vmap adds a leading lane axis)."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct


class EnvState(struct.PyTreeNode):
    """State of one half-field-offense episode.

    P players: attackers first (roster order), then the goalkeeper, then the other defenders.
    Positions in metres (rcssserver global frame, offense attacks +x, y grows "down"), velocities
    in m/cycle as rcssserver stores them (already decayed), angles in radians.
    """

    ball_pos: jax.Array  # [2]
    ball_vel: jax.Array  # [2]
    player_pos: jax.Array  # [P, 2]
    player_vel: jax.Array  # [P, 2]
    player_body: jax.Array  # [P] body direction, radians
    stamina: jax.Array  # [P]
    effort: jax.Array  # [P]
    recovery: jax.Array  # [P]
    capacity: jax.Array  # [P] stamina capacity left
    collided_ball: jax.Array  # [P] bool, collided with the ball this cycle
    collided_player: jax.Array  # [P] bool, collided with another player this cycle
    time: jax.Array  # int32, cycles since the episode began
    untouched: jax.Array  # int32, cycles since any player had the ball in its kickable area
    turnover: jax.Array  # int32, HFO referee defense-control counter
    holder: jax.Array  # int32, last player with the ball in its kickable area (-1 none)
    prev_ball_pos: jax.Array  # [2], ball at the previous referee analysis
    got_kick_bonus: jax.Array  # [A] bool, first-kickable reward already paid this episode
    prev_ball_prox: jax.Array  # [A] reward shaping memory: ball proximity feature
    prev_kickable: jax.Array  # [A] kickable feature (+-1)
    prev_ball_goal: jax.Array  # [] normalised ball-to-goal distance
    episode: jax.Array  # int32 episodes begun in this lane (for statistics)
    # each attacker's world model with EnvParams.perception = "hfo" (soccer.memory.Memory), else None
    memory: Any = None

    @property
    def num_players(self) -> int:
        return self.player_pos.shape[-2]


def zeros_like_players(num_players: int, num_offense: int) -> dict:
    """Helper for building a fresh state's bookkeeping fields."""
    return dict(
        collided_ball=jnp.zeros((num_players,), bool),
        collided_player=jnp.zeros((num_players,), bool),
        time=jnp.int32(0),
        untouched=jnp.int32(0),
        turnover=jnp.int32(0),
        holder=jnp.int32(-1),
        got_kick_bonus=jnp.zeros((num_offense,), bool),
    )
