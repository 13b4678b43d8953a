"""Two processes joined by jax.distributed on localhost (loopback coordinator, gloo CPU
collectives) train a few updates data-parallel and agree with the single-process run."""

import json
import os
import socket
import subprocess
import sys
import textwrap

import numpy as np

WORKER = textwrap.dedent("""
    import sys, json
    import jax
    pid, port, nproc = int(sys.argv[1]), sys.argv[2], int(sys.argv[3])
    if nproc > 1:
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
        jax.distributed.initialize(coordinator_address="127.0.0.1:" + port, num_processes=nproc, process_id=pid)
    import numpy as np
    from dcdac_jax.learn import TrainConfig, make_train
    from dcdac_jax.learn.sharding import init_on_mesh, jit_update_chunk, make_mesh
    cfg = TrainConfig(scenario="1v1", algo="impala", env_steps=10**6, num_lanes=16, rollout_len=4,
                      num_workers=4, policy_lag=2, hidden=(16,), updates_per_chunk=2)
    learner = make_train(cfg)
    mesh = make_mesh() if nproc > 1 else None
    s = learner.init(jax.random.key(3)) if mesh is None else init_on_mesh(learner, jax.random.key(3), mesh)
    step = jit_update_chunk(learner, mesh, s)
    for _ in range(2):
        s, m = step(s, learner.inputs)
    if pid == 0:
        print("RESULT" + json.dumps({k: np.asarray(v).tolist() for k, v in m.items() if np.ndim(v) == 0}))
""")


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(nproc):
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    port = str(_free_port())
    return [
        subprocess.Popen(
            [sys.executable, "-c", WORKER, str(i), port, str(nproc)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        for i in range(nproc)
    ]


def _collect(procs):
    outs = []
    try:
        for p in procs:
            outs.append(p.communicate(timeout=400))
    finally:
        for p in procs:
            p.kill()
            p.wait()
    for p, (_, e) in zip(procs, outs):
        assert p.returncode == 0, e[-3000:]
    return json.loads(outs[0][0].split("RESULT", 1)[1])


def test_two_process_run_matches_single_process():
    # all three interpreters at once: their (mostly single-threaded) compiles overlap on 2 cores
    two_procs, one_procs = _start(2), _start(1)
    try:
        two, one = _collect(two_procs), _collect(one_procs)
    finally:
        for p in two_procs + one_procs:
            p.kill()
            p.wait()
    assert two["env_steps"] == one["env_steps"] == 256 and two["update"] == one["update"] == 4
    for k in ("loss_total", "loss_pg", "loss_value", "entropy", "grad_norm", "mean_abs_log_rho"):
        np.testing.assert_allclose(two[k], one[k], rtol=1e-4, atol=1e-6, err_msg=k)
