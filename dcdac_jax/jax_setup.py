"""Setting JAX up before it starts: XLA's CPU flags, the persistent compilation cache, host devices,
multi-process runs.

Nothing here imports JAX at module level: the compilation cache is read from the environment
when JAX is imported, so :func:`use_compilation_cache` must run first; XLA reads ``XLA_FLAGS``
when JAX starts its backend (the first computation), so :func:`use_cpu_flags` runs when
``dcdac_jax`` is imported.
"""

from __future__ import annotations

import os
import re
import sys
from importlib import metadata
from pathlib import Path

__all__ = ["CPU_FLAGS", "CPU_ISAS", "enable_compilation_cache", "start_jax", "use_compilation_cache", "use_cpu_flags"]


CPU_FLAGS = ("--xla_cpu_experimental_ynn_fusion_type=-reduce",)
"""XLA flags for the CPU backend: YNNPACK's reduce fusions off. XLA hands reductions to YNNPACK
by default; for the simulator's many reductions over a few players or x / y pairs per lane,
XLA's own fused loops are several times faster."""

CPU_ISAS = ("SSE4_2", "AVX", "AVX2", "AVX512", "AVX512_VNNI", "AVX512_BF16", "AMX", "AMX_FP16")
"""The instruction sets ``DCDAC_CPU_ISA`` may pin XLA's CPU code to (``--xla_cpu_max_isa``)."""

CPU_FLAGS_JAXLIB = ((0, 9), (0, 11))
"""jaxlib versions [low, high) whose XLA knows :data:`CPU_FLAGS` (an unknown flag in
``XLA_FLAGS`` aborts the process, so other versions get none)."""


def _jaxlib_version() -> tuple[int, int] | None:
    try:
        m = re.match(r"(\d+)\.(\d+)", metadata.version("jaxlib"))
    except metadata.PackageNotFoundError:
        return None
    return (int(m.group(1)), int(m.group(2))) if m else None


def use_cpu_flags(environ=os.environ, jaxlib_version: tuple[int, int] | None = None) -> tuple[str, ...]:
    """Add :data:`CPU_FLAGS` to ``XLA_FLAGS`` in ``environ`` (changed in place) -> the flags added.

    ``DCDAC_CPU_ISA=AVX2`` (one of :data:`CPU_ISAS`) also pins the vector instructions XLA may
    use (``--xla_cpu_max_isa``): CPUs with more (AVX-512) then compile the narrower code of
    CPUs without; an unknown name is a ``ValueError``. Nothing is added when
    ``DCDAC_CPU_FLAGS=0``, when ``XLA_FLAGS`` already sets a flag of the same name (the user's
    choice wins), or when jaxlib (``jaxlib_version``, default the installed one) is outside
    :data:`CPU_FLAGS_JAXLIB`. Takes effect if JAX has not started its backend yet; the flags
    change how XLA compiles for the CPU, not what it computes, beyond float rounding.
    Accelerator backends ignore them.
    """
    isa = environ.get("DCDAC_CPU_ISA", "").strip().upper()
    if isa and isa not in CPU_ISAS:
        raise ValueError(f"DCDAC_CPU_ISA={environ['DCDAC_CPU_ISA']!r}: must be one of {', '.join(CPU_ISAS)}")
    if environ.get("DCDAC_CPU_FLAGS", "1") == "0":
        return ()
    version = _jaxlib_version() if jaxlib_version is None else jaxlib_version
    low, high = CPU_FLAGS_JAXLIB
    if version is None or not low <= version < high:
        return ()
    flags = environ.get("XLA_FLAGS", "")
    wanted = CPU_FLAGS + ((f"--xla_cpu_max_isa={isa}",) if isa else ())
    added = tuple(f for f in wanted if f.split("=", 1)[0] not in flags)
    if added:
        environ["XLA_FLAGS"] = " ".join([flags, *added]).strip()
    return added


def use_compilation_cache(environ=os.environ) -> str | None:
    """Turn on JAX's persistent compilation cache (on by default): ``DCDAC_COMPILATION_CACHE`` is a
    directory, ``1`` or unset for the user's cache directory (``~/.cache/dcdac-jax/jax``), ``0``
    for off. An explicit ``JAX_COMPILATION_CACHE_DIR`` wins. Returns the directory used (None when
    off). A later run of the same program (the same configuration's shapes) loads its compiled
    executables instead of compiling them; the executables, and so the results, are the same.
    Every program is kept, however quickly it compiled (the many small ones of eager calls, such
    as a network's initialisation, add up to seconds; an explicit
    ``JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS`` wins). Must run before JAX is imported: JAX
    reads these environment variables once, at import (they reach child processes too).
    """
    choice = environ.get("DCDAC_COMPILATION_CACHE", "1")
    if choice == "0":
        return None
    if choice in ("", "1"):
        base = Path(environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
        choice = str(base / "dcdac-jax" / "jax")
    environ.setdefault("JAX_COMPILATION_CACHE_DIR", choice)
    environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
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
