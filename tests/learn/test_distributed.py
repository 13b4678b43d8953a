"""Two processes started through the CLI itself (``dcdac train --coordinator ... --process-id``),
joined by jax.distributed on localhost (loopback coordinator, gloo CPU collectives), train
data-parallel and agree with the single-process run of the same command."""

import csv
import os
import socket
import subprocess
import sys

import numpy as np
import pytest

TRAIN = [
    "train", "--scenario", "1v1", "--sim", "calibrated", "--algo", "impala", "--env-steps", "256",
    "--lanes", "16", "--workers", "4",
    "--policy-lag", "2", "--seed", "3", "--quiet", "--eval-episodes", "0",
    "--set", "rollout_len=4", "--set", "hidden=[16]", "--set", "updates_per_chunk=2",
]  # fmt: skip


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cli(args):
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}  # one CPU device per process
    return subprocess.Popen([sys.executable, "-m", "dcdac_jax.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)  # fmt: skip


def _last_row(run_dir):
    with open(run_dir / "metrics.csv") as f:
        return list(csv.DictReader(f))[-1]


@pytest.mark.slow  # three interpreters, ~35 s: run with python -m pytest -q -m slow
def test_two_process_cli_run_matches_single_process(tmp_path):
    port = str(_free_port())
    two_dir, one_dir = tmp_path / "two", tmp_path / "one"
    dist = ["--coordinator", f"127.0.0.1:{port}", "--num-processes", "2"]
    # all three interpreters at once: their (mostly single-threaded) compiles overlap on 2 cores
    procs = [_cli([*TRAIN, "--out", str(two_dir), *dist, "--process-id", str(i)]) for i in range(2)]
    procs.append(_cli([*TRAIN, "--out", str(one_dir), "--devices", "1"]))
    try:
        outs = [p.communicate(timeout=400) for p in procs]
    finally:
        for p in procs:
            p.kill()
            p.wait()
    for p, (_, err) in zip(procs, outs):
        assert p.returncode == 0, err[-3000:]
    assert "data parallel over 2 devices (2 process(es))" in outs[0][1]
    two, one = _last_row(two_dir), _last_row(one_dir)
    assert two["env_steps"] == one["env_steps"] == "256" and two["update"] == one["update"] == "4"
    assert two["episodes"] == one["episodes"] and two["goals"] == one["goals"]
    for k in ("loss_total", "loss_pg", "loss_value", "entropy", "grad_norm", "mean_abs_log_rho"):
        np.testing.assert_allclose(float(two[k]), float(one[k]), rtol=1e-4, atol=1e-6, err_msg=k)
    assert (two_dir / "config.json").exists() and sorted(p.name for p in (two_dir / "checkpoints").iterdir())
