"""Building the real HFO stack from source: HFO, its rcssserver and librcsc, headless.

    dcdac hfo build [--prefix DIR] [--hfo-src URL_OR_DIR] [--rcssserver-src ...] [--librcsc-src ...]

Each source is a git URL or a local repository, checked out at the commit in :data:`SOURCES`.
HFO's ``CMakeLists.txt`` downloads the two forks at configure time; the build points each of
those ``ExternalProject_Add`` blocks at the local checkout instead, and switches off the
soccerwindow2 monitor and the additional teams, so nothing is downloaded during the build. The
result, under ``PREFIX``: ``hfo/`` (the HFO tree with ``bin/HFO``, the agent2d teams and the
Python client ``hfo/hfo.py``), ``rcssserver/``, ``librcsc/``, ``logs/`` and ``versions.json``.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
import re
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

__all__ = [
    "DEFAULT_PREFIX",
    "SOURCES",
    "Source",
    "build",
    "find_build",
    "install_command",
    "missing_packages",
    "point_at_local_sources",
]

DEFAULT_PREFIX = Path("~/.cache/dcdac-jax/hfo")
"""Where ``dcdac hfo build`` puts the build and ``dcdac hfo eval`` looks for it."""


@dataclasses.dataclass(frozen=True)
class Source:
    """One repository of the stack."""

    url: str
    """Its public git repository."""
    commit: str
    """The commit built (HFO's own master and the two forks' masters it was tested with)."""


SOURCES = {
    "hfo": Source("https://github.com/LARG/HFO.git", "b8b2a1d"),
    "rcssserver": Source("https://github.com/mhauskn/rcssserver.git", "82212ee"),
    "librcsc": Source("https://github.com/mhauskn/librcsc.git", "d222758"),
}
"""The three repositories, by the name of their folder under the prefix."""

_NEEDS = (
    # (what must exist, the Debian package that provides it)
    ("cmake", "cmake"),
    ("make", "make"),
    ("g++", "g++"),
    ("git", "git"),
    ("flex", "flex"),
    ("/usr/include/FlexLexer.h", "libfl-dev"),
    ("/usr/include/boost/system/error_code.hpp", "libboost-system-dev"),
    ("/usr/include/boost/filesystem.hpp", "libboost-filesystem-dev"),
    ("/usr/include/zlib.h", "zlib1g-dev"),
)


def missing_packages(exists: Callable[[str], bool] | None = None) -> list[str]:
    """The Debian packages the build needs that this machine lacks (programs on ``PATH``, headers
    under ``/usr/include``); ``exists`` replaces the check of one name (for tests)."""

    def present(name: str) -> bool:
        return Path(name).exists() if name.startswith("/") else shutil.which(name) is not None

    exists = exists or present
    return sorted({pkg for name, pkg in _NEEDS if not exists(name)})


def install_command(packages: list[str]) -> str:
    """The command that installs ``packages`` on Debian or Ubuntu."""
    return "apt-get update && apt-get install -y " + " ".join(packages)


def point_at_local_sources(cmakelists: str, sources: dict[str, Path]) -> str:
    """HFO's ``CMakeLists.txt`` with the ``GIT_REPOSITORY`` / ``GIT_TAG`` lines of each
    ``ExternalProject_Add(<name>`` block in ``sources`` replaced by ``SOURCE_DIR "<dir>"``;
    ``ValueError`` when a block is not found (a changed HFO)."""
    for name, src in sources.items():
        block = re.compile(rf'(ExternalProject_Add\({name}\n)\s*GIT_REPOSITORY "[^"]*"\n\s*GIT_TAG "[^"]*"\n')
        cmakelists, n = block.subn(lambda m, s=src: f'{m.group(1)}  SOURCE_DIR "{s}"\n', cmakelists)
        if n != 1:
            raise ValueError(f"HFO's CMakeLists.txt has no ExternalProject_Add({name}) block with GIT_REPOSITORY "
                             "and GIT_TAG lines: is this HFO's tree at the commit dcdac hfo build knows?")  # fmt: skip
    return cmakelists


def find_build(path: Path | str | None = None) -> Path:
    """The HFO tree of a build: ``path`` itself or its ``hfo/`` (default :data:`DEFAULT_PREFIX`);
    ``FileNotFoundError`` saying how to build one when neither has ``bin/HFO``."""
    root = Path(path or DEFAULT_PREFIX).expanduser().resolve()
    for tree in (root, root / "hfo"):
        if (tree / "bin" / "HFO").exists() and (tree / "hfo" / "hfo.py").exists():
            return tree
    raise FileNotFoundError(
        f"no HFO build at {root} (no bin/HFO and hfo/hfo.py there or in {root / 'hfo'}): build one with "
        f"`dcdac hfo build --prefix {root}` (about 10 minutes on 2 cores), or pass --hfo DIR"
    )


def _run(cmd: list[str], cwd: Path, log: Path) -> None:
    """``cmd`` in ``cwd`` with its output appended to ``log``; ``RuntimeError`` with the log's tail."""
    with open(log, "a") as f:
        f.write(f"$ {' '.join(cmd)}\n")
        f.flush()
        code = subprocess.run(cmd, cwd=cwd, stdout=f, stderr=subprocess.STDOUT).returncode
    if code:
        tail = "\n".join(log.read_text(errors="replace").splitlines()[-30:])
        raise RuntimeError(f"`{' '.join(cmd)}` failed (exit {code}) in {cwd}; full log {log}:\n{tail}")


def _checkout(origin: str, commit: str, dest: Path, log: Path) -> str:
    """``origin`` (git URL or local repository) cloned into ``dest`` at ``commit`` -> its full hash.
    An existing checkout at that commit is kept."""
    if (dest / ".git").exists():
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=dest, capture_output=True, text=True).stdout.strip()
        if head.startswith(commit):
            return head
        shutil.rmtree(dest)
    elif dest.exists():
        shutil.rmtree(dest)
    _run(["git", "clone", "--quiet", "--no-checkout", origin, str(dest)], dest.parent, log)
    _run(["git", "-c", "advice.detachedHead=false", "checkout", "--quiet", commit], dest, log)
    return subprocess.run(["git", "rev-parse", "HEAD"], cwd=dest, capture_output=True, text=True).stdout.strip()


