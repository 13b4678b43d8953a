"""Demonstration datasets: on-disk format, validated loader, returns, device buffer.

A demonstration dataset is what a scripted demonstrator produces when it is run
on ``L`` auto-resetting environment lanes for ``T`` steps (one ``lax.scan``).
All arrays are *time-major*.

On-disk format ``dcdac-demo``, ``format_version`` 1
====================================================

A single ``.npz`` file: a ZIP archive (members DEFLATE-compressed; readers
must not depend on the compression method) whose members are ``.npy`` files,
exactly what :func:`numpy.savez` writes, so ``numpy.load(path)`` can read it.
Every member carries a ZIP CRC-32, so corruption and truncation are detected
when the file is loaded.  The file holds exactly these seven members, and no
others:

=================  ========  ================  ==================================
member (``.npy``)  dtype     shape             meaning
=================  ========  ================  ==================================
``obs``            float32   ``[T, L, A, D]``  observation of each attacker at
                                               step t (before acting).  Finite.
``action``         int32     ``[T, L, A]``     demonstrator's action, in
                                               ``[0, num_actions)``.
``reward``         float32   ``[T, L, A]``     reward of each attacker for step
                                               t.  Finite.
``terminated``     bool      ``[T, L]``        step t ended the episode
                                               (terminal state reached).
``truncated``      bool      ``[T, L]``        step t ended the episode by a
                                               time limit.
``outcome``        int32     ``[T, L]``        outcome code of step t, in
                                               ``[0, 5)``: 0 IN_PLAY, 1 GOAL,
                                               2 CAPTURED_BY_DEFENSE,
                                               3 OUT_OF_BOUNDS, 4 OUT_OF_TIME.
``__meta__``       uint8     ``[n]``           UTF-8 JSON object, see below.
=================  ========  ================  ==================================

``A`` is the number of attackers (learning agents), ``D`` the observation size,
``T`` the number of steps and ``L`` the number of lanes; every array has
``T >= 1``, ``L >= 1``, ``A >= 1``, ``D >= 1``.  The environment auto-resets:
a step ``t`` with ``terminated[t, l] | truncated[t, l]`` is the last step of an
episode of lane ``l`` and step ``t + 1`` is the first step of the next one.
The final observation of an ended episode is not stored.  The outcome codes
are part of this format (fixed for ``format_version`` 1), whatever the
simulator's own enum is.

``__meta__`` is a JSON object with these keys:

====================  ======  ==================================================
key                   type    meaning
====================  ======  ==================================================
``format``            str     always ``"dcdac-demo"``.
``format_version``    int     ``1`` for this layout.
``scenario``          str     scenario name, e.g. ``"2v2"``.
``num_agents``        int     ``A``.
``obs_dim``           int     ``D``.
``num_actions``       int     size of the discrete action space.
``num_steps``         int     ``T``.
``num_lanes``         int     ``L``.
``env_params``        object  the environment parameters used (JSON form).
``code_version``      str     ``dcdac_jax.__version__`` of the collecting code.
``arrays``            object  ``{name: {"shape": [...], "dtype": "float32"}}``
                              for each of the six data arrays.
``extra``             object  optional, free-form (seed, demonstrator name...).
====================  ======  ==================================================

The discount factor is not metadata: returns are computed when the data is
loaded, with the learner's ``gamma`` (:func:`discounted_returns`).

Version policy.  ``format_version`` is an integer that is bumped on any change
that a reader of the previous version could misread or miss: a new, renamed or
removed array, a dtype, shape or meaning change, new outcome codes, a new
required meta key.  A reader accepts only the versions in
:data:`SUPPORTED_FORMAT_VERSIONS` and refuses others (newer files must not be
half-understood).  Unknown *meta keys* are kept in :attr:`DemoDataset.meta` and
otherwise ignored; unknown *array members* make the file invalid.

Files are written atomically (temporary file in the same directory, ``fsync``,
``os.replace``) so a reader never sees a half-written file, and
deterministically (fixed ZIP timestamps, sorted JSON keys): the same data and
metadata give the same bytes.

Every problem found when saving or loading raises :class:`DatasetError`
(a :class:`ValueError`) whose message names the file and the field.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import pathlib
import tempfile
import zipfile
import zlib
from typing import Any, Mapping

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

import dcdac_jax

__all__ = [
    "ARRAY_FIELDS",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "META_MEMBER",
    "NUM_OUTCOMES",
    "OUTCOME_NAMES",
    "SUPPORTED_FORMAT_VERSIONS",
    "DatasetError",
    "DemoBuffer",
    "DemoDataset",
    "discounted_returns",
    "incomplete_episode_mask",
    "load_dataset",
    "make_demo_buffer",
    "sample_demo",
    "save_dataset",
]

FORMAT_NAME = "dcdac-demo"
FORMAT_VERSION = 1
SUPPORTED_FORMAT_VERSIONS = (1,)
META_MEMBER = "__meta__"

OUTCOME_NAMES = ("IN_PLAY", "GOAL", "CAPTURED_BY_DEFENSE", "OUT_OF_BOUNDS", "OUT_OF_TIME")
NUM_OUTCOMES = len(OUTCOME_NAMES)

# name -> (dtype, axes); axes letters: T steps, L lanes, A agents, D obs dim.
ARRAY_FIELDS: dict[str, tuple[np.dtype, str]] = {
    "obs": (np.dtype(np.float32), "TLAD"),
    "action": (np.dtype(np.int32), "TLA"),
    "reward": (np.dtype(np.float32), "TLA"),
    "terminated": (np.dtype(np.bool_), "TL"),
    "truncated": (np.dtype(np.bool_), "TL"),
    "outcome": (np.dtype(np.int32), "TL"),
}

# Meta keys the caller of save_dataset provides (required / optional) and keys
# save_dataset computes itself.
_USER_META_REQUIRED = ("scenario", "num_agents", "obs_dim", "num_actions", "env_params")
_USER_META_OPTIONAL = ("code_version", "extra")
_WRITER_META = ("format", "format_version", "num_steps", "num_lanes", "arrays")
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


class DatasetError(ValueError):
    """A demonstration file (or the data to be saved) is invalid.

    ``path`` is the file and ``field`` the offending array or meta field
    (``None`` when the problem is the file as a whole).
    """

    def __init__(self, path: os.PathLike | str, field: str | None, problem: str):
        self.path = pathlib.Path(path)
        self.field = field
        self.problem = problem
        where = f"{self.path}" if field is None else f"{self.path}: field {field!r}"
        super().__init__(f"demonstration dataset {where}: {problem}")


# ----------------------------------------------------------------------------
# In-memory dataset
# ----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class DemoDataset:
    """A validated demonstration dataset (host numpy arrays, read-only).

    Array shapes are those of the file format (see the module docstring);
    ``meta`` is the decoded ``__meta__`` JSON object and ``path`` the file it
    came from (``None`` if built in memory).
    """

    obs: np.ndarray  # float32 [T, L, A, D]
    action: np.ndarray  # int32 [T, L, A]
    reward: np.ndarray  # float32 [T, L, A]
    terminated: np.ndarray  # bool [T, L]
    truncated: np.ndarray  # bool [T, L]
    outcome: np.ndarray  # int32 [T, L]
    meta: dict[str, Any]
    path: pathlib.Path | None = None

    @property
    def num_steps(self) -> int:
        return int(self.obs.shape[0])

    @property
    def num_lanes(self) -> int:
        return int(self.obs.shape[1])

    @property
    def num_agents(self) -> int:
        return int(self.obs.shape[2])

    @property
    def obs_dim(self) -> int:
        return int(self.obs.shape[3])

    @property
    def num_actions(self) -> int:
        return int(self.meta["num_actions"])

    @property
    def scenario(self) -> str:
        return str(self.meta["scenario"])

    @property
    def done(self) -> np.ndarray:
        """bool [T, L]: step t is the last step of an episode."""
        return np.logical_or(self.terminated, self.truncated)

    def arrays(self) -> dict[str, np.ndarray]:
        """The six data arrays by name (the ``arrays`` argument of :func:`save_dataset`)."""
        return {name: getattr(self, name) for name in ARRAY_FIELDS}

    def returns(self, gamma: float) -> np.ndarray:
        """float32 [T, L, A] discounted returns, see :func:`discounted_returns`."""
        return discounted_returns(self.reward, self.done, gamma)

    def incomplete_mask(self) -> np.ndarray:
        """bool [T, L] steps of each lane's unfinished trailing episode."""
        return incomplete_episode_mask(self.done)


