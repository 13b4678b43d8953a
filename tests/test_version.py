"""The package's version is the newest release of CHANGELOG.md, in pyproject.toml and at run time."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import dcdac_jax

ROOT = Path(__file__).parents[1]


def test_the_version_is_the_newest_release_in_the_changelog():
    released = re.findall(r"^## \[(\d+\.\d+\.\d+)\] - \d{4}-\d{2}-\d{2}$", (ROOT / "CHANGELOG.md").read_text(), re.M)
    assert released, "CHANGELOG.md names no dated release"
    newest = max(released, key=lambda v: tuple(map(int, v.split("."))))
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert project == dcdac_jax.__version__ == newest
