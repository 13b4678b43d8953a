"""What the host-side adapters (Gymnasium, PettingZoo) share: seeding, spaces, action checks and
the jitted one-lane and many-lane programs they call (numpy in, numpy out).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces

from dcdac_jax.rollout import reset_lanes
from dcdac_jax.soccer.env import Env
from dcdac_jax.soccer.spaces import Box as SimBox
from dcdac_jax.soccer.spaces import Discrete as SimDiscrete

RENDER_FPS = 10  # one rcssserver cycle is 100 ms
STEP_INFO_KEYS = ("outcome", "episode_length", "kick_fault")


def seed_key(seed) -> jax.Array:
    """A typed PRNG key from a non-negative integer seed: ``jax.random.key(seed)`` below 2**32,
    higher 32-bit words folded in above (JAX alone would keep only the low word)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer or None, got {seed!r}")
    seed = int(seed)
    key = jax.random.key(seed & 0xFFFFFFFF)
    seed >>= 32
    while seed:
        key = jax.random.fold_in(key, seed & 0xFFFFFFFF)
        seed >>= 32
    return key


def stream_key(current, seed, np_random, device):
    """The key stream after ``reset(seed=...)``: a new stream from ``seed``, the current one
    without a seed, or one drawn from the env's ``np_random`` before the first reset."""
    if seed is not None:
        return on_device(seed_key(seed), device)
    if current is None:
        return on_device(seed_key(int(np_random.integers(2**32))), device)
    return current


def gymnasium_space(space, lead: tuple[int, ...] = ()) -> spaces.Space:
    """The Gymnasium space of a simulator space (``soccer.spaces``): ``Box`` -> float32 ``Box`` of
    shape ``lead + shape``, ``Discrete(n)`` -> ``Discrete(n)`` (``MultiDiscrete`` of shape ``lead``)."""
    if isinstance(space, SimBox):
        return spaces.Box(space.low, space.high, (*lead, *space.shape), np.float32)
    if isinstance(space, SimDiscrete):
        return spaces.MultiDiscrete(np.full(lead, space.n)) if lead else spaces.Discrete(space.n)
    raise TypeError(f"no Gymnasium space for {space!r}")


def on_device(x, device):
    """``x`` placed on ``device`` (``None``: left where JAX puts it)."""
    return x if device is None else jax.device_put(x, device)


def to_host(tree):
    """Writable numpy copies of a pytree of device arrays (one transfer per leaf)."""
    return jax.tree.map(np.array, tree)


def check_actions(actions, shape: tuple[int, ...], num_actions: int) -> np.ndarray:
    """Host actions as int32 ``shape`` (size-1 axes may be missing or extra: a scalar for ``(1,)``);
    ``ValueError`` unless integers in ``[0, num_actions)``."""
    a = np.asarray(actions)
    if a.shape != shape and [d for d in a.shape if d != 1] == [d for d in shape if d != 1]:
        a = a.reshape(shape)
    if a.shape != shape:
        raise ValueError(f"actions must have shape {shape}, got {np.shape(actions)}")
    if not np.issubdtype(a.dtype, np.integer):
        raise ValueError(f"actions must be integers in [0, {num_actions - 1}], got dtype {a.dtype}")
    if a.size and (a.min() < 0 or a.max() >= num_actions):
        raise ValueError(f"actions must be in [0, {num_actions - 1}], got {a.tolist()}")
    return a.astype(np.int32)


def _cached(build):
    """``build(env, *static)`` memoised on its arguments when they hash (an ``Env`` with array
    parameters does not, and is built afresh)."""
    memo = functools.lru_cache(maxsize=64)(build)

    @functools.wraps(build)
    def get(*args):
        try:
            hash(args)
        except TypeError:
            return build(*args)
        return memo(*args)

    return get


@_cached
def lane_programs(env: Env):
    """Jitted one-lane programs over ``env.default_params`` (no auto-reset):

    ``reset(key) -> (key, state, obs [A, D])`` and
    ``step(key, state, actions int32 [A]) -> (key, state, (obs [A, D], reward [A], terminated [],
    truncated [], info))`` with ``info`` the ``outcome``, ``episode_length``, ``kick_fault`` [A]
    of :meth:`Env.step_env`. Each call splits ``key`` into the key it returns and the one it uses.
    """
    params = env.default_params

    def reset(key):
        key, k = jax.random.split(key)
        obs, state = env.reset(k, params)
        return key, state, obs

    def step(key, state, actions):
        key, k = jax.random.split(key)
        obs, state, reward, terminated, truncated, info = env.step_env(k, state, actions, params)
        return key, state, (obs, reward, terminated, truncated, {n: info[n] for n in STEP_INFO_KEYS})

    return jax.jit(reset), jax.jit(step)


@_cached
def vector_programs(env: Env, num_envs: int):
    """Jitted programs over ``num_envs`` auto-resetting lanes (``vmap(Env.step)``):

    ``reset(key) -> (key, state [N], obs [N, A, D])`` (lane keys ``split(k, N)``),
    ``reset_masked(key, state, obs, mask bool [N])`` (fresh episodes where ``mask``) and
    ``step(key, state, actions int32 [N, A]) -> (key, state, (obs, reward [N] (sum over
    attackers), terminated [N], truncated [N], info))``, ``info`` holding ``outcome``,
    ``episode_length``, ``kick_fault`` [N, A], ``final_obs`` [N, A, D], ``attacker_rewards`` [N, A].
    """
    params = env.default_params
    vstep = jax.vmap(env.step, in_axes=(0, 0, 0, None))

    def reset(key):
        key, k = jax.random.split(key)
        obs, state = reset_lanes(env, k, num_envs, params)
        return key, state, obs

    def reset_masked(key, state, obs, mask):
        key, fresh_state, fresh_obs = reset(key)
        pick = lambda f, s: jnp.where(mask.reshape(mask.shape + (1,) * (f.ndim - 1)), f, s)
        return key, jax.tree.map(pick, fresh_state, state), pick(fresh_obs, obs)

    def step(key, state, actions):
        key, k = jax.random.split(key)
        obs, state, reward, terminated, truncated, info = vstep(jax.random.split(k, num_envs), state, actions, params)
        host_info = {n: info[n] for n in STEP_INFO_KEYS}
        host_info.update(final_obs=info["final_obs"], attacker_rewards=reward)
        return key, state, (obs, reward.sum(axis=-1), terminated, truncated, host_info)

    return jax.jit(reset), jax.jit(reset_masked), jax.jit(step)
