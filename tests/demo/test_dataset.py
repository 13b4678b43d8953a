"""Tests for dcdac_jax.demo.dataset: file format, validation, returns, device buffer."""

from __future__ import annotations

import json
import os
import zipfile

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dcdac_jax
from dcdac_jax.demo import dataset as dd
from dcdac_jax.demo.dataset import DatasetError

T, L, A, D, NUM_ACTIONS = 7, 3, 2, 5, 4


def make_arrays(seed: int = 0, T=T, L=L, A=A, D=D) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    obs = rng.standard_normal((T, L, A, D)).astype(np.float32)
    # Awkward but valid bit patterns must survive exactly.
    obs.flat[0] = -0.0
    obs.flat[1] = np.float32(1e-45)  # subnormal
    obs.flat[2] = np.finfo(np.float32).max
    terminated = rng.random((T, L)) < 0.25
    truncated = (rng.random((T, L)) < 0.1) & ~terminated
    outcome = np.where(terminated, rng.integers(1, 4, (T, L)), 0)
    outcome = np.where(truncated, 4, outcome).astype(np.int32)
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
def saved(tmp_path):
    arrays = make_arrays()
    path = dd.save_dataset(tmp_path / "demo_2v2.npz", arrays, make_meta())
    return path, arrays


def read_members(path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def write_members(path, members: dict[str, np.ndarray]) -> None:
    """Write a raw .npz, bypassing save_dataset's validation (a 'foreign writer')."""
    os.unlink(path)
    with open(path, "wb") as f:
        np.savez(f, **members)


def get_meta(members) -> dict:
    return json.loads(members["__meta__"].tobytes().decode("utf-8"))


def set_meta(members, meta) -> None:
    members["__meta__"] = np.frombuffer(json.dumps(meta).encode("utf-8"), dtype=np.uint8)


def assert_error(excinfo, path, field):
    msg = str(excinfo.value)
    assert path.name in msg, msg
    assert field in msg, msg
    assert isinstance(excinfo.value, ValueError)


# ----------------------------------------------------------------------------
# Round trip and format
# ----------------------------------------------------------------------------


def test_round_trip_is_exact(saved):
    path, arrays = saved
    ds = dd.load_dataset(path)
    for name, arr in arrays.items():
        got = getattr(ds, name)
        assert got.dtype == arr.dtype, name
        assert got.shape == arr.shape, name
        assert got.tobytes() == arr.tobytes(), name
    want_meta = make_meta()
    want_meta.update(
        format="dcdac-demo",
        format_version=1,
        code_version=dcdac_jax.__version__,
        num_steps=T,
        num_lanes=L,
        arrays={
            n: {"shape": list(a.shape), "dtype": a.dtype.name} for n, a in arrays.items()
        },
    )
    assert ds.meta == want_meta
    assert (ds.scenario, ds.num_agents, ds.obs_dim, ds.num_actions) == ("2v2", A, D, NUM_ACTIONS)
    assert (ds.num_steps, ds.num_lanes) == (T, L)
    assert ds.path == path
    assert not ds.obs.flags.writeable


def test_file_is_plain_npz_and_resave_is_byte_identical(saved, tmp_path):
    path, arrays = saved
    members = read_members(path)
    assert set(members) == set(arrays) | {"__meta__"}
    assert members["__meta__"].dtype == np.uint8
    ds = dd.load_dataset(path)
    # Re-saving a loaded dataset (writer-managed meta keys included) gives the same bytes.
    path2 = dd.save_dataset(tmp_path / "again.npz", ds.arrays(), ds.meta)
    assert path2.read_bytes() == path.read_bytes()
    with zipfile.ZipFile(path) as zf:
        assert zf.testzip() is None


def test_foreign_npz_writer_with_valid_content_loads(saved):
    path, arrays = saved
    write_members(path, read_members(path))  # np.savez, uncompressed
    ds = dd.load_dataset(path, scenario="2v2", obs_dim=D, num_agents=A)
    assert ds.obs.tobytes() == arrays["obs"].tobytes()


def test_save_accepts_jax_arrays_and_numpy_meta(tmp_path):
    arrays = {k: jnp.asarray(v) for k, v in make_arrays().items()}
    meta = make_meta(num_agents=np.int64(A), env_params={"dt": np.float32(0.5), "xy": (1, 2)})
    ds = dd.load_dataset(dd.save_dataset(str(tmp_path / "j.npz"), arrays, meta))
    assert ds.meta["num_agents"] == A
    assert ds.meta["env_params"] == {"dt": 0.5, "xy": [1, 2]}


def test_save_is_atomic_and_leaves_no_temp_files(saved, tmp_path, monkeypatch):
    path, _ = saved
    before = path.read_bytes()

    def boom(src, dst):
        raise OSError("simulated crash before rename")

    monkeypatch.setattr(dd.os, "replace", boom)
    with pytest.raises(OSError, match="simulated"):
        dd.save_dataset(path, make_arrays(seed=1), make_meta())
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]


