"""Command line: demo collection round trip, eval output, clear errors for bad input."""

import json
import subprocess
import sys

import jax
import pytest

from dcdac_jax.cli import main
from dcdac_jax.demo.dataset import DatasetError, load_dataset
from dcdac_jax.learn.config import TrainConfig
from dcdac_jax.soccer import SERVER, make_env


@pytest.mark.slow
def test_demo_command_writes_a_loadable_dataset(tmp_path, capsys):
    out = tmp_path / "d.npz"
    main(["demo", "--scenario", "1v1", "--sim", "calibrated", "--episodes", "40", "--lanes", "16", "--out", str(out)])
    ds = load_dataset(out, scenario="1v1")
    assert ds.transitions.obs.shape[1:] == (16, 1, 67) and ds.num_episodes >= 40
    assert f"wrote {out}" in capsys.readouterr().out
    with pytest.raises(DatasetError, match="scenario"):
        load_dataset(out, scenario="2v2")
    # collected with the training defaults' reward, so `dcdac train --demos` takes it
    assert ds.meta["env_params"]["reward_goal_teammate"] == TrainConfig().env_overrides["reward_goal_teammate"]
    from dcdac_jax.run_demos import check_dataset_reward

    check_dataset_reward(out, ds.meta, TrainConfig(scenario="1v1").make_env())
    hfo = tmp_path / "hfo.npz"
    main(
        [
            "demo",
            "--scenario",
            "1v1",
            "--sim",
            "calibrated",
            "--episodes",
            "4",
            "--lanes",
            "4",
            "--out",
            str(hfo),
            "--set",
            "env_overrides={}",
        ]
    )
    assert load_dataset(hfo, scenario="1v1").meta["env_params"]["reward_goal_teammate"] == 1.0  # HFO's own


def test_eval_prints_rate(capsys):
    main(
        ["eval", "--policy", "scripted", "--scenario", "1v0", "--sim", "calibrated", "--episodes", "20", "--lanes", "8"]
    )
    out = capsys.readouterr().out
    assert "goal rate" in out and "20 episodes" in out


def test_eval_set_changes_the_simulator(tmp_path):
    # a trial clock of 20 cycles: the demonstrator alone before an empty goal cannot get there
    argv = ["eval", "--policy", "scripted", "--scenario", "1v0", "--sim", "calibrated",
            "--episodes", "16", "--lanes", "8", "--json"]  # fmt: skip
    main(argv + [str(tmp_path / "full.json")])
    main(argv + [str(tmp_path / "short.json"), "--set", "env_overrides.max_trial_time=20"])
    full, short = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("full", "short"))
    assert full["goal_rate"] > 0.5 and short["goal_rate"] == 0.0


