"""Data-parallel training over several (forced host) devices matches the single-device run."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

SCRIPT = textwrap.dedent("""
    import os, sys, json
    os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=%(n)d"
    import jax, numpy as np
    from dcdac_jax.learn import TrainConfig, make_train
    from dcdac_jax.learn.sharding import init_on_mesh, jit_update_chunk, make_mesh
    cfg = TrainConfig(scenario="1v1", algo="impala", env_steps=10**6, num_lanes=16, rollout_len=4,
                      num_workers=4, policy_lag=2, hidden=(16,), updates_per_chunk=2)
    assert len(jax.devices()) == %(n)d
    out = {}
    for name, mesh in (("single", None), ("sharded", make_mesh(%(n)d))):
        learner = make_train(cfg)
        s = learner.init(jax.random.key(3)) if mesh is None else init_on_mesh(learner, jax.random.key(3), mesh)
        step = jit_update_chunk(learner, mesh, s)
        if mesh is not None:
            assert len(s.obs.sharding.device_set) == %(n)d, s.obs.sharding
            assert s.params["params"]["policy"]["kernel"].sharding.is_fully_replicated
        ms = []
        for _ in range(2):
            s, m = step(s, learner.inputs)
            ms.append({k: np.asarray(v).tolist() for k, v in m.items() if k != "finite" and np.ndim(v) == 0})
        out[name] = dict(metrics=ms, params=[np.asarray(x).ravel()[:50].tolist() for x in jax.tree.leaves(s.params)],
                         obs=np.asarray(s.obs).ravel()[:200].tolist())
    print("RESULT" + json.dumps(out))
""")


@pytest.mark.slow  # a subprocess with forced host devices, ~25 s; 4 devices ~40 s more, same code path
@pytest.mark.parametrize("n", [2, 4])  # 4: ~40 s more, same code path
def test_sharded_matches_single_device(n):
    env = dict(os.environ)
    env.pop("XLA_FLAGS", None)
    r = subprocess.run([sys.executable, "-c", SCRIPT % dict(n=n)], capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    import json

    import numpy as np

    out = json.loads(r.stdout.split("RESULT", 1)[1])
    a, b = out["single"], out["sharded"]
    for ma, mb in zip(a["metrics"], b["metrics"]):
        assert ma["env_steps"] == mb["env_steps"] and ma["update"] == mb["update"]
        assert ma["episodes"] == mb["episodes"] and ma["goals"] == mb["goals"]
        np.testing.assert_allclose(ma["loss_total"], mb["loss_total"], rtol=1e-4, atol=1e-5)
    for pa, pb in zip(a["params"], b["params"]):
        np.testing.assert_allclose(pa, pb, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(a["obs"], b["obs"], atol=1e-5)


RESUME = textwrap.dedent("""
    import os, sys
    os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=2"
    import jax
    from dcdac_jax.learn.config import TrainConfig
    from dcdac_jax.train import run_training
    for job in sys.argv[1:]:  # OUT,DEVICES,CHUNKS,RESUME: several runs share one interpreter start
        out, devices, chunks, resume = job.split(",")
        cfg = TrainConfig(scenario="1v1", algo="impala", env_steps=int(chunks) * 2 * 16 * 4, num_lanes=16,
                          rollout_len=4, num_workers=2, hidden=(16,), updates_per_chunk=2)
        run_training(cfg, out, resume=resume == "1", devices=int(devices), progress=False, log=lambda *a: None)
""")


@pytest.mark.slow  # two subprocesses, ~40 s; the save / restore path itself is in tests/test_train.py
def test_checkpoint_restores_on_another_device_count(tmp_path):
    """Saved from a 2-device run, continued on 1 device: same metrics as a 1-device run."""
    import csv

    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}

    def run(*jobs):
        specs = [f"{out},{devices},{chunks},{int(resume)}" for out, devices, chunks, resume in jobs]
        r = subprocess.run([sys.executable, "-c", RESUME, *specs], capture_output=True, text=True, env=env, timeout=600)
        assert r.returncode == 0, r.stderr[-3000:]

    def metrics(out):
        with open(out / "metrics.csv") as f:
            return [{k: v for k, v in row.items() if k not in ("sps", "wall_s")} for row in csv.DictReader(f)]

    moved, ref = tmp_path / "moved", tmp_path / "ref"
    assert "," not in str(tmp_path)
    run((moved, 2, 2, False))
    # extending a run: --resume with a larger budget goes through config_from_args; here, directly
    import json

    cfg = json.loads((moved / "config.json").read_text())
    cfg["env_steps"] = 3 * 2 * 16 * 4
    (moved / "config.json").write_text(json.dumps(cfg))
    run((moved, 1, 3, True), (ref, 1, 3, False))
    a, b = metrics(moved), metrics(ref)
    assert len(a) == len(b) == 3
    for ra, rb in zip(a, b):
        assert ra["env_steps"] == rb["env_steps"] and ra["episodes"] == rb["episodes"] and ra["goals"] == rb["goals"]
        np.testing.assert_allclose(float(ra["loss_total"]), float(rb["loss_total"]), rtol=1e-4, atol=1e-6)
