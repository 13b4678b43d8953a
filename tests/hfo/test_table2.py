"""The committed Table 2 in the server (experiments/results/hfo/table2/): each seed's files agree
with each other, and the table is what its script makes of them."""

from __future__ import annotations

import importlib.util
import json
import shutil
import statistics
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
TABLE = ROOT / "experiments" / "results" / "hfo" / "table2"
_spec = importlib.util.spec_from_file_location("table2", ROOT / "experiments" / "hfo" / "table2.py")
assert _spec is not None and _spec.loader is not None
table2 = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(table2)

SEEDS = sorted(p for p in TABLE.iterdir() if (p / "run" / "config.json").exists())


@pytest.mark.parametrize("folder", SEEDS, ids=[p.name for p in SEEDS])
def test_each_seed_is_the_default_command_played_in_the_server(folder):
    from dcdac_jax.soccer import SERVER, simulator_of

    config = json.loads((folder / "run" / "config.json").read_text())
    assert simulator_of(config["env_overrides"]) == "server" and SERVER.items() <= config["env_overrides"].items()
    assert folder.name == f"{config['scenario']}-s{config['seed']}"
    for mode, fullstate, trials in (("noisy", False, 1000), ("fullstate", True, 300)):
        h = json.loads((folder / f"hfo-{mode}.json").read_text())
        assert h["fullstate"] is fullstate and h["trials"] == sum(h["outcomes"].values()) == trials
        assert h["goal_rate"] == pytest.approx(h["outcomes"]["GOAL"] / trials)
        assert h["ci95"][0] < h["goal_rate"] < h["ci95"][1]
        perception = h["simulated"]["env_overrides"].get("perception", "exact")
        assert perception == ("exact" if fullstate else "hfo")  # the simulated rate beside it, matching


def test_the_table_is_made_from_the_seeds_files(tmp_path):
    for folder in SEEDS:  # the script on a copy of the seeds' files writes the committed table again
        shutil.copytree(folder, tmp_path / folder.name)
    table2.main(["--dir", str(tmp_path)])
    assert (tmp_path / "table2.md").read_text() == (TABLE / "table2.md").read_text()
    doc = json.loads((TABLE / "table2.json").read_text())
    assert json.loads((tmp_path / "table2.json").read_text()) == doc
    seeds = doc["scenarios"]["2v2"]["seeds"]
    noisy = [s["noisy"]["goal_rate"] for s in seeds]
    assert doc["scenarios"]["2v2"]["summary"]["noisy"]["mean"] == pytest.approx(statistics.fmean(noisy))
    for s in seeds:
        assert s["noisy"]["gap"] == pytest.approx(s["noisy"]["simulated"] - s["noisy"]["goal_rate"], abs=1e-4)
