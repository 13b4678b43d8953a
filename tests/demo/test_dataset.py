"""Tests for dcdac_jax.demo.dataset: the on-disk format of a saved Transition batch and its validation.

The returns and the device buffer live in dcdac_jax.learn.demo_buffer (tests/learn/test_demo_buffer.py).
"""

from __future__ import annotations

import io
import json
import os
import re
import zipfile

import jax.numpy as jnp
import numpy as np
import pytest

import dcdac_jax
import dcdac_jax.files as files
from dcdac_jax.demo import dataset as dd
from dcdac_jax.demo.dataset import DatasetError
from dcdac_jax.rollout import Transition

T, L, A, D, NUM_ACTIONS = 5, 3, 2, 4, 4
MEMBERS = ("obs", "action", "reward", "terminated", "truncated", "outcome")  # the format's six arrays


def make_arrays(seed: int = 0, T=T, L=L, A=A, D=D) -> dict[str, np.ndarray]:
    """Six valid arrays; episodes end at (t=1, lane 0) and (t=3, lane 2) by a goal and at (t=4, lane 1)
    by the time limit (when T, L allow)."""
    rng = np.random.default_rng(seed)
    obs = rng.uniform(-1.0, 1.0, (T, L, A, D)).astype(np.float32)
    # Awkward but valid values must survive exactly, the range's closed ends included.
    if obs.size >= 4:
        obs.flat[0] = -0.0
        obs.flat[1] = np.float32(1e-45)  # subnormal
        obs.flat[2] = 1.0
        obs.flat[3] = -1.0
    terminated = np.zeros((T, L), bool)
    truncated = np.zeros((T, L), bool)
    for (t, lane), arr in (((1, 0), terminated), ((3, 2), terminated), ((4, 1), truncated)):
        if t < T and lane < L:
            arr[t, lane] = True
    outcome = np.where(terminated, 1, np.where(truncated, 4, 0)).astype(np.int32)
    return {
        "obs": obs,
        "action": rng.integers(0, NUM_ACTIONS, (T, L, A)).astype(np.int32),
        "reward": rng.standard_normal((T, L, A)).astype(np.float32),
        "terminated": terminated,
        "truncated": truncated,
        "outcome": outcome,
    }


def make_meta(**over) -> dict:
    meta = {
        "scenario": "2v2",
        "num_agents": A,
        "obs_dim": D,
        "num_actions": NUM_ACTIONS,
        "env_params": {"max_steps": 500, "field": [52.5, 34.0], "noise": {"kick": 0.05}},
        "extra": {"seed": 3, "demonstrator": "scripted-v0"},
    }
    meta.update(over)
    return meta


@pytest.fixture
def arrays() -> dict[str, np.ndarray]:
    return make_arrays()


@pytest.fixture
def saved(tmp_path, arrays):
    path = dd.save_dataset(tmp_path / "demo_2v2.npz", Transition(**arrays), make_meta())
    return path, arrays


