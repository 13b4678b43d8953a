"""The committed Table 2 in the server (experiments/results/hfo/table2/, and table2-3M/ beside it,
the default command at half its budget): each seed's files agree with each other, the table is
what its script makes of them, and table2/'s runs are today's default command."""

from __future__ import annotations

import importlib.util
import json
import shutil
import statistics
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
TABLE = ROOT / "experiments" / "results" / "hfo" / "table2"
TABLES = [TABLE, TABLE.with_name("table2-3M")]
_spec = importlib.util.spec_from_file_location("table2", ROOT / "experiments" / "hfo" / "table2.py")
assert _spec is not None and _spec.loader is not None
table2 = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(table2)

SEEDS = [p for t in TABLES for p in sorted(t.iterdir()) if (p / "run" / "config.json").exists()]
SHORTER = {"env_steps": 3_000_000, "beta.patience": 10}  # table2-3M's departure from the default command


@pytest.mark.parametrize("folder", SEEDS, ids=[f"{p.parent.name}/{p.name}" for p in SEEDS])
def test_each_seed_is_the_default_command_played_in_the_server(folder):
    from dcdac_jax.cli import build_parser, config_from_args
    from dcdac_jax.run_dir import read_run
    from dcdac_jax.soccer import SERVER, simulator_of

    config = json.loads((folder / "run" / "config.json").read_text())
    assert simulator_of(config["env_overrides"]) == "server" and SERVER.items() <= config["env_overrides"].items()
    assert folder.name == f"{config['scenario']}-s{config['seed']}"
    argv = ["train", "--scenario", config["scenario"], "--seed", str(config["seed"])]
    if folder.parent != TABLE:
        argv += [x for k, v in SHORTER.items() for x in ("--set", f"{k}={v}")]
    assert read_run(folder / "run")[0] == config_from_args(build_parser().parse_args(argv))[0], (
        f"{folder}: not what `dcdac {' '.join(argv)}` trains now; the defaults changed, so Table 2 in "
        "the server is to be run again (experiments/results/hfo/README.md says how)"
    )
    for mode, fullstate, trials in (("noisy", False, 1000), ("fullstate", True, 300)):
        h = json.loads((folder / f"hfo-{mode}.json").read_text())
        assert h["fullstate"] is fullstate and h["trials"] == sum(h["outcomes"].values()) == trials
        assert h["goal_rate"] == pytest.approx(h["outcomes"]["GOAL"] / trials)
        assert h["ci95"][0] < h["goal_rate"] < h["ci95"][1]
        perception = h["simulated"]["env_overrides"].get("perception", "exact")
        assert perception == ("exact" if fullstate else "hfo")  # the simulated rate beside it, matching


@pytest.mark.parametrize("table", TABLES, ids=[t.name for t in TABLES])
def test_the_table_is_made_from_the_seeds_files(table, tmp_path):
    for folder in (p for p in SEEDS if p.parent == table):  # the script on a copy of the seeds' files
        shutil.copytree(folder, tmp_path / folder.name)  # writes the committed table again
    table2.main(["--dir", str(tmp_path)])
    assert (tmp_path / "table2.md").read_text() == (table / "table2.md").read_text()
    doc = json.loads((table / "table2.json").read_text())
    assert json.loads((tmp_path / "table2.json").read_text()) == doc
    seeds = doc["scenarios"]["2v2"]["seeds"]
    noisy = [s["noisy"]["goal_rate"] for s in seeds]
    assert doc["scenarios"]["2v2"]["summary"]["noisy"]["mean"] == pytest.approx(statistics.fmean(noisy))
    for s in seeds:
        assert s["noisy"]["gap"] == pytest.approx(s["noisy"]["simulated"] - s["noisy"]["goal_rate"], abs=1e-4)
