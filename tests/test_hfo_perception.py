"""experiments/hfo/perception.py: recorded cycles matched to the server's, errors summarised."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).parents[1]
sys.path.insert(0, str(ROOT / "experiments" / "hfo"))
_spec = importlib.util.spec_from_file_location("perception", ROOT / "experiments" / "hfo" / "perception.py")
assert _spec is not None and _spec.loader is not None
perception = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(perception)


def test_match_cycles_finds_the_server_cycle_and_rejects_strangers():
    # the server's track: the agent walks along x, the ball 1 m ahead; the recording starts 3
    # server cycles late, its positions 0.1 m off, and one recorded cycle is nowhere near
    rng = np.random.default_rng(0)
    m = 60
    true_self = np.stack([np.arange(m) * 0.8 - 20.0, np.full(m, 5.0)], 1)
    true_ball = true_self + [1.0, 0.0]
    rec_idx = np.arange(3, 50)
    self_pos = true_self[rec_idx] + rng.uniform(-0.07, 0.07, (len(rec_idx), 2))
    ball_pos = true_ball[rec_idx] + rng.uniform(-0.07, 0.07, (len(rec_idx), 2))
    self_pos[10] = (30.0, -30.0)
    got = perception.match_cycles(self_pos, ball_pos, true_self, true_ball, window=20)
    want = rec_idx.copy()
    want[10] = -1
    np.testing.assert_array_equal(got, want)


def test_summarise_medians_by_defender_and_place():
    # goalie seen 0.5 m off 12 m away near goal, 2.0 m off 30 m away elsewhere; a field defender 1 m off
    rows = [(True, 12.0, 0.5, True), (True, 12.0, 0.5, True), (True, 30.0, 2.0, False), (False, 10.0, 1.0, True)]
    s = perception.summarise(rows)
    assert s["goalie, ball within 20 m of goal"]["error_median_m"] == pytest.approx(0.5)
    assert s["goalie, ball within 20 m of goal"]["sightings"] == 2
    assert s["goalie, all"]["error_median_m"] == pytest.approx(0.5)
    assert s["goalie, all"]["error_p90_m"] == pytest.approx(0.5 + 0.8 * 1.5)  # numpy's linear percentile
    assert s["field, all"]["error_per_metre_median"] == pytest.approx(0.1)
