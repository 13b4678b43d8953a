"""experiments/lag_table.py: the lag x passes x correction rows read from run directories, checked
on hand-made runs whose crossing points are worked out by hand."""

import importlib.util
import json
from pathlib import Path

import pytest

from dcdac_jax.files import write_csv, write_json
from dcdac_jax.learn.config import TrainConfig
from dcdac_jax.run_dir import write_run

_spec = importlib.util.spec_from_file_location("lag_table", Path(__file__).parents[1] / "experiments" / "lag_table.py")
lag_table = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(lag_table)


def make_run(path: Path, cfg: TrainConfig, goal, beta, ev=None, extra=None) -> Path:
    write_run(path, cfg, None)
    extra = extra or {}
    rows = [dict(env_steps=(i + 1) * 250_000, goal_rate=g, beta=b, **{k: v[i] for k, v in extra.items()})
            for i, (g, b) in enumerate(zip(goal, beta))]  # fmt: skip
    write_csv(path / "metrics.csv", rows, ["env_steps", "goal_rate", "beta", *extra])
    if ev is not None:
        write_json(path / "eval.json", ev)
    return path


def test_rows_are_worked_out_from_the_metrics(tmp_path):
    demo = lag_table.demonstrator_rate("2v2")
    assert demo == json.loads((lag_table.CALIBRATION / "scripted-2v2.json").read_text())["goal_rate"]
    # 5-chunk window (fewer at the start): [0, 0, 0, 0, 4d, 4d, 4d] -> means 0, 0, 0, 0, 0.8d, 1.6d, 2.4d
    goal = [0, 0, 0, 0, 4 * demo, 4 * demo, 4 * demo]
    cfg = TrainConfig(algo="dcdac-appo", num_workers=4, policy_lag=4, ppo_epochs=2, lag_correction=False)
    # the lag's log-ratio: 0.4 for the 4 chunks up to 1M steps, then 0.1; the passes' own ratio
    # (mean_abs_log_rho of a PPO learner) is not the lag and is not read
    lag = dict(lag_abs_log_rho=[0.4] * 4 + [0.1] * 3, lag_clipped_rho=[0.5] * 4 + [1.0] * 3, mean_abs_log_rho=[9.0] * 7)
    run = make_run(tmp_path / "a", cfg, goal, [0.1, 0.1, 0.1, 0, 0, 0, 0],
                   dict(goal_rate=0.75, ci95_low=0.7, ci95_high=0.8, episodes=2000), lag)  # fmt: skip
    s = lag_table.summarise(run)
    assert s["lags"] == (0, 1, 2, 3) and s["passes"] == "2 x 4" and s["correction"] == "none (rho = 1)"
    assert s["passed_at"] == 6 * 250_000  # the window's mean first exceeds d at 1.6d, chunk 6
    assert s["at_05M"] == 0.0 and s["at_1M"] == 0.0 and s["end"] == pytest.approx(2.4 * demo)
    assert s["beta_off"] == 4 * 250_000 and s["eval"] == (0.75, 0.7, 0.8, 2000)
    assert s["log_rho_1M"] == pytest.approx(0.4) and s["log_rho"] == pytest.approx((4 * 0.4 + 3 * 0.1) / 7)
    assert s["clipped_rho"] == pytest.approx((4 * 0.5 + 3) / 7)
    single_run = make_run(tmp_path / "b", TrainConfig(algo="dcdac"), [0.0] * 3, [0.1] * 3, None,
                          dict(mean_abs_log_rho=[0.2, 0.2, 0.5]))  # fmt: skip
    single = lag_table.summarise(single_run)
    assert (single["passes"], single["correction"], single["passed_at"], single["eval"]) == ("1", "V-trace", None, None)
    assert single["log_rho"] == pytest.approx(0.3) and single["clipped_rho"] is None  # a single step: its own ratio
    ppo = lag_table.summarise(make_run(tmp_path / "c", TrainConfig(algo="dcdac-ppo"), [0.0], [0.1]))
    assert (ppo["lags"], ppo["correction"], ppo["passes"]) == ((0, 0, 0, 0), "- (on-policy)", "4 x 4")
    lines = lag_table.table([s, single])
    assert lines[2].startswith("| a | 2v2 | dcdac-appo | 0 | 0, 1, 2, 3 | 2 x 4 | none (rho = 1) | 1.50M")
    assert lines[2].endswith("| 1.00M | 0.400, 0.271 | 0.714 | 0.750 (0.700-0.800) |")
    assert lines[3].endswith("| - | 0.300, 0.300 | - | - |")  # all three chunks within 1M


def test_run_folders_are_found_one_level_down_and_an_empty_one_is_an_error(tmp_path):
    make_run(tmp_path / "runs" / "x", TrainConfig(), [0.1], [0.1])
    make_run(tmp_path / "runs" / "y", TrainConfig(), [0.1], [0.1])
    assert [p.name for p in lag_table.run_dirs([tmp_path / "runs"])] == ["x", "y"]
    assert lag_table.run_dirs([tmp_path / "runs" / "y"]) == [tmp_path / "runs" / "y"]
    with pytest.raises(SystemExit, match="no run directory"):
        lag_table.run_dirs([tmp_path / "nothing"])