def read_members(path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def write_members(path, members: dict[str, np.ndarray]) -> None:
    """Write a raw .npz with np.savez, bypassing save_dataset's validation (a 'foreign writer')."""
    if os.path.exists(path):
        os.unlink(path)
    with open(path, "wb") as f:
        np.savez(f, **members)


def get_meta(members) -> dict:
    return json.loads(members["__meta__"].tobytes().decode("utf-8"))


def set_meta(members, meta) -> None:
    members["__meta__"] = np.frombuffer(json.dumps(meta).encode("utf-8"), dtype=np.uint8)


def edit_file(path, fn):
    members = read_members(path)
    fn(members)
    write_members(path, members)


def edit_meta(fn):
    def edit(members):
        meta = get_meta(members)
        fn(meta)
        set_meta(members, meta)

    return edit


def field_match(field: str) -> str:
    """The ``match=`` pattern of an error about ``field``."""
    return re.escape(f"field {field!r}")


def assert_error(excinfo, path, field):
    err = excinfo.value
    assert isinstance(err, ValueError)
    assert path.name in str(err), str(err)
    assert err.field == field, (err.field, str(err))
    assert err.path == path


# ----------------------------------------------------------------------------
# Round trip and format
# ----------------------------------------------------------------------------


def test_format_constants():
    assert (dd.FORMAT_NAME, dd.FORMAT_VERSION, dd.META) == ("dcdac-demo", 2, "__meta__")
    assert dd.SUPPORTED_FORMAT_VERSIONS == (1, 2)
    assert tuple(dd.FIELDS) == MEMBERS
    assert {n: dt for n, (dt, _) in dd.FIELDS.items()} == {
        "obs": np.float32,
        "action": np.int32,
        "reward": np.float32,
        "terminated": np.bool_,
        "truncated": np.bool_,
        "outcome": np.int32,
    }


def test_round_trip_is_exact(saved):
    path, arrays = saved
    ds = dd.load_dataset(path)
    assert isinstance(ds.transitions, Transition)
    for name, arr in arrays.items():
        got = getattr(ds.transitions, name)
        assert isinstance(got, np.ndarray), name
        assert got.dtype == arr.dtype, name
        assert got.shape == arr.shape, name
        assert got.tobytes() == arr.tobytes(), name  # bit-exact: -0.0 and the subnormal included
        assert not got.flags.writeable, name
    # Fields that are not part of the format stay unset.
    for name in ("episode_length", "kick_fault", "final_obs", "logp", "value"):
        assert getattr(ds.transitions, name) is None, name
    want_meta = make_meta()
    want_meta.update(format="dcdac-demo", format_version=2, code_version=dcdac_jax.__version__)
    assert ds.meta == want_meta
    assert ds.scenario == "2v2"
    assert ds.path == path
    assert ds.num_episodes == 3  # two goals and one time-out in make_arrays
    with pytest.raises(ValueError):
        ds.transitions.obs[0, 0, 0, 0] = 0.5


def test_file_is_compressed_npz_with_exactly_the_format_members(saved):
    path, arrays = saved
    members = read_members(path)
    assert set(members) == set(MEMBERS) | {"__meta__"}
    for name in MEMBERS:
        assert members[name].dtype == arrays[name].dtype and members[name].shape == arrays[name].shape
    raw = members["__meta__"]
    assert raw.dtype == np.uint8 and raw.ndim == 1
    meta = json.loads(raw.tobytes().decode("utf-8"))
    assert meta["format"] == "dcdac-demo" and meta["format_version"] == 2
    # Version 2 takes the sizes from the arrays themselves: no v1 shape bookkeeping in the meta.
    assert not {"arrays", "num_steps", "num_lanes"} & set(meta)
    with zipfile.ZipFile(path) as zf:
        assert zf.testzip() is None
        assert {i.compress_type for i in zf.infolist()} == {zipfile.ZIP_DEFLATED}


def test_foreign_npz_writer_with_valid_content_loads(saved):
    path, arrays = saved
    write_members(path, read_members(path))  # np.savez, uncompressed
    ds = dd.load_dataset(path, scenario="2v2", obs_dim=D, num_agents=A)
    for name in MEMBERS:
        assert getattr(ds.transitions, name).tobytes() == arrays[name].tobytes(), name


def test_format_version_1_file_still_loads(tmp_path, arrays):
    path = tmp_path / "old_v1.npz"
    meta_v1 = {
        "format": "dcdac-demo",
        "format_version": 1,
        "scenario": "2v2",
        "num_agents": A,
        "obs_dim": D,
        "num_actions": NUM_ACTIONS,
        "env_params": {"max_steps": 500},
        "code_version": "0.0.9",
        "num_steps": T,
        "num_lanes": L,
        "arrays": {n: {"shape": list(a.shape), "dtype": a.dtype.name} for n, a in arrays.items()},
    }
    with open(path, "wb") as f:
        np.savez(f, **arrays, __meta__=np.frombuffer(json.dumps(meta_v1).encode("utf-8"), np.uint8))
    ds = dd.load_dataset(path, scenario="2v2", obs_dim=D, num_agents=A)
    for name, arr in arrays.items():
        got = getattr(ds.transitions, name)
        assert got.dtype == arr.dtype and got.tobytes() == arr.tobytes(), name
    assert ds.meta == meta_v1  # the v1-only keys are kept as they are
    assert ds.num_episodes == 3
    # Saving it again writes the current version.
    again = dd.load_dataset(dd.save_dataset(tmp_path / "v2.npz", ds.transitions, ds.meta))
    assert again.meta["format_version"] == 2
    assert again.transitions.obs.tobytes() == arrays["obs"].tobytes()


def test_save_accepts_jax_arrays_and_numpy_meta(tmp_path, arrays):
    tr = Transition(**{k: jnp.asarray(v) for k, v in arrays.items()})
    meta = make_meta(num_agents=np.int64(A), env_params={"dt": np.float32(0.5), "xy": (1, 2)})
    ds = dd.load_dataset(dd.save_dataset(str(tmp_path / "j.npz"), tr, meta))
    assert ds.meta["num_agents"] == A and type(ds.meta["num_agents"]) is int
    assert ds.meta["env_params"] == {"dt": 0.5, "xy": [1, 2]}
    assert ds.transitions.obs.tobytes() == arrays["obs"].tobytes()


def test_save_sets_format_keys_and_keeps_given_code_version(tmp_path, arrays):
    meta = make_meta(format="something-else", format_version=1, code_version="9.9.9")
    ds = dd.load_dataset(dd.save_dataset(tmp_path / "k.npz", Transition(**arrays), meta))
    assert (ds.meta["format"], ds.meta["format_version"]) == ("dcdac-demo", 2)
    assert ds.meta["code_version"] == "9.9.9"


def test_save_creates_parent_and_overwrites(tmp_path, arrays):
    path = tmp_path / "sub" / "dir" / "d.npz"
    dd.save_dataset(path, Transition(**arrays), make_meta())
    other = make_arrays(seed=1)
    assert dd.save_dataset(path, Transition(**other), make_meta(scenario="x")) == path
    ds = dd.load_dataset(path)
    assert ds.scenario == "x" and ds.transitions.reward.tobytes() == other["reward"].tobytes()
    assert sorted(p.name for p in path.parent.iterdir()) == ["d.npz"]  # no temporary file left


def test_save_is_atomic_and_leaves_no_temp_files(saved, tmp_path, monkeypatch):
    path, _ = saved
    before = path.read_bytes()

    def boom(src, dst):
        raise OSError("simulated crash before rename")

    monkeypatch.setattr(files.os, "replace", boom)
    with pytest.raises(OSError, match="simulated"):
        dd.save_dataset(path, Transition(**make_arrays(seed=1)), make_meta())
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]


