"""Batched, pure-functional RoboCup-2D half-field offense (HFO) with rcssserver physics."""

from dcdac_jax.soccer.actions import ACTION_NAMES, NUM_ACTIONS
from dcdac_jax.soccer.env import Env, make_env, reset_state
from dcdac_jax.soccer.params import (
    AGENT2D,
    DEFAULT_SIMULATOR,
    PERCEPTIONS,
    SCENARIOS,
    SERVER,
    SIMULATORS,
    EnvParams,
    Scenario,
    deterministic,
    parse_scenario,
    simulator_of,
    simulator_overrides,
)
from dcdac_jax.soccer.referee import (
    CAPTURED_BY_DEFENSE,
    GOAL,
    IN_PLAY,
    NUM_OUTCOMES,
    OUT_OF_BOUNDS,
    OUT_OF_TIME,
    OUTCOME_NAMES,
)
from dcdac_jax.soccer.registry import SIM_VERSION, env_id, make, registered_ids
from dcdac_jax.soccer.state import EnvState

__all__ = [
    "ACTION_NAMES",
    "NUM_ACTIONS",
    "Env",
    "make_env",
    "reset_state",
    "SCENARIOS",
    "AGENT2D",
    "SERVER",
    "PERCEPTIONS",
    "SIMULATORS",
    "DEFAULT_SIMULATOR",
    "simulator_of",
    "simulator_overrides",
    "EnvParams",
    "Scenario",
    "deterministic",
    "parse_scenario",
    "CAPTURED_BY_DEFENSE",
    "GOAL",
    "IN_PLAY",
    "OUT_OF_BOUNDS",
    "OUT_OF_TIME",
    "NUM_OUTCOMES",
    "OUTCOME_NAMES",
    "EnvState",
    "SIM_VERSION",
    "env_id",
    "make",
    "registered_ids",
]