def build(prefix: Path | str = DEFAULT_PREFIX, origins: dict[str, str] | None = None, jobs: int | None = None,
          say: Callable[[str], None] = print) -> Path:  # fmt: skip
    """Check out, configure, compile and install the stack under ``prefix`` -> the HFO tree.

    ``origins``: a git URL or local repository per :data:`SOURCES` name (default: GitHub).
    ``RuntimeError`` naming the missing Debian packages (and their install command) before
    anything is done, or with the tail of the failing step's log.
    """
    missing = missing_packages()
    if missing:
        raise RuntimeError(f"the HFO build needs Debian packages this machine lacks: {' '.join(missing)}\n"
                           f"install them with: {install_command(missing)}")  # fmt: skip
    prefix = Path(prefix).expanduser().resolve()
    logs = prefix / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    origins = {name: (origins or {}).get(name) or src.url for name, src in SOURCES.items()}
    t0 = time.perf_counter()

    def step(text: str) -> None:
        say(f"[{time.perf_counter() - t0:6.0f} s] {text}")

    commits = {}
    for name, src in SOURCES.items():
        step(f"checking out {name} {src.commit} from {origins[name]}")
        commits[name] = _checkout(origins[name], src.commit, prefix / name, logs / "checkout.log")
    tree = prefix / "hfo"
    cmakelists = tree / "CMakeLists.txt"
    patched = point_at_local_sources(cmakelists.read_text(), {n: prefix / n for n in ("rcssserver", "librcsc")})
    cmakelists.write_text(patched)
    (tree / "build").mkdir(exist_ok=True)
    step("configuring (cmake, log logs/cmake.log)")
    _run(["cmake", "-DCMAKE_BUILD_TYPE=RelWithDebInfo", "-DBUILD_SOCCERWINDOW=False",
          "-DINSTALL_ADDITIONAL_TEAMS=False", ".."], tree / "build", logs / "cmake.log")  # fmt: skip
    jobs = jobs or os.cpu_count() or 1
    step(f"compiling with {jobs} jobs (about 10 minutes on 2 cores; log logs/make.log)")
    _run(["make", f"-j{jobs}"], tree / "build", logs / "make.log")
    step("installing into the HFO tree (log logs/install.log)")
    _run(["make", "install"], tree / "build", logs / "install.log")
    found = find_build(tree)
    built = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    where = {n: o if "://" in o or o.startswith("git@") else "a local repository" for n, o in origins.items()}
    versions = {**commits, "origins": where, "built": built, "python": sys.version.split()[0]}
    (prefix / "versions.json").write_text(json.dumps(versions, indent=2) + "\n")
    step(f"built {found / 'bin' / 'HFO'} (commits in {prefix / 'versions.json'})")
    return found
