"""The HFO server: its command line, a launch that waits for each agent, and its statistics.

A *build* is an HFO source tree with ``bin/HFO`` (the launcher: rcssserver, agent2d NPCs, a
trainer) and ``hfo/hfo.py`` (its Python client), beside a ``versions.json`` that names the
commits it was built from. Trials use this project's trial clock: ``--frames-per-trial 500
--untouched-time 100`` (``EnvParams.max_trial_time`` / ``max_untouched_time``).
"""

from __future__ import annotations

import json
import os
import re
import time
from pathlib import Path

__all__ = [
    "OUTCOMES",
    "STATS",
    "build_versions",
    "parse_stats",
    "recorded_command",
    "server_command",
    "wait_for",
]

OUTCOMES = ("GOAL", "CAPTURED_BY_DEFENSE", "OUT_OF_BOUNDS", "OUT_OF_TIME")
"""How an HFO trial ends (HFO's status names, ``SERVER_DOWN`` apart)."""

STATS = {
    "trials": r"Trials\s*:\s*(\d+)",
    "GOAL": r"Goals\s*:\s*(\d+)",
    "CAPTURED_BY_DEFENSE": r"Defense Captured\s*:\s*(\d+)",
    "OUT_OF_BOUNDS": r"Balls Out of Bounds\s*:\s*(\d+)",
    "OUT_OF_TIME": r"Out of Time\s*:\s*(\d+)",
    "total_frames": r"TotalFrames = (\d+)",
}
"""The patterns of HFO's end-of-run ``printStats`` lines."""


def parse_stats(text: str) -> dict:
    """HFO's ``printStats`` lines -> counts; ``ValueError`` naming what is missing."""
    out = {}
    for name, pattern in STATS.items():
        m = re.findall(pattern, text)
        if not m:
            raise ValueError(f"HFO printed no {name!r} line ({pattern}); last output:\n{text[-2000:]}")
        out[name] = int(m[-1])
    return out


def build_versions(hfo: Path) -> dict | None:
    """The commits a build was made from (``versions.json`` beside its tree), None when unrecorded."""
    path = Path(hfo).parent / "versions.json"
    return json.loads(path.read_text()) if path.exists() else None


def server_command(hfo: Path, python: str, offense: str, defense: int, trials: int, seed: int, port: int,
                   fullstate: bool, log_dir: Path | None = None) -> tuple[list[str], dict]:  # fmt: skip
    """``(argv, environment)`` of ``bin/HFO`` headless with this simulator's trial clock (500 cycles,
    100 untouched) and agent2d's defense; ``offense``: ``--offense-npcs=N`` or ``--offense-agents=N``;
    ``log_dir``: keep the server's game and command logs (``.rcg`` / ``.rcl``) there, else none."""
    logging = [f"--log-dir={Path(log_dir).resolve()}/"] if log_dir else ["--no-logging"]
    cmd = [python, str(hfo / "bin" / "HFO"), "--headless", *logging, offense,
           f"--defense-npcs={defense}", f"--trials={trials}", "--frames-per-trial=500", "--untouched-time=100",
           f"--seed={seed}", f"--port={port}"] + (["--fullstate"] if fullstate else [])  # fmt: skip
    return cmd, {**os.environ, "PATH": f"{Path(python).parent}:{os.environ.get('PATH', '')}"}


def recorded_command(cmd: list[str]) -> str:
    """``server_command``'s argv as a result records it: ``bin/HFO`` and its flags, without the
    machine's paths (the Python, the build directory, a log directory)."""
    args = ["--log-dir=DIR/" if a.startswith("--log-dir=") else a for a in cmd[2:]]
    return " ".join(["bin/HFO", *args])


def wait_for(log: Path, text: str, count: int, server, timeout: float = 120.0) -> None:
    """Until ``text`` is in ``log`` ``count`` times (HFO's trainer waits for each agent in turn);
    ``RuntimeError`` with the log's tail when the server exits or ``timeout`` s pass first."""
    t0 = time.perf_counter()
    while log.read_text(errors="replace").count(text) < count:
        if server.poll() is not None or time.perf_counter() - t0 > timeout:
            raise RuntimeError(f"HFO did not ask for agent {count} ({log}):\n{log.read_text()[-3000:]}")
        time.sleep(0.2)
