"""The simulator benchmark (dcdac_jax/bench.py): host-device flags, CPU name, a tiny run."""

from __future__ import annotations

from dcdac_jax.bench import ANCHOR, bench, bench_anchor, cpu_model, with_host_devices


def test_with_host_devices_replaces_only_its_flag():
    env = {"XLA_FLAGS": "--xla_foo=1 --xla_force_host_platform_device_count=8"}
    assert with_host_devices(env, 2) is env
    assert env["XLA_FLAGS"].split() == ["--xla_foo=1", "--xla_force_host_platform_device_count=2"]
    assert with_host_devices({}, 3)["XLA_FLAGS"] == "--xla_force_host_platform_device_count=3"


def test_cpu_model_names_a_processor():
    name = cpu_model()
    assert isinstance(name, str) and name.strip()


def test_tiny_bench_counts_steps_and_episodes():
    row = bench("1v0", lanes=2, steps=520, repeats=1)
    assert row["lanes"] == 2 and row["steps"] == 520 and row["env_steps_per_s"] > 0
    assert row["compile_s"] > 0 and row["run_s"] > 0
    # 2 x 520 cycles (warm-up and timed run) of 2 lanes with the 500-cycle clock: each lane ends at least one episode
    assert row["episodes_ended"] >= 2


def test_anchor_bench_steps_jaxmarl_mpe_through_its_episodes():
    row = bench_anchor(lanes=4, steps=30, repeats=1)
    assert row["scenario"] == ANCHOR and row["lanes"] == 4 and row["steps"] == 30 and row["env_steps_per_s"] > 0
    # 30 cycles of the timed run with MPE's 25-cycle episodes: every lane ends exactly one episode
    assert row["episodes_ended"] == 4
