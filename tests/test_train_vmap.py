"""Vmapped training (a group of runs in ``dcdac_jax.train.run_group``, ``dcdac sweep --vmap``): the same
runs as one after another, resumable, and grids that cannot be vmapped refused before anything compiles."""

from __future__ import annotations

import csv
import dataclasses
import json
import re
import shutil
import time

import numpy as np
import pytest

from dcdac_jax.cli import main
from dcdac_jax.learn import TrainConfig
from dcdac_jax.learn.beta import BetaConfig
from dcdac_jax.learn.config import VALUE_KEYS
from dcdac_jax.learn.groups import check_vmappable
from dcdac_jax.learn.overrides import apply_overrides
from dcdac_jax.train import run_group

# DCDAC with a fixed beta: 2 beta0 values x 2 seeds, each seed with its own demonstrations
SETS = ["num_lanes=8", "num_workers=2", "rollout_len=4", "hidden=[16]", "updates_per_chunk=2", "demo_batch=8",
        "beta.schedule=fixed"]  # fmt: skip
BASE = ["--scenario", "1v1", "--sim", "calibrated",
        "--algo", "dcdac", "--env-steps", "256", "--seeds", "2", "--eval-episodes", "8",
        "--quiet", *(a for s in SETS for a in ("--set", s))]  # fmt: skip
GRID = ["--grid", "beta.beta0=0.1,0.9"]
RUNS = ["beta00.1-s0", "beta00.1-s1", "beta00.9-s0", "beta00.9-s1"]
TIMING = {"sps", "wall_s"}


@pytest.fixture(scope="module")
def small_demos():
    mp = pytest.MonkeyPatch()
    mp.setattr("dcdac_jax.run_demos.DEMO_EPISODES", 12)  # a few scripted episodes per seed are enough here
    yield
    mp.undo()


def metrics(run_dir):
    with open(run_dir / "metrics.csv") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def both(tmp_path_factory, small_demos):
    root = tmp_path_factory.mktemp("vmap")
    main(["sweep", *BASE, *GRID, "--out", str(root / "seq")])
    main(["sweep", *BASE, *GRID, "--vmap", "--out", str(root / "vmap")])
    return root / "seq", root / "vmap"


def assert_same_metrics(a_rows, b_rows, rtol=1e-5, atol=1e-6):
    assert len(a_rows) == len(b_rows) and a_rows
    for t, (a, b) in enumerate(zip(a_rows, b_rows, strict=True)):
        assert set(a) == set(b)
        for k in a:
            if k in TIMING:
                continue
            x, y = float(a[k] or "nan"), float(b[k] or "nan")
            assert (np.isnan(x) and np.isnan(y)) or np.isclose(x, y, rtol=rtol, atol=atol), (t, k, x, y)


@pytest.mark.slow
def test_vmapped_training_reproduces_the_sequential_runs(tmp_path, small_demos):
    # two runs that differ in a value (beta0) and the seed, one after another and as one vmapped
    # program, give the same metrics (the whole `dcdac sweep --vmap` against `dcdac sweep`, with
    # evaluation, kill and resume, below)
    from dcdac_jax.train import run_training

    base = apply_overrides(TrainConfig(scenario="1v1", algo="dcdac", env_steps=128), SETS).validate()
    cfgs = [
        dataclasses.replace(base, beta=dataclasses.replace(base.beta, beta0=b), seed=s) for b, s in ((0.1, 0), (0.9, 1))
    ]
    seq = [tmp_path / "seq0", tmp_path / "seq1"]
    for cfg, d in zip(cfgs, seq, strict=True):
        run_training(cfg, d, progress=False, log=lambda *a: None)
    vm = [tmp_path / "vm0", tmp_path / "vm1"]
    run_group(cfgs, vm, progress=False, log=lambda *a: None)
    for a, b in zip(seq, vm, strict=True):
        assert len(metrics(a)) == 2  # 128 env steps = 2 chunks of 2 updates x 8 lanes x 4 steps
        assert_same_metrics(metrics(a), metrics(b))
        assert (b / "checkpoints" / "2").is_dir()
    assert [float(metrics(d)[-1]["beta"]) for d in vm] == pytest.approx([0.1, 0.9])  # values of one program
    sha = [json.loads((d / "config.json").read_text())["demos"]["sha256"] for d in vm]
    assert sha[0] != sha[1]  # each seed its own demonstrations


