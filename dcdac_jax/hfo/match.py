"""One HFO run, supervised: the server and its agent processes launched, watched and stopped.

The server's trainer prints one ``EndOfTrial: <goals> / <trials> <frame> <STATUS>`` line per
trial; :func:`supervise` reads them as they come (the trials finished so far, whatever happens
next) and stops everything when the server dies, an agent fails, no trial ends for ``stall_s``
seconds (a hung agent), or the user presses Ctrl-C, returning what finished with the reason.
"""

from __future__ import annotations

import dataclasses
import os
import re
import signal
import socket
import subprocess
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from dcdac_jax.hfo.server import OUTCOMES

__all__ = ["Match", "Trial", "free_port", "read_trials", "supervise"]

_END = re.compile(r"^EndOfTrial: (\d+) / (\d+) (\d+) (\w+?)(?:-\d+)?$", re.M)


@dataclasses.dataclass(frozen=True)
class Trial:
    """How one trial ended and its length (the server's frames since the previous trial ended)."""

    outcome: str
    cycles: int


@dataclasses.dataclass
class Match:
    """What a supervised run gave."""

    trials: list[Trial]
    """The trials that finished, in order."""
    stopped: str | None
    """None when the run finished; else why it was stopped early."""
    server_log: str
    """The server's output."""
    agent_codes: list[int | None]
    """Each agent process's exit code (None: it was killed)."""
    wall_s: float
    """Seconds from launch to the end."""


def read_trials(text: str) -> list[Trial]:
    """The ``EndOfTrial`` lines of a server's output -> its trials; ``ValueError`` for a status
    that is not one of :data:`OUTCOMES`."""
    trials, last = [], 0
    for m in _END.finditer(text):
        frame, outcome = int(m.group(3)), m.group(4)
        if outcome not in OUTCOMES:
            raise ValueError(f"unknown HFO trial ending {outcome!r} in {m.group(0)!r}")
        trials.append(Trial(outcome, frame - last))
        last = frame
    return trials


def _port_free(port: int) -> bool:
    for kind in (socket.SOCK_DGRAM, socket.SOCK_STREAM):
        with socket.socket(socket.AF_INET, kind) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                return False
    return True


def free_port(start: int = 6000, span: int = 3, tries: int = 200) -> int:
    """The first base port from ``start`` (in steps of ``span``) whose ``span`` ports (HFO's
    server, coach and online-coach ports) are all free on 127.0.0.1; ``RuntimeError`` if none."""
    for base in range(start, start + span * tries, span):
        if all(_port_free(base + i) for i in range(span)):
            return base
    raise RuntimeError(f"no {span} free consecutive ports in {start}-{start + span * tries}")


def _stop(proc: subprocess.Popen, grace_s: float = 5.0) -> None:
    """SIGTERM to ``proc``'s process group, SIGKILL after ``grace_s``."""
    if proc.poll() is not None:
        return
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=grace_s)
            return
        except subprocess.TimeoutExpired:
            continue


def supervise(server_cmd: Sequence[str], env: dict, cwd: Path, agent_cmds: Sequence[Sequence[str]], workdir: Path,
              on_trial: Callable[[list[Trial]], None] = lambda trials: None, start_s: float = 300.0,
              stall_s: float = 60.0, poll_s: float = 0.25, agent_env: dict | None = None) -> Match:  # fmt: skip
    """Launch the server, then each agent when the server asks for it; watch until the server's
    run ends -> the :class:`Match`.

    ``on_trial(new_trials)`` is called as trials finish. ``start_s``: the most seconds one agent
    may take to connect (imports, compilation); ``stall_s``: the most seconds with no trial
    ending once the game has started; ``agent_env``: the agents' environment (default this
    process's). Logs go to ``workdir`` (``server.log``, ``agent<i>.log``).
    """
    workdir.mkdir(parents=True, exist_ok=True)
    log_path = workdir / "server.log"
    t0 = time.perf_counter()
    log = open(log_path, "w")
    run_env = {**env, "PYTHONUNBUFFERED": "1"}
    agent_env_run = {**(os.environ if agent_env is None else agent_env), "PYTHONUNBUFFERED": "1"}
    server = subprocess.Popen(list(server_cmd), cwd=cwd, env=run_env, stdout=log, stderr=subprocess.STDOUT,
                              start_new_session=True)  # fmt: skip
    agents: list[subprocess.Popen] = []
    seen: list[Trial] = []
    stopped = None
    launched = 0
    last_change = time.perf_counter()

    def text() -> str:
        return log_path.read_text(errors="replace")

    try:
        while True:
            out = text()
            if launched < len(agent_cmds) and out.count("Waiting for player-controlled agent") > launched:
                agents.append(subprocess.Popen(list(agent_cmds[launched]), env=agent_env_run,
                                               stdout=open(workdir / f"agent{launched}.log", "w"),
                                               stderr=subprocess.STDOUT, start_new_session=True))  # fmt: skip
                launched += 1
                last_change = time.perf_counter()
            trials = read_trials(out)
            if len(trials) > len(seen):
                on_trial(trials[len(seen) :])
                seen = trials
                last_change = time.perf_counter()
            if server.poll() is not None:
                if launched < len(agent_cmds):
                    stopped = f"the server exited (code {server.returncode}) before every agent connected"
                elif server.returncode:
                    stopped = f"the server exited with code {server.returncode}"
                break
            failed = [i for i, a in enumerate(agents) if a.poll() not in (None, 0)]
            if failed:
                stopped = f"agent {failed[0]} exited with code {agents[failed[0]].returncode}"
                break
            idle = time.perf_counter() - last_change
            started = "Starting game" in out
            if (started and idle > stall_s) or (not started and idle > start_s):
                what = "no trial ended" if started else "the game did not start"
                stopped = f"{what} for {idle:.0f} s (an agent or the server hung)"
                break
            time.sleep(poll_s)
    except KeyboardInterrupt:
        stopped = "interrupted (Ctrl-C)"
    finally:
        if stopped is None:  # the server finished its trials: the agents see SERVER_DOWN and exit
            for a in agents:
                try:
                    a.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    _stop(a)
        for a in agents:
            _stop(a)
        _stop(server)
        log.close()
    out = text()
    trials = read_trials(out)
    if len(trials) > len(seen):
        on_trial(trials[len(seen) :])
    return Match(trials, stopped, out, [a.returncode for a in agents], time.perf_counter() - t0)
