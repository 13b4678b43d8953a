"""Files written whole or not at all, the CSV tables of runs and sweeps, and the paths they record.

Every file the package writes goes through :func:`atomic_file`: the content is written to a
hidden temporary file beside the target (``.<name>.<random>.tmp``), flushed to disk, then renamed
over the target, so a crash leaves the old file or the new one, never a torn one. The temporary
file is removed when writing fails. A path that a file records (a run's dataset, say) is
relative to the directory that holds the file (:func:`recorded_path`, :func:`resolve_recorded`),
so a directory can be moved or copied with what it records.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import uuid
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import IO, Any

__all__ = [
    "atomic_file",
    "make_writable_dir",
    "read_csv",
    "recorded_path",
    "resolve_recorded",
    "temporary_name",
    "writable_output",
    "write_csv",
    "write_json",
    "write_text",
]


def temporary_name(path: Path) -> Path:
    """The temporary file :func:`atomic_file` writes before ``path``: ``.<name>.<random>.tmp`` beside it."""
    return path.with_name(f".{path.name}.{uuid.uuid4().hex[:12]}.tmp")


@contextlib.contextmanager
def atomic_file(path, mode: str = "w", **open_kw) -> Iterator[IO[Any]]:
    """``with atomic_file(path) as f: f.write(...)``: the file object of a temporary file that
    replaces ``path`` (its directory made if missing) when the block ends without an error."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_name(path)
    try:
        with open(tmp, mode.replace("w", "x"), **open_kw) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text(path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically; returns ``path``."""
    with atomic_file(path, "w", encoding=encoding, newline="") as f:
        f.write(text)
    return Path(path)


def write_json(path, obj, indent: int = 2) -> Path:
    """Write ``obj`` as indented JSON to ``path`` atomically; returns ``path``."""
    return write_text(path, json.dumps(obj, indent=indent))


def read_csv(path) -> tuple[list[dict[str, str]], list[str] | None]:
    """``(rows, column names)`` of a CSV file with a header; ``([], None)`` when it does not exist."""
    path = Path(path)
    if not path.exists():
        return [], None
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        return list(reader), list(reader.fieldnames) if reader.fieldnames is not None else None


def write_csv(path, rows: Sequence[dict], fields: Sequence[str]) -> Path:
    """Write ``rows`` under the header ``fields`` atomically (keys outside ``fields`` are dropped)."""
    with atomic_file(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(fields), extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    return Path(path)


def make_writable_dir(directory: Path) -> None:
    """Make ``directory`` (and its parents) and prove a file can be written in it; ``OSError`` if not."""
    directory.mkdir(parents=True, exist_ok=True)
    probe = directory / ".write-test"
    probe.write_text("")
    probe.unlink()


def writable_output(path, flag: str, *, suffixes: tuple[str, ...] = (), overwrite: bool = True) -> Path:
    """``path`` checked before any work: not a directory, one of ``suffixes`` (when given), not an
    existing file unless ``overwrite``, and its directory writable (made if missing)."""
    out = Path(path)
    if out.is_dir():
        raise ValueError(f"{flag} {out}: is a directory; give a file name")
    if suffixes and out.suffix.lower() not in suffixes:
        raise ValueError(f"{flag} {out}: the file name must end in {' or '.join(suffixes)}")
    if out.exists() and not overwrite:
        raise ValueError(f"{flag} {out}: exists already; remove it or pass --force to overwrite")
    try:
        make_writable_dir(out.parent)
    except OSError as e:
        raise ValueError(f"{flag} {out}: cannot write there ({e.strerror or e})") from None
    return out


def recorded_path(path, base) -> str:
    """``path`` as a file in directory ``base`` records it: relative to ``base`` (``"demos.npz"``,
    ``"../data/demos.npz"``), POSIX separators."""
    return Path(os.path.relpath(Path(path).resolve(), Path(base).resolve())).as_posix()


def resolve_recorded(recorded, base) -> Path:
    """The path a file in directory ``base`` records as ``recorded`` (:func:`recorded_path`; an
    absolute path, as older files record, stays as it is)."""
    p = Path(recorded)
    return p if p.is_absolute() else Path(base) / p