def _set(name, value):
    return lambda a, m: a.__setitem__(name, value(a[name]) if callable(value) else value)


def _set_at(name, index, value):
    return lambda a, m: a[name].__setitem__(index, value)


def _meta(key, value=None, pop=False):
    return lambda a, m: m.pop(key) if pop else m.__setitem__(key, value)


@pytest.mark.parametrize(
    "mutate, field",
    [
        (_set("action", lambda x: x + NUM_ACTIONS), "action"),
        (_set("action", lambda x: x.astype(np.int64)), "action"),
        (_set_at("obs", (0, 0, 0, 0), np.nan), "obs"),
        (_set_at("obs", (0, 0, 0, 0), 1.5), "obs"),
        (_set("reward", lambda x: x.astype(np.float64)), "reward"),
        (_set_at("reward", (2, 1, 0), -np.inf), "reward"),
        (_set("terminated", lambda x: x.astype(np.uint8)), "terminated"),
        (_set("truncated", lambda x: x[:, :-1]), "truncated"),
        (_set("outcome", None), "outcome"),  # a record without the referee's codes
        (_set_at("outcome", (0, 0), 5), "outcome"),
        (_meta("obs_dim", D + 1), "obs"),
        (_meta("num_agents", A + 1), "obs"),
        (_meta("num_actions", 2), "action"),
        (_meta("scenario", pop=True), "__meta__.scenario"),
        (_meta("scenario", ""), "__meta__.scenario"),
        (_meta("code_version", 3), "__meta__.code_version"),
        (_meta("num_actions", 0), "__meta__.num_actions"),
        (_meta("num_agents", True), "__meta__.num_agents"),
        (_meta("obs_dim", float(D)), "__meta__.obs_dim"),
        (_meta("env_params", [1, 2]), "__meta__.env_params"),
        (_meta("env_params", {"x": object()}), "__meta__"),
        (_meta("extra", {"x": float("nan")}), "__meta__"),
    ],
)
def test_save_validates_before_writing(tmp_path, arrays, mutate, field):
    meta = make_meta()
    mutate(arrays, meta)
    path = tmp_path / "bad.npz"
    with pytest.raises(DatasetError, match=field_match(field)) as excinfo:
        dd.save_dataset(path, Transition(**arrays), meta)
    assert_error(excinfo, path, field)
    assert list(tmp_path.iterdir()) == []


