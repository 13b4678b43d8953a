"""Demonstration collection (dcdac_jax/demo/collect.py): the demonstrator's own rollout, saved."""

from __future__ import annotations

import jax
import numpy as np

from dcdac_jax.demo.collect import collect_demos, collect_to_file
from dcdac_jax.demo.dataset import FIELDS, load_dataset
from dcdac_jax.soccer import GOAL, make_env


def test_collect_counts_episodes_and_keeps_compile_apart(tmp_path):
    env = make_env("1v0", max_trial_time=50)
    # the default 64 cycles a call, as collect_to_file below collects: one program for both
    tr, meta, st = collect_demos(env, 20, jax.random.key(0), lanes=8)
    assert st["episodes"] >= 20 and st["compile_s"] > 0 and st["run_s"] > 0
    assert meta["scenario"] == "1v0" and meta["obs_dim"] == 58 and meta["num_agents"] == 1
    assert tr.obs.shape == (st["steps"], 8, 1, 58) and st["steps"] % 64 == 0
    done = np.asarray(tr.terminated | tr.truncated)
    assert int(done.sum()) == st["episodes"]
    np.testing.assert_array_equal(done, np.asarray(tr.outcome) > 0)  # an ended step has an outcome
    assert not np.any(np.asarray(tr.terminated & tr.truncated))
    assert st["goals"] == int((np.asarray(tr.outcome) == GOAL).sum())
    assert st["env_steps"] == st["steps"] * 8
    # the file round trip keeps every field
    path, st2 = collect_to_file(env, 20, tmp_path / "d.npz", jax.random.key(0), lanes=8)
    ds = load_dataset(path, scenario="1v0")
    assert ds.num_episodes == st2["episodes"]
    for name in FIELDS:
        assert getattr(ds.transitions, name).dtype == FIELDS[name][0]
