"""What the ``dcdac`` subcommands share: argument checks and help texts."""

from __future__ import annotations

import json

__all__ = ["POLICY_HELP", "SIM_HELP", "WANDB_HELP", "positive", "sim_pairs"]


def positive(name: str, value) -> None:
    """``ValueError`` unless ``value`` is an integer >= 1 (``--lanes``, ``--episodes``, ...)."""
    if not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


WANDB_HELP = "also log to Weights & Biases (the wandb extra; WANDB_MODE=offline works without a network)"
POLICY_HELP = "scripted, random, pretrained:<name> (a committed team), a training run directory or an exported .npz"
SIM_HELP = (
    "the simulator: calibrated (its defense fitted to the paper's demonstrator rates), agent2d (closest to "
    "real HFO against agent2d's NPCs, exact perception as HFO's --fullstate) or server (agent2d with HFO's own "
    "perception; the default); applied before any --set"
)


def sim_pairs(name) -> list[str]:
    """``--sim NAME`` as the ``--set env_overrides.FIELD=VALUE`` pairs it stands for (None: the
    default simulator's, :data:`~dcdac_jax.soccer.params.DEFAULT_SIMULATOR`)."""
    from dcdac_jax.soccer.params import DEFAULT_SIMULATOR, simulator_overrides

    name = DEFAULT_SIMULATOR if name is None else name
    return [f"env_overrides.{k}={json.dumps(v)}" for k, v in simulator_overrides(name).items()]
