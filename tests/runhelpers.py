"""The one tiny ``dcdac train`` run shape of the command-line tests: 1v1, 8 lanes in 2 workers,
4-step rollouts, a 16-unit network, 2 updates a chunk (64 env steps), one learning rate (so the
budget does not enter the compiled program and every test of an algorithm shares one program), in
the calibrated simulator (the quickest to compile; the default one is tested on its own)."""

from __future__ import annotations

TINY = ["--scenario", "1v1", "--sim", "calibrated", "--lanes", "8", "--workers", "2", "--quiet",
        "--set", "rollout_len=4", "--set", "hidden=[16]", "--set", "updates_per_chunk=2",
        "--set", "lr_schedule=constant", "--eval-episodes", "0"]  # fmt: skip
CHUNK = 8 * 4 * 2
"""Env steps of one chunk of :data:`TINY`."""