@pytest.mark.parametrize(
    "mutate, field",
    [
        (lambda a, m: a.__setitem__("action", a["action"] + NUM_ACTIONS), "action"),
        (lambda a, m: a["obs"].__setitem__((0, 0, 0, 0), np.nan), "obs"),
        (lambda a, m: a.__setitem__("reward", a["reward"].astype(np.float64)), "reward"),
        (lambda a, m: a.pop("outcome"), "outcome"),
        (lambda a, m: m.__setitem__("obs_dim", D + 1), "obs"),
        (lambda a, m: m.pop("scenario"), "scenario"),
        (lambda a, m: m.__setitem__("format_version", 2), "format_version"),
        (lambda a, m: m.__setitem__("typo_key", 1), "typo_key"),
        (lambda a, m: m.__setitem__("env_params", {"x": object()}), "env_params"),
    ],
)
def test_save_validates_before_writing(tmp_path, mutate, field):
    arrays, meta = make_arrays(), make_meta()
    mutate(arrays, meta)
    path = tmp_path / "bad.npz"
    with pytest.raises(DatasetError) as excinfo:
        dd.save_dataset(path, arrays, meta)
    assert_error(excinfo, path, field)
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------
# Load error paths
# ----------------------------------------------------------------------------


def test_missing_file(tmp_path):
    path = tmp_path / "nope.npz"
    with pytest.raises(DatasetError, match="not found") as excinfo:
        dd.load_dataset(path)
    assert path.name in str(excinfo.value)


def test_not_a_zip(tmp_path):
    path = tmp_path / "text.npz"
    path.write_text("obs,action\n1,2\n")
    with pytest.raises(DatasetError, match="not a valid") as excinfo:
        dd.load_dataset(path)
    assert path.name in str(excinfo.value)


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
    """Byte range of a member's (compressed) data inside the zip file."""
    data = path.read_bytes()
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo(member)
    off = info.header_offset
    assert data[off : off + 4] == b"PK\x03\x04"
    name_len = int.from_bytes(data[off + 26 : off + 28], "little")
    extra_len = int.from_bytes(data[off + 28 : off + 30], "little")
    start = off + 30 + name_len + extra_len
    return start, start + info.compress_size


@pytest.mark.parametrize("member, field", [("obs.npy", "obs"), ("reward.npy", "reward"),
                                           ("__meta__.npy", "__meta__")])
@pytest.mark.parametrize("where", [0.5, 0.9])
def test_flipped_byte_in_payload_is_detected(saved, member, field, where):
    path, _ = saved
    start, end = _payload_span(path, member)
    data = bytearray(path.read_bytes())
    pos = start + int((end - start) * where)
    data[pos] ^= 0x5A
    path.write_bytes(bytes(data))
    with pytest.raises(DatasetError) as excinfo:
        dd.load_dataset(path)
    assert_error(excinfo, path, field)


def test_flipped_byte_in_uncompressed_array_data_fails_crc(saved):
    # Foreign (np.savez, stored) file: flip one float of obs; only the CRC can tell.
    path, _ = saved
    write_members(path, read_members(path))
    start, end = _payload_span(path, "obs.npy")
    data = bytearray(path.read_bytes())
    data[end - 3] ^= 0x01  # low mantissa bit region of a late obs value
    path.write_bytes(bytes(data))
    with pytest.raises(DatasetError, match="CRC") as excinfo:
        dd.load_dataset(path)
    assert_error(excinfo, path, "obs")


def _edit(path, fn):
    members = read_members(path)
    fn(members)
    write_members(path, members)