def test_save_refuses_an_empty_axis(tmp_path):
    path = tmp_path / "empty.npz"
    with pytest.raises(DatasetError, match=field_match("obs")) as excinfo:
        dd.save_dataset(path, Transition(**make_arrays(T=0)), make_meta())
    assert_error(excinfo, path, "obs")
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------
# Observation range
# ----------------------------------------------------------------------------

OUT_OF_RANGE = [1.5, 1e30, -1.5, -1e30, float(np.nextafter(np.float32(1.0), np.float32(2.0)))]


@pytest.mark.parametrize("value", OUT_OF_RANGE)
def test_save_rejects_obs_outside_unit_range(tmp_path, arrays, value):
    assert np.isfinite(np.float32(value))  # finite: only the range check can catch it
    arrays["obs"][2, 1, 0, 3] = value
    path = tmp_path / "bad.npz"
    with pytest.raises(DatasetError, match=field_match("obs")) as excinfo:
        dd.save_dataset(path, Transition(**arrays), make_meta())
    assert_error(excinfo, path, "obs")
    assert "[-1, 1]" in str(excinfo.value)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("value", OUT_OF_RANGE)
def test_load_rejects_obs_outside_unit_range(saved, value):
    path, _ = saved
    edit_file(path, lambda m: m["obs"].__setitem__((4, 2, 1, 0), value))
    with pytest.raises(DatasetError, match=field_match("obs")) as excinfo:
        dd.load_dataset(path)
    assert_error(excinfo, path, "obs")


def test_obs_range_message_counts(saved):
    path, _ = saved

    def edit(m):
        m["obs"][0, 0, 0, :2] = [1.5, 1e30]

    edit_file(path, edit)
    with pytest.raises(DatasetError, match=r"field 'obs'.*2 value\(s\) outside"):
        dd.load_dataset(path)


def test_obs_range_is_closed(tmp_path, arrays):
    arrays["obs"][...] = np.where(arrays["obs"] >= 0, np.float32(1.0), np.float32(-1.0))
    path = dd.save_dataset(tmp_path / "edges.npz", Transition(**arrays), make_meta())
    assert set(np.unique(dd.load_dataset(path).transitions.obs)) == {-1.0, 1.0}


# ----------------------------------------------------------------------------
# Members
# ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["junk", "episode_length", "obs_v2"])
def test_unknown_member_is_refused(saved, name):
    path, _ = saved
    edit_file(path, lambda m: m.__setitem__(name, np.zeros((T, L), np.int32)))
    with pytest.raises(DatasetError, match=field_match(name)) as excinfo:
        dd.load_dataset(path)
    assert_error(excinfo, path, name)


@pytest.mark.parametrize("name", MEMBERS + ("__meta__",))
def test_missing_member_is_refused(saved, name):
    path, _ = saved
    edit_file(path, lambda m: m.pop(name))
    with pytest.raises(DatasetError, match=field_match(name)) as excinfo:
        dd.load_dataset(path)
    assert_error(excinfo, path, name)


# ----------------------------------------------------------------------------
# Load error paths
# ----------------------------------------------------------------------------


def test_missing_file(tmp_path):
    path = tmp_path / "nope.npz"
    with pytest.raises(DatasetError, match="not found") as excinfo:
        dd.load_dataset(path)
    assert path.name in str(excinfo.value) and excinfo.value.field is None


def test_directory_is_not_a_dataset(tmp_path):
    path = tmp_path / "adir.npz"
    path.mkdir()
    with pytest.raises(DatasetError, match="not a regular file") as excinfo:
        dd.load_dataset(path)
    assert path.name in str(excinfo.value)


def test_not_a_zip(tmp_path):
    path = tmp_path / "text.npz"
    path.write_text("obs,action\n1,2\n")
    with pytest.raises(DatasetError) as excinfo:
        dd.load_dataset(path)
    assert path.name in str(excinfo.value) and excinfo.value.field is None


def test_plain_npy_file_is_refused(tmp_path):
    path = tmp_path / "single.npz"
    with open(path, "wb") as f:
        np.save(f, np.zeros((3, 2), np.float32))
    with pytest.raises(DatasetError) as excinfo:
        dd.load_dataset(path)
    assert path.name in str(excinfo.value)


