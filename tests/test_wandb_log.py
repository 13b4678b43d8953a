"""The Weights & Biases log (dcdac_jax/wandb_log.py), run offline and read back from its files.

W&B writes an offline run to ``run_dir/wandb/offline-run-*/run-<id>.wandb``: a LevelDB-style log
(a 7-byte file header, then 32 KiB blocks of CRC-checked chunks) whose records are W&B's
``Record`` protocol buffers. :func:`read_runs` decodes it with the protocol buffer classes the
``wandb`` package ships, so the tests assert what was stored, not what was called.
"""

from __future__ import annotations

import json
import struct
import sys
import time
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from dcdac_jax.learn.config import TrainConfig
from dcdac_jax.wandb_log import ID_FILE, WandbLog

BLOCK, HEADER = 32768, 7  # the log's block size and the size of a chunk header (crc32, length, type)
FULL, FIRST, MIDDLE, LAST = 1, 2, 3, 4


@pytest.fixture
def offline(tmp_path, monkeypatch):
    """W&B offline, quiet, with every directory of its own under ``tmp_path``."""
    pytest.importorskip("wandb")
    for name in ("WANDB_API_KEY", "WANDB_ENTITY", "WANDB_PROJECT", "WANDB_RUN_ID", "WANDB_RUN_GROUP", "WANDB_RESUME"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_SILENT", "true")
    for name in ("WANDB_DIR", "WANDB_CONFIG_DIR", "WANDB_CACHE_DIR", "WANDB_DATA_DIR", "WANDB_ARTIFACT_DIR"):
        path = tmp_path / "wandb-home" / name.lower()
        path.mkdir(parents=True)
        monkeypatch.setenv(name, str(path))
    return tmp_path


def log_records(path: Path) -> list:
    """The ``Record`` messages of one ``.wandb`` file, in order."""
    from wandb.proto import wandb_internal_pb2

    data = path.read_bytes()
    ident, magic, version = struct.unpack("<4sHB", data[:HEADER])
    assert (ident, magic, version) == (b":W&B", 0xBEE1, 0), "not a W&B transaction log"
    out, parts, pos = [], [], HEADER
    while pos + HEADER <= len(data):
        if BLOCK - pos % BLOCK < HEADER:  # a block's tail too short for a chunk header is padding
            pos += BLOCK - pos % BLOCK
            continue
        crc, length, kind = struct.unpack("<IHB", data[pos : pos + HEADER])
        chunk = data[pos + HEADER : pos + HEADER + length]
        if len(chunk) < length:  # a chunk still being written
            break
        pos += HEADER + length
        if kind == 0 and length == 0:  # zero padding up to the block's end
            pos += -pos % BLOCK
            continue
        assert zlib.crc32(bytes([kind]) + chunk) == crc, f"{path}: corrupt chunk at {pos}"
        parts.append(chunk)
        if kind in (FULL, LAST):
            record = wandb_internal_pb2.Record()
            record.ParseFromString(b"".join(parts))
            out.append(record)
            parts = []
        else:
            assert kind in (FIRST, MIDDLE), kind
    return out


def complete_log(path: Path, timeout: float = 30.0) -> list:
    """The records of a finished run's ``.wandb`` file once it ends with the exit record: W&B's
    service closes the file a moment after ``finish`` returns."""
    deadline = time.monotonic() + timeout
    while True:
        records = log_records(path)
        if records and records[-1].WhichOneof("record_type") == "exit":
            return records
        assert time.monotonic() < deadline, f"{path}: no exit record after {timeout} s"
        time.sleep(0.05)


def _key(item) -> str:
    return item.key or ".".join(item.nested_key)


def read_runs(run_dir: Path) -> list[dict]:
    """Each W&B run session stored under ``run_dir/wandb``, oldest first: its id, project, group,
    config, history rows (``{key: value}``, nested keys joined by dots), summary and metric
    definitions."""
    files = [p for p in (run_dir / "wandb").glob("*/run-*.wandb") if not p.parent.is_symlink()]  # not latest-run
    files.sort(key=lambda p: p.stat().st_mtime_ns)
    runs = []
    for path in files:
        run = dict(file=path, history=[], summary={}, config={}, metrics=[])
        for record in complete_log(path):
            kind = record.WhichOneof("record_type")
            if kind == "run":
                run.update(id=record.run.run_id, project=record.run.project, group=record.run.run_group)
                run["config"].update({_key(u): json.loads(u.value_json) for u in record.run.config.update})
            elif kind == "config":
                run["config"].update({_key(u): json.loads(u.value_json) for u in record.config.update})
            elif kind == "history":
                run["history"].append({_key(i): json.loads(i.value_json) for i in record.history.item})
            elif kind == "summary":
                run["summary"].update({_key(u): json.loads(u.value_json) for u in record.summary.update})
                for r in record.summary.remove:
                    run["summary"].pop(_key(r), None)
            elif kind == "metric":
                m = record.metric
                run["metrics"].append((m.name or m.glob_name, m.step_metric))
        runs.append(run)
    return runs


def ours(row: dict) -> dict:
    """A history row without W&B's own keys (``_step``, ``_runtime``, ``_timestamp``)."""
    return {k: v for k, v in row.items() if not k.startswith("_")}


ROWS = [
    {"env_steps": 1000, "chunk": 1, "loss": 0.5, "goal_rate": 0.125, "beta": 1.0, "phase": "demo", "switched": False},
    {"env_steps": 2000, "chunk": 2, "loss": 0.25, "goal_rate": 0.25, "beta": np.float32(0.5), "phase": "demo",
     "switched": True},
    {"env_steps": 3000, "chunk": 3, "loss": float("nan"), "goal_rate": 0.5, "beta": 0.0, "phase": "rl",
     "switched": True},
]  # fmt: skip
RESULTS = {
    "policy": {"scenario": "2v2", "policy": "trained", "episodes": 200, "goal_rate": 0.7, "ci95_low": 0.63,
               "ci95_high": 0.76, "n_GOAL": 140},
    "demonstrator": {"scenario": "2v2", "policy": "scripted", "episodes": 200, "goal_rate": 0.5, "ci95_low": 0.43,
                     "ci95_high": 0.57, "n_GOAL": 100},
}  # fmt: skip


def train_values(row: dict) -> dict:
    """What :meth:`WandbLog.row` must store for a metrics row: its numeric columns."""
    return {"env_steps": row["env_steps"]} | {
        f"train/{k}": float(v) for k, v in row.items() if k not in ("env_steps", "phase", "switched")
    }


def assert_rows_equal(got: list[dict], want: list[dict]) -> None:
    assert [sorted(g) for g in got] == [sorted(w) for w in want]
    for g, w in zip(got, want):
        np.testing.assert_allclose([g[k] for k in sorted(w)], [w[k] for k in sorted(w)], rtol=1e-7)  # NaN == NaN


def test_rows_evaluation_and_image_are_stored_at_env_steps(offline):
    run_dir = offline / "runs" / "2v2-s0"
    png = run_dir / "curves.png"
    png.parent.mkdir(parents=True)
    Image.fromarray(np.full((6, 10, 3), 200, np.uint8)).save(png)
    config = TrainConfig()
    log = WandbLog(run_dir, config, group="sweep-a", project="hfo-tests")
    for row in ROWS:
        log.row(row)
    log.image(png)
    log.image(run_dir / "no-such.png")  # nothing to log
    log.evaluation(RESULTS, env_steps=3000)
    log.close()
    log.close()  # a second close is harmless

    [run] = read_runs(run_dir)
    assert json.loads((run_dir / ID_FILE).read_text()) == {"id": log.id, "project": "hfo-tests", "group": "sweep-a"}
    assert (run["id"], run["project"], run["group"]) == (log.id, "hfo-tests", "sweep-a")
    assert run["file"].parent.parent == run_dir / "wandb"  # W&B's files stay in the run directory
    assert {k: v for k, v in run["config"].items() if not k.startswith("_")} == json.loads(json.dumps(config.to_dict()))
    # every key is plotted against env_steps, W&B's own step is not used
    assert ("env_steps", "") in run["metrics"] and ("*", "env_steps") in run["metrics"]

    history = [ours(r) for r in run["history"]]
    assert len(history) == 5  # three rows, the image, the evaluation
    assert_rows_equal(history[:3], [train_values(r) for r in ROWS])  # NaN stored as NaN; strings, bools left out
    image = history[3]
    assert image["env_steps"] == 3000 and image["curves._type"] == "image-file"
    assert (image["curves.width"], image["curves.height"]) == (10, 6)
    assert (run["file"].parent / "files" / image["curves.path"]).is_file()
    evaluation = history[4]
    assert evaluation["env_steps"] == 3000
    for who, r in RESULTS.items():
        for k, v in r.items():
            if isinstance(v, str):
                assert f"eval/{who}/{k}" not in evaluation
            else:
                assert evaluation[f"eval/{who}/{k}"] == pytest.approx(v)
            assert run["summary"][f"eval/{who}/{k}"] == v  # every field in the summary
    assert "resumed_from_env_steps" not in run["summary"]


def test_a_resumed_run_and_a_later_evaluation_continue_the_same_wandb_run(offline):
    run_dir = offline / "run"
    first = WandbLog(run_dir, {"seed": 3}, group="g1")
    for row in ROWS:
        first.row(row)
    first.close()
    # resumed from the checkpoint at 2000 env steps: the row at 3000 is logged again, then 4000
    again = WandbLog(run_dir, {"seed": 3}, start_env_steps=2000)
    assert again.id == first.id
    again.row(ROWS[2])
    again.row(ROWS[2] | {"env_steps": 4000, "chunk": 4})
    again.close()
    final = WandbLog(run_dir)  # the final evaluation, from another command
    final.evaluation(RESULTS, env_steps=4000)
    final.close()

    runs = read_runs(run_dir)
    assert len(runs) == 3
    assert {r["id"] for r in runs} == {first.id} and {r["group"] for r in runs} == {"g1"}
    assert {r["project"] for r in runs} == {"dcdac-jax"}
    assert [[ours(h)["env_steps"] for h in r["history"]] for r in runs] == [[1000, 2000, 3000], [3000, 4000], [4000]]
    assert runs[1]["summary"]["resumed_from_env_steps"] == 2000
    assert runs[2]["summary"]["eval/policy/goal_rate"] == 0.7
    assert runs[0]["config"]["seed"] == runs[1]["config"]["seed"] == 3
    assert json.loads((run_dir / ID_FILE).read_text()) == {"id": first.id, "project": "dcdac-jax", "group": "g1"}


def test_runs_of_several_directories_open_at_once_stay_apart(offline):
    logs = [WandbLog(offline / f"run{i}", {"seed": i}, group="vmapped") for i in range(2)]
    assert logs[0].id != logs[1].id
    for row in ROWS:
        for i, log in enumerate(logs):
            log.row(row | {"loss": i})
    for log in logs:
        log.close()
    for i, log in enumerate(logs):
        [run] = read_runs(offline / f"run{i}")
        assert run["id"] == log.id and run["config"]["seed"] == i
        assert [ours(h)["train/loss"] for h in run["history"]] == [i, i, i]


def test_without_wandb_the_error_names_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "wandb", None)  # `import wandb` raises ImportError
    with pytest.raises(ValueError) as err:
        WandbLog(tmp_path / "run")
    assert str(err.value) == "--wandb needs wandb: pip install 'dcdac-jax[wandb]'"
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_dcdac_train_wandb_logs_the_csv_rows_the_config_and_the_evaluation(offline):
    # the console command end to end: every metrics.csv row at its env_steps, the run's config,
    # the final evaluation of the team and the demonstrator, curves.png; one W&B run
    from dcdac_jax.cli import main

    run_dir = offline / "run"
    sets = ["num_lanes=8", "num_workers=2", "rollout_len=4", "hidden=[16]", "updates_per_chunk=2"]
    main(["train", "--scenario", "1v1", "--algo", "impala", "--env-steps", "128", "--quiet", "--eval-episodes", "8",
          "--wandb", "--out", str(run_dir), *(a for s in sets for a in ("--set", s))])  # fmt: skip
    runs = read_runs(run_dir)
    assert len({r["id"] for r in runs}) == 1 and runs[0]["id"] == json.loads((run_dir / ID_FILE).read_text())["id"]
    with (run_dir / "metrics.csv").open() as f:
        csv_rows = list(__import__("csv").DictReader(f))
    history = [ours(h) for r in runs for h in r["history"]]
    train = [h for h in history if "train/goal_rate" in h]
    assert [h["env_steps"] for h in train] == [int(float(r["env_steps"])) for r in csv_rows] == [64, 128]
    for h, r in zip(train, csv_rows):
        for k in ("loss_total", "beta", "episodes"):
            np.testing.assert_allclose(h[f"train/{k}"], float(r[k]), rtol=1e-6)
    assert runs[0]["config"]["scenario"] == "1v1" and runs[0]["config"]["algo"] == "impala"
    ev = json.loads((run_dir / "eval.json").read_text())
    summary = {k: v for r in runs for k, v in r["summary"].items()}
    assert summary["eval/policy/goal_rate"] == pytest.approx(ev["goal_rate"])
    assert summary["eval/demonstrator/goal_rate"] == pytest.approx(ev["demonstrator"]["goal_rate"])
    images = {k.split(".")[0] for h in history for k in h if k.endswith("._type") and h[k] == "image-file"}
    assert images == {"curves", "curves_with_demonstrator"}  # the training curves, then with the demonstrator
