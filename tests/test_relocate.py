"""A run directory records no path of the machine it was made on: moved elsewhere, it evaluates and
resumes there, and the committed results record no absolute path either."""

from __future__ import annotations

import csv
import json
import re
import shutil
from pathlib import Path

import jax
import pytest
from runhelpers import CHUNK, TINY

from dcdac_jax.cli import main
from dcdac_jax.demo.collect import collect_demos
from dcdac_jax.demo.dataset import save_dataset
from dcdac_jax.files import recorded_path, resolve_recorded
from dcdac_jax.learn.config import TrainConfig

ROOT = Path(__file__).parents[1]
TIMINGS = {"sps", "wall_s", "train_wall_s"}
ABSOLUTE = re.compile(r"(?<![\w.])/(tmp|root|home|work|Users|var|opt)/")


def test_recorded_paths_are_relative_to_the_directory_that_holds_them(tmp_path):
    run = tmp_path / "runs" / "a"
    assert recorded_path(run / "demos.npz", run) == "demos.npz"
    assert recorded_path(tmp_path / "data" / "d.npz", run) == "../../data/d.npz"
    assert resolve_recorded("../../data/d.npz", run) == run / "../../data/d.npz"
    assert resolve_recorded("/abs/d.npz", run) == Path("/abs/d.npz")  # what older runs recorded


def _metrics(run: Path) -> list[dict]:
    with (run / "metrics.csv").open() as f:
        return [{k: v for k, v in r.items() if k not in TIMINGS} for r in csv.DictReader(f)]


def test_a_moved_run_evaluates_and_resumes_where_it_is_now(tmp_path, capsys):
    tr, meta, _ = collect_demos(TrainConfig(scenario="1v1").make_env(), 30, jax.random.key(5), lanes=16)
    made = tmp_path / "made-here" / "run"
    made.mkdir(parents=True)
    save_dataset(made / "demos.npz", tr, meta)
    train = ["train", *TINY, "--algo", "dcdac"]
    assert main([*train, "--env-steps", str(2 * CHUNK), "--demos", str(made / "demos.npz"), "--out", str(made)]) == 0
    cfg = json.loads((made / "config.json").read_text())
    assert cfg["demos"]["path"] == "demos.npz"
    for f in made.rglob("*"):  # nothing the project writes names where it was made (orbax's own
        # commit notes in checkpoints/ do, and are never read back: the resume below shows it)
        if f.is_file() and f.suffix not in (".npz", ".png") and "checkpoints" not in f.parts:
            assert str(tmp_path) not in f.read_text(errors="replace"), f
    moved = tmp_path / "somewhere" / "else"
    moved.parent.mkdir()
    shutil.move(made, moved)
    assert not made.exists()

    capsys.readouterr()
    # 16 episodes on 16 lanes: tests/test_train.py's final evaluation of a 1v1 run, the same program
    assert main(["eval", "--policy", str(moved), "--episodes", "16", "--lanes", "16"]) == 0
    assert "goal rate" in capsys.readouterr().out
    # resumed there: it finds its dataset by the recorded relative path (a broken path refuses to
    # resume: "the run's demonstration dataset ... is gone") and trains the third chunk
    assert main(["train", "--resume", str(moved), "--env-steps", str(3 * CHUNK), "--quiet",
                 "--eval-episodes", "0"]) == 0  # fmt: skip
    assert "resumed" in capsys.readouterr().err
    assert len(_metrics(moved)) == 3 and json.loads((moved / "config.json").read_text())["demos"] == cfg["demos"]


@pytest.mark.parametrize("tree", ["experiments/results", "dcdac_jax/pretrained"])
def test_committed_results_record_no_absolute_path(tree):
    bad = []
    for f in sorted((ROOT / tree).rglob("*")):
        if f.suffix in (".json", ".csv", ".txt", ".md"):
            text = f.read_text(errors="replace")
            bad += [f"{f.relative_to(ROOT)}: {text[m.start() : m.start() + 80]}" for m in ABSOLUTE.finditer(text)]
    assert not bad, "\n".join(bad[:20]) + f"\n({len(bad)} in all)"
