"""experiments/switch_off.py: runs aligned at the switch, and the rates around it, on hand-made runs."""

import csv
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

_spec = importlib.util.spec_from_file_location(
    "switch_off", Path(__file__).parents[1] / "experiments" / "switch_off.py"
)
switch_off = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(switch_off)  # type: ignore[union-attr]

STEP = 100_000  # env steps per chunk of the hand-made run


def make_run(path: Path, betas, goals, episodes, evaluated=True):
    path.mkdir(parents=True)
    with (path / "metrics.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["env_steps", "beta", "goal_rate", "entropy"])
        w.writeheader()
        for i, (b, g, e) in enumerate(zip(betas, goals, episodes, strict=True)):
            w.writerow(dict(env_steps=(i + 1) * STEP, beta=b, goal_rate=g / e, entropy=0.1 + 0.01 * i))
    if evaluated:
        (path / "eval.json").write_text(json.dumps(dict(goal_rate=0.5, episodes=2000)))
    return path


def test_rates_around_the_switch_by_hand(tmp_path):
    # 40 chunks of 0.1M steps; beta 0 from chunk 20 (2.0M steps, its end is the first with beta 0)
    n = 40
    betas = [0.1] * 19 + [0.0] * (n - 19)
    goals = [3] * 19 + [1] * (n - 19)
    r = switch_off.load(make_run(tmp_path / "run", betas, goals, [10] * n))
    assert r["off"] == 20 * STEP
    # the 1M steps before: chunks ending at 1.1M .. 2.0M: nine of 3/10 and the switch chunk 1/10
    before, after = switch_off.windowed(r, "goal_rate", 1e6, [r["off"], r["off"] + 1e6])
    assert before == pytest.approx((9 * 0.3 + 0.1) / 10) and after == pytest.approx(0.1)
    # a window read between chunk ends takes the last chunk ended: 2.05M -> the chunk ending at 2.0M
    assert switch_off.windowed(r, "goal_rate", 1e6, [r["off"] + 5e4])[0] == pytest.approx(before)
    x, y = switch_off.windows(r, "goal_rate")
    assert np.allclose(np.diff(x), 0.5) and x[0] == pytest.approx(-1.75)  # centres, in M steps since the switch
    assert y[0] == pytest.approx(0.3) and y[-1] == pytest.approx(0.1)
    _, ent = switch_off.windows(r, "entropy")
    assert ent[0] == pytest.approx(np.mean([0.1 + 0.01 * i for i in range(5)]))


def test_unfinished_or_never_switched_runs_are_left_out(tmp_path):
    assert switch_off.load(tmp_path / "absent") is None
    assert switch_off.load(make_run(tmp_path / "running", [0.0] * 5, [1] * 5, [10] * 5, evaluated=False)) is None
    assert switch_off.load(make_run(tmp_path / "kept", [0.1] * 5, [1] * 5, [10] * 5)) is None
