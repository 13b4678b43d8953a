"""``--set KEY=VALUE`` overrides of a :class:`~dcdac_jax.learn.config.TrainConfig`."""

from __future__ import annotations

import json
from collections.abc import Sequence

from dcdac_jax.learn.config import TrainConfig

__all__ = ["apply_overrides", "override_pairs"]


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
        if head == "scenario":
            raise ValueError(
                f"--set {pair!r}: choose the scenario with --scenario (it also sets the scenario's defaults, "
                "TrainConfig.for_scenario)"
            )
        if head not in d:
            raise ValueError(f"--set {pair!r}: TrainConfig has no field {head!r}; fields: {sorted(d)}")
        if sub:
            if not isinstance(d[head], dict):
                raise ValueError(f"--set {pair!r}: {head!r} has no sub-fields")
            d[head] = {**d[head], sub: value}
        else:
            d[head] = value
    return TrainConfig.from_dict(d)


def override_pairs(config: TrainConfig, base: TrainConfig, skip: Sequence[str] = ()) -> list[str]:
    """The ``--set`` pairs that turn ``base`` into ``config`` (``apply_overrides(base, pairs) ==
    config``), in field order, leaving out the fields in ``skip``: a differing field of a dict
    field (``beta``, ``env_overrides``) as ``KEY.FIELD=VALUE``, or the whole dict where ``base``
    has a field ``config`` lacks; values as JSON, strings bare."""

    def word(value) -> str:
        return value if isinstance(value, str) else json.dumps(value)

    mine, theirs = config.to_dict(), base.to_dict()
    pairs = []
    for key, value in mine.items():
        if key in skip or value == theirs[key]:
            continue
        if isinstance(value, dict) and not set(theirs[key]) - set(value):
            pairs += [f"{key}.{k}={word(v)}" for k, v in value.items() if theirs[key].get(k) != v]
        else:
            pairs.append(f"{key}={word(value)}")
    return pairs


def env_overrides(pairs: Sequence[str], command: str) -> dict:
    """``["env_overrides.mark_radius=0", ...]`` -> ``{"mark_radius": 0}``, checked against
    :class:`EnvParams` (the ``--set`` of commands that take only simulator parameters)."""
    from dcdac_jax.soccer.params import check_env_overrides

    out = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        head, _, field = key.partition(".")
        if not sep or head != "env_overrides" or not field:
            raise ValueError(
                f"--set {pair!r}: {command} takes only env_overrides.FIELD=VALUE (the simulator's parameters)"
            )
        try:
            out[field] = json.loads(text)
        except json.JSONDecodeError:
            out[field] = text
    try:
        check_env_overrides(out)
    except TypeError as err:  # an unknown field: bad input, as a wrong value is
        raise ValueError(str(err)) from None
    return out
