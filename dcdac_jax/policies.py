"""Trained policies in five lines: load a run (or an exported file) and act.

    import jax, dcdac_jax
    policy = dcdac_jax.load_policy("runs/2v2-dcdac-s0")        # a run directory, or policy.npz
    env = dcdac_jax.make(policy.env_id)
    obs, state = env.reset(jax.random.key(0))
    actions = policy.act(jax.random.key(1), obs)                 # or policy.greedy(obs)

``act`` and ``greedy`` are pure and jittable, for one lane (``obs [A, D]``) or any batch
(``obs [..., A, D]``). :meth:`Policy.export` writes the parameters and the few facts needed to
rebuild the network to one ``.npz`` file that :func:`load_policy` reads without the trainer,
the run directory or its checkpoints.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import sys
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import traverse_util

from dcdac_jax.learn.networks import ActorCritic, apply_agents
from dcdac_jax.soccer.registry import SIM_VERSION, env_id

__all__ = ["EXPORT_FORMAT", "PRETRAINED_PREFIX", "Policy", "load_policy", "pretrained_index", "pretrained_names"]

EXPORT_FORMAT = "dcdac-policy"
_META = "__policy__"


@dataclasses.dataclass(frozen=True, eq=False)
class Policy:
    """A trained actor-critic for the attackers of one scenario.

    Attributes: ``scenario`` (e.g. ``"2v2"``), ``hidden`` (torso widths), ``params`` (network
    variables with a leading agent axis ``[P, ...]``, ``P = A`` or 1 when shared), ``source``
    (where it was loaded from).
    """

    scenario: str
    hidden: tuple[int, ...]
    params: Any
    source: str = ""

    @property
    def env_id(self) -> str:
        return env_id(self.scenario)

    @property
    def net(self) -> ActorCritic:
        return ActorCritic(hidden=tuple(self.hidden), num_actions=12)

    def logits(self, obs) -> jax.Array:
        """``obs [..., A, D] -> logits [..., A, 12]``."""
        return apply_agents(self.net, self.params, jnp.asarray(obs))[0]

    def act(self, key, obs) -> jax.Array:
        """Actions sampled from the policy (how it was trained and evaluated): int32 ``[..., A]``."""
        return jax.random.categorical(key, self.logits(obs)).astype(jnp.int32)

    def greedy(self, obs) -> jax.Array:
        """The most likely action of each attacker: int32 ``[..., A]``."""
        return jnp.argmax(self.logits(obs), axis=-1).astype(jnp.int32)

    def lane_policy(self, greedy: bool = False):
        """The one-lane ``(key, env_state, obs) -> actions`` form of ``evaluate`` and ``render``
        (sampled, or ``greedy``): a ``jax.tree_util.Partial`` whose leaves are the parameters, so
        a jitted evaluation takes them as an argument and one compiled program serves every
        policy with the same network sizes."""
        return jax.tree_util.Partial(_lane_fn(tuple(self.hidden), bool(greedy)), self.params)

    def export(self, path) -> Path:
        """Write ``path`` (``.npz``): every parameter array by its flattened name, and the meta
        JSON (format, scenario, hidden sizes, simulator version). Atomic."""
        path = Path(path)
        if path.suffix != ".npz":
            raise ValueError(f"export {path}: the file name must end in .npz")
        flat = traverse_util.flatten_dict(jax.device_get(self.params), sep="/")
        meta = dict(format=EXPORT_FORMAT, version=1, scenario=self.scenario, hidden=list(self.hidden),
                    sim_version=SIM_VERSION)  # fmt: skip
        arrays = {f"p:{k}": np.asarray(v) for k, v in flat.items()}
        arrays[_META] = np.frombuffer(json.dumps(meta).encode("utf-8"), np.uint8)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp")
        with open(tmp, "wb") as f:
            np.savez(f, **{**arrays})  # pyright: ignore[reportArgumentType]
        os.replace(tmp, path)
        return path


@functools.cache
def _lane_fn(hidden: tuple[int, ...], greedy: bool):
    """``(params, key, env_state, obs [A, D]) -> int32 [A]`` for one network shape (cached, so
    equal policies share one function and jit's cache)."""
    net = ActorCritic(hidden=hidden, num_actions=12)

    def fn(params, key, env_state, obs):
        del env_state
        logits = apply_agents(net, params, jnp.asarray(obs))[0]
        if greedy:
            return jnp.argmax(logits, axis=-1).astype(jnp.int32)
        return jax.random.categorical(key, logits).astype(jnp.int32)

    return fn


def _load_export(path: Path) -> Policy:
    with np.load(path, allow_pickle=False) as z:
        if _META not in z.files:
            raise ValueError(f"{path}: not an exported policy (no {_META} member)")
        meta = json.loads(z[_META].tobytes().decode("utf-8"))
        if meta.get("format") != EXPORT_FORMAT:
            raise ValueError(f"{path}: format {meta.get('format')!r} is not {EXPORT_FORMAT!r}")
        flat = {k[2:]: jnp.asarray(z[k]) for k in z.files if k.startswith("p:")}
    params = traverse_util.unflatten_dict(flat, sep="/")
    return _checked(Policy(str(meta["scenario"]), tuple(meta["hidden"]), params, str(path)))


def _checked(policy: Policy) -> Policy:
    bad = [jax.tree_util.keystr(p) for p, x in jax.tree_util.tree_leaves_with_path(policy.params)
           if not np.all(np.isfinite(np.asarray(x)))]  # fmt: skip
    if bad:
        raise ValueError(f"{policy.source}: non-finite parameters ({', '.join(bad[:3])})")
    return policy


PRETRAINED_PREFIX = "pretrained:"
PRETRAINED_DIR = Path(__file__).parent / "pretrained"
"""The committed teams: ``pretrained/<scenario>.npz`` (exported final policies of the default
runs) and ``pretrained/index.json`` (how each was made and its published evaluation)."""


def pretrained_names() -> list[str]:
    """The names :func:`load_policy` accepts after ``pretrained:`` (e.g. ``["2v2", "2v5", "4v5"]``)."""
    return sorted(p.stem for p in PRETRAINED_DIR.glob("*.npz"))


def pretrained_index() -> dict[str, Any]:
    """``pretrained/index.json``: per name, the training command, its evaluation (goal rate and
    95% interval over its episodes) and the demonstrator's in the same scenario."""
    path = PRETRAINED_DIR / "index.json"
    return json.loads(path.read_text()) if path.is_file() else {}


def _pretrained_path(name: str) -> Path:
    names = pretrained_names()
    if name not in names:
        raise ValueError(f"{PRETRAINED_PREFIX}{name}: no such pretrained team; available: "
                         f"{', '.join(PRETRAINED_PREFIX + n for n in names) or 'none'}")  # fmt: skip
    return PRETRAINED_DIR / f"{name}.npz"


def load_policy(source) -> Policy:
    """A :class:`Policy` from ``"pretrained:<scenario>"`` (a committed team, see
    :func:`pretrained_names`), a training run directory (its newest good checkpoint) or a file
    written by :meth:`Policy.export`; ``ValueError`` for non-finite parameters."""
    if isinstance(source, str) and source.startswith(PRETRAINED_PREFIX):
        policy = _load_export(_pretrained_path(source[len(PRETRAINED_PREFIX) :]))
        return dataclasses.replace(policy, source=source)
    path = Path(source)
    if path.is_file():
        return _load_export(path)
    if not path.is_dir():
        raise FileNotFoundError(f"{source}: neither a training run directory nor an exported policy file")
    from dcdac_jax.checkpoint import Checkpoints
    from dcdac_jax.learn.trainer import abstract_state
    from dcdac_jax.run_dir import read_run

    config, _ = read_run(path)
    step, state = Checkpoints(path / "checkpoints").restore_newest_good(
        abstract_state(config), lambda msg: print(msg, file=sys.stderr)
    )
    if step is None:
        raise FileNotFoundError(f"run {path} has no checkpoint yet")
    return _checked(Policy(config.scenario, tuple(config.hidden), state.params, f"{path} (chunk {step})"))
