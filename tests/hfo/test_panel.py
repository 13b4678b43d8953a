"""The committed fidelity panel (experiments/results/hfo/panel/): complete, self-consistent, and
its table and plot made from its JSON."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
PANEL = ROOT / "experiments" / "results" / "hfo" / "panel" / "panel.json"
_spec = importlib.util.spec_from_file_location("panel", ROOT / "experiments" / "hfo" / "panel.py")
assert _spec is not None and _spec.loader is not None
panel = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(panel)


@pytest.fixture(scope="module")
def doc():
    return json.loads(PANEL.read_text())


def test_the_panel_plays_eight_policies_without_fullstate(doc):
    noisy = {r["policy"] for r in doc["rows"] if r["mode"] == "noisy"}
    assert len(noisy) >= 8
    assert {"scripted:2v2", "random:2v2"} <= noisy  # the demonstrator and the floor
    assert any(p.endswith("@greedy") for p in noisy) and any("early" in p for p in noisy)


def test_every_row_is_whole_and_its_gap_is_its_two_rates(doc):
    for r in doc["rows"]:
        h, s = r["server"], r["simulated"]
        assert h["episodes"] == doc["trials"] and h["stopped"] is None, r["policy"]
        assert s["episodes"] == doc["episodes"]
        assert math.isclose(sum(h["outcome_shares"].values()), 1.0, abs_tol=1e-9)
        assert h["ci95"][0] <= h["goal_rate"] <= h["ci95"][1]
        # the stored gap is the simulated rate minus the server's, recomputed here
        want = panel.gaps(h, s)
        assert r["gap"]["outcome_shares"] == pytest.approx(want.pop("outcome_shares"))
        assert {k: v for k, v in r["gap"].items() if k != "outcome_shares"} == pytest.approx(want)
        assert r["gap"]["goal_rate"] == pytest.approx(s["goal_rate"] - h["goal_rate"])
        assert s["env_overrides"].get("perception", "exact") == ("exact" if r["mode"] == "fullstate" else "hfo")


def test_the_table_and_the_plot_come_from_the_json(doc):
    table = PANEL.with_suffix(".md").read_text()
    assert table == panel.markdown(doc)
    assert len(table.strip().splitlines()) == 2 + len(doc["rows"])
    assert PANEL.with_suffix(".png").stat().st_size > 10_000
