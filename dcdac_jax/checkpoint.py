"""Checkpoints of the whole :class:`TrainState`: orbax, a checksum per step, and restore from the
newest checkpoint that verifies.

Each save writes the sha256 of the state's arrays to ``<checkpoints>.sha256.json``, then the
state with orbax (atomically: a temporary directory, renamed once complete). A restore
recomputes the sum; a checkpoint that cannot be read or does not match is reported and the next
older one is tried. With ``background=True`` a save returns once the arrays are copied and orbax
writes them while training goes on (a crash then loses at most the save in flight; the older
checkpoint stays until the new one is complete).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import numpy as np

from dcdac_jax.files import write_json

__all__ = ["Checkpoints", "CorruptCheckpoint", "state_checksum"]


class CorruptCheckpoint(ValueError):
    """A checkpoint that cannot be restored or whose arrays do not match their checksum."""


def state_checksum(state) -> str | None:
    """sha256 over every leaf's dtype, shape and bytes (tree order); None when some array is not
    fully addressable from this process (a multi-process run)."""
    h = hashlib.sha256()
    for leaf in jax.tree.leaves(state):
        if isinstance(leaf, jax.Array) and not leaf.is_fully_addressable:
            return None
        a = np.ascontiguousarray(np.asarray(leaf))
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _placed_like(restored, like):
    """``restored`` placed as ``like`` is: an array ``like`` that is not committed to a device
    (a fresh state, say) gives an uncommitted copy, so a resumed run's compiled program is the
    fresh run's (a committed argument fixes its sharding in the program, and so its cache key)."""
    if isinstance(like, jax.Array) and not like.committed and isinstance(restored, jax.Array):
        return jax.device_put(np.asarray(restored))
    return restored


class Checkpoints:
    """orbax ``CheckpointManager`` over ``directory`` keeping the ``keep`` newest steps.

    ``background``: :meth:`save` returns before the files are written (:meth:`wait` blocks until
    they are; the next save, :meth:`steps` and :meth:`restore` wait first).
    """

    def __init__(self, directory: Path, keep: int = 2, background: bool = False):
        import orbax.checkpoint as ocp

        self._ocp = ocp
        self.directory = Path(directory).resolve()
        self.background = background
        options = ocp.CheckpointManagerOptions(max_to_keep=keep, enable_async_checkpointing=background)
        self.mgr = ocp.CheckpointManager(self.directory, options=options)
        self._sums_path = self.directory.with_name(self.directory.name + ".sha256.json")

    def wait(self) -> None:
        """Block until a save in flight is complete on disk."""
        self.mgr.wait_until_finished()

    def steps(self) -> list[int]:
        self.wait()
        return sorted(int(s) for s in self.mgr.all_steps())

    def latest(self) -> int | None:
        steps = self.steps()
        return steps[-1] if steps else None

    def _sums(self) -> dict[str, str]:
        try:
            return json.loads(self._sums_path.read_text())
        except (OSError, ValueError):
            return {}

    def save(self, step: int, state) -> None:
        """Checkpoint ``state`` as ``step``; its checksum is recorded first, so a complete
        checkpoint always has one (a sum whose checkpoint never completed is unused)."""
        digest = state_checksum(state)
        kept = {str(s) for s in self.steps()}  # waits for the previous save
        if digest is not None and jax.process_index() == 0:
            sums = {k: v for k, v in self._sums().items() if k in kept}
            sums[str(step)] = digest
            write_json(self._sums_path, sums, indent=1)
        self.mgr.save(step, args=self._ocp.args.StandardSave(state))
        if not self.background:
            self.wait()

    def restore(self, step: int, like) -> Any:
        """The checkpoint of ``step`` in the shapes, dtypes and shardings of ``like`` (arrays or
        ``ShapeDtypeStruct``; no sharding means the first local device; an uncommitted array of
        ``like`` gives an uncommitted one); ``CorruptCheckpoint`` when it cannot be read or fails
        its checksum."""
        device = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])

        def target(x):
            return jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=getattr(x, "sharding", None) or device)

        self.wait()
        try:
            state = self.mgr.restore(step, args=self._ocp.args.StandardRestore(jax.tree.map(target, like)))
        except Exception as e:  # orbax / tensorstore raise many kinds
            first = str(e).strip().splitlines()[0][:300] if str(e).strip() else type(e).__name__
            raise CorruptCheckpoint(f"checkpoint {step} in {self.directory} cannot be read: {first}") from None
        want = self._sums().get(str(step))
        if want is not None:
            got = state_checksum(state)
            if got is not None and got != want:
                raise CorruptCheckpoint(f"checkpoint {step} in {self.directory} does not match its checksum")
        return jax.tree.map(_placed_like, state, like)

    def restore_newest_good(self, like, log: Callable[[str], None] = print) -> tuple[int | None, Any]:
        """``(step, state)`` of the newest checkpoint that restores and verifies, ``(None, None)``
        when there is none at all; ``CorruptCheckpoint`` naming each one when none is good."""
        problems = []
        for step in reversed(self.steps()):
            try:
                return step, self.restore(step, like)
            except CorruptCheckpoint as e:
                problems.append(str(e))
                log(f"warning: {e}; trying the previous checkpoint")
        if problems:
            raise CorruptCheckpoint("no checkpoint could be restored: " + "; ".join(problems))
        return None, None
