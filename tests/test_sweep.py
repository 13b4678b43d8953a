"""``dcdac sweep`` (dcdac_jax/sweep.py): a grid over seeds, results files, resume, bad grids."""

from __future__ import annotations

import csv
import json
import shutil
import time

import numpy as np
import pytest

import dcdac_jax.sweep as sweep_mod
import dcdac_jax.sweep_report as sweep_report
from dcdac_jax.cli import main
from dcdac_jax.logs import trailing_mean, window_chunks
from dcdac_jax.sweep import parse_grid, plan

BASE = ["--scenario", "1v1", "--sim", "calibrated",
        "--algo", "impala", "--env-steps", "128", "--seeds", "2", "--eval-episodes", "8",
        "--quiet", "--set", "num_lanes=8", "--set", "num_workers=2", "--set", "rollout_len=4",
        "--set", "hidden=[16]", "--set", "updates_per_chunk=2"]  # fmt: skip
GRID = ["--grid", "lr=0.001,0.003"]


def read_rows(out):
    with open(out / "results.csv") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "s"
    main(["sweep", *BASE, *GRID, "--out", str(out)])
    return out


@pytest.mark.slow
def test_sweep_writes_every_run_and_the_results(swept):
    rows = read_rows(swept)
    assert [(r["variant"], r["seed"]) for r in rows] == [("lr0.001", "0"), ("lr0.001", "1"), ("lr0.003", "0"),
                                                         ("lr0.003", "1")]  # fmt: skip
    for r in rows:
        cfg = json.loads((swept / "runs" / f"{r['variant']}-s{r['seed']}" / "config.json").read_text())
        assert cfg["lr"] == float(r["lr"]) and cfg["seed"] == int(r["seed"]) and cfg["num_lanes"] == 8
        assert int(r["env_steps"]) == 128 and int(r["episodes"]) == 8
        assert float(r["ci95_low"]) <= float(r["goal_rate"]) <= float(r["ci95_high"])
    res = json.loads((swept / "results.json").read_text())
    assert res["demonstrator"]["policy"] == "scripted" and len(res["runs"]) == 4 and res["left_alone"] == []
    md = (swept / "results.md").read_text()
    assert "| lr0.001 |" in md and "| lr0.003 |" in md and "+-" in md and "Demonstrator (scripted)" in md
    assert (swept / "results.png").stat().st_size > 0
    # seeds differ, variants differ: the runs are really distinct
    a = (swept / "runs" / "lr0.001-s0" / "metrics.csv").read_text()
    assert a != (swept / "runs" / "lr0.001-s1" / "metrics.csv").read_text()


