"""The policy API (dcdac_jax/policies.py): load a run or an exported file, act, export."""

from __future__ import annotations

import io
import json
import pickle
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dcdac_jax
from dcdac_jax.cli import main
from dcdac_jax.demo.dataset import save_dataset
from dcdac_jax.learn.networks import ActorCritic
from dcdac_jax.policies import Policy, load_policy
from dcdac_jax.rollout import Transition

TINY = ["--scenario", "2v2", "--sim", "calibrated",
        "--algo", "impala", "--env-steps", "128", "--lanes", "8", "--workers", "2", "--quiet",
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
    p = Policy("1v0", (4,), {"params": {"w": jnp.array([np.nan])}}, "mem")
    path = p.export(tmp_path / "nan.npz")
    with pytest.raises(ValueError, match="non-finite"):
        load_policy(path)


EXPECTED = "expected an .npz written by Policy.export: parameter arrays 'p:<name>' and a '__policy__' meta member"


def tiny_dataset(path):
    t, lanes, a, d = 3, 2, 2, 85
    tr = Transition(obs=np.zeros((t, lanes, a, d), np.float32), action=np.zeros((t, lanes, a), np.int32),
                    reward=np.zeros((t, lanes, a), np.float32), terminated=np.zeros((t, lanes), bool),
                    truncated=np.zeros((t, lanes), bool), outcome=np.zeros((t, lanes), np.int32))  # fmt: skip
    meta = {"scenario": "2v2", "num_agents": a, "obs_dim": d, "num_actions": 12, "env_params": {}}
    return save_dataset(path, tr, meta)


def export_meta(**over):
    meta = {"format": "dcdac-policy", "version": 1, "scenario": "1v0", "hidden": [4], "sim_version": 0, **over}
    return np.frombuffer(json.dumps(meta).encode(), np.uint8)


def tiny_params(d=58, h=4, copies=1):
    z = lambda *shape: np.zeros((copies, *shape), np.float32)
    return {"p:params/torso_0/kernel": z(d, h), "p:params/torso_0/bias": z(h), "p:params/policy/kernel": z(h, 12),
            "p:params/policy/bias": z(12), "p:params/value/kernel": z(h, 1), "p:params/value/bias": z(1)}  # fmt: skip


def not_a_policy_files(tmp_path):
    """(file, what its message must say) for files that are not policies."""
    files = []

    def add(name, why, write):
        path = tmp_path / name
        write(path)
        files.append((path, why))

    add("random.npz", r"no '__policy__' member \(it holds 'a', 'b'\)", lambda p: np.savez(p, a=np.zeros(3), b=1))
    add("text.npz", r"not an \.npz archive", lambda p: p.write_text("policy weights, honest\n"))
    add("pickle.npz", r"not an \.npz archive", lambda p: p.write_bytes(pickle.dumps({"params": [1.0, 2.0]})))
    add("empty.npz", r"not an \.npz archive", lambda p: p.write_bytes(b""))
    add("dataset.npz", "a demonstration dataset", tiny_dataset)
    add("array.npz", r"a single \.npy array of shape \(3,\)", lambda p: p.write_bytes(_npy(np.zeros(3))))
    add("truncated.npz", r"not an \.npz archive \(BadZipFile",
        lambda p: p.write_bytes(_npz_bytes(a=np.zeros(100))[:-30]))  # fmt: skip
    add("objects.npz", "member 'p:x' holds Python objects",
        lambda p: np.savez(p, __policy__=export_meta(), **{"p:x": np.array([{}], object)}))  # fmt: skip
    add("meta_not_json.npz", "its '__policy__' member is not JSON",
        lambda p: np.savez(p, __policy__=np.frombuffer(b"\xff{", np.uint8), **tiny_params()))  # fmt: skip
    add("other_format.npz", "its meta format is 'something-else', not 'dcdac-policy'",
        lambda p: np.savez(p, __policy__=export_meta(format="something-else"), **tiny_params()))  # fmt: skip
    add("no_hidden.npz", "lacks a scenario name or a list of hidden sizes",
        lambda p: np.savez(p, __policy__=export_meta(hidden=None), **tiny_params()))  # fmt: skip
    add("no_params.npz", r"no parameter arrays \('p:<name>' members\)",
        lambda p: np.savez(p, __policy__=export_meta()))  # fmt: skip
    add("wrong_width.npz", r"not the 1v0 network with hidden sizes \[4\].*'params/torso_0/kernel'",
        lambda p: np.savez(p, __policy__=export_meta(), **tiny_params(d=85)))  # fmt: skip
    add("three_copies.npz", r"hidden sizes \[4\] and 1 copy \(",
        lambda p: np.savez(p, __policy__=export_meta(), **tiny_params(copies=3)))  # fmt: skip
    return files


def _npz_bytes(**arrays):
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _npy(array):
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def test_files_that_are_not_policies_say_what_a_policy_file_is(tmp_path):
    good = tmp_path / "good.npz"
    np.savez(good, __policy__=export_meta(), **tiny_params())
    assert load_policy(good).obs_shape == (1, 58)  # the hand-written policy file is a valid one
    for path, why in not_a_policy_files(tmp_path):
        with pytest.raises(ValueError) as err:
            load_policy(path)
        msg = str(err.value)
        assert msg.startswith(f"{path}: not a dcdac-jax policy file: ") and msg.endswith(EXPECTED), msg
        assert re.search(why, msg), (path.name, msg)
        assert "pickle" not in msg.replace("pickle.npz", "") and "allow_pickle" not in msg, msg


def test_eval_on_a_file_that_is_not_a_policy_is_a_one_line_error(tmp_path):
    bad = tmp_path / "weights.npz"
    bad.write_text("not weights")
    with pytest.raises(SystemExit) as err:
        main(["eval", "--scenario", "1v0", "--policy", str(bad), "--episodes", "2"])
    assert str(err.value).startswith("dcdac eval: error: ") and f"{bad}: not a dcdac-jax policy file" in str(err.value)


def test_observations_of_the_wrong_shape_name_the_expected_shape():
    net = ActorCritic(hidden=(16,), num_actions=12)
    params = jax.tree.map(lambda x: x[None], net.init(jax.random.key(0), jnp.zeros((85,))))  # one shared copy
    policy = Policy("2v2", (16,), params, "mem")  # 2v2: 2 attackers of 85 features
    good = jnp.zeros((3, 2, 85))
    assert policy.act(jax.random.key(0), good).shape == (3, 2) and jax.jit(policy.greedy)(good).shape == (3, 2)
    for shape in [(85,), (2, 58), (3, 1, 85), (2, 85, 2), (4, 86)]:
        obs = jnp.zeros(shape)
        want = re.escape(f"2v2 policy: observations must have shape [..., A, D] = [..., 2, 85] "
                         f"(2 attackers, 85 features each), got {shape}")  # fmt: skip
        for fn in (policy.logits, policy.greedy, lambda o: policy.act(jax.random.key(0), o)):
            with pytest.raises(ValueError, match=want):
                fn(obs)
            with pytest.raises(ValueError, match=want):  # the check is static: it holds under jit
                jax.jit(fn)(obs)