@pytest.mark.slow
def test_vmapped_sweep_reproduces_the_sequential_runs(both):
    seq, vm = both
    for name in RUNS:
        a, b = metrics(seq / "runs" / name), metrics(vm / "runs" / name)
        assert len(a) == 4  # 256 env steps = 4 chunks of 2 updates x 8 lanes x 4 steps
        assert_same_metrics(a, b)
        # the same run directory: config (with its own dataset record), checkpoints, evaluation
        ca = json.loads((seq / "runs" / name / "config.json").read_text())
        cb = json.loads((vm / "runs" / name / "config.json").read_text())
        assert ca.pop("demos")["sha256"] == cb.pop("demos")["sha256"] and ca == cb
        assert (vm / "runs" / name / "checkpoints" / "4").is_dir()
        ea = json.loads((seq / "runs" / name / "eval.json").read_text())
        eb = json.loads((vm / "runs" / name / "eval.json").read_text())
        assert ea["goal_rate"] == eb["goal_rate"] and eb["vmapped_runs"] == 4
    # the variants really differ: beta0 is a value of the one program, not a constant
    b01, b09 = metrics(vm / "runs" / "beta00.1-s0"), metrics(vm / "runs" / "beta00.9-s0")
    assert float(b01[-1]["beta"]) == pytest.approx(0.1) and float(b09[-1]["beta"]) == pytest.approx(0.9)
    assert b01[-1]["loss_total"] != b09[-1]["loss_total"]
    # seeds draw their own demonstrations
    d0 = json.loads((vm / "runs" / "beta00.1-s0" / "config.json").read_text())["demos"]["sha256"]
    d1 = json.loads((vm / "runs" / "beta00.1-s1" / "config.json").read_text())["demos"]["sha256"]
    assert d0 != d1
    rows = {r["variant"] + r["seed"]: r for r in csv.DictReader(open(vm / "results.csv"))}
    assert len(rows) == 4 and (vm / "results.png").stat().st_size > 0


@pytest.mark.slow
def test_killed_vmapped_sweep_continues_to_the_same_results(both, tmp_path, small_demos):
    _, vm = both
    out = tmp_path / "killed"
    shutil.copytree(vm, out)
    # a kill during chunk 4 of the vmapped program: no chunk-4 checkpoint, row or evaluation
    for name in RUNS:
        run = out / "runs" / name
        shutil.rmtree(run / "checkpoints" / "4")
        (run / "eval.json").unlink()
        lines = (run / "metrics.csv").read_text().splitlines()
        (run / "metrics.csv").write_text("\n".join(lines[:-1]) + "\n")
    main(["sweep", *BASE, *GRID, "--vmap", "--out", str(out)])  # continues from every run's chunk 3
    for name in RUNS:
        assert_same_metrics(metrics(vm / "runs" / name), metrics(out / "runs" / name), rtol=0, atol=0)
        assert (out / "runs" / name / "checkpoints" / "4").is_dir()
    before = {r["variant"] + r["seed"]: r["goal_rate"] for r in csv.DictReader(open(vm / "results.csv"))}
    after = {r["variant"] + r["seed"]: r["goal_rate"] for r in csv.DictReader(open(out / "results.csv"))}
    assert before == after


@pytest.mark.slow
def test_a_vmapped_run_resumes_alone_with_dcdac_train(both, tmp_path, small_demos):
    _, vm = both
    run = tmp_path / "one"
    shutil.copytree(vm / "runs" / "beta00.9-s1", run)
    main(["train", "--resume", str(run), "--env-steps", "384", "--quiet", "--eval-episodes", "0"])
    rows = metrics(run)
    assert len(rows) == 6 and float(rows[-1]["beta"]) == pytest.approx(0.9)