# ----------------------------------------------------------------------------
# Validation (shared by save and load)
# ----------------------------------------------------------------------------


def _is_int(x: Any) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def _json_default(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray) or hasattr(x, "__array__"):
        return np.asarray(x).tolist()
    raise TypeError(f"object of type {type(x).__name__} is not JSON serializable")


def _check_meta_fields(path: pathlib.Path, meta: Mapping[str, Any]) -> None:
    """Types and values of the meta keys every valid file has."""
    for key in ("scenario", "code_version"):
        if key not in meta:
            raise DatasetError(path, f"{META_MEMBER}.{key}", "missing")
        if not isinstance(meta[key], str) or not meta[key]:
            raise DatasetError(
                path, f"{META_MEMBER}.{key}", f"must be a non-empty string, got {meta[key]!r}"
            )
    for key in ("num_agents", "obs_dim", "num_actions"):
        if key not in meta:
            raise DatasetError(path, f"{META_MEMBER}.{key}", "missing")
        if not _is_int(meta[key]) or meta[key] < 1:
            raise DatasetError(
                path, f"{META_MEMBER}.{key}", f"must be an integer >= 1, got {meta[key]!r}"
            )
    if "env_params" not in meta:
        raise DatasetError(path, f"{META_MEMBER}.env_params", "missing")
    if not isinstance(meta["env_params"], Mapping):
        raise DatasetError(
            path,
            f"{META_MEMBER}.env_params",
            f"must be a JSON object (dict), got {type(meta['env_params']).__name__}",
        )
    if "extra" in meta and not isinstance(meta["extra"], Mapping):
        raise DatasetError(
            path, f"{META_MEMBER}.extra", f"must be a dict, got {type(meta['extra']).__name__}"
        )


