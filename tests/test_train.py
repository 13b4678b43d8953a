"""Host loop: run directory contents, atomic checkpoints, resume equals an uninterrupted run."""

import csv
import json
import shutil

import numpy as np
import pytest

from dcdac_jax.learn.config import TrainConfig
from dcdac_jax.train import run_training

CFG = TrainConfig(  # runhelpers.TINY's run (the command-line tests share its program)
    scenario="1v1",
    algo="impala",
    env_steps=3 * 2 * 8 * 4,
    num_lanes=8,
    rollout_len=4,
    num_workers=2,
    policy_lag=2,
    hidden=(16,),
    updates_per_chunk=2,
    lr_schedule="constant",
)
VOLATILE = {"sps", "wall_s"}  # timing columns


def rows(path):
    with open(path) as f:
        return [{k: v for k, v in r.items() if k not in VOLATILE} for r in csv.DictReader(f)]


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "full"
    run_training(CFG, out, progress=False, log=lambda *a: None)
    return out


def test_run_directory(full_run):
    assert json.loads((full_run / "config.json").read_text()) == CFG.to_dict()
    r = rows(full_run / "metrics.csv")
    assert len(r) == 3
    for col in ("env_steps", "iteration", "goal_rate", "beta", "episodes"):
        assert col in r[0]
    assert [int(x["env_steps"]) for x in r] == [64, 128, 192]
    assert float(r[-1]["iteration"]) == pytest.approx(192 / 3000)
    assert (full_run / "curves.png").stat().st_size > 0
    assert sorted(p.name for p in (full_run / "checkpoints").iterdir() if p.name.isdigit()) == ["2", "3"]


def test_resume_after_a_kill_equals_uninterrupted(full_run, tmp_path):
    killed = tmp_path / "killed"
    shutil.copytree(full_run, killed)
    shutil.rmtree(killed / "checkpoints" / "3")  # the process died before chunk 3 was saved
    run_training(CFG, killed, resume=True, progress=False, log=lambda *a: None)
    assert rows(killed / "metrics.csv") == rows(full_run / "metrics.csv")
    # machines.json: the machine of the first start, then this one from the resumed chunk
    machines = json.loads((killed / "machines.json").read_text())
    assert [m["from_chunk"] for m in machines] == [0, 2]
    assert all(m["jax"] and m["cpu"] and isinstance(m["isa"], list) for m in machines)


def test_ctrl_c_keeps_the_last_checkpoint_complete_and_resume_equals_uninterrupted(full_run, tmp_path, monkeypatch,
                                                                                   capsys):  # fmt: skip
    import dcdac_jax.train as train

    def interrupt_after_chunk_2(bar, steps, text):
        bar.update(steps, text)
        if bar.done >= 2 * 64:  # chunk 2's save has just been handed to the background writer
            raise KeyboardInterrupt

    monkeypatch.setattr(train, "write_progress", interrupt_after_chunk_2)
    out = tmp_path / "interrupted"
    with pytest.raises(KeyboardInterrupt):
        run_training(CFG, out, progress=True, log=lambda *a: None)
    monkeypatch.undo()
    err = capsys.readouterr().err  # stderr is not a terminal here: plain lines, the last one on the way out
    assert "\r" not in err and "train: 128/192 env steps" in err.splitlines()[-1]
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["1", "2"]  # no half-written step
    assert sorted(json.loads((out / "checkpoints.sha256.json").read_text())) == ["1", "2"]
    logged = []
    run_training(CFG, out, resume=True, progress=False, log=logged.append)
    assert any("resumed" in m and "chunk 2" in m for m in logged)
    assert rows(out / "metrics.csv") == rows(full_run / "metrics.csv")


@pytest.mark.slow
def test_checkpoint_every_saves_fewer_and_resumes_from_the_last_one(full_run, tmp_path):
    out = tmp_path / "sparse"
    run_training(CFG, out, progress=False, checkpoint_every=2, log=lambda *a: None)
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["2", "3"]  # chunk 2, then the last
    shutil.rmtree(out / "checkpoints" / "3")
    run_training(CFG, out, resume=True, progress=False, checkpoint_every=2, log=lambda *a: None)
    assert rows(out / "metrics.csv") == rows(full_run / "metrics.csv")
    out3 = tmp_path / "last-only"
    run_training(CFG, out3, progress=False, checkpoint_every=3, log=lambda *a: None)
    assert sorted(p.name for p in (out3 / "checkpoints").iterdir()) == ["3"]


