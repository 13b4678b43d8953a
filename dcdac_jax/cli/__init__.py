"""The ``dcdac`` console script: train, sweep, eval, demo, render, bench, hfo.

    dcdac train --scenario 2v2 --algo dcdac --env-steps 6000000 --seed 0 --out runs/2v2
    dcdac train --resume runs/2v2
    dcdac eval --policy scripted --scenario 2v2 --episodes 2000
    dcdac eval --policy runs/2v2 --episodes 2000          # a trained run's latest checkpoint
    dcdac demo --scenario 2v2 --episodes 1000 --out demos/2v2.npz
    dcdac render --scenario 2v2 --policy scripted --out episode.png [--gif episode.gif]
    dcdac bench [--scenarios 2v2 4v5] [--lanes 1 64 1024 4096]
    dcdac hfo build                                        # the real HFO server, from source
    dcdac hfo eval --policy pretrained:2v2 --trials 500    # a team played in it

Each subcommand's arguments live beside its implementation (``train``, ``play``, ``data``, ``hfo``).
"""

from __future__ import annotations

import argparse

from dcdac_jax.cli.data import add_bench, add_demo
from dcdac_jax.cli.hfo import add_hfo
from dcdac_jax.cli.play import add_eval, add_render
from dcdac_jax.cli.train import add_sweep, add_train, config_from_args
from dcdac_jax.jax_setup import enable_compilation_cache, use_compilation_cache

__all__ = ["build_parser", "config_from_args", "enable_compilation_cache", "main", "use_compilation_cache"]


def version_string() -> str:
    """``dcdac-jax X (simulator vN: HFO-<n>v<m>-vN ids)``."""
    from dcdac_jax import __version__
    from dcdac_jax.soccer.registry import SIM_VERSION

    return f"dcdac-jax {__version__} (simulator v{SIM_VERSION}: environment ids HFO-<offense>v<defense>-v{SIM_VERSION})"


def build_parser():
    """The ``dcdac`` argument parser: every subcommand, each with its ``fn``."""
    ap = argparse.ArgumentParser(prog="dcdac", description="DCDAC soccer agents in JAX")
    ap.add_argument("--version", action="version", version=version_string())
    sub = ap.add_subparsers(dest="cmd", required=True)
    for add in (add_train, add_sweep, add_eval, add_demo, add_render, add_bench, add_hfo):
        add(sub)
    return ap


def main(argv=None):
    use_compilation_cache()  # before anything imports JAX (the parser's --version does)
    args = build_parser().parse_args(argv)
    try:
        args.fn(args)
    except Exception as err:  # bad config / input, or a run that stopped: a message, not a traceback
        from dcdac_jax.train import TrainingStopped

        if isinstance(err, (ValueError, FileNotFoundError, TrainingStopped)):
            raise SystemExit(f"dcdac {args.cmd}: error: {err}") from None
        raise
    return 0
