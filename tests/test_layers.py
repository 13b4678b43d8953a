"""The package's layers import only downwards (an ast scan of every module's imports)."""

from __future__ import annotations

import ast
from pathlib import Path

import dcdac_jax

ROOT = Path(dcdac_jax.__file__).parent
# layer of each module or package (by its first dotted part below dcdac_jax)
LAYERS = {
    "soccer": 0,
    "vtrace": 0,
    "files": 0,
    "result_cache": 0,
    "progress": 0,
    "rollout": 1,
    "demo": 2,
    "learn": 3,
    "evaluate": 4,
    "train": 4,
    "logs": 4,
    "wandb_log": 4,
    "run_demos": 4,
    "jax_setup": 4,
    "bench": 4,
    "checkpoint": 4,
    "run_dir": 4,
    "policies": 4,
    "adapters": 4,
    "hfo": 5,
    "sweep": 5,
    "sweep_report": 5,
    "cli": 6,
}


def _layer(parts: list[str]) -> int:
    return LAYERS[parts[0]]


def _imports():
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT).with_suffix("").parts
        if rel == ("__init__",):
            continue
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("dcdac_jax."):
                yield rel, node.module.split(".")[1:], node.lineno
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name.startswith("dcdac_jax."):
                        yield rel, alias.name.split(".")[1:], node.lineno


def test_every_module_has_a_layer():
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT).with_suffix("").parts
        assert rel == ("__init__",) or rel[0] in LAYERS, rel


def test_imports_go_downwards_only():
    bad = [
        f"{'/'.join(src)}.py:{line} imports dcdac_jax.{'.'.join(dst)}"
        for src, dst, line in _imports()
        if _layer(dst) > _layer(list(src))
    ]
    assert not bad, bad


def test_learn_does_not_import_demo_and_demo_does_not_import_evaluate():
    edges = {("/".join(src), dst[0]) for src, dst, _ in _imports()}
    assert not any(src.startswith("learn/") and dst == "demo" for src, dst in edges)
    assert not any(src.startswith("demo/") and dst in ("evaluate", "learn", "train") for src, dst in edges)
