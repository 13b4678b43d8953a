"""Versioned environment ids: ``make("HFO-2v2-v0")``.

An id names the scenario and the simulator version, ``HFO-<offense>v<defense>-v<SIM_VERSION>``, so
that a result says which simulator produced it. ``SIM_VERSION`` goes up whenever a change alters
what an episode means (physics, referee, observations, rewards, random streams); older versions
are not kept in the package, and asking for one is an error that says which version is here.
"""

from __future__ import annotations

import re

from dcdac_jax.soccer.env import Env, make_env
from dcdac_jax.soccer.params import SCENARIOS, parse_scenario

__all__ = ["SIM_VERSION", "env_id", "make", "registered_ids"]

SIM_VERSION = 0
_ID = re.compile(r"HFO-(\d+v\d+)-v(\d+)")


def env_id(scenario: str) -> str:
    """The versioned id of a scenario name, e.g. ``"2v2" -> "HFO-2v2-v0"``."""
    return f"HFO-{parse_scenario(scenario).name}-v{SIM_VERSION}"


def registered_ids() -> list[str]:
    """The ids of the preset scenarios (any ``HFO-<n>v<m>-v0`` works too)."""
    return [env_id(name) for name in SCENARIOS]


def make(name: str, **overrides) -> Env:
    """An environment by versioned id (``"HFO-4v5-v0"``) or plain scenario name (``"4v5"``);
    ``overrides`` are ``EnvParams`` fields as in :func:`make_env`."""
    m = _ID.fullmatch(name)
    if m is None:
        if name.startswith("HFO-"):
            raise ValueError(f"{name!r} is not an id of the form HFO-<offense>v<defense>-v<version>, e.g. "
                             f"{env_id('2v2')!r}")  # fmt: skip
        return make_env(name, **overrides)
    scenario, version = m.group(1), int(m.group(2))
    if version != SIM_VERSION:
        raise ValueError(
            f"{name!r}: simulator version {version} is not this package's; it provides v{SIM_VERSION} "
            f"({env_id(scenario)})"
        )
    return make_env(scenario, **overrides)
