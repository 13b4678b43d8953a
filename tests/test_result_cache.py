"""The result cache (dcdac_jax/result_cache.py): what is reused, what is not, and a bad entry."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import jax
import pytest

from dcdac_jax import evaluate as evaluate_module
from dcdac_jax import result_cache, run_demos
from dcdac_jax.demo import collect as collect_module
from dcdac_jax.evaluate import demonstrator_eval_key, evaluate, evaluate_scripted, scripted_policy
from dcdac_jax.soccer import make_env


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    directory = tmp_path / "cache"
    monkeypatch.setenv("DCDAC_RESULT_CACHE", str(directory))
    return directory


def _refuse(*args, **kwargs):
    raise AssertionError("computed, but the cache holds this result")


def test_cache_dir_from_the_environment(tmp_path):
    assert result_cache.cache_dir({"DCDAC_RESULT_CACHE": "0"}) is None
    assert result_cache.cache_dir({"DCDAC_RESULT_CACHE": str(tmp_path)}) == tmp_path
    assert result_cache.cache_dir({"XDG_CACHE_HOME": str(tmp_path)}) == tmp_path / "dcdac-jax" / "results"
    assert result_cache.cache_dir({"XDG_CACHE_HOME": str(tmp_path), "DCDAC_RESULT_CACHE": "1"}) == (
        tmp_path / "dcdac-jax" / "results"
    )


def test_the_source_digest_follows_every_byte_and_name(tmp_path):
    (tmp_path / "pkg" / "sub").mkdir(parents=True)
    (tmp_path / "pkg" / "a.py").write_text("x = 1\n")
    (tmp_path / "pkg" / "sub" / "b.py").write_text("y = 2\n")
    (tmp_path / "pkg" / "notes.txt").write_text("not code")
    first = result_cache.source_digest(tmp_path / "pkg")
    assert result_cache.source_digest(tmp_path / "pkg") == first
    (tmp_path / "pkg" / "notes.txt").write_text("changed, but not code")
    assert result_cache.source_digest(tmp_path / "pkg") == first
    (tmp_path / "pkg" / "sub" / "b.py").write_text("y = 3\n")
    changed = result_cache.source_digest(tmp_path / "pkg")
    assert changed != first
    (tmp_path / "pkg" / "sub" / "b.py").rename(tmp_path / "pkg" / "sub" / "c.py")
    assert result_cache.source_digest(tmp_path / "pkg") not in (first, changed)


def test_a_key_follows_its_settings_and_the_code():
    settings = {"episodes": 10, "seed": 1}
    key = result_cache.cache_key("k", settings, fingerprint="code-a")
    assert key == result_cache.cache_key("k", dict(reversed(settings.items())), fingerprint="code-a")
    assert key != result_cache.cache_key("k", {**settings, "seed": 2}, fingerprint="code-a")
    assert key != result_cache.cache_key("k", settings, fingerprint="code-b")
    assert key != result_cache.cache_key("j", settings, fingerprint="code-a")
    assert len(result_cache.code_fingerprint()) == 64
    with pytest.raises(TypeError):
        result_cache.cache_key("k", {"x": object()})


def test_env_settings_name_every_parameter_and_refuse_arrays():
    env = make_env("1v0", max_trial_time=5)
    s = result_cache.env_settings(env, env.default_params)
    assert s["params"]["max_trial_time"] == 5 and "1v0" in s["scenario"]
    other = make_env("1v0", max_trial_time=6)
    assert result_cache.env_settings(other, other.default_params) != s
    batched = env.default_params.replace(goal_half_width=jax.numpy.full((3,), 7.01))
    with pytest.raises(TypeError, match="EnvParams.goal_half_width is not a scalar"):
        result_cache.env_settings(env, batched)


def test_the_demonstrators_evaluation_is_computed_once_and_read_back(cache, monkeypatch):
    env = make_env("1v0", max_trial_time=5)
    played = evaluate_scripted(env, 12, lanes=4)
    # the stored result is the uncached evaluation's, exactly
    direct = evaluate(env, scripted_policy(env, env.default_params), 12, demonstrator_eval_key(), name="scripted",
                      lanes=4)  # fmt: skip
    assert played == direct
    assert len(list(cache.glob("scripted-eval-*.json"))) == 1
    monkeypatch.setattr(evaluate_module, "evaluate", _refuse)
    assert evaluate_scripted(env, 12, lanes=4) == played
    with pytest.raises(AssertionError, match="computed"):  # other settings: computed
        evaluate_scripted(env, 13, lanes=4)
    with pytest.raises(AssertionError, match="computed"):
        evaluate_scripted(make_env("1v0", max_trial_time=6), 12, lanes=4)


def test_a_damaged_entry_is_computed_again(cache):
    env = make_env("1v0", max_trial_time=5)
    played = evaluate_scripted(env, 12, lanes=4)
    (entry,) = cache.glob("scripted-eval-*.json")
    entry.write_text('{"goal_rate": 0.5')  # torn
    assert evaluate_scripted(env, 12, lanes=4) == played
    assert json.loads(entry.read_text())["goal_rate"] == played.goal_rate


def test_off_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv("DCDAC_RESULT_CACHE", "0")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    env = make_env("1v0", max_trial_time=5)
    evaluate_scripted(env, 12, lanes=4)
    assert not any(tmp_path.iterdir())


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_a_runs_demonstrations_are_copied_from_the_cache_byte_for_byte(cache, tmp_path, monkeypatch):
    monkeypatch.setattr(run_demos, "DEMO_EPISODES", 20)
    monkeypatch.setattr(collect_module, "COLLECT_LANES", 8)
    env = make_env("1v0", max_trial_time=50)
    lines = []
    assert not run_demos.collect_new_dataset(env, 3, tmp_path / "a" / "demos.npz", lines.append)
    assert lines[0].startswith("collecting 20 demonstration episodes")
    monkeypatch.setattr(collect_module, "collect_to_file", _refuse)
    lines.clear()
    assert run_demos.collect_new_dataset(env, 3, tmp_path / "b" / "demos.npz", lines.append)
    assert "copied from the result cache" in lines[0]
    assert _sha(tmp_path / "b" / "demos.npz") == _sha(tmp_path / "a" / "demos.npz")
    with pytest.raises(AssertionError, match="computed"):  # another seed's dataset is collected
        run_demos.collect_new_dataset(env, 4, tmp_path / "c" / "demos.npz", lines.append)
    # a data file gone from the cache: collected again, not an error
    for data in cache.glob("demos-*.npz"):
        data.unlink()
    with pytest.raises(AssertionError, match="computed"):
        run_demos.collect_new_dataset(env, 3, tmp_path / "d" / "demos.npz", lines.append)


def test_prune_removes_the_least_recently_used_beyond_the_bound(tmp_path):
    for i in range(5):
        path = tmp_path / f"e{i}.json"
        path.write_bytes(b"x" * 100)
        os.utime(path, (1000 + i, 1000 + i))
    removed = result_cache.prune(tmp_path, 250)
    assert sorted(p.name for p in removed) == ["e0.json", "e1.json", "e2.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e3.json", "e4.json"]


def test_a_bad_size_bound_says_what_it_wants(cache, monkeypatch):
    monkeypatch.setenv("DCDAC_RESULT_CACHE_MB", "lots")
    env = make_env("1v0", max_trial_time=5)
    with pytest.raises(ValueError, match="DCDAC_RESULT_CACHE_MB must be a number of megabytes, got 'lots'"):
        evaluate_scripted(env, 12, lanes=4)