@pytest.mark.parametrize(
    "grid, match",
    [
        (["--grid", "policy_lag=1,2"], r"--vmap --grid policy_lag: policy_lag shapes the compiled program"),
        (["--grid", "share_params=false,true"], r"--grid share_params: share_params shapes"),
        (["--grid", "demo_mode=weight,sample"], r"demo_mode shapes"),
        (["--grid", "lr=0.001,fast"], r"lr"),  # wrong type, named
        (["--grid", "learning_rate=0.1,0.2"], r"learning_rate"),  # unknown key, named
    ],
)
def test_bad_vmap_grids_stop_before_anything_compiles(grid, match, tmp_path):
    out = tmp_path / "bad"
    t0 = time.perf_counter()
    with pytest.raises(SystemExit) as e:
        main(["sweep", *BASE, *grid, "--vmap", "--out", str(out)])
    assert re.search(match, str(e.value.code)), e.value.code
    assert time.perf_counter() - t0 < 5 and not out.exists()  # nothing written, nothing compiled


@pytest.mark.parametrize("every", [0, -1, 1.5])
def test_bad_checkpoint_every_stops_the_vmapped_loop_before_anything_is_written(every, tmp_path):
    cfg = TrainConfig(scenario="1v1", num_lanes=8, num_workers=2)
    outs = [tmp_path / "a", tmp_path / "b"]
    with pytest.raises(ValueError, match="--checkpoint-every must be an integer >= 1"):
        run_group([cfg, dataclasses.replace(cfg, seed=1)], outs, checkpoint_every=every)
    assert not any(o.exists() for o in outs)


def test_check_vmappable_names_the_static_field():
    a = TrainConfig(scenario="1v1", num_lanes=8, num_workers=2)
    check_vmappable(
        [a, dataclasses.replace(a, seed=3, lr=1e-4, c_e=0.2, beta=dataclasses.replace(a.beta, beta0=0.5, patience=4))]
    )
    with pytest.raises(ValueError, match="num_lanes differs"):
        check_vmappable([a, dataclasses.replace(a, num_lanes=16)])
    with pytest.raises(ValueError, match=r"beta.schedule differs"):
        check_vmappable([a, dataclasses.replace(a, beta=BetaConfig(schedule="smooth"))])
    with pytest.raises(ValueError, match="one env_steps"):
        check_vmappable([a, dataclasses.replace(a, env_steps=10)])


def test_values_hold_every_value_key_of_the_config():
    cfg = TrainConfig(lr=1e-4, c_e=0.03, gamma=0.97, lr_off=2e-5, beta=BetaConfig(beta0=0.25, patience=7, horizon=11))
    v = cfg.values()
    assert set(v) - {"beta"} == {k for k in VALUE_KEYS if k != "seed" and "." not in k} - {
        "c_e_off"
    }  # None: not a value
    assert set(v["beta"]) == {k.split(".")[1] for k in VALUE_KEYS if k.startswith("beta.")}
    for key in VALUE_KEYS:
        obj = cfg.beta if key.startswith("beta.") else cfg
        field = key.split(".")[-1]
        if key == "seed" or getattr(obj, field) is None:
            continue
        got = v["beta"][field] if key.startswith("beta.") else v[field]
        assert float(got) == pytest.approx(getattr(obj, field))
    assert v["beta"]["patience"].dtype == np.int32 and v["lr"].dtype == np.float32
    # IMPALA's controller is fixed at 0 whatever beta0 the config carries
    imp = TrainConfig(algo="impala", beta=BetaConfig(beta0=0.5))
    assert float(imp.values()["beta"]["beta0"]) == 0.0
    key = cfg.program_key()
    assert key["lr"] == "value" and key["beta"]["beta0"] == "value" and key["hidden"] == [128, 128]
    assert key["c_e_off"] is None and key["lr_off"] == "value"  # whether an optional value is set shapes it
    assert key == dataclasses.replace(cfg, seed=5, lr=0.5, lr_off=1e-3).program_key()
    assert key != dataclasses.replace(cfg, lr_off=None).program_key()
