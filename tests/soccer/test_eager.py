"""``compiled_when_eager`` (dcdac_jax/soccer/eager.py): an eager call is one compiled program; a
traced call is traced as it is, or with ``reuse_trace`` traced once and reused, computing what
the inline trace computes."""

from __future__ import annotations

import jax
import jax.monitoring
import jax.numpy as jnp
import numpy as np

from dcdac_jax.rollout import reset_lanes
from dcdac_jax.soccer import make_env
from dcdac_jax.soccer.eager import compiled_when_eager

COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"


class CountCompiles:
    """XLA compiles while in the ``with`` block (the listener is removed on exit)."""

    def __init__(self):
        self.n = 0

    def _seen(self, event, duration, **kw):
        if event == COMPILE_EVENT:
            self.n += 1

    def __enter__(self):
        jax.monitoring.register_event_duration_secs_listener(self._seen)
        return self

    def __exit__(self, *exc):
        jax.monitoring.unregister_event_duration_listener(self._seen)


def test_an_eager_env_step_is_one_program_and_equals_the_jitted_one():
    # an odd clock, so no other test has compiled this exact program in this process
    env = make_env("1v1", max_trial_time=37)
    key = jax.random.key(0)
    _, s = env.reset(key)
    with CountCompiles() as first:
        out = env.step(jax.random.key(1), s, np.array([3]))
    assert first.n <= 3  # one program (plus at most a key split or a conversion), not one per primitive
    ref = jax.jit(lambda k, st, a: env.step(k, st, a))(jax.random.key(1), s, jnp.array([3], jnp.int32))
    for a, b in zip(jax.tree.leaves(out), jax.tree.leaves(ref), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    with CountCompiles() as again:
        env.step(jax.random.key(2), s, np.array([5]))  # the same shapes: nothing new to compile
    assert again.n == 0


def test_eager_reset_lanes_is_the_jitted_one():
    env = make_env("2v2")
    got = reset_lanes(env, jax.random.key(3), 5)
    ref = jax.jit(lambda k: reset_lanes(env, k, 5))(jax.random.key(3))
    for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(ref), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    st = got[1]
    assert st.player_pos.shape == (5, env.num_players, 2) and len(set(np.asarray(st.ball_pos[:, 0]))) == 5


def test_traced_calls_are_traced_as_written_and_unhashable_statics_run_eagerly():
    calls = []

    @compiled_when_eager(static_argnums=(0,))
    def scale(factor, x):
        calls.append(type(x).__name__)
        return x * factor

    assert float(scale(2.0, jnp.float32(3.0))) == 6.0  # eager: traced once by jit
    assert float(scale(2.0, jnp.float32(4.0))) == 8.0  # the same program: not traced again
    assert len(calls) == 1
    jaxpr = jax.make_jaxpr(lambda x: scale(2.0, x))(jnp.float32(1.0))
    assert [e.primitive.name for e in jaxpr.jaxpr.eqns] == ["mul"]  # inlined, no nested jit
    n = len(calls)
    out = scale(np.array([1.0, 2.0]), jnp.float32(2.0))  # an array cannot be a static: runs as is
    np.testing.assert_allclose(out, [2.0, 4.0])
    assert calls[n:] == ["ArrayImpl"]  # called eagerly with the concrete array, not traced


def test_a_reused_trace_runs_the_python_once_and_computes_what_the_inline_trace_does():
    calls = []

    def body(env, x, a, b):
        calls.append(1)
        return x * (a * b)  # Python-valued a, b: multiplied in double precision, as inline

    inline = compiled_when_eager(static_argnums=(0,))(body)
    reused = compiled_when_eager(static_argnums=(0,), reuse_trace=True)(body)
    x = jnp.float32(3.0)
    # 0.1 * 0.3 in double, rounded once, is not float32(0.1) * float32(0.3): a nested call that
    # took them as float32 arguments would round differently
    assert np.float32(0.1 * 0.3) != np.float32(0.1) * np.float32(0.3)
    want = jax.jit(lambda x: inline("env", x, 0.1, 0.3))(x)
    calls.clear()
    got = [jax.jit(lambda x: reused("env", x, 0.1, 0.3))(x), jax.jit(lambda x: 2 * reused("env", x, 0.1, 0.3))(x)]
    assert len(calls) == 1  # two programs, one trace of the body
    assert np.asarray(got[0]).tobytes() == np.asarray(want).tobytes()
    np.testing.assert_array_equal(got[1], 2 * want)
    jax.jit(lambda x: reused("env", x, 0.2, 0.3))(x)  # another Python value: another trace
    assert len(calls) == 2
    eqns = jax.make_jaxpr(lambda x: reused("env", x, 0.1, 0.3))(x).jaxpr.eqns
    assert [e.primitive.name for e in eqns] == ["jit"]  # one nested call


def test_an_environment_step_is_traced_once_for_every_program_of_its_shapes(monkeypatch):
    from dcdac_jax.soccer.env import Env

    traced = []
    advance = Env._advance
    monkeypatch.setattr(Env, "_advance", lambda self, *a, **k: traced.append(1) or advance(self, *a, **k))
    env = make_env("1v1", max_trial_time=41)  # a clock no other test uses: nothing traced before
    lanes = 3
    st = jax.eval_shape(lambda k: reset_lanes(env, k, lanes), jax.random.key(0))[1]  # traced, not compiled
    keys = jax.random.split(jax.random.key(1), lanes)
    acts = jnp.zeros((lanes, 1), jnp.int32)
    one = jax.make_jaxpr(lambda k, s, a: env.step_lanes(k, s, a)[2])(keys, st, acts)
    two = jax.make_jaxpr(lambda k, s, a: env.step_lanes(k, s, a)[0])(keys, st, acts)  # another program
    assert len(traced) == 1
    assert one.out_avals[0].shape == (lanes, 1) and two.out_avals[0].shape == (lanes, 1, env.obs_dim)
