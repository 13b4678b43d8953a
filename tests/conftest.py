"""Test-run setup: JAX's persistent compilation cache, shared with the tests' subprocesses.

Most of the suite's time is XLA compiling the same programs run after run; the cache keeps the
compiled executables on disk (``DCDAC_TEST_COMPILATION_CACHE``, default the user's cache
directory ``~/.cache/dcdac-jax/jax-tests``; ``0`` turns it off). The environment variables are
set before JAX starts, so the CLI and multi-process tests' child processes use it too.

The suite compiles several hundred small programs, each about once: XLA's backend optimisation
level 0 (the same HLO, LLVM's optimisation passes off) compiles them a quarter faster and runs
them slower, a good trade for tests. ``DCDAC_TEST_XLA_OPT=1`` compiles as a user's run does.
"""

from __future__ import annotations

import os
from pathlib import Path


def _cache_dir() -> str | None:
    choice = os.environ.get("DCDAC_TEST_COMPILATION_CACHE", "")
    if choice == "0":
        return None
    if choice:
        return choice
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return str(base / "dcdac-jax" / "jax-tests")


_dir = _cache_dir()
if _dir is not None:
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", _dir)
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.2")
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")
else:  # off for the CLI called in-process and its children as well (it turns the cache on by default)
    os.environ.setdefault("DCDAC_COMPILATION_CACHE", "0")

if os.environ.get("DCDAC_TEST_XLA_OPT", "") != "1" and "xla_backend_optimization_level" not in os.environ.get(
    "XLA_FLAGS", ""
):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=0").strip()