def _check_array(path: pathlib.Path, name: str, arr: np.ndarray, dims: dict[str, int]) -> None:
    """dtype and shape of one data array; fills/compares the T, L, A, D sizes in ``dims``."""
    dtype, axes = ARRAY_FIELDS[name]
    if arr.dtype != dtype:
        raise DatasetError(path, name, f"dtype must be {dtype.name}, got {arr.dtype}")
    if arr.ndim != len(axes):
        raise DatasetError(
            path,
            name,
            f"must have rank {len(axes)} [{', '.join(axes)}], got shape {list(arr.shape)}",
        )
    for axis, size in zip(axes, arr.shape):
        if size < 1:
            raise DatasetError(path, name, f"axis {axis} is empty (shape {list(arr.shape)})")
        if axis in dims and dims[axis][0] != size:
            expected, source = dims[axis]
            raise DatasetError(
                path,
                name,
                f"shape {list(arr.shape)} [{', '.join(axes)}] has {axis}={size}, "
                f"inconsistent with {axis}={expected} from {source}",
            )
        dims.setdefault(axis, (size, name))


def _check_values(path: pathlib.Path, arrays: Mapping[str, np.ndarray], num_actions: int) -> None:
    action = arrays["action"]
    bad = (action < 0) | (action >= num_actions)
    if bad.any():
        raise DatasetError(
            path,
            "action",
            f"{int(bad.sum())} value(s) outside [0, num_actions={num_actions}) "
            f"(min {int(action.min())}, max {int(action.max())})",
        )
    outcome = arrays["outcome"]
    bad = (outcome < 0) | (outcome >= NUM_OUTCOMES)
    if bad.any():
        raise DatasetError(
            path,
            "outcome",
            f"{int(bad.sum())} value(s) outside [0, {NUM_OUTCOMES}) "
            f"(min {int(outcome.min())}, max {int(outcome.max())})",
        )
    for name in ("obs", "reward"):
        n_bad = int(np.size(arrays[name]) - np.count_nonzero(np.isfinite(arrays[name])))
        if n_bad:
            raise DatasetError(
                path, name, f"{n_bad} non-finite value(s) (NaN or +-inf) of {arrays[name].size}"
            )