def _edit_meta(fn):
    def edit(members):
        meta = get_meta(members)
        fn(meta)
        set_meta(members, meta)

    return edit


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda m: m.pop("__meta__"), "__meta__"),
        (lambda m: m.__setitem__("__meta__", np.frombuffer(b"{not json", np.uint8)), "__meta__"),
        (lambda m: m.__setitem__("__meta__", np.zeros(3, np.float32)), "__meta__"),
        (_edit_meta(lambda meta: meta.__setitem__("format", "something-else")), "format"),
        (_edit_meta(lambda meta: meta.pop("format")), "format"),
        (_edit_meta(lambda meta: meta.__setitem__("format_version", 2)), "format_version"),
        (_edit_meta(lambda meta: meta.__setitem__("format_version", "1")), "format_version"),
        (_edit_meta(lambda meta: meta.pop("num_actions")), "num_actions"),
        (_edit_meta(lambda meta: meta.__setitem__("num_steps", T + 1)), "num_steps"),
        (_edit_meta(lambda meta: meta.__setitem__("num_agents", A + 1)), "num_agents"),
        (_edit_meta(lambda meta: meta["arrays"]["obs"].__setitem__("dtype", "float64")), "obs"),
        (_edit_meta(lambda meta: meta.__setitem__("env_params", [1, 2])), "env_params"),
        (lambda m: m.pop("truncated"), "truncated"),
        (lambda m: m.__setitem__("junk", np.zeros(2)), "junk"),
        (lambda m: m.__setitem__("obs", m["obs"].astype(np.float64)), "obs"),
        (lambda m: m.__setitem__("action", m["action"].astype(np.int64)), "action"),
        (lambda m: m.__setitem__("terminated", m["terminated"].astype(np.uint8)), "terminated"),
        (lambda m: m.__setitem__("obs", m["obs"][..., :-1]), "obs"),
        (lambda m: m.__setitem__("obs", m["obs"][:, :, 0]), "obs"),
        (lambda m: m.__setitem__("action", m["action"][:-1]), "action"),
        (lambda m: m.__setitem__("reward", m["reward"][:, :, :1]), "reward"),
        (lambda m: m.__setitem__("truncated", m["truncated"][:, :-1]), "truncated"),
        (lambda m: m.__setitem__("outcome", m["outcome"][..., None]), "outcome"),
        (lambda m: m["action"].__setitem__((1, 2, 1), NUM_ACTIONS), "action"),
        (lambda m: m["action"].__setitem__((0, 0, 0), -1), "action"),
        (lambda m: m["outcome"].__setitem__((0, 0), 5), "outcome"),
        (lambda m: m["obs"].__setitem__((0, 1, 1, 2), np.nan), "obs"),
        (lambda m: m["reward"].__setitem__((3, 0, 0), np.inf), "reward"),
    ],
)
def test_invalid_content_raises_naming_file_and_field(saved, edit, field):
    path, _ = saved
    _edit(path, edit)
    with pytest.raises(DatasetError) as excinfo:
        dd.load_dataset(path)
    assert_error(excinfo, path, field)
    assert excinfo.value.field is not None and field in excinfo.value.field


def test_unsupported_version_message_says_what_is_supported(saved):
    path, _ = saved
    _edit(path, _edit_meta(lambda meta: meta.__setitem__("format_version", 2)))
    with pytest.raises(DatasetError, match=r"unsupported format_version 2.*supports \[1\]"):
        dd.load_dataset(path)


def test_non_finite_message_counts(saved):
    path, _ = saved

    def edit(m):
        m["obs"][0, 0, 0, :3] = [np.nan, np.inf, -np.inf]

    _edit(path, edit)
    with pytest.raises(DatasetError, match=r"'obs'.*3 non-finite"):
        dd.load_dataset(path)


@pytest.mark.parametrize(
    "kwargs, field",
    [({"scenario": "3v3"}, "scenario"), ({"obs_dim": D + 1}, "obs_dim"),
     ({"num_agents": A + 1}, "num_agents")],
)
def test_requested_mismatch(saved, kwargs, field):
    path, _ = saved
    with pytest.raises(DatasetError) as excinfo:
        dd.load_dataset(path, **kwargs)
    assert_error(excinfo, path, field)
    assert repr(next(iter(kwargs.values()))) in str(excinfo.value)


def test_unknown_meta_keys_are_kept(saved):
    path, _ = saved
    _edit(path, _edit_meta(lambda meta: meta.__setitem__("note", "hi")))
    assert dd.load_dataset(path).meta["note"] == "hi"


