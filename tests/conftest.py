"""Test-run setup: JAX's persistent compilation cache, shared with the tests' subprocesses.

Most of the suite's time is XLA compiling the same programs run after run; the cache keeps the
compiled executables on disk (``DCDAC_TEST_COMPILATION_CACHE``, default the user's cache
directory ``~/.cache/dcdac-jax/jax-tests``; ``0`` turns it off). The environment variables are
set before JAX starts, so the CLI and multi-process tests' child processes use it too. The
result cache (``dcdac_jax.result_cache``) is off, so every test computes what it checks.

The suite compiles several hundred small programs, each about once: XLA's backend optimisation
level 0 (the same HLO, LLVM's optimisation passes off) compiles them a quarter faster and runs
them slower, a good trade for tests; so does XLA's older CPU fusion code generator
(``--xla_cpu_use_fusion_emitters=false``: the same fused computations, emitted loop by loop), which
halves the compile of a training chunk. ``DCDAC_TEST_XLA_OPT=1`` compiles as a user's run does; so
do the ``users_codegen`` tests, those of one file together in a child process.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest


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

# every test computes what it checks: the result cache off (its own tests turn it on in a tmp dir)
os.environ["DCDAC_RESULT_CACHE"] = "0"

# the flags as the user set them (the first conftest import; pytest-xdist's workers inherit both)
USERS_XLA_FLAGS = os.environ.setdefault("DCDAC_USERS_XLA_FLAGS", os.environ.get("XLA_FLAGS", ""))
TEST_CODEGEN = (
    os.environ.get("DCDAC_TEST_XLA_OPT", "") != "1" and "xla_backend_optimization_level" not in USERS_XLA_FLAGS
)
if TEST_CODEGEN:
    os.environ["XLA_FLAGS"] = (
        USERS_XLA_FLAGS + " --xla_backend_optimization_level=0 --xla_cpu_use_fusion_emitters=false"
    ).strip()


_CHILD_OUTCOMES: dict[str, str | None] = {}  # a users_codegen test's node id -> None (passed) or its report


def _run_file_in_users_codegen(item) -> None:
    """Every ``users_codegen`` test of ``item``'s file in one child pytest compiled as users' runs
    are (one start-up, programs they share compiled once); their outcomes in :data:`_CHILD_OUTCOMES`."""
    import tempfile
    import xml.etree.ElementTree as ET

    items = [i for i in item.session.items if i.path == item.path and i.get_closest_marker("users_codegen")]
    env = {**os.environ, "DCDAC_TEST_XLA_OPT": "1", "XLA_FLAGS": USERS_XLA_FLAGS}
    with tempfile.TemporaryDirectory() as tmp:
        junit = Path(tmp) / "junit.xml"
        # "-m users_codegen" over the default "not slow": the parent selected these tests
        cmd = [sys.executable, "-m", "pytest", "-q", "-n0", "-p", "no:cacheprovider", f"--junitxml={junit}",
               "-m", "users_codegen", *(i.nodeid for i in items)]  # fmt: skip
        proc = subprocess.run(cmd, cwd=item.config.rootpath, env=env, capture_output=True, text=True)
        output = f"{proc.stdout[-6000:]}{proc.stderr[-2000:]}"
        cases = {c.get("name"): c for c in ET.parse(junit).iter("testcase")} if junit.exists() else {}
    for i in items:
        case = cases.get(i.name)
        bad = None if case is None else next((e for e in case if e.tag in ("failure", "error")), None)
        if case is None:
            _CHILD_OUTCOMES[i.nodeid] = f"the child pytest did not report it:\n{output}"
        elif bad is not None:
            _CHILD_OUTCOMES[i.nodeid] = f"{bad.get('message', '')}\n{bad.text or ''}"[-6000:]
        elif any(e.tag == "skipped" for e in case):
            _CHILD_OUTCOMES[i.nodeid] = "skipped"
        else:
            _CHILD_OUTCOMES[i.nodeid] = None


@pytest.hookimpl(tryfirst=True)
def pytest_pyfunc_call(pyfuncitem):
    """A ``users_codegen`` test (two programs that must agree bit for bit, which holds with the
    code generation of users' runs, not with the tests' faster-compiling one) runs in a child
    pytest compiled as users' runs are, with the other such tests of its file; its failure there
    is this test's."""
    if pyfuncitem.get_closest_marker("users_codegen") is None or not TEST_CODEGEN:
        return None
    if pyfuncitem.nodeid not in _CHILD_OUTCOMES:
        _run_file_in_users_codegen(pyfuncitem)
    outcome = _CHILD_OUTCOMES[pyfuncitem.nodeid]
    if outcome == "skipped":
        pytest.skip("skipped in the child pytest compiled as users' runs are")
    if outcome is not None:
        pytest.fail(f"{pyfuncitem.nodeid} compiled as users' runs are:\n{outcome}")
    return True