@pytest.mark.slow
def test_killed_sweep_continues_and_keeps_finished_runs(swept, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(swept, out)
    # a kill in the middle of the last run: its evaluation and its last chunk are gone
    victim = out / "runs" / "lr0.003-s1"
    (victim / "eval.json").unlink()
    lines = (victim / "metrics.csv").read_text().splitlines()
    (victim / "metrics.csv").write_text("\n".join(lines[:-1]) + "\n")
    shutil.rmtree(victim / "checkpoints" / "2")
    stamps = {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("*.csv") if "lr0.003-s1" not in str(p)}
    time.sleep(0.01)
    main(["sweep", *BASE, *GRID, "--out", str(out)])
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps  # finished runs were not retrained
    before, after = read_rows(swept), read_rows(out)
    for b, a in zip(before, after):
        assert (b["variant"], b["seed"], b["goal_rate"], b["env_steps"]) == (a["variant"], a["seed"], a["goal_rate"],
                                                                            a["env_steps"])  # fmt: skip


@pytest.mark.slow
def test_a_run_trained_elsewhere_is_evaluated_the_sweeps_way_not_retrained(swept, tmp_path):
    """A run directory that ``dcdac train`` finished (its own evaluation: other episodes, the
    demonstrator beside) is evaluated again as the sweep evaluates, with the sweep's key."""
    out = tmp_path / "trained"
    shutil.copytree(swept, out)
    run = out / "runs" / "lr0.001-s1"
    own = {"policy": f"trained:{run}", "episodes": 1000, "goal_rate": 0.999, "ci95_low": 0.99, "ci95_high": 1.0,
           "demonstrator": {"policy": "scripted", "episodes": 1000}}  # fmt: skip
    (run / "eval.json").write_text(json.dumps(own))
    stamp = (run / "metrics.csv").stat().st_mtime_ns
    main(["sweep", *BASE, *GRID, "--out", str(out)])
    assert (run / "metrics.csv").stat().st_mtime_ns == stamp  # not retrained
    ev = json.loads((run / "eval.json").read_text())
    assert ev["policy"] == "lr0.001" and ev["episodes"] == 8 and "demonstrator" not in ev
    before = {(r["variant"], r["seed"]): r["goal_rate"] for r in read_rows(swept)}
    assert {(r["variant"], r["seed"]): r["goal_rate"] for r in read_rows(out)} == before  # the same key and episodes


@pytest.mark.slow
def test_a_run_with_another_config_is_named_and_left_alone(swept, tmp_path):
    out = tmp_path / "other"
    shutil.copytree(swept, out)
    cfg_path = out / "runs" / "lr0.001-s1" / "config.json"
    cfg = json.loads(cfg_path.read_text())
    cfg["c_e"] = 0.5
    cfg_path.write_text(json.dumps(cfg))
    main(["sweep", *BASE, *GRID, "--out", str(out)])
    res = json.loads((out / "results.json").read_text())
    assert res["left_alone"] == [str(out / "runs" / "lr0.001-s1")]
    assert [(r["variant"], r["seed"]) for r in res["runs"]] == [("lr0.001", 0), ("lr0.003", 0), ("lr0.003", 1)]
    assert "Left alone" in (out / "results.md").read_text()


@pytest.mark.slow
def test_a_sweep_written_before_a_config_field_was_added_is_the_same_sweep(swept, tmp_path):
    """A ``sweep.json`` (and run ``config.json``) that lacks a field added since (``c_e_off``) is
    the same sweep, not "another sweep": nothing is retrained; a different value still is another."""
    out = tmp_path / "older"
    shutil.copytree(swept, out)
    spec = json.loads((out / "sweep.json").read_text())
    assert "c_e_off" in spec["base"]
    del spec["base"]["c_e_off"]
    (out / "sweep.json").write_text(json.dumps(spec))
    for cfg_path in (out / "runs").glob("*/config.json"):
        cfg = json.loads(cfg_path.read_text())
        del cfg["c_e_off"]
        cfg_path.write_text(json.dumps(cfg))
    stamps = {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("*.csv")}
    main(["sweep", *BASE, *GRID, "--out", str(out)])
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps
    assert read_rows(out) == [dict(r, run_dir=r["run_dir"].replace(str(swept), str(out))) for r in read_rows(swept)]
    spec["base"]["c_e"] = 0.5
    (out / "sweep.json").write_text(json.dumps(spec))
    with pytest.raises(SystemExit) as e:
        main(["sweep", *BASE, *GRID, "--out", str(out)])
    assert "holds another sweep" in str(e.value.code)


@pytest.mark.parametrize("grid, match", [
    (["--grid", "bogus=1,2"], "no field 'bogus'"),
    (["--grid", "lr=fast,0.1"], r"TrainConfig\.lr: must be a finite number"),
    (["--grid", "beta.patience=1.5,2"], r"BetaConfig\.patience must be an integer"),
    (["--grid", "seed=1,2"], "use --seeds"),
    (["--grid", "lr"], "expected KEY=V1,V2"),
    (["--grid", "lr=0.1,0.1"], "repeated values"),
])  # fmt: skip
def test_bad_grid_stops_before_anything_compiles(grid, match, tmp_path):
    t0 = time.perf_counter()
    with pytest.raises(SystemExit) as e:
        main(["sweep", *BASE, *grid, "--out", str(tmp_path / "x")])
    assert __import__("re").search(match, str(e.value.code)), e.value.code
    assert time.perf_counter() - t0 < 5 and not (tmp_path / "x").exists()


def test_parse_grid_keeps_json_lists_whole():
    assert parse_grid(["hidden=[64,64],[128]", "beta.schedule=fixed,plateau"]) == {
        "hidden": [[64, 64], [128]],
        "beta.schedule": ["fixed", "plateau"],
    }
    sweep = plan("o", "2v2", "dcdac", 40960, ["beta.beta0=0,0.5", "hidden=[32],[64]"], ["beta.schedule=fixed"], 1)
    assert [v[0] for v in sweep.variants] == ["beta00-hidden[32]", "beta00-hidden[64]", "beta00.5-hidden[32]",
                                              "beta00.5-hidden[64]"]  # fmt: skip
    assert sweep.variants[2][2].beta.beta0 == 0.5 and sweep.variants[3][2].hidden == (64,)


def test_trailing_mean_hand_cases():
    np.testing.assert_allclose(trailing_mean(np.array([0.0, 1.0, 2.0, 3.0]), 2), [0.0, 0.5, 1.5, 2.5])
    np.testing.assert_allclose(trailing_mean(np.array([4.0, 2.0, 0.0]), 5), [4.0, 3.0, 2.0])
    s = trailing_mean(np.array([np.nan, 1.0, np.nan, 3.0]), 2)
    assert np.isnan(s[0]) and s[1] == 1.0 and s[2] == 1.0 and s[3] == 3.0


def test_window_chunks_counts_chunks_in_a_step_window():
    steps = 40960 * np.arange(1, 200)
    assert window_chunks(steps, 0.5e6) == 12  # 500,000 / 40,960 = 12.2
    assert window_chunks(steps, 1000) == 1  # never fewer than one chunk
    assert window_chunks(np.array([81920.0]), 163840) == 2  # one row: its own env steps per chunk
    # a 1M-step window read at the last chunk: the mean over the last 24 chunks' rates
    rates = np.linspace(0.0, 1.0, len(steps))
    assert trailing_mean(rates, window_chunks(steps, 1e6))[-1] == np.mean(rates[-24:])


def test_named_variants_cross_the_grid_and_bad_names_stop(tmp_path):
    sweep = plan("o", "2v5", "dcdac", 40960, ["lr=0.001,0.002"], [], 1,
                 named={"fixed": ["beta.schedule=fixed"], "imp": ["algo=impala"]})  # fmt: skip
    assert [v[0] for v in sweep.variants] == ["fixed-lr0.001", "fixed-lr0.002", "imp-lr0.001", "imp-lr0.002"]
    assert sweep.variants[0][2].beta.schedule == "fixed" and sweep.variants[3][2].algo == "impala"
    assert sweep.variants[3][2].lr == 0.002 and sweep.spec()["variants"]["imp"] == ["algo=impala"]
    sweep_report.write_results(tmp_path, sweep, {"runs": [], "demonstrator": {"goal_rate": 0.1, "ci95_low": 0.05,
                             "ci95_high": 0.15, "episodes": 10}, "left_alone": []})  # fmt: skip
    md = (tmp_path / "results.md").read_text()
    assert "Variants: fixed (beta.schedule=fixed); imp (algo=impala)" in md and "| imp-lr0.002 | - | not run |" in md
    with pytest.raises(ValueError, match="variant name .a b.: it names a directory"):
        plan("o", "2v5", "dcdac", 40960, [], [], 1, named={"a b": []})
    with pytest.raises(ValueError, match="lr is also in the grid"):
        plan("o", "2v5", "dcdac", 40960, ["lr=0.1,0.2"], [], 1, named={"x": ["lr=0.3"]})
    with pytest.raises(ValueError, match=r"variant x: .*lr"):
        plan("o", "2v5", "dcdac", 40960, [], [], 1, named={"x": ["lr=fast"]})


def test_a_sweep_may_grow_named_variants_but_not_change_or_drop_one():
    def spec(named):
        return json.loads(json.dumps(plan("o", "2v5", "dcdac", 40960, [], [], 2, named=named).spec()))

    two = {"fixed": ["beta.schedule=fixed"], "imp": ["algo=impala"]}
    stored = spec(two)
    same_spec = sweep_mod._same_spec
    assert same_spec(stored, plan("o", "2v5", "dcdac", 40960, [], [], 2, named=two))
    grown = dict(two, ppo=["algo=dcdac-ppo"])  # a method added: the stored runs stay the sweep's
    assert same_spec(stored, plan("o", "2v5", "dcdac", 40960, [], [], 2, named=grown))
    changed = dict(two, imp=["algo=bc"])
    assert not same_spec(stored, plan("o", "2v5", "dcdac", 40960, [], [], 2, named=changed))
    assert not same_spec(stored, plan("o", "2v5", "dcdac", 40960, [], [], 2, named={"fixed": two["fixed"]}))
    assert not same_spec(stored, plan("o", "2v5", "dcdac", 40960, [], [], 3, named=grown))  # seeds differ
    assert not same_spec(stored, plan("o", "2v5", "dcdac", 40960, [], [], 2))  # no named variants


@pytest.mark.slow
def test_only_trains_the_named_variants_and_lists_the_rest_pending(swept, tmp_path):
    out = tmp_path / "partial"
    shutil.copytree(swept, out)
    for seed in (0, 1):
        shutil.rmtree(out / "runs" / f"lr0.003-s{seed}")
    sets = [BASE[i + 1] for i in range(len(BASE)) if BASE[i] == "--set"]
    sweep = plan(out, "1v1", "impala", 128, ["lr=0.001,0.003"], sets, 2)
    stamps = {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("metrics.csv")}
    res = sweep_mod.run_sweep(sweep, eval_episodes=8, only={"lr0.001"})
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps  # finished runs are reported, not retrained
    assert res["pending"] == [str(out / "runs" / "lr0.003-s0"), str(out / "runs" / "lr0.003-s1")]
    assert [(r["variant"], r["seed"]) for r in res["runs"]] == [("lr0.001", 0), ("lr0.001", 1)]
    md = (out / "results.md").read_text()
    assert "| lr0.003 | - | not run |" in md and "Not trained yet (2 runs" in md
    res = sweep_mod.run_sweep(sweep, eval_episodes=8, only={"lr0.003"})  # trains them now, as the full sweep would
    assert res["pending"] == []
    key = lambda r: (r["variant"], r["seed"], r["goal_rate"], r["env_steps"])  # noqa: E731
    assert [key(r) for r in read_rows(out)] == [key(r) for r in read_rows(swept)]