# ----------------------------------------------------------------------------
# Returns
# ----------------------------------------------------------------------------
#
# Hand-worked example, T=6, L=2, A=2, gamma=0.9.
#
# lane 0: terminated at t=2; episode t=3..5 never ends (incomplete trailing episode).
#   agent 0 rewards [1, 0, 2 | 0, 0, 1]
#     G2 = 2              G1 = 0 + .9*2 = 1.8      G0 = 1 + .9*1.8 = 2.62
#     G5 = 1              G4 = 0 + .9*1 = 0.9      G3 = 0 + .9*0.9 = 0.81
#   agent 1 rewards [0, 0, 0 | 0, 0, 10]
#     G2 = G1 = G0 = 0    (without the reset G2 would be .9*8.1 = 7.29)
#     G5 = 10             G4 = 9                   G3 = 8.1
# lane 1: terminated at t=1, truncated at t=5 (both episodes complete).
#   agent 0 rewards [3, -1 | 0, 0, 0, 5]
#     G1 = -1             G0 = 3 + .9*-1 = 2.1
#     G5 = 5  G4 = 4.5  G3 = 4.05  G2 = 3.645
#   agent 1 rewards [0, 0 | 0, 1, 0, 0]
#     G1 = G0 = 0         (without the reset G1 would be .9^2*1 = 0.81)
#     G5 = 0  G4 = 0  G3 = 1  G2 = 0.9

GAMMA = 0.9
R = np.zeros((6, 2, 2), np.float32)
R[:, 0, 0] = [1, 0, 2, 0, 0, 1]
R[:, 0, 1] = [0, 0, 0, 0, 0, 10]
R[:, 1, 0] = [3, -1, 0, 0, 0, 5]
R[:, 1, 1] = [0, 0, 0, 1, 0, 0]
TERM = np.zeros((6, 2), bool)
TERM[2, 0] = True
TERM[1, 1] = True
TRUNC = np.zeros((6, 2), bool)
TRUNC[5, 1] = True
G = np.zeros((6, 2, 2))
G[:, 0, 0] = [2.62, 1.8, 2, 0.81, 0.9, 1]
G[:, 0, 1] = [0, 0, 0, 8.1, 9, 10]
G[:, 1, 0] = [2.1, -1, 3.645, 4.05, 4.5, 5]
G[:, 1, 1] = [0, 0, 0.9, 1, 0, 0]
INCOMPLETE = np.zeros((6, 2), bool)
INCOMPLETE[3:, 0] = True


def test_discounted_returns_hand_worked():
    ret = dd.discounted_returns(R, TERM | TRUNC, GAMMA)
    assert ret.dtype == np.float32 and ret.shape == R.shape
    np.testing.assert_allclose(ret, G, rtol=1e-6, atol=1e-6)


def test_discounted_returns_edge_gammas():
    done = TERM | TRUNC
    np.testing.assert_array_equal(dd.discounted_returns(R, done, 0.0), R)
    # gamma = 1: undiscounted reward-to-go within the episode.
    g1 = dd.discounted_returns(R, done, 1.0)
    assert g1[0, 0, 0] == 3 and g1[3, 0, 1] == 10 and g1[2, 1, 0] == 5
    with pytest.raises(ValueError):
        dd.discounted_returns(R, done, 1.5)
    with pytest.raises(ValueError):
        dd.discounted_returns(R, done[:, :1], 0.9)


def test_incomplete_episode_mask():
    np.testing.assert_array_equal(dd.incomplete_episode_mask(TERM | TRUNC), INCOMPLETE)
    # A lane that never ends an episode is entirely incomplete.
    assert dd.incomplete_episode_mask(np.zeros((4, 1), bool)).all()
    # A done at the last step leaves nothing incomplete.
    done = np.zeros((4, 1), bool)
    done[-1] = True
    assert not dd.incomplete_episode_mask(done).any()


def _example_dataset(tmp_path) -> dd.DemoDataset:
    T_, L_, A_, D_ = 6, 2, 2, 3
    t, l, a, d = np.meshgrid(*map(np.arange, (T_, L_, A_, D_)), indexing="ij")
    obs = (1000 * t + 100 * l + 10 * a + d).astype(np.float32)  # encodes (t, l, a)
    action = ((np.arange(T_)[:, None, None] + np.arange(L_)[None, :, None]
               + np.arange(A_)[None, None, :]) % NUM_ACTIONS).astype(np.int32)
    outcome = np.where(TERM, 1, np.where(TRUNC, 4, 0)).astype(np.int32)
    arrays = dict(obs=obs, action=action, reward=R, terminated=TERM, truncated=TRUNC,
                  outcome=outcome)
    meta = make_meta(num_agents=A_, obs_dim=D_)
    return dd.load_dataset(dd.save_dataset(tmp_path / "example.npz", arrays, meta))


