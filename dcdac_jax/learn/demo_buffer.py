"""The device-side demonstration buffer: returns of the demonstrations, layout, sampling.

A demonstration record is a time-major batch of :class:`dcdac_jax.rollout.Transition` ``[T, L]``
(what :mod:`dcdac_jax.demo.dataset` loads). :func:`make_demo_buffer` computes the discounted
returns ``G^D`` of eq. (4) with the learner's ``gamma``, drops the unfinished trailing episode of
each lane (its returns would be cut short) and flattens (step, lane) into rows;
:func:`sample_demo` draws a batch of rows inside the compiled update.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from dcdac_jax.soccer.referee import GOAL

__all__ = [
    "DemoBuffer",
    "discounted_returns",
    "incomplete_episode_mask",
    "DEMO_ROWS_BLOCK",
    "make_demo_buffer",
    "pad_demo_buffers",
    "pad_demo_rows",
    "sample_demo",
]


def discounted_returns(reward: np.ndarray, done: np.ndarray, gamma: float) -> np.ndarray:
    """Per-step discounted returns within episodes, time-major, computed in float64.

    ``reward [T, L, ...]``, ``done [T, L]``: ``G[T-1] = r[T-1]``,
    ``G[t] = r[t] + gamma (1 - done[t]) G[t+1]``; returned as float32 of ``reward``'s shape. An
    episode cut by the time limit, or by the end of the record, is not bootstrapped (no value
    function at load time); :func:`incomplete_episode_mask` marks the latter.
    """
    reward = np.asarray(reward)
    done = np.asarray(done)
    if reward.ndim < 2 or done.shape != reward.shape[:2]:
        raise ValueError(f"reward must be [T, L, ...] and done [T, L]; got {reward.shape} and {done.shape}")
    if not 0.0 <= float(gamma) <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], got {gamma}")
    r = reward.astype(np.float64)
    cont = (float(gamma) * (1.0 - done.astype(np.float64))).reshape(done.shape + (1,) * (r.ndim - 2))
    out = np.empty_like(r)
    g = np.zeros_like(r[0])
    for t in range(r.shape[0] - 1, -1, -1):
        g = r[t] + cont[t] * g
        out[t] = g
    return out.astype(np.float32)


def incomplete_episode_mask(done: np.ndarray) -> np.ndarray:
    """bool ``[T, L]``: the steps after each lane's last ``done`` (its unfinished episode)."""
    done = np.asarray(done, dtype=bool)
    if done.ndim != 2:
        raise ValueError(f"done must be [T, L], got shape {done.shape}")
    ended_later = np.flip(np.logical_or.accumulate(np.flip(done, 0), axis=0), 0)
    return ~ended_later


@struct.dataclass
class DemoBuffer:
    """Demonstration rows on device; row ``n`` is one (step, lane) pair in time-major order.

    Attributes:
        obs: float32 ``[N, A, D]``, what each attacker saw.
        action: int32 ``[N, A]``, the demonstrator's actions.
        ret: float32 ``[N, A]``, each attacker's discounted return ``G^D`` from that step.
        count: int32 ``[]``, the rows in use when the buffer is padded (``None``: all ``N``;
            :func:`pad_demo_buffers` stacks buffers of different sizes for a vmapped sweep).
        goal_rate: float32 ``[]``, goals / episodes of the record's finished episodes (the
            demonstrator's rate, for the beta controller's ``gate``); ``None`` if not known.
    """

    obs: jax.Array
    action: jax.Array
    ret: jax.Array
    count: jax.Array | None = None
    goal_rate: jax.Array | None = None

    @property
    def size(self) -> int:
        """The rows held, padding included (``obs.shape[0]``)."""
        return int(self.obs.shape[0])

    @property
    def rows(self) -> int:
        """The rows in use: ``count`` of an unstacked buffer, else :attr:`size`."""
        return self.size if self.count is None else int(self.count)


