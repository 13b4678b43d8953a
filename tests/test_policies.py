"""The policy API (dcdac_jax/policies.py): load a run or an exported file, act, export."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dcdac_jax
from dcdac_jax.cli import main
from dcdac_jax.policies import Policy, load_policy

TINY = ["--scenario", "2v2", "--algo", "impala", "--env-steps", "128", "--lanes", "8", "--workers", "2", "--quiet",
        "--set", "rollout_len=4", "--set", "hidden=[16]", "--set", "updates_per_chunk=2",
        "--eval-episodes", "0"]  # fmt: skip


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "2v2"
    assert main(["train", "--out", str(out), *TINY]) == 0
    return out


def test_five_lines_play_an_episode(run_dir):
    policy = dcdac_jax.load_policy(run_dir)
    env = dcdac_jax.make(policy.env_id)
    obs, state = env.reset(jax.random.key(0))
    act = jax.jit(policy.act)
    step = jax.jit(env.step)
    for t in range(500):  # one episode: at most the 500-cycle clock
        obs, state, reward, terminated, truncated, info = step(
            jax.random.key(t + 1), state, act(jax.random.key(t), obs)
        )
        if bool(terminated | truncated):
            break
    assert bool(terminated | truncated) and int(info["outcome"]) > 0
    assert policy.env_id == "HFO-2v2-v0" and policy.hidden == (16,) and "chunk 2" in policy.source


def test_export_round_trip_loads_without_the_run(run_dir, tmp_path):
    policy = load_policy(run_dir)
    path = policy.export(tmp_path / "p.npz")
    again = load_policy(path)
    assert isinstance(again, Policy) and again.scenario == "2v2" and again.hidden == (16,)
    obs = jax.random.uniform(jax.random.key(3), (7, 2, 85), minval=-1, maxval=1)  # a batch of lanes
    np.testing.assert_array_equal(policy.greedy(obs), again.greedy(obs))
    np.testing.assert_array_equal(policy.act(jax.random.key(4), obs), again.act(jax.random.key(4), obs))
    assert policy.act(jax.random.key(4), obs).shape == (7, 2) and policy.greedy(obs[0]).shape == (2,)
    # the greedy action is the argmax of the logits; sampling follows them
    logits = np.asarray(policy.logits(obs))
    np.testing.assert_array_equal(policy.greedy(obs), logits.argmax(-1))
    with pytest.raises(ValueError, match=r"\.npz"):
        policy.export(tmp_path / "p.bin")


def test_bad_sources(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_policy(tmp_path / "nothing")
    bad = tmp_path / "x.npz"
    np.savez(bad, a=np.zeros(3))
    with pytest.raises(ValueError, match="not an exported policy"):
        load_policy(bad)
    p = Policy("1v0", (4,), {"params": {"w": jnp.array([np.nan])}}, "mem")
    path = p.export(tmp_path / "nan.npz")
    with pytest.raises(ValueError, match="non-finite"):
        load_policy(path)
