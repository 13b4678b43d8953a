"""experiments/hfo/yardstick.py: HFO's end-of-run statistics read from a recorded real run."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
_spec = importlib.util.spec_from_file_location("yardstick", ROOT / "experiments" / "hfo" / "yardstick.py")
assert _spec is not None and _spec.loader is not None
yardstick = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(yardstick)

# bin/HFO --headless --no-logging --offense-npcs=1 --defense-npcs=1 --trials=5 --seed=3 (HFO b8b2a1d)
RECORDED = (ROOT / "tests" / "fixtures" / "hfo_1v1_5_trials.txt").read_text()


def test_recorded_hfo_statistics_are_read():
    s = yardstick.parse_stats(RECORDED)
    assert s == {"trials": 5, "GOAL": 4, "CAPTURED_BY_DEFENSE": 1, "OUT_OF_BOUNDS": 0, "OUT_OF_TIME": 0,
                 "total_frames": 414}  # fmt: skip
    # the per-trial lines agree with the summary
    ends = [ln.split()[-1].split("-")[0] for ln in RECORDED.splitlines() if ln.startswith("EndOfTrial")]
    assert len(ends) == 5 and ends.count("GOAL") == 4 and ends.count("CAPTURED_BY_DEFENSE") == 1


def test_missing_statistics_name_the_line():
    with pytest.raises(ValueError, match="'GOAL'"):
        yardstick.parse_stats(RECORDED.replace("Goals", "Goalz"))