def make_demo_buffer(record, gamma: float) -> DemoBuffer:
    """A :class:`DemoBuffer` from a demonstration record with ``obs [T, L, A, D]``, ``action``,
    ``reward [T, L, A]``, ``terminated`` and ``truncated [T, L]`` (a ``Transition`` batch), and
    ``outcome [T, L]`` for :attr:`DemoBuffer.goal_rate` (``None`` without it).

    Keeps the ``N = T L - incomplete_episode_mask(done).sum()`` rows of finished episodes;
    ``ValueError`` when no episode has ended.
    """
    obs = np.asarray(record.obs)
    T, L, A, D = obs.shape
    done = np.logical_or(np.asarray(record.terminated), np.asarray(record.truncated))
    ret = discounted_returns(np.asarray(record.reward), done, gamma)
    keep = np.flatnonzero(~incomplete_episode_mask(done).reshape(T * L))
    if keep.size == 0:
        raise ValueError("no complete episode in the demonstrations: the demo buffer would be empty")
    outcome = getattr(record, "outcome", None)
    goal_rate = None
    if outcome is not None:
        goal_rate = jnp.float32(np.mean(np.asarray(outcome)[done] == GOAL))
    return DemoBuffer(
        obs=jnp.asarray(obs.reshape(T * L, A, D)[keep], dtype=jnp.float32),
        action=jnp.asarray(np.asarray(record.action).reshape(T * L, A)[keep], dtype=jnp.int32),
        ret=jnp.asarray(ret.reshape(T * L, A)[keep], dtype=jnp.float32),
        goal_rate=goal_rate,
    )


def sample_demo(key: jax.Array, buf: DemoBuffer, batch_size: int) -> tuple[jax.Array, jax.Array, jax.Array]:
    """``batch_size`` rows drawn uniformly with replacement from the first ``count`` (static size) ->
    ``(obs [B, A, D], action [B, A], ret [B, A])``."""
    idx = jax.random.randint(key, (batch_size,), 0, buf.obs.shape[0] if buf.count is None else buf.count)
    return jnp.take(buf.obs, idx, axis=0), jnp.take(buf.action, idx, axis=0), jnp.take(buf.ret, idx, axis=0)


DEMO_ROWS_BLOCK = 32768
"""A run's demonstration buffer holds a multiple of this many rows (:func:`pad_demo_rows`)."""


def pad_demo_rows(buf: DemoBuffer, block: int = DEMO_ROWS_BLOCK) -> DemoBuffer:
    """``buf`` zero-padded to the next multiple of ``block`` rows, with ``count`` = its rows:
    :func:`sample_demo` draws the same rows as from ``buf``, and the datasets of one command at
    other seeds (a few rows more or fewer) give the compiled update the same shapes, so runs
    share one program (and the compilation cache's entry)."""
    if not isinstance(block, int) or block < 1:
        raise ValueError(f"block must be an integer >= 1, got {block!r}")
    rows = buf.rows
    n = -(-rows // block) * block
    pad = lambda x: _zero_rows(x[:rows], n)
    return DemoBuffer(obs=pad(buf.obs), action=pad(buf.action), ret=pad(buf.ret), count=jnp.int32(rows),
                      goal_rate=buf.goal_rate)  # fmt: skip


def _zero_rows(x, n: int) -> jax.Array:
    """``x [N, ...]`` with zero rows appended up to ``n`` (on device)."""
    x = jnp.asarray(x)
    return jnp.pad(x, ((0, n - x.shape[0]),) + ((0, 0),) * (x.ndim - 1))


def pad_demo_buffers(buffers) -> DemoBuffer:
    """Buffers of different sizes ``N_i`` stacked on a leading run axis: each zero-padded to the
    largest ``N``, with ``count`` = its rows in use (:attr:`DemoBuffer.rows`) so that
    :func:`sample_demo` draws from its own rows only (the same draws as the unpadded buffer)."""
    n = max(b.size for b in buffers)
    return DemoBuffer(
        obs=jnp.stack([_zero_rows(b.obs, n) for b in buffers]),
        action=jnp.stack([_zero_rows(b.action, n) for b in buffers]),
        ret=jnp.stack([_zero_rows(b.ret, n) for b in buffers]),
        count=jnp.asarray([b.rows for b in buffers], jnp.int32),
        goal_rate=None if any(b.goal_rate is None for b in buffers) else jnp.stack([b.goal_rate for b in buffers]),
    )
