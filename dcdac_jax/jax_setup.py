"""Setting JAX up before it starts: the persistent compilation cache, host devices, multi-process runs.

Nothing here imports JAX at module level: the compilation cache is read from the environment
when JAX is imported, so :func:`use_compilation_cache` must run first.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ["enable_compilation_cache", "start_jax", "use_compilation_cache"]


def use_compilation_cache(environ=os.environ) -> str | None:
    """Turn on JAX's persistent compilation cache (on by default): ``DCDAC_COMPILATION_CACHE`` is a
    directory, ``1`` or unset for the user's cache directory (``~/.cache/dcdac-jax/jax``), ``0``
    for off. An explicit ``JAX_COMPILATION_CACHE_DIR`` wins. Returns the directory used (None when
    off). A later run of the same program (the same configuration's shapes) loads its compiled
    executables instead of compiling them; the executables, and so the results, are the same.
    Must run before JAX is imported: JAX reads these environment variables once, at import (they
    reach child processes too).
    """
    choice = environ.get("DCDAC_COMPILATION_CACHE", "1")
    if choice == "0":
        return None
    if choice in ("", "1"):
        base = Path(environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
        choice = str(base / "dcdac-jax" / "jax")
    environ.setdefault("JAX_COMPILATION_CACHE_DIR", choice)
    environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")
    return environ["JAX_COMPILATION_CACHE_DIR"]


def enable_compilation_cache() -> str | None:
    """:func:`use_compilation_cache` for a script that may have imported JAX already (e.g.
    ``experiments/paper.py``): also sets JAX's configuration, which takes effect if nothing has
    been compiled yet. Returns the directory (None when off)."""
    directory = use_compilation_cache(os.environ)
    if directory is not None and "jax" in sys.modules:
        import jax

        jax.config.update("jax_compilation_cache_dir", directory)
        jax.config.update(
            "jax_persistent_cache_min_compile_time_secs",
            float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]),
        )
    return directory


def start_jax(args):
    """Before JAX starts its backend: split the CPU into host devices, join a multi-process run.

    Nothing here may touch the backend before ``jax.distributed.initialize``.
    """
    host_devices = getattr(args, "host_devices", None)
    if host_devices is not None:
        if not isinstance(host_devices, int) or host_devices < 1:
            raise ValueError(f"--host-devices must be an integer >= 1, got {host_devices!r}")
        from dcdac_jax.bench import with_host_devices

        with_host_devices(os.environ, host_devices)
    if getattr(args, "coordinator", None) or os.environ.get("DCDAC_DISTRIBUTED"):
        import jax

        # CPU collectives across processes (ignored by accelerator backends)
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
        # explicit flags, else JAX's own detection (SLURM, Open MPI, TPU pods, ...)
        jax.distributed.initialize(
            coordinator_address=args.coordinator, num_processes=args.num_processes, process_id=args.process_id
        )
