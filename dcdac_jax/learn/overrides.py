"""``--set KEY=VALUE`` overrides of a :class:`~dcdac_jax.learn.config.TrainConfig`."""

from __future__ import annotations

import json
from collections.abc import Sequence

from dcdac_jax.learn.config import TrainConfig

__all__ = ["apply_overrides"]


def apply_overrides(config: TrainConfig, pairs: Sequence[str]) -> TrainConfig:
    """``["c_e=0.03", "beta.patience=20", "hidden=[64,64]"]`` -> a new config (``dcdac train --set``).

    Keys are :class:`TrainConfig` fields (``beta.<field>`` for :class:`BetaConfig`,
    ``env_overrides.<field>`` for ``EnvParams``); values are JSON (a bare word is a string).
    Unknown fields are refused by :meth:`TrainConfig.from_dict` and :meth:`TrainConfig.validate`.
    """
    d = config.to_dict()
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep or not key:
            raise ValueError(f"--set {pair!r}: expected KEY=VALUE, e.g. --set c_e=0.03")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        head, _, sub = key.partition(".")
        if head not in d:
            raise ValueError(f"--set {pair!r}: TrainConfig has no field {head!r}; fields: {sorted(d)}")
        if sub:
            if not isinstance(d[head], dict):
                raise ValueError(f"--set {pair!r}: {head!r} has no sub-fields")
            d[head] = {**d[head], sub: value}
        else:
            d[head] = value
    return TrainConfig.from_dict(d)
