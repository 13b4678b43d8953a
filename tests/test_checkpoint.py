"""Checkpoints: round trip, the keep-newest window, checksums recorded for every complete step,
and the same in background mode (the save returns before the files are written)."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dcdac_jax.checkpoint import Checkpoints, CorruptCheckpoint, state_checksum


def make_state(i: int) -> dict:
    k = jax.random.key(i)
    return {
        "w": jax.random.normal(k, (64, 32), jnp.float32),
        "step": jnp.int32(i),
        "key": jax.random.key_data(k),
        "nested": {"b": jnp.arange(5, dtype=jnp.float32) * i},
    }


@pytest.mark.parametrize("background", [False, True])
def test_round_trip_keeps_the_newest_two_with_their_sums(tmp_path, background):
    ck = Checkpoints(tmp_path / "checkpoints", keep=2, background=background)
    states = {i: make_state(i) for i in range(1, 5)}
    for i, s in states.items():
        ck.save(i, s)
    assert ck.steps() == [3, 4]  # steps() waits for the save in flight
    sums = json.loads((tmp_path / "checkpoints.sha256.json").read_text())
    for i in (3, 4):
        assert sums[str(i)] == state_checksum(states[i])
        got = Checkpoints(tmp_path / "checkpoints").restore(i, states[i])  # a fresh reader, as a resume
        for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(states[i]), strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert set(sums) <= {"2", "3", "4"}  # pruned to the kept steps (plus the one deleted last)


def test_a_background_save_is_complete_after_wait(tmp_path):
    ck = Checkpoints(tmp_path / "checkpoints", background=True)
    s = make_state(7)
    ck.save(1, s)
    ck.wait()
    assert (tmp_path / "checkpoints" / "1").is_dir()
    assert [p.name for p in (tmp_path / "checkpoints").iterdir() if "tmp" in p.name] == []
    assert Checkpoints(tmp_path / "checkpoints").latest() == 1


def test_a_wrong_sum_is_refused_and_the_older_step_used(tmp_path):
    ck = Checkpoints(tmp_path / "checkpoints", background=True)
    ck.save(1, make_state(1))
    ck.save(2, make_state(2))
    ck.wait()
    path = tmp_path / "checkpoints.sha256.json"
    sums = json.loads(path.read_text())
    sums["2"] = sums["1"]
    path.write_text(json.dumps(sums))
    reader = Checkpoints(tmp_path / "checkpoints")
    with pytest.raises(CorruptCheckpoint, match="does not match its checksum"):
        reader.restore(2, make_state(0))
    warnings = []
    step, state = reader.restore_newest_good(make_state(0), warnings.append)
    assert step == 1 and int(state["step"]) == 1 and "checkpoint 2" in warnings[0]