def _validate(
    path: pathlib.Path, arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any]
) -> None:
    """Full consistency check of a complete (arrays, meta) pair, writer meta included."""
    _check_meta_fields(path, meta)
    dims: dict[str, tuple[int, str]] = {}
    for name in ARRAY_FIELDS:
        _check_array(path, name, arrays[name], dims)
    for key, axis in (("num_steps", "T"), ("num_lanes", "L"), ("num_agents", "A"), ("obs_dim", "D")):
        value = meta.get(key)
        size, source = dims[axis]
        if not _is_int(value) or value < 1:
            raise DatasetError(
                path, f"{META_MEMBER}.{key}", f"must be an integer >= 1, got {value!r}"
            )
        if value != size:
            raise DatasetError(
                path,
                f"{META_MEMBER}.{key}",
                f"is {value} but array {source!r} has {axis}={size} "
                f"(shape {list(arrays[source].shape)} [{', '.join(ARRAY_FIELDS[source][1])}])",
            )
    specs = meta.get("arrays")
    if not isinstance(specs, Mapping):
        raise DatasetError(path, f"{META_MEMBER}.arrays", f"must be a dict, got {specs!r}")
    for name in ARRAY_FIELDS:
        spec = specs.get(name)
        want = {"shape": list(arrays[name].shape), "dtype": arrays[name].dtype.name}
        if not isinstance(spec, Mapping) or dict(spec) != want:
            raise DatasetError(
                path, name, f"{META_MEMBER}.arrays[{name!r}] = {spec!r} does not match the array {want}"
            )
    _check_values(path, arrays, int(meta["num_actions"]))


# ----------------------------------------------------------------------------
# Save
# ----------------------------------------------------------------------------


def _full_meta(path: pathlib.Path, arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any]) -> dict:
    if not isinstance(meta, Mapping):
        raise DatasetError(path, META_MEMBER, f"meta must be a dict, got {type(meta).__name__}")
    allowed = set(_USER_META_REQUIRED) | set(_USER_META_OPTIONAL) | set(_WRITER_META)
    for key in meta:
        if key not in allowed:
            raise DatasetError(
                path, f"{META_MEMBER}.{key}", f"unknown meta key (allowed: {sorted(allowed)})"
            )
    for key in _USER_META_REQUIRED:
        if key not in meta:
            raise DatasetError(path, f"{META_MEMBER}.{key}", "missing")
    obs = arrays["obs"]
    computed = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "num_steps": int(obs.shape[0]) if obs.ndim == 4 else None,
        "num_lanes": int(obs.shape[1]) if obs.ndim == 4 else None,
        "arrays": {
            name: {"shape": list(arrays[name].shape), "dtype": arrays[name].dtype.name}
            for name in ARRAY_FIELDS
        },
    }
    full = dict(meta)
    full.setdefault("code_version", dcdac_jax.__version__)
    for key, value in computed.items():
        # Writer-managed keys may be passed (e.g. re-saving a loaded dataset's
        # meta) but must agree with what the writer computes.
        if key in full and full[key] != value:
            raise DatasetError(
                path,
                f"{META_MEMBER}.{key}",
                f"is computed by save_dataset as {value!r}; a different value {full[key]!r} was given",
            )
        full[key] = value
    # JSON-normalise (tuples -> lists, numpy scalars/arrays -> python) so that
    # the in-memory meta equals what load_dataset will return.
    for key in full:
        try:
            json.dumps(full[key], allow_nan=False, default=_json_default)
        except (TypeError, ValueError) as e:
            raise DatasetError(path, f"{META_MEMBER}.{key}", f"not JSON-serialisable: {e}") from None
    full = json.loads(json.dumps(full, allow_nan=False, default=_json_default))
    return full


