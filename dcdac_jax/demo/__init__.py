"""Scripted demonstrator and demonstration datasets."""

from dcdac_jax.demo.policy import DemoRules, scripted_actions

__all__ = ["DemoRules", "scripted_actions"]
