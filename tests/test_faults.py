"""The fault catalogue: what the project survives, what it refuses, and how a user recovers.

One test (or one parameter row) per case; each uses tiny configurations and fails if the case
goes back to a traceback, a hang, silent success or lost work. ``docs/faults.md`` states the
promises these tests hold the code to.
"""

from __future__ import annotations

import json
import os
import shutil
import time

import jax
import numpy as np
import pytest
from runhelpers import CHUNK, TINY

from dcdac_jax.cli import main
from dcdac_jax.demo.collect import collect_demos
from dcdac_jax.demo.dataset import save_dataset
from dcdac_jax.learn.config import TrainConfig
from dcdac_jax.soccer import make_env


def train(out, *extra, algo="impala", steps=2 * CHUNK):
    return main(["train", "--algo", algo, "--env-steps", str(steps), "--out", str(out), *TINY, *extra])


def fails(argv, match):
    """The command exits with an error message (not a traceback) matching ``match``."""
    with pytest.raises(SystemExit) as e:
        main(argv)
    msg = str(e.value.code)
    assert msg.startswith("dcdac "), msg
    assert __import__("re").search(match, msg), msg
    return msg


@pytest.fixture(scope="module")
def demos_1v1(tmp_path_factory):
    """A small valid 1v1 dataset file, collected with the training defaults' reward."""
    path = tmp_path_factory.mktemp("demos") / "d.npz"
    tr, meta, _ = collect_demos(TrainConfig(scenario="1v1").make_env(), 30, jax.random.key(5), lanes=16)
    save_dataset(path, tr, meta)
    return path, tr, meta


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """A finished 2-chunk impala run (checkpoints 1 and 2)."""
    out = tmp_path_factory.mktemp("runs") / "ok"
    assert train(out) == 0
    return out


def copy_run(run, tmp_path, name="copy"):
    dst = tmp_path / name
    shutil.copytree(run, dst)
    return dst


# ---------------------------------------------------------------------- silent failure, lost work
@pytest.mark.parametrize("setting, metric", [("lr=1e6", "params|loss|grad_norm"), ("c_e=1e38", "loss|grad_norm")])
def test_non_finite_training_stops_and_keeps_the_last_good_checkpoint(tmp_path, setting, metric):
    out = tmp_path / "nan"
    msg = fails(["train", "--algo", "impala", "--env-steps", str(6 * CHUNK), "--out", str(out), *TINY,
                 "--set", setting], rf"chunk \d+ .*({metric})\S* is not finite")  # fmt: skip
    steps = sorted(int(p.name) for p in (out / "checkpoints").iterdir() if p.name.isdigit())
    stopped = int(msg.split("chunk ")[1].split(" ")[0])
    assert all(s < stopped for s in steps)  # the non-finite state was never checkpointed
    if steps:
        assert f"chunk {steps[-1]}) is kept" in msg
    else:
        assert "no checkpoint was saved" in msg
    assert (out / "config.json").exists()  # a run (it started), whose metrics end with the bad chunk


def test_eval_and_render_refuse_non_finite_parameters(finished_run, tmp_path):
    run = copy_run(finished_run, tmp_path)
    ckpt = run / "checkpoints"
    shutil.rmtree(ckpt / "1")
    # rewrite the newest checkpoint with NaN parameters through the project's own checkpointer
    from dcdac_jax.checkpoint import Checkpoints
    from dcdac_jax.learn.trainer import abstract_state

    mgr = Checkpoints(ckpt)
    state = mgr.restore(2, abstract_state(TrainConfig.from_dict(_config(run))))
    bad = state.replace(params=jax.tree.map(lambda x: x * np.nan, state.params))
    shutil.rmtree(ckpt / "2")
    mgr = Checkpoints(ckpt)
    mgr.save(2, bad)
    fails(["eval", "--policy", str(run), "--episodes", "4", "--lanes", "4"], "non-finite parameters")
    fails(["render", "--scenario", "1v1", "--policy", str(run), "--out", str(tmp_path / "e.png")],
          "non-finite parameters")  # fmt: skip


def _config(run):
    d = json.loads((run / "config.json").read_text())
    d.pop("demos", None)
    return d


