"""XLA's CPU flags for the simulator: added on import, never over the user's, only where known."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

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


def test_the_instruction_set_pin_is_added_and_checked():
    env = {"DCDAC_CPU_ISA": "avx2"}
    assert use_cpu_flags(env, (0, 10)) == (*CPU_FLAGS, "--xla_cpu_max_isa=AVX2")
    mine = {"DCDAC_CPU_ISA": "AVX2", "XLA_FLAGS": "--xla_cpu_max_isa=AVX"}
    assert use_cpu_flags(mine, (0, 10)) == CPU_FLAGS and "--xla_cpu_max_isa=AVX " in mine["XLA_FLAGS"] + " "
    with pytest.raises(ValueError, match="AVX3"):
        use_cpu_flags({"DCDAC_CPU_ISA": "AVX3"}, (0, 10))


def _digests(*isas: str | None) -> list[str]:
    """Per pin, a fresh process's bits of ``a * b + c`` and ``sin(a)`` (the processes run side by
    side): with FMA, XLA contracts the first and evaluates the second's polynomial with it;
    without, each product is rounded."""
    code = (
        "import dcdac_jax, jax, jax.numpy as jnp, numpy as np\n"
        "a, b, c = (jax.random.normal(jax.random.key(i), (4096,)) for i in range(3))\n"
        "f = jax.jit(lambda a, b, c: (a * b + c, jnp.sin(a)))\n"
        "print(*(int(np.asarray(x).view(np.uint32).sum(dtype=np.uint64)) for x in f(a, b, c)))\n"
    )
    base = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "DCDAC_CPU_ISA")}
    procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=base | ({"DCDAC_CPU_ISA": isa} if isa else {})) for isa in isas]  # fmt: skip
    outs = []
    for isa, proc in zip(isas, procs, strict=True):
        out, err = proc.communicate()
        assert proc.returncode == 0, f"DCDAC_CPU_ISA={isa}: {err[-2000:]}"
        outs.append(out)
    return outs


def test_pinning_the_instruction_set_reaches_xla():
    """On a CPU whose widest vector extension is AVX2 with FMA (the machines of the committed
    results), pinning AVX2 computes what the default does, and pinning AVX (no FMA) does not."""
    flags = set(Path("/proc/cpuinfo").read_text().split()) if Path("/proc/cpuinfo").exists() else set()
    if use_cpu_flags({}) == () or not {"avx2", "fma"} <= flags or "avx512f" in flags:
        pytest.skip("needs an AVX2 + FMA CPU without AVX-512 and a jaxlib that knows the flags")
    default, avx2, avx = _digests(None, "AVX2", "AVX")
    assert avx2 == default
    assert avx != default