@pytest.mark.parametrize("name", ["__meta__", "obs"])
def test_member_that_is_not_an_npy_array_is_refused(saved, name):
    path, _ = saved
    members = read_members(path)
    path.unlink()
    with zipfile.ZipFile(path, "w") as zf:
        for k, v in members.items():
            if k == name:
                zf.writestr(f"{k}.npy", v.tobytes())  # raw bytes, no .npy header
            else:
                buf = io.BytesIO()
                np.save(buf, v)
                zf.writestr(f"{k}.npy", buf.getvalue())
    with pytest.raises(DatasetError, match=field_match(name)) as excinfo:
        dd.load_dataset(path)
    assert_error(excinfo, path, name)


@pytest.mark.parametrize("keep", [0, 10, 0.5, -1, -30])
def test_truncated_file(saved, keep):
    path, _ = saved
    data = path.read_bytes()
    n = int(len(data) * keep) if isinstance(keep, float) else keep % len(data) if keep else 0
    path.write_bytes(data[:n])
    with pytest.raises(DatasetError) as excinfo:
        dd.load_dataset(path)
    assert path.name in str(excinfo.value)


def _payload_span(path, member):
    """Byte range of a member's (possibly compressed) data inside the zip file."""
    data = path.read_bytes()
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo(member)
    off = info.header_offset
    assert data[off : off + 4] == b"PK\x03\x04"
    name_len = int.from_bytes(data[off + 26 : off + 28], "little")
    extra_len = int.from_bytes(data[off + 28 : off + 30], "little")
    start = off + 30 + name_len + extra_len
    return start, start + info.compress_size


@pytest.mark.parametrize("name", ["obs", "reward", "__meta__"])
@pytest.mark.parametrize("where", [0.3, 0.6])
def test_flipped_byte_in_compressed_payload_is_detected(saved, name, where):
    path, _ = saved
    start, end = _payload_span(path, f"{name}.npy")
    data = bytearray(path.read_bytes())
    data[start + int((end - start) * where)] ^= 0x5A
    path.write_bytes(bytes(data))
    with pytest.raises(DatasetError, match=field_match(name)) as excinfo:
        dd.load_dataset(path)
    assert_error(excinfo, path, name)


@pytest.mark.parametrize("name", ["obs", "reward"])
def test_flipped_bit_in_uncompressed_array_data_fails_crc(saved, name):
    # Foreign (np.savez, stored) file: flip a low mantissa bit of the last value; the value stays
    # valid (finite, in range), so only the CRC can tell.
    path, _ = saved
    write_members(path, read_members(path))
    _, end = _payload_span(path, f"{name}.npy")
    data = bytearray(path.read_bytes())
    data[end - 4] ^= 0x01  # lowest byte of the little-endian float32
    path.write_bytes(bytes(data))
    with pytest.raises(DatasetError, match="CRC") as excinfo:
        dd.load_dataset(path)
    assert_error(excinfo, path, name)


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda m: m.__setitem__("__meta__", np.frombuffer(b"{not json", np.uint8)), "__meta__"),
        (lambda m: m.__setitem__("__meta__", np.frombuffer(b"\xff\xfe{}", np.uint8)), "__meta__"),
        (lambda m: m.__setitem__("__meta__", np.frombuffer(b"[1, 2]", np.uint8)), "__meta__"),
        (lambda m: m.__setitem__("__meta__", np.zeros(3, np.float32)), "__meta__"),
        (lambda m: m.__setitem__("__meta__", np.zeros((2, 2), np.uint8)), "__meta__"),
        (lambda m: m.__setitem__("outcome", np.array([{"a": 1}], dtype=object)), "outcome"),
        (edit_meta(lambda meta: meta.__setitem__("format", "something-else")), "__meta__.format"),
        (edit_meta(lambda meta: meta.pop("format")), "__meta__.format"),
        (edit_meta(lambda meta: meta.__setitem__("format_version", 3)), "__meta__.format_version"),
        (edit_meta(lambda meta: meta.__setitem__("format_version", 0)), "__meta__.format_version"),
        (edit_meta(lambda meta: meta.__setitem__("format_version", "2")), "__meta__.format_version"),
        (edit_meta(lambda meta: meta.__setitem__("format_version", True)), "__meta__.format_version"),
        (edit_meta(lambda meta: meta.pop("format_version")), "__meta__.format_version"),
        (edit_meta(lambda meta: meta.pop("num_actions")), "__meta__.num_actions"),
        (edit_meta(lambda meta: meta.pop("code_version")), "__meta__.code_version"),
        (edit_meta(lambda meta: meta.__setitem__("scenario", 7)), "__meta__.scenario"),
        (edit_meta(lambda meta: meta.__setitem__("env_params", [1, 2])), "__meta__.env_params"),
        (edit_meta(lambda meta: meta.__setitem__("num_agents", A + 1)), "obs"),
        (edit_meta(lambda meta: meta.__setitem__("obs_dim", D + 1)), "obs"),
        (edit_meta(lambda meta: meta.__setitem__("num_actions", 1)), "action"),
        (lambda m: m.__setitem__("obs", m["obs"].astype(np.float64)), "obs"),
        (lambda m: m.__setitem__("action", m["action"].astype(np.int64)), "action"),
        (lambda m: m.__setitem__("terminated", m["terminated"].astype(np.uint8)), "terminated"),
        (lambda m: m.__setitem__("outcome", m["outcome"].astype(np.uint32)), "outcome"),
        (lambda m: m.__setitem__("obs", m["obs"][..., :-1]), "obs"),
        (lambda m: m.__setitem__("obs", m["obs"][:, :, 0]), "obs"),
        (lambda m: m.__setitem__("action", m["action"][:-1]), "action"),
        (lambda m: m.__setitem__("reward", m["reward"][:, :, :1]), "reward"),
        (lambda m: m.__setitem__("truncated", m["truncated"][:, :-1]), "truncated"),
        (lambda m: m.__setitem__("outcome", m["outcome"][..., None]), "outcome"),
        (lambda m: m["action"].__setitem__((1, 2, 1), NUM_ACTIONS), "action"),
        (lambda m: m["action"].__setitem__((0, 0, 0), -1), "action"),
        (lambda m: m["outcome"].__setitem__((0, 0), 5), "outcome"),
        (lambda m: m["outcome"].__setitem__((2, 1), -1), "outcome"),
        (lambda m: m["obs"].__setitem__((0, 1, 1, 2), np.nan), "obs"),
        (lambda m: m["reward"].__setitem__((3, 0, 0), np.inf), "reward"),
    ],
)
def test_invalid_content_raises_naming_file_and_field(saved, edit, field):
    path, _ = saved
    edit_file(path, edit)
    with pytest.raises(DatasetError, match=field_match(field)) as excinfo:
        dd.load_dataset(path)
    assert_error(excinfo, path, field)