def test_dataset_with_absurd_finite_values_is_rejected_at_load(tmp_path, demos_1v1):
    _, tr, meta = demos_1v1
    path = tmp_path / "absurd.npz"
    np.savez(path, **{k: np.asarray(getattr(tr, k)) for k in ("action", "reward", "terminated", "truncated",
                                                               "outcome")},
             obs=np.full(np.shape(tr.obs), 1e30, np.float32),
             __meta__=np.frombuffer(json.dumps({**meta, "format": "dcdac-demo", "format_version": 2}).encode(),
                                    np.uint8))  # fmt: skip
    fails(["train", "--algo", "dcdac", "--env-steps", str(CHUNK), "--out", str(tmp_path / "r"), *TINY,
           "--demos", str(path)], r"field 'obs'.*outside the observation range")  # fmt: skip
    assert not (tmp_path / "r" / "config.json").exists()


def test_flipped_bytes_in_a_checkpoint_fall_back_to_the_older_one(finished_run, tmp_path):
    run = copy_run(finished_run, tmp_path)
    files = [p for p in (run / "checkpoints" / "2").rglob("*") if p.is_file() and p.stat().st_size > 64]
    for p in files:
        data = bytearray(p.read_bytes())
        for i in range(len(data) // 3, len(data), max(len(data) // 7, 1)):
            data[i] ^= 0xFF
        p.write_bytes(bytes(data))
    from dcdac_jax.checkpoint import Checkpoints
    from dcdac_jax.learn.trainer import abstract_state

    warnings = []
    step, _ = Checkpoints(run / "checkpoints").restore_newest_good(
        abstract_state(TrainConfig.from_dict(_config(run))), warnings.append
    )
    assert step == 1 and warnings and "checkpoint 2" in warnings[0]


@pytest.mark.parametrize("damage", ["truncate", "empty_metadata"])
def test_corrupt_newest_checkpoint_resumes_from_the_older_one(finished_run, tmp_path, damage, capsys):
    run = copy_run(finished_run, tmp_path)
    step_dir = run / "checkpoints" / "2"
    if damage == "truncate":
        biggest = max((p for p in step_dir.rglob("*") if p.is_file()), key=lambda p: p.stat().st_size)
        biggest.write_bytes(biggest.read_bytes()[: biggest.stat().st_size // 3])
    else:
        metas = [p for p in step_dir.rglob("_METADATA")]
        assert metas
        for p in metas:
            p.write_text("")
    # extend by one chunk: resumes from chunk 1, recomputes chunk 2 and runs chunk 3
    assert main(["train", "--resume", str(run), "--env-steps", str(3 * CHUNK), "--quiet", "--eval-episodes", "0"]) == 0
    err = capsys.readouterr().err
    assert "checkpoint 2" in err and "trying the previous checkpoint" in err and "resumed" in err
    assert "Traceback" not in err
    rows = (run / "metrics.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 3


@pytest.mark.slow
def test_resume_uses_the_recorded_dataset_and_refuses_another(tmp_path, demos_1v1):
    path, tr, meta = demos_1v1
    out = tmp_path / "dc"
    assert train(out, "--demos", str(path), algo="dcdac", steps=CHUNK) == 0
    rec = json.loads((out / "config.json").read_text())["demos"]
    assert (out / rec["path"]).resolve() == path.resolve() and len(rec["sha256"]) == 64
    # plain --resume with a larger budget reads the recorded file and saves the new budget
    assert main(["train", "--resume", str(out), "--env-steps", str(2 * CHUNK), "--quiet", "--eval-episodes", "0"]) == 0
    assert json.loads((out / "config.json").read_text())["env_steps"] == 2 * CHUNK
    # a later plain --resume does not stop early at the old budget: nothing left, exit 0, same rows
    assert main(["train", "--resume", str(out), "--quiet", "--eval-episodes", "0"]) == 0
    assert len((out / "metrics.csv").read_text().strip().splitlines()) == 1 + 2
    # another dataset is refused
    other = tmp_path / "other.npz"
    tr2, meta2, _ = collect_demos(TrainConfig(scenario="1v1").make_env(), 30, jax.random.key(6), lanes=16)
    save_dataset(other, tr2, meta2)
    fails(["train", "--resume", str(out), "--demos", str(other), "--env-steps", str(3 * CHUNK)],
          "not the one the run trained on")  # fmt: skip
    # the recorded file gone: refused with the way out
    moved = tmp_path / "moved.npz"
    shutil.copy(path, moved)
    cfg = json.loads((out / "config.json").read_text())
    cfg["demos"]["path"] = str(tmp_path / "gone.npz")
    (out / "config.json").write_text(json.dumps(cfg))
    fails(["train", "--resume", str(out), "--env-steps", str(3 * CHUNK)], "is gone; pass the same data with --demos")
    assert (
        main(
            [
                "train",
                "--resume",
                str(out),
                "--demos",
                str(moved),
                "--env-steps",
                str(3 * CHUNK),
                "--quiet",
                "--eval-episodes",
                "0",
            ]
        )
        == 0
    )


@pytest.mark.parametrize("flag", [["--seed", "4"], ["--algo", "bc"], ["--set", "lr=1e-4"], ["--lanes", "16"],
                                  ["--beta0", "0.2"], ["--out", "x"]])  # fmt: skip
def test_resume_refuses_flags_it_would_ignore(finished_run, flag):
    fails(["train", "--resume", str(finished_run), *flag], "cannot be changed on an existing run")


def test_resume_below_the_steps_done_is_refused(finished_run, tmp_path):
    run = copy_run(finished_run, tmp_path)
    fails(["train", "--resume", str(run), "--env-steps", str(CHUNK), "--quiet"], "past the 1 chunks")


def test_stale_directory_without_config_is_refused(finished_run, tmp_path):
    stale = copy_run(finished_run, tmp_path)
    (stale / "config.json").unlink()
    before = (stale / "metrics.csv").read_text()
    fails(["train", "--algo", "impala", "--out", str(stale), *TINY], "not empty and is not a run of this project")
    assert (stale / "metrics.csv").read_text() == before  # nothing appended
    fails(["eval", "--policy", str(stale), "--episodes", "4"], "no config.json")


def test_a_failed_start_leaves_a_directory_that_can_be_used_again(tmp_path, demos_1v1):
    path, _, _ = demos_1v1
    out = tmp_path / "retry"
    # a 1v1 dataset for a 2v2 run: refused at load, after the directory was made
    fails(["train", "--algo", "dcdac", "--scenario", "2v2", "--env-steps", str(CHUNK), "--out", str(out),
           "--demos", str(path), "--quiet"], "scenario")  # fmt: skip
    assert out.is_dir() and not (out / "config.json").exists()
    assert train(out) == 0  # the same --out works now (the file's finished_run program, without demonstrations)
    assert (out / "config.json").exists()


def test_budgets_beyond_the_int32_step_counter_are_refused():
    fails(["train", "--env-steps", str(2**31), "--out", "unused"], r"int32\) holds at most")
    with pytest.raises(ValueError, match="env_steps"):
        TrainConfig(env_steps=2**31 - 1).validate()  # rounds up past the counter in whole chunks
    TrainConfig(env_steps=2_000_000_000).validate()


# ---------------------------------------------------------------------- crashes and hangs
def test_demo_lane_counts_are_checked_up_front(tmp_path):
    t0 = time.perf_counter()
    fails(["demo", "--scenario", "1v1", "--lanes", "0", "--out", str(tmp_path / "a.npz")], r"--lanes must be")
    fails(["demo", "--scenario", "2v2", "--lanes", "20000000", "--out", str(tmp_path / "b.npz")], r"GiB")
    fails(["demo", "--scenario", "1v1", "--episodes", "0", "--out", str(tmp_path / "c.npz")], r"--episodes must be")
    assert time.perf_counter() - t0 < 10  # refused before anything compiles


@pytest.mark.parametrize("argv, match", [
    (["--set", "hidden=5"], r"TrainConfig\.hidden: must be a list"),
    (["--set", "env_overrides=5"], r"TrainConfig\.env_overrides: must be a JSON object"),
    (["--set", "beta.patience=[1]"], r"TrainConfig\.beta: BetaConfig\.patience must be an integer"),
    (["--set", "beta.patience=abc"], r"TrainConfig\.beta: BetaConfig\.patience must be an integer"),
    (["--set", "env_overrides.ball_rand=abc"], r"EnvParams\.ball_rand must be a finite number"),
    (["--set", "env_overrides.max_trial_time=0"], r"EnvParams\.max_trial_time must be at least 1"),
    (["--seed", "99999999999999999999"], r"TrainConfig\.seed: must fit a signed 64-bit"),
    (["--beta0", "2"], r"beta0 must be in \[0, 1\]"),
    (["--host-devices", "-1"], r"--host-devices must be an integer >= 1"),
    (["--devices", "0"], r"--devices must be an integer >= 1"),
    (["--checkpoint-every", "0"], r"--checkpoint-every must be an integer >= 1"),
])  # fmt: skip
def test_bad_train_input_is_a_message(tmp_path, argv, match):
    out = tmp_path / "r"
    fails(["train", "--out", str(out), "--env-steps", str(CHUNK), *TINY, *argv], match)
    assert not (out / "config.json").exists()


def test_train_out_that_is_a_file_or_unwritable(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    fails(["train", "--algo", "impala", "--out", str(f), *TINY], "is a file")
    if os.geteuid() != 0:  # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        fails(["train", "--algo", "impala", "--out", str(ro / "run"), *TINY], "cannot write there")
    fails(["train", "--algo", "impala", "--out", "/proc/dcdac-run", *TINY], "cannot write there")


def test_malformed_config_json_is_a_message(finished_run, tmp_path):
    run = copy_run(finished_run, tmp_path)
    (run / "config.json").write_text("{ not json")
    fails(["eval", "--policy", str(run), "--episodes", "4"], "config.json: not a readable JSON")
    fails(["train", "--resume", str(run)], "config.json: not a readable JSON")


def test_eval_input_checked_before_the_rollout(tmp_path):
    fails(["eval", "--scenario", "1v0", "--lanes", "0", "--episodes", "4"], r"--lanes must be")
    fails(["eval", "--scenario", "1v0", "--episodes", "4", "--json", "/proc/x/r.json"], "cannot write there")
    (tmp_path / "d").mkdir()
    t0 = time.perf_counter()
    fails(["eval", "--scenario", "1v0", "--episodes", "4", "--json", str(tmp_path / "d")], "is a directory")
    assert time.perf_counter() - t0 < 5


def test_output_paths_checked_before_the_work(tmp_path):
    existing = tmp_path / "d.npz"
    existing.write_bytes(b"keep me")
    fails(["demo", "--scenario", "1v0", "--episodes", "2", "--out", str(existing)], "exists already")
    assert existing.read_bytes() == b"keep me"
    fails(["demo", "--scenario", "1v0", "--episodes", "2", "--out", "/proc/x/d.npz"], "cannot write there")
    (tmp_path / "somedir").mkdir()
    fails(["render", "--scenario", "1v0", "--out", str(tmp_path / "somedir")], "is a directory")
    fails(["render", "--scenario", "1v0", "--out", str(tmp_path / "picture")], r"must end in \.png")
    fails(["render", "--scenario", "1v0", "--out", str(tmp_path / "e.png"), "--gif", "/proc/x/e.gif"],
          "cannot write there")  # fmt: skip


def test_demo_force_overwrites(tmp_path):
    out = tmp_path / "d.npz"
    out.write_bytes(b"old")
    main(
        [
            "demo",
            "--scenario",
            "1v0",
            "--sim",
            "calibrated",
            "--episodes",
            "2",
            "--lanes",
            "4",
            "--out",
            str(out),
            "--force",
        ]
    )
    assert out.read_bytes()[:2] == b"PK"


def test_action_far_out_of_range_is_clipped_not_wrapped():
    env = make_env("1v0", deterministic_mode=True)
    _, s = env.reset(jax.random.key(0))
    big = np.array([2**40], np.int64)  # int32 wrap-around would make it action 0
    _, s_big, r_big, *_ = env.step(jax.random.key(1), s, big)
    _, s_max, r_max, *_ = env.step(jax.random.key(1), s, np.array([11], np.int64))
    np.testing.assert_array_equal(s_big.player_pos, s_max.player_pos)
    np.testing.assert_array_equal(r_big, r_max)
    _, s_neg, *_ = env.step(jax.random.key(1), s, np.array([-(2**40)], np.int64))
    _, s_zero, *_ = env.step(jax.random.key(1), s, np.array([0], np.int64))
    np.testing.assert_array_equal(s_neg.player_pos, s_zero.player_pos)


def test_a_finished_job_reports_where_its_time_went(finished_run):
    """phases.json: every phase of the job, each >= 0, the training loop inside the total."""
    import json

    from dcdac_jax.cli.train import phase_text

    phases = json.loads((finished_run / "phases.json").read_text())
    for key in ("startup_s", "demonstrations_s", "setup_s", "compile_s", "training_s", "total_s"):
        assert phases[key] >= 0.0, key
    assert phases["compile_s"] <= phases["training_s"] <= phases["total_s"]
    assert phases["startup_s"] > 0.0  # read from /proc: the interpreter and its imports took time
    line = phase_text(phases)
    assert line.startswith("phases: start-up ") and f"total {phases['total_s']:.1f} s" in line
