"""experiments/paper.py's report path on synthetic finished runs (no training): which runs it
gathers, the mean +- sample std it writes, the merged metrics CSV and the smoothing of the curves."""

import csv
import dataclasses
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

_spec = importlib.util.spec_from_file_location("paper", Path(__file__).parents[1] / "experiments" / "paper.py")
paper = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(paper)


def test_smooth_hand_case():
    np.testing.assert_allclose(paper.smooth(np.array([0.0, 1.0, 2.0, 3.0]), 2), [0.0, 0.5, 1.5, 2.5])
    np.testing.assert_allclose(paper.smooth(np.array([4.0, 2.0, 0.0]), 5), [4.0, 3.0, 2.0])
    s = paper.smooth(np.array([np.nan, 1.0, np.nan, 3.0]), 2)
    assert np.isnan(s[0]) and s[1] == 1.0 and s[2] == 1.0 and s[3] == 3.0


def test_std_is_the_sample_std():
    assert paper.std([0.5]) == 0.0
    # [0.2, 0.4]: mean 0.3, squared deviations 0.01 + 0.01, / (2 - 1) -> sqrt(0.02)
    assert paper.std([0.2, 0.4]) == pytest.approx(np.sqrt(0.02))


def _fake_run(out, name, seed, goal_rates, eval_rate, extra_field=None, dirname=None, **config_changes):
    d = out / "runs" / (dirname or f"{paper.slug(name)}-s{seed}")
    d.mkdir(parents=True)
    fields = ["env_steps", "iteration", "goal_rate"] + ([extra_field] if extra_field else [])
    with (d / "metrics.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        for i, g in enumerate(goal_rates):
            w.writerow(
                {"env_steps": 40960 * (i + 1), "iteration": 40960 * (i + 1) / 3000, "goal_rate": g}
                | ({extra_field: 1.0} if extra_field else {})
            )
    cfg = dataclasses.replace(paper.run_config("fig5", name, seed, 2000), **config_changes)
    (d / "config.json").write_text(json.dumps(cfg.to_dict()))
    (d / "eval.json").write_text(
        json.dumps(
            {"goal_rate": eval_rate, "episodes": 2000, "ci95_low": eval_rate - 0.02, "ci95_high": eval_rate + 0.02}
        )
    )
    return d


def test_report_gathers_every_finished_run(tmp_path):
    out = tmp_path / "fig5"
    out.mkdir()
    (out / "demonstrator.json").write_text(
        json.dumps({"goal_rate": 0.5, "ci95_low": 0.48, "ci95_high": 0.52, "episodes": 2000})
    )
    _fake_run(out, "dcdac", 0, [0.1] * 10, 0.55)
    _fake_run(out, "dcdac", 10, [0.2] * 10, 0.58)  # seed 10 sorts after 2 by number, not as text
    _fake_run(out, "dcdac", 2, [0.3] * 10, 0.61)
    _fake_run(out, "dcdac", 0, [0.9] * 10, 0.99, dirname="dcdac-s0-old")  # not a run name: ignored
    _fake_run(out, "dcdac-paper", 0, [0.0] * 9 + [1.0], 0.25, extra_field="loss_demo")
    _fake_run(out, "impala", 0, [0.5] * 10, 0.5, lr=1e-3)  # another configuration: left out, named
    (out / "runs" / "ippo-s0").mkdir()  # unfinished (no eval.json): left out of the report
    logged = []
    # seeds=range(1) and report_only: nothing trained, but seeds 2 and 10 are still reported
    results = paper.run_all("fig5", out, range(1), 2000, 10, report_only=True, log=logged.append)
    assert set(results) == {"demonstrator", "dcdac", "dcdac-paper"}
    assert [Path(r["run_dir"]).name for r in results["dcdac"]] == ["dcdac-s0", "dcdac-s2", "dcdac-s10"]
    assert len(logged) == 1 and "impala-s0" in logged[0] and "lr=0.001" in logged[0]
    assert not (out / "demos.npz").exists()  # report-only collects nothing
    paper.write_outputs("fig5", out, results, 2000)
    md = (out / "results.md").read_text()
    ev = np.array([0.55, 0.61, 0.58])
    assert (
        f"| dcdac | 3 | 0.200 +- 0.100 | {ev.mean():.3f} +- {ev.std(ddof=1):.3f} | 2000 | "
        "0.550 (0.530-0.570), 0.610 (0.590-0.630), 0.580 (0.560-0.600) |"
    ) in md  # seed order 0, 2, 10
    # last 10% of 10 chunks = the last chunk
    assert "| dcdac-paper | 1 | 1.000 | 0.250 | 2000 | 0.250 (0.230-0.270) |" in md  # one seed: no spread
    for name in ("impala", "bc", "ippo", "dcdac-fixed"):
        assert f"| {name} | 0 | not run | not run | - | - |" in md
    assert "0.500 (95% CI 0.480-0.520)" in md
    with (out / "metrics.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 40 and {r["method"] for r in rows} == {"dcdac", "dcdac-paper"}
    assert rows[0].keys() >= {"method", "seed", "goal_rate", "loss_demo"}  # union of the runs' fields
    assert sorted({r["seed"] for r in rows if r["method"] == "dcdac"}) == ["0", "10", "2"]
    assert (out / "fig5.png").stat().st_size > 10_000
    res = json.loads((out / "results.json").read_text())
    assert [r["goal_rate"] for r in res["dcdac"]] == [0.55, 0.61, 0.58]


def test_report_without_finished_runs_says_so(tmp_path):
    out = tmp_path / "fig7"
    out.mkdir()
    (out / "demonstrator.json").write_text(
        json.dumps({"goal_rate": 0.1, "ci95_low": 0.09, "ci95_high": 0.12, "episodes": 2000})
    )
    results = paper.run_all("fig7", out, range(1), 2000, 10, report_only=True, log=lambda *a: None)
    with pytest.raises(SystemExit, match="no finished runs"):
        paper.write_outputs("fig7", out, results, 2000)
