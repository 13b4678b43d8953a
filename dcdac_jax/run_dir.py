"""The run directory of ``dcdac train``: what makes a directory a run, and its ``config.json``.

A directory is a run of this project when it holds ``config.json``: the :class:`TrainConfig`
fields plus ``demos``, the demonstration dataset the run trains on (its path relative to the
run directory and the sha256 of its arrays), so that ``--resume`` trains on the same data or
refuses; nothing in a run directory names where it is, so it can be moved or copied. ``config.json``
is written last, once start-up has succeeded (data loaded, state built); until then a directory
holds at most the start-up's own files (a collected ``demos*.npz``) and may be used again.
A directory that holds anything else is not a run and is refused before any work.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from dcdac_jax.files import make_writable_dir, write_json
from dcdac_jax.learn.config import TrainConfig

__all__ = [
    "MACHINES_FILE",
    "PHASES_FILE",
    "RUN_FILE",
    "check_new_run_dir",
    "continues_run",
    "read_run",
    "record_machine",
    "record_phases",
    "seconds_since_process_start",
    "write_run",
]

RUN_FILE = "config.json"
MACHINES_FILE = "machines.json"
"""Where a run lists the machines that trained it, one entry per start or resume."""
PHASES_FILE = "phases.json"
"""Where ``dcdac train`` writes where the job's time went (seconds per phase)."""
_START_UP_FILES = ("demos.npz", "demos.p*.npz", ".demos*.tmp")  # what an unfinished start may leave


def read_run(run_dir) -> tuple[TrainConfig, dict[str, Any] | None]:
    """``(config, demos record or None)`` of a run directory; ``FileNotFoundError`` when it is not
    a run, ``ValueError`` naming the file when ``config.json`` is malformed."""
    path = Path(run_dir) / RUN_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir}: no {RUN_FILE} there (not a training run directory)")
    try:
        d = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: not a readable JSON run configuration ({e})") from None
    if not isinstance(d, dict):
        raise ValueError(f"{path}: must hold a JSON object, got {type(d).__name__}")
    demos = d.pop("demos", None)
    if demos is not None and not (isinstance(demos, dict) and {"path", "sha256"} <= set(demos)):
        raise ValueError(f"{path}: 'demos' must be an object with 'path' and 'sha256', got {demos!r}")
    try:
        return TrainConfig.from_dict(d), demos
    except (TypeError, ValueError) as e:
        raise ValueError(f"{path}: {e}") from None


def continues_run(saved: TrainConfig, config: TrainConfig) -> bool:
    """Whether ``config`` continues the run whose ``config.json`` holds ``saved``: equal apart from
    ``env_steps`` (a run may be extended, nothing else)."""
    return dataclasses.replace(saved, env_steps=config.env_steps) == config


def write_run(run_dir, config: TrainConfig, demos: dict[str, Any] | None) -> None:
    """Write ``config.json`` atomically (:func:`dcdac_jax.files.write_json`)."""
    path = Path(run_dir) / RUN_FILE
    d = config.to_dict()
    if demos is not None:
        d["demos"] = demos
    write_json(path, d)


def record_machine(run_dir, chunk: int) -> list[dict]:
    """Append this machine to the run's :data:`MACHINES_FILE` -> its entries: from which ``chunk``
    it trained, the CPU (:func:`dcdac_jax.bench.cpu_identity`), JAX's and jaxlib's versions and
    ``XLA_FLAGS``. Runs are bit for bit the same only on the same CPU model and versions."""
    import os
    from importlib import metadata

    import jax

    from dcdac_jax.bench import cpu_identity

    path = Path(run_dir) / MACHINES_FILE
    try:
        entries = json.loads(path.read_text()) if path.exists() else []
    except (OSError, json.JSONDecodeError):
        entries = []
    entries = [e for e in entries if isinstance(e, dict) and e.get("from_chunk", -1) < chunk]
    entries.append({"from_chunk": chunk, **cpu_identity(), "jax": jax.__version__, "jaxlib": metadata.version("jaxlib"),
                    "xla_flags": os.environ.get("XLA_FLAGS", "")})  # fmt: skip
    write_json(path, entries)
    return entries


def record_phases(run_dir, replace: bool = False, **seconds: float) -> dict:
    """Merge ``seconds`` (phase name -> seconds) into the run's :data:`PHASES_FILE` (``replace``:
    start it anew, as each training session does) -> all of them."""
    path = Path(run_dir) / PHASES_FILE
    try:
        phases = json.loads(path.read_text()) if path.exists() and not replace else {}
    except (OSError, json.JSONDecodeError):
        phases = {}
    phases.update({k: round(float(v), 2) for k, v in seconds.items()})
    write_json(path, phases)
    return phases


def seconds_since_process_start() -> float | None:
    """Seconds since this process started (Linux's /proc), None where that cannot be read."""
    import os

    try:
        start_ticks = int(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])
        uptime = float(Path("/proc/uptime").read_text().split()[0])
        return uptime - start_ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


def check_new_run_dir(out_dir) -> Path:
    """The directory for a new run, made if missing; ``ValueError`` when it is a file, already a
    run, holds anything but a failed start's own files, or cannot be written."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: is a file, not a directory")
    if (out / RUN_FILE).exists():
        raise ValueError(f"{out} already holds a run ({RUN_FILE}); use --resume {out} or another --out")
    if out.is_dir():
        others = sorted(p.name for p in out.iterdir() if not any(p.match(g) for g in _START_UP_FILES))
        if others:
            shown = ", ".join(others[:5]) + (", ..." if len(others) > 5 else "")
            raise ValueError(
                f"--out {out}: the directory is not empty and is not a run of this project (it holds {shown}); "
                "choose a new or empty directory"
            )
    try:
        make_writable_dir(out)
    except OSError as e:
        raise ValueError(f"--out {out}: cannot write there ({e.strerror or e})") from None
    return out