def test_refuses_to_overwrite_a_run(full_run):
    with pytest.raises(ValueError, match="already holds a run"):
        run_training(CFG, full_run, progress=False, log=lambda *a: None)


def test_tensorboard_events_read_back_equal_the_csv(tmp_path):
    pytest.importorskip("tensorboardX")
    from tbparse import SummaryReader

    out = tmp_path / "tb"
    cfg = TrainConfig(**{**CFG.to_dict(), "env_steps": 2 * 2 * 8 * 4})
    run_training(cfg, out, progress=False, log=lambda *a: None, tensorboard=True)
    csv_rows = rows(out / "metrics.csv")
    scalars = SummaryReader(str(out / "tensorboard")).scalars
    for col in ("goal_rate", "loss_total", "beta", "episodes", "grad_norm", "iteration"):
        got = scalars[scalars.tag == f"train/{col}"].sort_values("step")
        assert got.step.tolist() == [int(r["env_steps"]) for r in csv_rows], col
        np.testing.assert_allclose(got.value.to_numpy(), [float(r[col]) for r in csv_rows], rtol=1e-6, err_msg=col)
    texts = SummaryReader(str(out / "tensorboard"), pivot=False).text
    assert any("num_lanes" in v for v in texts.value)  # the config as text


def test_final_evaluation_compares_with_the_demonstrator(full_run, tmp_path):
    from dcdac_jax.evaluate import final_evaluation, format_comparison

    run = tmp_path / "copy"
    shutil.copytree(full_run, run)
    res = final_evaluation(run, episodes=16, lanes=16, log=lambda *a: None)
    saved = json.loads((run / "eval.json").read_text())
    assert saved == res and saved["episodes"] == saved["demonstrator"]["episodes"] == 16
    assert saved["policy"] == "trained:."  # the run the file is in, wherever it is now
    assert saved["demonstrator"]["policy"] == "scripted" and 0 <= saved["goal_rate"] <= 1
    line = format_comparison(res)
    assert "trained team goal rate" in line and "demonstrator" in line and "over 16 episodes" in line
    p, d = res, res["demonstrator"]
    expect = "above" if p["ci95_low"] > d["ci95_high"] else "below" if p["ci95_high"] < d["ci95_low"] else "level"
    assert expect in line


def test_a_dataset_with_another_reward_is_refused():
    from dcdac_jax.run_demos import check_dataset_reward
    from dcdac_jax.soccer import make_env

    goal, shaped = make_env("2v2", sparse_reward=True), make_env("2v2")
    check_dataset_reward("d.npz", {"env_params": {"sparse_reward": True}}, goal)
    check_dataset_reward("d.npz", {"env_params": {}}, goal)  # a dataset that does not say: not refused
    with pytest.raises(ValueError, match="collected with HFO's shaped reward .* trains on the goal-only reward"):
        check_dataset_reward("d.npz", {"env_params": {"sparse_reward": False}}, goal)
    with pytest.raises(ValueError, match="collected with the goal-only reward .* set env_overrides.sparse_reward=true"):
        check_dataset_reward("d.npz", {"env_params": {"sparse_reward": True}}, shaped)
    team = make_env("2v2", reward_goal_teammate=5.0)  # the defaults' team goal reward
    check_dataset_reward("d.npz", {"env_params": {"sparse_reward": False, "reward_goal_teammate": 5.0}}, team)
    with pytest.raises(ValueError, match=r"reward_goal_teammate=1\.0, but .* reward_goal_teammate=5\.0.*"
                       r"env_overrides\.reward_goal_teammate=1\.0"):  # fmt: skip
        check_dataset_reward("d.npz", {"env_params": {"sparse_reward": False, "reward_goal_teammate": 1.0}}, team)
    # the goal-only reward pays 1 on a goal whatever the shaped coefficients say
    check_dataset_reward("d.npz", {"env_params": {"sparse_reward": True, "reward_goal_teammate": 1.0}},
                         make_env("2v2", sparse_reward=True, reward_goal_teammate=5.0))  # fmt: skip
