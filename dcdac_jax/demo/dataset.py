"""Demonstration datasets on disk: a saved batch of :class:`dcdac_jax.rollout.Transition`.

Format ``dcdac-demo``, ``format_version`` 2: one ``.npz`` file (``numpy.savez_compressed``;
``numpy.load`` reads it) with exactly these members, time-major over ``T`` steps of ``L``
auto-resetting lanes with ``A`` attackers and observations of size ``D``:

==============  =======  ==============  ==================================================
member          dtype    shape           meaning
==============  =======  ==============  ==================================================
``obs``         float32  ``[T, L, A, D]`` observation before acting, in ``[-1, 1]``
``action``      int32    ``[T, L, A]``    the demonstrator's action, in ``[0, num_actions)``
``reward``      float32  ``[T, L, A]``    reward of the step, finite
``terminated``  bool     ``[T, L]``       the step ended the episode in a terminal state
``truncated``   bool     ``[T, L]``       the step ended the episode by the time limit
``outcome``     int32    ``[T, L]``       referee code (``soccer.referee``: 0 IN_PLAY, 1 GOAL,
                                          2 CAPTURED_BY_DEFENSE, 3 OUT_OF_BOUNDS, 4 OUT_OF_TIME)
``__meta__``    uint8    ``[n]``          UTF-8 JSON object
==============  =======  ==============  ==================================================

After a step with ``terminated | truncated`` the lane's next step starts a fresh episode. The
meta object holds ``format`` (``"dcdac-demo"``), ``format_version``, ``scenario``,
``num_agents``, ``obs_dim``, ``num_actions``, ``env_params`` (the simulator parameters used),
``code_version`` and optionally ``extra`` (free-form). Sizes come from the arrays' own ``.npy``
headers. Version 1 files (which also listed the shapes in the meta) are read too. A reader
refuses versions it does not know; unknown meta keys are kept, unknown members are an error.
Files are written atomically (temporary file in the same directory, then ``os.replace``).
Every problem raises :class:`DatasetError` (a ``ValueError``) naming the file and the field.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pathlib
import zipfile
import zlib
from collections.abc import Mapping
from typing import Any

import numpy as np

import dcdac_jax
from dcdac_jax.files import atomic_file
from dcdac_jax.rollout import Transition
from dcdac_jax.soccer.referee import NUM_OUTCOMES

__all__ = [
    "FIELDS",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "DatasetError",
    "DemoDataset",
    "content_hash",
    "load_dataset",
    "save_dataset",
]

FORMAT_NAME = "dcdac-demo"
FORMAT_VERSION = 2
SUPPORTED_FORMAT_VERSIONS = (1, 2)
META = "__meta__"
FIELDS: dict[str, tuple[np.dtype, str]] = {  # name -> (dtype, axes: T steps, L lanes, A agents, D obs)
    "obs": (np.dtype(np.float32), "TLAD"),
    "action": (np.dtype(np.int32), "TLA"),
    "reward": (np.dtype(np.float32), "TLA"),
    "terminated": (np.dtype(np.bool_), "TL"),
    "truncated": (np.dtype(np.bool_), "TL"),
    "outcome": (np.dtype(np.int32), "TL"),
}
_META_INTS = ("num_agents", "obs_dim", "num_actions")


class DatasetError(ValueError):
    """A demonstration file (or data to be saved) is invalid; ``path`` and ``field`` say where."""

    def __init__(self, path, field: str | None, problem: str):
        self.path, self.field, self.problem = pathlib.Path(path), field, problem
        where = f"{self.path}" if field is None else f"{self.path}: field {field!r}"
        super().__init__(f"demonstration dataset {where}: {problem}")


@dataclasses.dataclass(frozen=True, eq=False)
class DemoDataset:
    """A validated dataset: ``transitions`` (host numpy ``Transition``, read-only arrays
    ``[T, L, ...]``), the decoded ``meta`` and the ``path`` it came from."""

    transitions: Transition
    meta: dict[str, Any]
    path: pathlib.Path | None = None

    @property
    def scenario(self) -> str:
        return str(self.meta["scenario"])

    @property
    def num_episodes(self) -> int:
        return int(np.count_nonzero(self.transitions.done))


def content_hash(transitions: Transition) -> str:
    """sha256 of a dataset's six arrays (names, dtypes, shapes, bytes): the same data gives the same
    hash whatever file (or ZIP timestamps) it came from."""
    h = hashlib.sha256()
    for name in FIELDS:
        a = np.ascontiguousarray(np.asarray(getattr(transitions, name)))
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _is_int(x: Any) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def _validate(path: pathlib.Path, arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any]) -> None:
    """Meta types, every array's dtype / rank / axis sizes (T, L, A, D agree across arrays and
    with the meta), and the value ranges."""
    for key in ("scenario", "code_version"):
        if not isinstance(meta.get(key), str) or not meta[key]:
            raise DatasetError(path, f"{META}.{key}", f"must be a non-empty string, got {meta.get(key)!r}")
    for key in _META_INTS:
        if not _is_int(meta.get(key)) or meta[key] < 1:
            raise DatasetError(path, f"{META}.{key}", f"must be an integer >= 1, got {meta.get(key)!r}")
    if not isinstance(meta.get("env_params"), Mapping):
        raise DatasetError(path, f"{META}.env_params", f"must be a JSON object, got {meta.get('env_params')!r}")
    dims = {"A": (meta["num_agents"], f"{META}.num_agents"), "D": (meta["obs_dim"], f"{META}.obs_dim")}
    for name, (dtype, axes) in FIELDS.items():
        arr = arrays[name]
        if arr.dtype != dtype:
            raise DatasetError(path, name, f"dtype must be {dtype.name}, got {arr.dtype}")
        if arr.ndim != len(axes):
            raise DatasetError(
                path, name, f"must have rank {len(axes)} [{', '.join(axes)}], got shape {list(arr.shape)}"
            )
        for axis, size in zip(axes, arr.shape):
            if size < 1:
                raise DatasetError(path, name, f"axis {axis} is empty (shape {list(arr.shape)})")
            want, source = dims.setdefault(axis, (size, name))
            if size != want:
                raise DatasetError(
                    path,
                    name,
                    f"shape {list(arr.shape)} [{', '.join(axes)}] has {axis}={size}, "
                    f"inconsistent with {axis}={want} from {source}",
                )
    for name, hi in (("action", meta["num_actions"]), ("outcome", NUM_OUTCOMES)):
        bad = (arrays[name] < 0) | (arrays[name] >= hi)
        if bad.any():
            raise DatasetError(
                path,
                name,
                f"{int(bad.sum())} value(s) outside [0, {hi}) "
                f"(min {int(arrays[name].min())}, max {int(arrays[name].max())})",
            )
    for name in ("obs", "reward"):
        n_bad = arrays[name].size - int(np.count_nonzero(np.isfinite(arrays[name])))
        if n_bad:
            raise DatasetError(path, name, f"{n_bad} non-finite value(s) (NaN or +-inf) of {arrays[name].size}")
    n_out = int(np.count_nonzero(np.abs(arrays["obs"]) > 1.0))
    if n_out:
        raise DatasetError(
            path,
            "obs",
            f"{n_out} value(s) outside the observation range [-1, 1] "
            f"(max |obs| {float(np.abs(arrays['obs']).max()):.3g})",
        )


def save_dataset(path, transitions: Transition, meta: Mapping[str, Any]) -> pathlib.Path:
    """Validate and atomically write ``transitions`` (its six format fields, dtypes exact) with
    ``meta`` (``scenario``, ``num_agents``, ``obs_dim``, ``num_actions``, ``env_params``, optional
    ``code_version`` and ``extra``); returns the path. Nothing touches the disk if invalid."""
    path = pathlib.Path(path)
    arrays = {name: np.ascontiguousarray(np.asarray(getattr(transitions, name))) for name in FIELDS}
    full = {**meta, "format": FORMAT_NAME, "format_version": FORMAT_VERSION}
    full.setdefault("code_version", dcdac_jax.__version__)
    try:
        full = json.loads(json.dumps(full, allow_nan=False, default=lambda x: np.asarray(x).tolist()))
    except (TypeError, ValueError) as e:
        raise DatasetError(path, META, f"not JSON-serialisable: {e}") from None
    _validate(path, arrays, full)
    meta_bytes = np.frombuffer(json.dumps(full, sort_keys=True).encode("utf-8"), np.uint8)
    with atomic_file(path, "wb") as f:
        np.savez_compressed(f, **{**arrays, META: meta_bytes})
    return path


_CORRUPT = (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError, KeyError, NotImplementedError)


def load_dataset(
    path, *, scenario: str | None = None, obs_dim: int | None = None, num_agents: int | None = None
) -> DemoDataset:
    """Read and fully validate a dataset; ``scenario`` / ``obs_dim`` / ``num_agents``, when given,
    must match the file (so a learner cannot silently train on another scenario's data)."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise DatasetError(path, None, "file not found" if not path.exists() else "not a regular file")
    try:
        npz = np.load(path, allow_pickle=False)
    except _CORRUPT as e:
        raise DatasetError(
            path, None, f"not a valid .npz file (truncated or corrupt?): {type(e).__name__}: {e}"
        ) from None
    if not isinstance(npz, np.lib.npyio.NpzFile):
        raise DatasetError(path, None, f"not a .npz archive (a single {type(npz).__name__} array)")
    with npz:
        members = set(npz.files)
        if META not in members:
            raise DatasetError(path, META, f"missing {META} member (not a {FORMAT_NAME} file?)")
        meta = _read_meta(path, _read(path, npz, META))
        extra = sorted(members - set(FIELDS) - {META})
        if extra:
            raise DatasetError(
                path, extra[0], f"unexpected member {extra[0]!r} for format_version {meta['format_version']}"
            )
        arrays = {}
        for name in FIELDS:
            if name not in members:
                raise DatasetError(path, name, "missing array field")
            arrays[name] = _read(path, npz, name)
    _validate(path, arrays, meta)
    for key, want in (("scenario", scenario), ("obs_dim", obs_dim), ("num_agents", num_agents)):
        if want is not None and meta[key] != want:
            raise DatasetError(path, key, f"file has {key}={meta[key]!r} but {want!r} was requested")
    for arr in arrays.values():
        arr.setflags(write=False)
    return DemoDataset(Transition(**arrays), meta, path)


def _read(path: pathlib.Path, npz, name: str) -> np.ndarray:
    try:
        arr = npz[name]  # the ZIP layer checks each member's CRC-32
    except _CORRUPT as e:
        raise DatasetError(path, name, f"corrupt member {name}.npy: {type(e).__name__}: {e}") from None
    if not isinstance(arr, np.ndarray):
        raise DatasetError(path, name, f"member {name}.npy is not a .npy array (no array header)")
    return arr


def _read_meta(path: pathlib.Path, raw: np.ndarray) -> dict[str, Any]:
    if raw.dtype != np.uint8 or raw.ndim != 1:
        raise DatasetError(path, META, f"must be a 1-D uint8 array of JSON bytes, got {raw.dtype} {list(raw.shape)}")
    try:
        meta = json.loads(raw.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DatasetError(path, META, f"not valid UTF-8 JSON: {e}") from None
    if not isinstance(meta, dict):
        raise DatasetError(path, META, f"must be a JSON object, got {type(meta).__name__}")
    if meta.get("format") != FORMAT_NAME:
        raise DatasetError(path, f"{META}.format", f"expected {FORMAT_NAME!r}, got {meta.get('format')!r}")
    version = meta.get("format_version")
    if not _is_int(version) or version not in SUPPORTED_FORMAT_VERSIONS:
        raise DatasetError(
            path,
            f"{META}.format_version",
            f"unsupported format_version {version!r}; this reader "
            f"(dcdac_jax {dcdac_jax.__version__}) supports {list(SUPPORTED_FORMAT_VERSIONS)}",
        )
    return meta
