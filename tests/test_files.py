"""Atomic writes and the CSV tables (dcdac_jax/files.py)."""

from __future__ import annotations

import os

import pytest

from dcdac_jax import files


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "table.csv"
    files.write_csv(path, [{"a": 1, "b": 2}], ["a", "b"])
    before = path.read_bytes()
    with pytest.raises(RuntimeError, match="mid-write"):
        with files.atomic_file(path) as f:
            f.write("a,b\n3,")
            raise RuntimeError("mid-write")
    assert path.read_bytes() == before and os.listdir(tmp_path) == ["table.csv"]


def test_a_crash_before_the_rename_keeps_the_old_file(tmp_path, monkeypatch):
    path = files.write_json(tmp_path / "x.json", {"v": 1})

    def boom(src, dst):
        raise OSError("crash before rename")

    monkeypatch.setattr(files.os, "replace", boom)
    with pytest.raises(OSError, match="before rename"):
        files.write_json(path, {"v": 2})
    assert path.read_text() == '{\n  "v": 1\n}' and os.listdir(tmp_path) == ["x.json"]


def test_csv_round_trip_and_missing_file(tmp_path):
    rows = [{"env_steps": 64, "goal_rate": 0.5, "extra": "dropped"}, {"env_steps": 128, "goal_rate": float("nan")}]
    files.write_csv(tmp_path / "m.csv", rows, ["env_steps", "goal_rate"])
    got, fields = files.read_csv(tmp_path / "m.csv")
    assert fields == ["env_steps", "goal_rate"]
    assert got == [{"env_steps": "64", "goal_rate": "0.5"}, {"env_steps": "128", "goal_rate": "nan"}]
    assert files.read_csv(tmp_path / "absent.csv") == ([], None)


def test_temporary_files_are_hidden_and_unique(tmp_path):
    a, b = files.temporary_name(tmp_path / "demos.npz"), files.temporary_name(tmp_path / "demos.npz")
    assert a != b and a.parent == tmp_path and a.name.startswith(".demos.npz.") and a.suffix == ".tmp"


def test_writable_output_refuses_what_it_cannot_write(tmp_path):
    (tmp_path / "d").mkdir()
    with pytest.raises(ValueError, match="is a directory"):
        files.writable_output(tmp_path / "d", "--out")
    with pytest.raises(ValueError, match=r"must end in \.png"):
        files.writable_output(tmp_path / "x.gif", "--out", suffixes=(".png",))
    (tmp_path / "e.npz").write_text("")
    with pytest.raises(ValueError, match="exists already"):
        files.writable_output(tmp_path / "e.npz", "--out", overwrite=False)
    out = files.writable_output(tmp_path / "new" / "sub" / "f.json", "--json", suffixes=(".json",))
    assert out.parent.is_dir() and not out.exists()