@pytest.mark.parametrize(
    "argv, msg",
    [
        (["eval", "--scenario", "3x3", "--episodes", "5"], "unknown scenario"),
        (["eval", "--policy", "nonexistent_dir", "--scenario", "1v0"], "--policy must be"),
        (["demo", "--scenario", "1v0", "--episodes", "0", "--out", "x.npz"], "--episodes must be an integer >= 1"),
        (["demo", "--scenario", "1v0", "--set", "lr=0.1", "--out", "x.npz"], "takes only env_overrides"),
        (["eval", "--scenario", "1v0", "--set", "lr=0.1"], "dcdac eval takes only env_overrides.FIELD=VALUE"),
        (["eval", "--scenario", "1v0", "--set", "env_overrides.no_such=1"], "unknown EnvParams field"),
        (["eval", "--scenario", "1v0", "--set", "env_overrides.agent2d_goalie=3"], "agent2d_goalie"),
        (["eval", "--scenario", "1v0", "--sim", "hfo"], "--sim 'hfo': no such simulator; known: calibrated, agent2d"),
        (["train", "--scenario", "1v0", "--sim", "real", "--out", "unused-run-dir"], "no such simulator"),
        (["train", "--resume", "unused-run-dir", "--sim", "agent2d"], "--sim cannot be changed on an existing run"),
    ],
)
def test_bad_input_gives_message(argv, msg, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert msg in str(e.value)


def test_console_script_help():
    r = subprocess.run([sys.executable, "-m", "dcdac_jax.cli", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "train" in r.stdout and "eval" in r.stdout


@pytest.mark.parametrize("name", ["1v0", "2v2"])
def test_step_keeps_state_types(name):
    """step returns a state with exactly the reset state's shapes, dtypes and weak types, so a
    jitted loop that feeds it back never recompiles."""
    env = make_env(name)
    _, s0 = jax.jit(env.reset)(jax.random.key(0))
    s1 = jax.jit(env.step)(jax.random.key(1), s0, jax.numpy.zeros(env.num_agents, jax.numpy.int32))[1]
    for a, b in zip(jax.tree.leaves(s0), jax.tree.leaves(s1)):
        assert (a.shape, a.dtype, a.weak_type) == (b.shape, b.dtype, b.weak_type)


def test_train_set_overrides_reach_the_config():
    from dcdac_jax.cli import build_parser, config_from_args
    from dcdac_jax.learn.config import TrainConfig

    args = build_parser().parse_args(
        [
            "train",
            "--scenario",
            "1v0",
            "--set",
            "c_e=0.03",
            "--set",
            "hidden=[64, 32]",
            "--set",
            "beta.patience=7",
            "--set",
            "demo_advantage=return_minus_value",
            "--set",
            "env_overrides.ball_decay=0.9",
        ]
    )
    config, _, resume = config_from_args(args)
    assert not resume
    assert config.c_e == 0.03 and config.hidden == (64, 32) and config.beta.patience == 7
    assert config.beta.schedule == TrainConfig().beta.schedule  # the other beta fields are kept
    assert config.demo_advantage == "return_minus_value" and config.env_overrides == {
        **TrainConfig().env_overrides,
        **SERVER,  # the default simulator's
        "ball_decay": 0.9,
    }


def test_train_starts_from_the_scenarios_defaults():
    from dcdac_jax.cli import build_parser, config_from_args
    from dcdac_jax.learn.config import SCENARIO_DEFAULTS

    def config(*argv):
        return config_from_args(build_parser().parse_args(["train", "--sim", "calibrated", *argv]))[0]

    assert config() == TrainConfig() == config("--scenario", "2v2")
    four = config("--scenario", "4v5")
    assert (four.env_steps, four.lr_schedule, four.lr_off) == (15_000_000, "linear", None)
    assert four == TrainConfig(scenario="4v5", **SCENARIO_DEFAULTS["4v5"])
    assert config("--scenario", "2v5").lr_schedule == "constant" and config("--scenario", "2v5").lr_off == 5e-4
    # flags and --set come after the scenario's defaults
    assert config("--scenario", "4v5", "--env-steps", "6000000").env_steps == 6_000_000
    assert config("--scenario", "4v5", "--set", "lr_schedule=constant").lr_schedule == "constant"


def test_train_sim_is_its_overrides_and_set_comes_after():
    from dcdac_jax.cli import build_parser, config_from_args
    from dcdac_jax.soccer import AGENT2D, SERVER

    def config(*argv):
        return config_from_args(build_parser().parse_args(["train", "--scenario", "1v0", *argv]))[0]

    base = dict(TrainConfig().env_overrides)
    assert config("--sim", "calibrated").env_overrides == base  # TrainConfig's own: EnvParams' defaults
    assert config("--sim", "server") == config() and config().env_overrides == {**base, **SERVER}  # the default
    assert config("--sim", "agent2d").env_overrides == {**base, **AGENT2D}
    tuned = config("--sim", "agent2d", "--set", "env_overrides.catch_dist=1.2", "--set", "env_overrides.mark_radius=2")
    assert tuned.env_overrides == {**base, **AGENT2D, "catch_dist": 1.2, "mark_radius": 2}
    # the preset is the same run as its --set list written out
    pairs = [f"env_overrides.{k}={json.dumps(v)}" for k, v in AGENT2D.items()]
    assert config("--sim", "agent2d") == config("--sim", "calibrated", *[x for p in pairs for x in ("--set", p)])


@pytest.mark.parametrize(
    "pair, msg",
    [
        ("c_e", "expected KEY=VALUE"),
        ("no_such_field=1", "has no field 'no_such_field'"),
        ("c_e.x=1", "has no sub-fields"),
        ("beta.nope=1", "unknown beta key"),
        ("beta.beta0=1.5", "beta0 must be in [0, 1]"),
        ("scenario=4v5", "choose the scenario with --scenario"),
    ],
)
def test_train_bad_set_gives_message(pair, msg):
    with pytest.raises(SystemExit) as e:
        main(["train", "--scenario", "1v0", "--set", pair, "--out", "unused-run-dir"])
    assert msg in str(e.value)


def test_compilation_cache_setting():
    from dcdac_jax.cli import use_compilation_cache

    env = {"XDG_CACHE_HOME": "/c"}
    assert use_compilation_cache(env) == "/c/dcdac-jax/jax"  # on by default, the user's cache directory
    assert env["JAX_COMPILATION_CACHE_DIR"] == "/c/dcdac-jax/jax"
    assert env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] == "0"  # small programs kept too
    mine = {"XDG_CACHE_HOME": "/c", "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "2"}
    use_compilation_cache(mine)
    assert mine["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] == "2"
    assert use_compilation_cache({"DCDAC_COMPILATION_CACHE": "/d"}) == "/d"
    assert use_compilation_cache({"DCDAC_COMPILATION_CACHE": "/d", "JAX_COMPILATION_CACHE_DIR": "/j"}) == "/j"
    off = {"DCDAC_COMPILATION_CACHE": "0", "XDG_CACHE_HOME": "/c"}
    assert use_compilation_cache(off) is None and "JAX_COMPILATION_CACHE_DIR" not in off


@pytest.mark.slow
def test_cli_fills_the_compilation_cache(tmp_path):
    """The console command's compiled programs land in the cache (the variables are set before
    anything imports JAX; when the parser imported it first, nothing was written)."""
    import os

    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION_CACHE", "DCDAC_COMPILATION"))}
    env |= {"XDG_CACHE_HOME": str(tmp_path), "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}
    argv = ["eval", "--policy", "scripted", "--scenario", "1v0", "--sim", "calibrated",
            "--episodes", "4", "--lanes", "4"]  # fmt: skip
    r = subprocess.run([sys.executable, "-m", "dcdac_jax.cli", *argv], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    assert any((tmp_path / "dcdac-jax" / "jax").iterdir())


def test_scripts_that_imported_jax_first_still_fill_the_cache(tmp_path):
    """``enable_compilation_cache`` (experiments/paper.py) after ``import jax``, before any compile."""
    import os

    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION_CACHE", "DCDAC_COMPILATION"))}
    env |= {"XDG_CACHE_HOME": str(tmp_path), "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}
    code = (
        "import jax, jax.numpy as jnp\n"
        "from dcdac_jax.cli import enable_compilation_cache\n"
        "print(enable_compilation_cache())\n"
        "jax.block_until_ready(jax.jit(lambda x: jnp.sin(x) @ x.T)(jnp.ones((64, 64))))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == str(tmp_path / "dcdac-jax" / "jax")
    assert any((tmp_path / "dcdac-jax" / "jax").iterdir())