def save_dataset(
    path: os.PathLike | str, arrays: Mapping[str, Any], meta: Mapping[str, Any]
) -> pathlib.Path:
    """Validate and atomically write a demonstration dataset; returns the path written.

    ``arrays`` holds the six data arrays (numpy or jax; dtypes must already be
    exactly those of the format, nothing is cast).  ``meta`` holds
    ``scenario``, ``num_agents``, ``obs_dim``, ``num_actions``, ``env_params``
    and optionally ``code_version`` (default ``dcdac_jax.__version__``) and
    ``extra``; the remaining meta keys are computed.  The path is used as
    given (no ``.npz`` suffix is appended); missing parent directories are
    created.  Raises :class:`DatasetError` before touching the disk if
    anything is invalid.
    """
    path = pathlib.Path(path)
    if not isinstance(arrays, Mapping):
        raise DatasetError(path, None, f"arrays must be a dict, got {type(arrays).__name__}")
    for name in arrays:
        if name not in ARRAY_FIELDS:
            raise DatasetError(path, name, f"unknown array field (expected {list(ARRAY_FIELDS)})")
    host: dict[str, np.ndarray] = {}
    for name in ARRAY_FIELDS:
        if name not in arrays:
            raise DatasetError(path, name, "missing array field")
        host[name] = np.ascontiguousarray(np.asarray(arrays[name]))
    full_meta = _full_meta(path, host, meta)
    _validate(path, host, full_meta)

    meta_bytes = json.dumps(full_meta, sort_keys=True, allow_nan=False).encode("utf-8")
    members = dict(host)
    members[META_MEMBER] = np.frombuffer(meta_bytes, dtype=np.uint8)

    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            with zipfile.ZipFile(f, mode="w", compression=zipfile.ZIP_DEFLATED) as zf:
                for name in [*ARRAY_FIELDS, META_MEMBER]:
                    info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
                    info.compress_type = zipfile.ZIP_DEFLATED
                    info.external_attr = 0o644 << 16
                    with zf.open(info, mode="w", force_zip64=True) as member:
                        np.lib.format.write_array(member, members[name], allow_pickle=False)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp_name, path)
    except BaseException:
        try:
            os.unlink(tmp_name)
        except FileNotFoundError:
            pass
        raise
    _fsync_dir(path.parent)
    return path