def test_unsupported_version_message_says_what_is_supported(saved):
    path, _ = saved
    edit_file(path, edit_meta(lambda meta: meta.__setitem__("format_version", 3)))
    with pytest.raises(DatasetError, match=r"unsupported format_version 3.*supports \[1, 2\]"):
        dd.load_dataset(path)


def test_non_finite_message_counts(saved):
    path, _ = saved

    def edit(m):
        m["obs"][0, 0, 0, :3] = [np.nan, np.inf, -np.inf]

    edit_file(path, edit)
    with pytest.raises(DatasetError, match=r"field 'obs'.*3 non-finite"):
        dd.load_dataset(path)


@pytest.mark.parametrize(
    "kwargs, field",
    [({"scenario": "3v3"}, "scenario"), ({"obs_dim": D + 1}, "obs_dim"), ({"num_agents": A + 1}, "num_agents")],
)
def test_requested_mismatch(saved, kwargs, field):
    path, _ = saved
    with pytest.raises(DatasetError, match=field_match(field)) as excinfo:
        dd.load_dataset(path, **kwargs)
    assert_error(excinfo, path, field)
    assert repr(next(iter(kwargs.values()))) in str(excinfo.value)


def test_requested_match_loads(saved):
    path, _ = saved
    ds = dd.load_dataset(path, scenario="2v2", obs_dim=D, num_agents=A)
    assert ds.transitions.obs.shape == (T, L, A, D)


def test_unknown_meta_keys_are_kept(saved):
    path, _ = saved
    edit_file(path, edit_meta(lambda meta: meta.__setitem__("note", {"by": "hand"})))
    assert dd.load_dataset(path).meta["note"] == {"by": "hand"}


def test_num_episodes_counts_terminated_or_truncated_steps(tmp_path):
    arrays = make_arrays(T=3, L=2)
    arrays["terminated"][:] = [[True, False], [False, False], [True, True]]
    arrays["truncated"][:] = [[False, True], [False, False], [False, False]]
    arrays["outcome"][:] = [[1, 4], [0, 0], [2, 3]]
    ds = dd.load_dataset(dd.save_dataset(tmp_path / "n.npz", Transition(**arrays), make_meta()))
    assert ds.num_episodes == 4
