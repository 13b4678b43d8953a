"""XLA's CPU flags for the simulator: added on import, never over the user's, only where known."""

from __future__ import annotations

import os
import subprocess
import sys

from dcdac_jax.jax_setup import CPU_FLAGS, CPU_FLAGS_JAXLIB, use_cpu_flags

FLAG = CPU_FLAGS[0]
NAME = FLAG.split("=", 1)[0]


def test_flags_are_added_once_beside_the_users_own():
    env = {"XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    assert use_cpu_flags(env, (0, 10)) == CPU_FLAGS
    assert env["XLA_FLAGS"] == f"--xla_force_host_platform_device_count=2 {FLAG}"
    assert use_cpu_flags(env, (0, 10)) == ()  # already there: nothing added twice
    assert env["XLA_FLAGS"].count(NAME) == 1
    empty: dict[str, str] = {}
    assert use_cpu_flags(empty, (0, 10)) == CPU_FLAGS and empty["XLA_FLAGS"] == FLAG


def test_the_users_setting_wins_and_the_switch_turns_it_off():
    mine = {"XLA_FLAGS": f"{NAME}="}
    assert use_cpu_flags(mine, (0, 10)) == () and mine["XLA_FLAGS"] == f"{NAME}="
    off = {"DCDAC_CPU_FLAGS": "0"}
    assert use_cpu_flags(off, (0, 10)) == () and "XLA_FLAGS" not in off


def test_jaxlib_versions_that_do_not_know_the_flag_get_none():
    low, high = CPU_FLAGS_JAXLIB
    for version in ((low[0], low[1] - 1), high, (high[0] + 1, 0)):
        env: dict[str, str] = {}
        assert use_cpu_flags(env, version) == () and "XLA_FLAGS" not in env, version
    assert use_cpu_flags({}, low) == CPU_FLAGS


def test_importing_the_package_sets_the_flags_xla_compiles_with():
    """A fresh process: ``import dcdac_jax`` puts the flags in ``XLA_FLAGS`` before JAX's backend
    starts, and the compiled program of a per-lane reduction holds no YNNPACK fusion."""
    code = (
        "import os, jax, jax.numpy as jnp\n"
        "import dcdac_jax\n"
        "print(os.environ.get('XLA_FLAGS', ''))\n"
        "f = jax.jit(lambda x: jnp.sum(x * x, axis=-1))\n"
        "print('ynn' in f.lower(jnp.ones((4096, 9, 2))).compile().as_text())\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "DCDAC_CPU_FLAGS")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True).stdout
    flags, has_ynn = out.split("\n")[:2]
    if use_cpu_flags({}) == ():  # this jaxlib is outside the known range: nothing to check
        assert NAME not in flags
        return
    assert FLAG in flags.split()
    assert has_ynn == "False"
