"""experiments/paper.py: each figure is a sweep of named methods (validated plans, seed-major,
the settings each method claims) and Table 2 is read from the sweeps' results (no training)."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

_spec = importlib.util.spec_from_file_location("paper", Path(__file__).parents[1] / "experiments" / "paper.py")
paper = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(paper)


@pytest.mark.parametrize("exp", ["fig5", "fig6", "fig7"])
def test_every_figure_is_a_valid_seed_major_sweep(exp, tmp_path):
    sweep = paper.paper_sweep(exp, tmp_path / exp, 2, 10)
    runs = list(sweep.runs())
    names = list(paper.methods(exp))
    assert [(n, s) for n, s, _, _ in runs] == [(n, s) for s in range(2) for n in names]  # seed-major
    for _, seed, _, cfg in runs:
        assert cfg.scenario == paper.PAPER[exp]["scenario"] and cfg.seed == seed and cfg.env_steps == 30_000
    assert not (tmp_path / exp).exists()  # planning writes nothing


def test_methods_carry_their_settings(tmp_path):
    cfgs = {n: c for n, s, _, c in paper.paper_sweep("fig5", tmp_path, 1, 10).runs()}
    kept = ["beta.schedule=fixed", "lr_off=null", "lr_schedule=constant", "vtrace_lambda=1.0"]  # as first run
    assert cfgs["dcdac"] == paper.plan("x", "2v2", "dcdac", 30_000, [], kept, 1).base  # V-trace, beta kept
    assert cfgs["dcdac-ppo"] == paper.plan("x", "2v2", "dcdac-ppo", 30_000, [], kept, 1).base  # beta kept
    ppo_adaptive = ["beta.schedule=plateau", "lr_schedule=constant", "vtrace_lambda=1.0"]  # a quarter, held
    assert cfgs["dcdac-ppo-adaptive"] == paper.plan("x", "2v2", "dcdac-ppo", 30_000, [], ppo_adaptive, 1).base
    assert cfgs["dcdac-appo-adaptive"] == paper.plan("x", "2v2", None, 30_000, [], [], 1).base  # the defaults
    assert [cfgs[m].algo for m in ("impala", "bc", "ippo")] == ["impala", "bc", "ippo"]
    p = cfgs["dcdac-paper"]
    assert (p.lr, p.demo_advantage, p.beta.schedule, p.beta.patience) == (6e-4, "return_minus_value", "plateau", 10)
    assert (p.beta.gate, p.share_params, p.c_e, p.lr_schedule) == ("none", False, 0.01, "constant")
    assert p.env_overrides == {} and cfgs["dcdac"].env_overrides == {"reward_goal_teammate": 5.0}  # HFO's / team
    assert all(cfgs[m].env_overrides == cfgs["dcdac"].env_overrides for m in ("impala", "bc", "ippo"))
    assert cfgs["dcdac"].beta.schedule == "fixed" and cfgs["dcdac"].beta.beta0 == 0.1
    assert cfgs["dcdac-adaptive"].beta.schedule == "plateau" and cfgs["dcdac-adaptive"].beta.gate == "demonstrator"
    f7 = {n: c for n, s, _, c in paper.paper_sweep("fig7", tmp_path, 1, 10).runs()}
    assert f7["beta0"].algo == "impala" and [f7[f"beta0.{b}"].beta.beta0 for b in (1, 2, 5)] == [0.1, 0.2, 0.5]
    assert f7["plateau-sample"].demo_mode == "sample" and f7["smooth"].beta.schedule == "smooth"
    assert f7["plateau"].beta.gate == "none" and f7["adaptive"].beta.gate == "demonstrator"  # the paper's rule, ours
    assert f7["beta0.1"] == paper.plan("x", "2v5", "dcdac", 30_000, [], kept, 1).base  # V-trace, beta kept
    assert f7["dcdac-ppo"] == paper.plan("x", "2v5", "dcdac-ppo", 30_000, [], kept, 1).base  # beta kept
    assert f7["dcdac-ppo-adaptive"] == paper.plan("x", "2v5", "dcdac-ppo", 30_000, [], ppo_adaptive, 1).base
    assert f7["dcdac-appo-adaptive"] == paper.plan("x", "2v5", None, 30_000, [], [], 1).base  # the defaults
    f6 = {n: c for n, s, _, c in paper.paper_sweep("fig6", tmp_path, 1, 10).runs()}
    assert f6["dcdac-appo-adaptive"] == paper.plan("x", "4v5", None, 30_000, [], [], 1).base  # 4v5's defaults
    assert (f6["dcdac-appo-adaptive"].lr_schedule, f6["dcdac-appo-adaptive"].lr_off) == ("linear", None)
    assert f6["dcdac"] == paper.plan("x", "4v5", "dcdac", 30_000, [], kept, 1).base
    for algo in ("dcdac-appo", "dcdac-ppo"):
        adaptive = cfgs[f"{algo}-adaptive"]
        assert (adaptive.algo, adaptive.beta.schedule, adaptive.beta.gate) == (algo, "plateau", "demonstrator")
        assert (adaptive.lr, adaptive.lr_off) == (2e-3, 5e-4)  # a quarter once beta is 0
    assert cfgs["dcdac-appo-adaptive"].worker_lags == (0, 1, 0, 1)  # lagged workers
    adaptive_names = ("dcdac-ppo-adaptive", "dcdac-appo-adaptive")
    others = [c for figure in (cfgs, f7) for n, c in figure.items() if n not in adaptive_names]
    assert all(c.lr_off is None for c in others)  # the figures' other methods: one learning rate, as they were run


def test_table2_reads_the_sweeps_results(tmp_path):
    fig5 = tmp_path / "fig5"
    fig5.mkdir()
    runs = [{"variant": "dcdac", "seed": s, "goal_rate": g} for s, g in enumerate([0.55, 0.61, 0.58])]
    runs.append({"variant": "impala", "seed": 0, "goal_rate": 0.9})  # not DCDAC: not in Table 2
    runs += [{"variant": "dcdac-ppo", "seed": s, "goal_rate": g} for s, g in enumerate([0.7, 0.66])]
    runs.append({"variant": "dcdac-ppo-adaptive", "seed": 0, "goal_rate": 0.64})
    runs += [{"variant": "dcdac-appo-adaptive", "seed": s, "goal_rate": g} for s, g in enumerate([0.74, 0.72])]
    (fig5 / "results.json").write_text(json.dumps({"demonstrator": {"goal_rate": 0.5}, "runs": runs}))
    lines = paper.table2(tmp_path)
    ev = np.array([0.55, 0.61, 0.58])
    pp = np.array([0.7, 0.66])
    ap = np.array([0.74, 0.72])
    assert lines[2] == (
        f"| 2v2 | 0.500 | {ap.mean():.3f} +- {ap.std(ddof=1):.3f} | 2 | 0.640 | 1 "
        f"| {pp.mean():.3f} +- {pp.std(ddof=1):.3f} | 2 | {ev.mean():.3f} +- {ev.std(ddof=1):.3f} | 3 | 0.520 | 0.630 |"
    )
    assert len(lines) == 3  # no fig6 results: no 4v5 row


@pytest.mark.parametrize("exp", ["fig5", "fig6", "fig7"])
def test_the_committed_runs_are_the_figures_runs(exp):
    # a change of the defaults must leave every committed figure run the plan's run (else
    # `paper.py` would leave it alone, or retrain it); checked on the committed config.json files
    from dcdac_jax.run_dir import continues_run, read_run
    from dcdac_jax.sweep import _same_spec

    out = Path(__file__).parents[1] / paper.FIGURES / exp
    sweep = paper.paper_sweep(exp, out, 3, paper.PAPER[exp]["iterations"])
    assert _same_spec(json.loads((out / "sweep.json").read_text()), sweep)
    found = 0
    for name, seed, _, cfg in sweep.runs():
        run = out / "runs" / f"{name}-s{seed}"
        saved, demos = read_run(run)
        assert continues_run(saved, cfg), run
        assert demos is not None or not cfg.uses_demo
        found += 1
    assert found == 3 * len(paper.methods(exp))


def test_every_results_folder_is_in_the_index():
    # experiments/results/README.md names every folder (ablation names may be written {2v2,4v5}-...)
    import re

    results = Path(__file__).parents[1] / "experiments" / "results"
    named = set()
    for token in re.findall(r"`([^`]+)`", (results / "README.md").read_text()):
        m = re.search(r"\{([^}]+)\}", token)
        alternatives = [token] if m is None else [token[: m.start()] + a + token[m.end() :] for a in m[1].split(",")]
        named.update(t.strip("/") for t in alternatives)
    for top in ("figures", "ablations", "departures", "benchmarks", "examples"):
        for entry in sorted((results / top).iterdir()):
            assert entry.name in named or f"{top}/{entry.name}" in named, f"{top}/{entry.name} is not in the index"
    tops = {p.name for p in results.iterdir()} - {"README.md"}
    assert all(f"{t}/" in (results / "README.md").read_text() for t in tops), tops