def _fsync_dir(directory: pathlib.Path) -> None:
    """Make the rename durable (best effort; not possible on every platform)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# ----------------------------------------------------------------------------
# Load
# ----------------------------------------------------------------------------

_CORRUPT_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError, NotImplementedError)


def _read_member(path: pathlib.Path, zf: zipfile.ZipFile, field: str) -> np.ndarray:
    try:
        data = zf.read(f"{field}.npy")  # checks the CRC-32
        buf = io.BytesIO(data)
        arr = np.lib.format.read_array(buf, allow_pickle=False)
        if buf.read(1):
            raise ValueError("trailing bytes after the array data")
    except _CORRUPT_ERRORS as e:
        raise DatasetError(path, field, f"corrupt member {field}.npy: {type(e).__name__}: {e}") from None
    return arr


def load_dataset(
    path: os.PathLike | str,
    *,
    scenario: str | None = None,
    obs_dim: int | None = None,
    num_agents: int | None = None,
) -> DemoDataset:
    """Read, fully validate and return a demonstration dataset.

    ``scenario``, ``obs_dim`` and ``num_agents``, when given, must match the
    file (so a learner cannot silently train on another scenario's data).
    Any problem raises :class:`DatasetError` naming the file and the field.
    The returned arrays are read-only.
    """
    path = pathlib.Path(path)
    if not path.exists():
        raise DatasetError(path, None, "file not found")
    if not path.is_file():
        raise DatasetError(path, None, "not a regular file")
    try:
        zf = zipfile.ZipFile(path, mode="r")
    except OSError as e:
        raise DatasetError(path, None, f"cannot read file: {e}") from None
    except _CORRUPT_ERRORS as e:
        raise DatasetError(
            path, None, f"not a valid .npz/zip file (truncated or corrupt?): {type(e).__name__}: {e}"
        ) from None
    with zf:
        try:
            names = zf.namelist()
        except _CORRUPT_ERRORS as e:  # pragma: no cover - defensive
            raise DatasetError(path, None, f"corrupt zip directory: {e}") from None
        if f"{META_MEMBER}.npy" not in names:
            raise DatasetError(
                path, META_MEMBER, f"missing {META_MEMBER} member (not a {FORMAT_NAME} file?)"
            )
        meta = _decode_meta(path, _read_member(path, zf, META_MEMBER))
        expected_members = {f"{n}.npy" for n in [*ARRAY_FIELDS, META_MEMBER]}
        for name in names:
            if name not in expected_members:
                raise DatasetError(
                    path,
                    name.removesuffix(".npy"),
                    f"unexpected member {name!r} for format_version {meta['format_version']}",
                )
        arrays: dict[str, np.ndarray] = {}
        for field in ARRAY_FIELDS:
            if f"{field}.npy" not in names:
                raise DatasetError(path, field, "missing array field")
            arrays[field] = _read_member(path, zf, field)

    _validate(path, arrays, meta)

    for key, want in (("scenario", scenario), ("obs_dim", obs_dim), ("num_agents", num_agents)):
        if want is not None and meta[key] != want:
            raise DatasetError(
                path, key, f"file has {key}={meta[key]!r} but {want!r} was requested"
            )
    for arr in arrays.values():
        arr.setflags(write=False)
    return DemoDataset(**arrays, meta=meta, path=path)


def _decode_meta(path: pathlib.Path, raw: np.ndarray) -> dict[str, Any]:
    if raw.dtype != np.uint8 or raw.ndim != 1:
        raise DatasetError(
            path, META_MEMBER, f"must be a 1-D uint8 array of JSON bytes, got {raw.dtype} {list(raw.shape)}"
        )
    try:
        meta = json.loads(raw.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DatasetError(path, META_MEMBER, f"not valid UTF-8 JSON: {e}") from None
    if not isinstance(meta, dict):
        raise DatasetError(path, META_MEMBER, f"must be a JSON object, got {type(meta).__name__}")
    fmt = meta.get("format")
    if fmt != FORMAT_NAME:
        raise DatasetError(
            path, f"{META_MEMBER}.format", f"expected {FORMAT_NAME!r}, got {fmt!r}"
        )
    version = meta.get("format_version")
    if not _is_int(version) or version not in SUPPORTED_FORMAT_VERSIONS:
        raise DatasetError(
            path,
            f"{META_MEMBER}.format_version",
            f"unsupported format_version {version!r}; this reader "
            f"(dcdac_jax {dcdac_jax.__version__}) supports {list(SUPPORTED_FORMAT_VERSIONS)}",
        )
    return meta


# ----------------------------------------------------------------------------
# Returns
# ----------------------------------------------------------------------------


def discounted_returns(reward: np.ndarray, done: np.ndarray, gamma: float) -> np.ndarray:
    """Per-step discounted returns within episodes, time-major.

    ``reward`` is ``[T, L, ...]`` (normally ``[T, L, A]``) and ``done``
    ``[T, L]`` (``terminated | truncated``).  Computed backwards in float64::

        G[T-1] = r[T-1]
        G[t]   = r[t] + gamma * (1 - done[t]) * G[t+1]

    and returned as float32 with ``reward``'s shape.  An episode ended by
    truncation is cut there too (no bootstrapping: there is no value function
    at load time).  The trailing episode of a lane that has not ended by step
    ``T - 1`` is also cut there (``G[T-1] = r[T-1]``), so its returns are
    underestimates; :func:`incomplete_episode_mask` marks those steps so that
    the learner can exclude them (:func:`make_demo_buffer` does by default).
    """
    reward = np.asarray(reward)
    done = np.asarray(done)
    if reward.ndim < 2 or done.shape != reward.shape[:2]:
        raise ValueError(
            f"reward must be [T, L, ...] and done [T, L]; got {reward.shape} and {done.shape}"
        )
    if not 0.0 <= float(gamma) <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], got {gamma}")
    r = reward.astype(np.float64)
    # continue[t] = gamma * (1 - done[t]), broadcast over trailing axes.
    cont = (float(gamma) * (1.0 - done.astype(np.float64))).reshape(done.shape + (1,) * (r.ndim - 2))
    out = np.empty_like(r)
    g = np.zeros_like(r[0])
    for t in range(r.shape[0] - 1, -1, -1):
        g = r[t] + cont[t] * g
        out[t] = g
    return out.astype(np.float32)


def incomplete_episode_mask(done: np.ndarray) -> np.ndarray:
    """bool ``[T, L]``: True for the steps of each lane's trailing episode that
    has not ended by ``T - 1`` (steps after the lane's last ``done``; every step
    if the lane never ended an episode)."""
    done = np.asarray(done, dtype=bool)
    if done.ndim != 2:
        raise ValueError(f"done must be [T, L], got shape {done.shape}")
    # ended_later[t] = any(done[t:]) per lane.
    ended_later = np.flip(np.logical_or.accumulate(np.flip(done, 0), axis=0), 0)
    return ~ended_later


# ----------------------------------------------------------------------------
# Device buffer
# ----------------------------------------------------------------------------


@flax.struct.dataclass
class DemoBuffer:
    """Demonstration transitions on device, flattened over (step, lane).

    Row ``n`` is one (step, lane) pair, in time-major order; the agent axis is
    kept because the attackers are independent learners with stacked
    parameters (``obs[n, a]`` is what attacker ``a`` saw).  ``ret[n, a]`` is
    attacker ``a``'s discounted return from that step; ``complete[n]`` is False
    for rows of an unfinished trailing episode (only present when the buffer
    was built with ``drop_incomplete=False``).
    """

    obs: jax.Array  # float32 [N, A, D]
    action: jax.Array  # int32 [N, A]
    ret: jax.Array  # float32 [N, A]
    complete: jax.Array  # bool [N]

    @property
    def size(self) -> int:
        return int(self.obs.shape[0])


def make_demo_buffer(ds: DemoDataset, gamma: float, drop_incomplete: bool = True) -> DemoBuffer:
    """Compute returns with ``gamma`` and lay the dataset out for sampling.

    With ``drop_incomplete`` (the default) the steps of each lane's unfinished
    trailing episode, whose returns are truncated, are left out, so
    ``N = T * L - incomplete_episode_mask(done).sum()``.  Raises
    :class:`DatasetError` if no row is left.
    """
    T, L, A, D = ds.obs.shape
    ret = discounted_returns(ds.reward, ds.done, gamma)  # [T, L, A]
    complete = ~incomplete_episode_mask(ds.done)  # [T, L]
    obs = ds.obs.reshape(T * L, A, D)
    action = ds.action.reshape(T * L, A)
    ret = ret.reshape(T * L, A)
    complete = complete.reshape(T * L)
    if drop_incomplete:
        keep = np.flatnonzero(complete)
        obs, action, ret, complete = obs[keep], action[keep], ret[keep], complete[keep]
    if obs.shape[0] == 0:
        raise DatasetError(
            ds.path or pathlib.Path("<in-memory>"),
            "terminated/truncated",
            "no complete episode in the dataset: the demo buffer would be empty",
        )
    return DemoBuffer(
        obs=jnp.asarray(obs, dtype=jnp.float32),
        action=jnp.asarray(action, dtype=jnp.int32),
        ret=jnp.asarray(ret, dtype=jnp.float32),
        complete=jnp.asarray(complete, dtype=jnp.bool_),
    )


def sample_demo(
    key: jax.Array, buf: DemoBuffer, batch_size: int
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Uniformly sample ``batch_size`` rows with replacement (jittable;
    ``batch_size`` must be static).  Returns ``(obs [B, A, D], action [B, A],
    ret [B, A])``, all from the same rows."""
    idx = jax.random.randint(key, (batch_size,), 0, buf.obs.shape[0])
    return (
        jnp.take(buf.obs, idx, axis=0),
        jnp.take(buf.action, idx, axis=0),
        jnp.take(buf.ret, idx, axis=0),
    )