def test_dataset_returns_methods(tmp_path):
    ds = _example_dataset(tmp_path)
    np.testing.assert_allclose(ds.returns(GAMMA), G, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(ds.incomplete_mask(), INCOMPLETE)


# ----------------------------------------------------------------------------
# Device buffer
# ----------------------------------------------------------------------------


def test_make_demo_buffer_drops_incomplete(tmp_path):
    ds = _example_dataset(tmp_path)
    buf = dd.make_demo_buffer(ds, GAMMA)
    # 6 * 2 = 12 (step, lane) pairs minus lane 0's 3 incomplete steps.
    assert buf.size == 9
    chex.assert_shape(buf.obs, (9, 2, 3))
    chex.assert_shape((buf.action, buf.ret), (9, 2))
    assert buf.obs.dtype == jnp.float32 and buf.action.dtype == jnp.int32
    assert buf.ret.dtype == jnp.float32 and bool(buf.complete.all())
    # Time-major order of the kept (t, l) pairs.
    kept = [(0, 0), (0, 1), (1, 0), (1, 1), (2, 0), (2, 1), (3, 1), (4, 1), (5, 1)]
    np.testing.assert_array_equal(np.asarray(buf.obs), np.stack([ds.obs[t, l] for t, l in kept]))
    np.testing.assert_array_equal(np.asarray(buf.action), np.stack([ds.action[t, l] for t, l in kept]))
    np.testing.assert_allclose(np.asarray(buf.ret), np.stack([G[t, l] for t, l in kept]), rtol=1e-6)


def test_make_demo_buffer_keep_incomplete(tmp_path):
    ds = _example_dataset(tmp_path)
    buf = dd.make_demo_buffer(ds, GAMMA, drop_incomplete=False)
    assert buf.size == 12
    np.testing.assert_array_equal(np.asarray(buf.complete), ~INCOMPLETE.reshape(-1))
    np.testing.assert_allclose(np.asarray(buf.ret), G.reshape(12, 2), rtol=1e-6, atol=1e-6)


def test_make_demo_buffer_without_complete_episode_raises(tmp_path):
    arrays = make_arrays(T=3, L=1)
    arrays["terminated"][:] = False
    arrays["truncated"][:] = False
    arrays["outcome"][:] = 0
    path = tmp_path / "never_ends.npz"
    ds = dd.load_dataset(dd.save_dataset(path, arrays, make_meta()))
    with pytest.raises(DatasetError, match="no complete episode") as excinfo:
        dd.make_demo_buffer(ds, GAMMA)
    assert path.name in str(excinfo.value)


def test_sample_demo_under_jit(tmp_path):
    ds = _example_dataset(tmp_path)
    buf = dd.make_demo_buffer(ds, GAMMA)
    B = 2000
    sample = jax.jit(dd.sample_demo, static_argnames="batch_size")
    obs, action, ret = sample(jax.random.PRNGKey(0), buf, batch_size=B)
    chex.assert_shape(obs, (B, 2, 3))
    chex.assert_shape((action, ret), (B, 2))
    obs, action, ret = map(np.asarray, (obs, action, ret))
    buf_obs, buf_action, buf_ret = map(np.asarray, (buf.obs, buf.action, buf.ret))
    # Each sampled obs is a buffer row, and action/ret come from the same row.
    match = (obs[:, None] == buf_obs[None]).all(axis=(2, 3))  # [B, N]
    assert (match.sum(axis=1) == 1).all()
    idx = match.argmax(axis=1)
    np.testing.assert_array_equal(action, buf_action[idx])
    np.testing.assert_array_equal(ret, buf_ret[idx])
    # Uniform with replacement: every row drawn, none wildly over-represented.
    counts = np.bincount(idx, minlength=buf.size)
    assert counts.min() > 0 and counts.max() < 2 * B / buf.size
    # Different keys, different batches; same key, same batch.
    obs2, _, _ = sample(jax.random.PRNGKey(1), buf, batch_size=B)
    obs3, _, _ = sample(jax.random.PRNGKey(0), buf, batch_size=B)
    assert not np.array_equal(obs, np.asarray(obs2))
    np.testing.assert_array_equal(obs, np.asarray(obs3))
