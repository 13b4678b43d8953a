"""dcdac_jax.hfo.server and the report helpers of dcdac_jax.hfo.play, without a server: HFO's
statistics read from a recorded real run, the command line, the tables."""

from __future__ import annotations

from pathlib import Path

import pytest

from dcdac_jax.hfo.play import outcome_cells, record_path, transfer_markdown, yardstick_markdown
from dcdac_jax.hfo.server import OUTCOMES, parse_stats, recorded_command, server_command

ROOT = Path(__file__).parents[2]
# bin/HFO --headless --no-logging --offense-npcs=1 --defense-npcs=1 --trials=5 --seed=3 (HFO b8b2a1d)
RECORDED = (ROOT / "tests" / "fixtures" / "hfo_1v1_5_trials.txt").read_text()


def test_recorded_hfo_statistics_are_read():
    s = parse_stats(RECORDED)
    assert s == {"trials": 5, "GOAL": 4, "CAPTURED_BY_DEFENSE": 1, "OUT_OF_BOUNDS": 0, "OUT_OF_TIME": 0,
                 "total_frames": 414}  # fmt: skip
    # the per-trial lines agree with the summary
    ends = [ln.split()[-1].split("-")[0] for ln in RECORDED.splitlines() if ln.startswith("EndOfTrial")]
    assert len(ends) == 5 and ends.count("GOAL") == 4 and ends.count("CAPTURED_BY_DEFENSE") == 1


def test_missing_statistics_name_the_line():
    with pytest.raises(ValueError, match="'GOAL'"):
        parse_stats(RECORDED.replace("Goals", "Goalz"))


def test_the_server_command_has_the_simulators_trial_clock_and_records_no_machine_path(tmp_path):
    cmd, env = server_command(tmp_path / "hfo", "/opt/venv/bin/python", "--offense-agents=2", 2, 300, 7, 6123,
                              True, tmp_path / "logs")  # fmt: skip
    assert cmd[:3] == ["/opt/venv/bin/python", str(tmp_path / "hfo" / "bin" / "HFO"), "--headless"]
    for flag in ("--frames-per-trial=500", "--untouched-time=100", "--defense-npcs=2", "--trials=300",
                 "--seed=7", "--port=6123", "--fullstate", "--offense-agents=2"):  # fmt: skip
        assert flag in cmd
    assert env["PATH"].startswith("/opt/venv/bin:")  # bin/HFO's own Python children find HFO's venv
    rec = recorded_command(cmd)
    assert rec.startswith("bin/HFO --headless --log-dir=DIR/ ") and str(tmp_path) not in rec
    assert "--no-logging" in server_command(tmp_path, "python", "--offense-npcs=1", 1, 5, 1, 6000, False)[0]


def test_recordings_of_later_agents_sit_beside_agent_0s():
    assert record_path(Path("/r/rec.npz"), 0) == Path("/r/rec.npz")
    assert record_path(Path("/r/rec.npz"), 2) == Path("/r/rec-agent2.npz")


def test_tables_show_the_outcomes_and_the_simulated_rate():
    row = {"policy": "pretrained:2v2", "scenario": "2v2", "fullstate": False, "episodes": 10, "goal_rate": 0.3,
           "ci95": [0.108, 0.603], "outcomes": dict(zip(OUTCOMES, (3, 5, 1, 1), strict=True)),
           "mean_length": 81.25}  # fmt: skip
    assert outcome_cells(row) == "10 | 0.300 (0.108-0.603) | 5 | 1 | 1 | 81.2 |"
    doc = {"runs": [row], "simulated": {"pretrained:2v2": {"goal_rate": 0.75, "ci95_low": 0.7, "ci95_high": 0.8}}}
    line = transfer_markdown(doc).splitlines()[2]
    assert line.startswith("| pretrained:2v2 | 2v2 | 0.750 (0.700-0.800) | hfo | no | 10 | 0.300")
    assert yardstick_markdown([row]).splitlines()[2] == "| 2v2 | no | " + outcome_cells(row)
