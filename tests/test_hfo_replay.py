"""experiments/hfo/one_cycle.py on a recorded HFO run (tests/fixtures/hfo): the multi-cycle replay
of the defense agrees with the one-cycle check at one cycle, and its baseline is the distance
agent2d's defenders moved."""

import importlib.util
from pathlib import Path

import numpy as np

ROOT = Path(__file__).parents[1]
_spec = importlib.util.spec_from_file_location("one_cycle", ROOT / "experiments" / "hfo" / "one_cycle.py")
one_cycle = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(one_cycle)
REC = np.load(ROOT / "tests" / "fixtures" / "hfo" / "2v2_fullstate.npz")


def test_the_replay_at_one_cycle_is_the_one_cycle_check():
    err1, coast1, moved1 = one_cycle.defender_errors(REC)
    err, still = one_cycle.drift_errors(REC, [1, 3])
    assert set(err) == {("goalie", 1), ("goalie", 3), ("field", 1), ("field", 3)}
    ours = np.concatenate([err["goalie", 1], err["field", 1]])
    base = np.concatenate([still["goalie", 1], still["field", 1]])
    assert len(ours) == len(err1) > 50
    np.testing.assert_allclose(np.sort(ours), np.sort(err1), atol=1e-5)
    np.testing.assert_allclose(np.sort(base), np.sort(moved1), atol=1e-5)
    # three cycles on: fewer starts (a trial's last two cycles have no third), errors grown
    assert len(err["field", 3]) < len(err["field", 1])
    assert np.median(err["field", 3]) > np.median(err["field", 1])


def test_env_overrides_reach_the_replayed_simulator():
    err, still = one_cycle.drift_errors(REC, [3], {"defense_dash_power": 0.0})  # defenders that cannot dash
    # with no dash they coast: three cycles of decay from their real velocities, nearly standing still
    # next to agent2d's moving defenders
    assert np.median(err["field", 3]) > 0.8 * np.median(still["field", 3])
