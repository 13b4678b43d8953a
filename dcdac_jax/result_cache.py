"""A cache on disk of results that are a pure function of the code and their settings.

Some work a run repeats is the same on every run of a scenario: the scripted demonstrator's
evaluation on its fixed key, and the demonstration dataset of a training seed. This cache keeps
such a result under a key made of the settings that define it *and* a fingerprint of the code
that computes it (:func:`code_fingerprint`: the bytes of every module of the package, the JAX
and jaxlib versions, ``XLA_FLAGS`` and the CPU model), so a cached result is only ever reused by
code that would compute the very same bytes. A JAX compilation cache keeps executables; this one
keeps what they compute.

``DCDAC_RESULT_CACHE``: a directory, ``1`` or unset for the user's cache directory
(``~/.cache/dcdac-jax/results``, under ``XDG_CACHE_HOME`` when set), ``0`` for off. The cache
holds at most ``DCDAC_RESULT_CACHE_MB`` megabytes (default 2048): after each store the entries
used least recently are removed beyond it. An entry that cannot be read is recomputed.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import platform
import shutil
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from dcdac_jax.files import atomic_file, write_json

__all__ = [
    "DEFAULT_MAX_MB",
    "cache_dir",
    "cache_key",
    "cached_file",
    "cached_json",
    "code_fingerprint",
    "env_settings",
    "prune",
]

DEFAULT_MAX_MB = 2048
"""The cache's size bound (megabytes) unless ``DCDAC_RESULT_CACHE_MB`` sets one."""

PACKAGE_ROOT = Path(__file__).resolve().parent


def cache_dir(environ: Mapping[str, str] = os.environ) -> Path | None:
    """The cache's directory from ``DCDAC_RESULT_CACHE`` (None: off)."""
    choice = environ.get("DCDAC_RESULT_CACHE", "1")
    if choice == "0":
        return None
    if choice in ("", "1"):
        base = Path(environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
        return base / "dcdac-jax" / "results"
    return Path(choice)


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def source_digest(root: Path) -> str:
    """sha256 of every ``*.py`` file under ``root`` (relative paths and bytes, in path order)."""
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(path.relative_to(root).as_posix().encode() + b"\0")
        h.update(path.read_bytes() + b"\0")
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """What a cached result was computed by: the package's source, JAX, jaxlib, ``XLA_FLAGS``
    and the CPU model, as one sha256 (computed once per process)."""
    import jax
    import jaxlib

    parts = {
        "source": source_digest(PACKAGE_ROOT),
        "jax": jax.__version__,
        "jaxlib": getattr(jaxlib, "__version__", "?"),
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "cpu": _cpu_model(),
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()


def cache_key(kind: str, settings: Mapping[str, Any], fingerprint: str | None = None) -> str:
    """The entry name of a result: ``<kind>-<sha256 of the settings and the code fingerprint>``
    (``settings`` must be JSON-serialisable; ``TypeError`` otherwise)."""
    blob = json.dumps({"settings": settings, "code": fingerprint or code_fingerprint()}, sort_keys=True)
    return f"{kind}-{hashlib.sha256(blob.encode()).hexdigest()[:32]}"


def env_settings(env, params) -> dict:
    """An environment's settings as JSON: its scenario (``repr``) and every ``EnvParams`` field
    as a Python scalar (``TypeError`` for a field that is not one, e.g. a batched array)."""
    import dataclasses

    import numpy as np

    fields = {}
    for f in dataclasses.fields(params):
        value = np.asarray(getattr(params, f.name))
        if value.ndim:
            raise TypeError(f"EnvParams.{f.name} is not a scalar")
        fields[f.name] = value.item()
    return {"scenario": repr(env.scenario), "params": fields}


def _max_bytes(environ: Mapping[str, str] = os.environ) -> int:
    raw = environ.get("DCDAC_RESULT_CACHE_MB", str(DEFAULT_MAX_MB))
    try:
        mb = float(raw)
    except ValueError:
        raise ValueError(f"DCDAC_RESULT_CACHE_MB must be a number of megabytes, got {raw!r}") from None
    return int(mb * 2**20)


def prune(directory: Path, max_bytes: int) -> list[Path]:
    """Remove the entries of ``directory`` used least recently (oldest modification time first)
    until the rest hold at most ``max_bytes``; returns the removed paths."""
    entries = [(p, p.stat()) for p in Path(directory).iterdir() if p.is_file() and not p.name.startswith(".")]
    entries.sort(key=lambda e: e[1].st_mtime, reverse=True)
    kept, removed = 0, []
    for path, st in entries:
        kept += st.st_size
        if kept > max_bytes:
            path.unlink(missing_ok=True)
            removed.append(path)
    return removed


def _touch(path: Path) -> None:
    try:
        os.utime(path)
    except OSError:
        pass


def _entry(kind: str, settings: Callable[[], Mapping[str, Any]]) -> Path | None:
    """The cache path (no suffix) of a result, or None: the cache is off, or ``settings()`` cannot
    be keyed (it raises ``TypeError``, or the settings are not JSON)."""
    directory = cache_dir()
    if directory is None:
        return None
    try:
        return directory / cache_key(kind, settings())
    except TypeError:
        return None


def _copy(src: Path, dst: Path) -> None:
    """``src``'s bytes to ``dst``, written atomically."""
    with atomic_file(dst, "wb") as out, open(src, "rb") as f:
        shutil.copyfileobj(f, out, length=2**22)


def cached_json(kind: str, settings: Callable[[], Mapping[str, Any]], compute: Callable[[], dict]) -> tuple[dict, bool]:
    """``(compute(), False)``, stored under ``settings()``; or ``(the stored dict, True)`` when an
    entry of the same settings and code exists. Off, or with settings that cannot be keyed:
    computed."""
    entry = _entry(kind, settings)
    if entry is None:
        return compute(), False
    path = entry.with_name(entry.name + ".json")
    try:
        stored = json.loads(path.read_text())
        if isinstance(stored, dict):
            _touch(path)
            return stored, True
    except (OSError, ValueError):
        pass
    value = compute()
    _store(path, lambda p: write_json(p, value))
    return value, False


def cached_file(
    kind: str,
    settings: Callable[[], Mapping[str, Any]],
    target: Path,
    produce: Callable[[Path], dict],
    suffix: str = "",
) -> tuple[dict, bool]:
    """A file ``target`` as ``produce(target)`` writes it (returning a JSON-serialisable dict of
    facts about it), or copied from the cache when an entry of the same ``settings()`` and code
    exists. Returns ``(facts, hit)``. Off, or with settings that cannot be keyed: produced."""
    entry = _entry(kind, settings)
    if entry is None:
        return produce(target), False
    data, facts_path = entry.with_name(entry.name + suffix), entry.with_name(entry.name + ".json")
    try:
        facts = json.loads(facts_path.read_text())
        if isinstance(facts, dict) and data.is_file():
            _copy(data, target)
            _touch(data)
            _touch(facts_path)
            return facts, True
    except (OSError, ValueError):
        pass
    facts = produce(target)
    if _store(data, lambda p: _copy(target, p)):
        _store(facts_path, lambda p: write_json(p, facts))
    return facts, False


def _store(path: Path, write: Callable[[Path], Any]) -> bool:
    """Write one entry (then keep the cache within its bound); a cache that cannot be written is
    skipped, never an error of the work that used it."""
    try:
        write(path)
        prune(path.parent, _max_bytes())
        return True
    except OSError:
        return False
