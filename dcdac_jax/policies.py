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
import sys
import zipfile
import zlib
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import traverse_util

from dcdac_jax.files import atomic_file
from dcdac_jax.learn.networks import ActorCritic, apply_agents
from dcdac_jax.soccer.params import parse_scenario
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

    @property
    def obs_shape(self) -> tuple[int, int]:
        """``(A, D)``: the attackers and the features each observes in the policy's scenario."""
        sc = parse_scenario(self.scenario)
        return sc.num_offense, sc.obs_dim

    def logits(self, obs) -> jax.Array:
        """``obs [..., A, D] -> logits [..., A, 12]``; ``ValueError`` for observations of another shape
        (a static check: jittable)."""
        obs = jnp.asarray(obs)
        a, d = self.obs_shape
        if obs.ndim < 2 or tuple(obs.shape[-2:]) != (a, d):
            raise ValueError(
                f"{self.scenario} policy: observations must have shape [..., A, D] = [..., {a}, {d}] "
                f"({a} attackers, {d} features each), got {tuple(obs.shape)}"
            )
        return apply_agents(self.net, self.params, obs)[0]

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
        with atomic_file(path, "wb") as f:
            np.savez(f, **{**arrays})  # pyright: ignore[reportArgumentType]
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


_EXPECTED = f"expected an .npz written by Policy.export: parameter arrays 'p:<name>' and a {_META!r} meta member"
_UNREADABLE = (ValueError, EOFError, OSError, zipfile.BadZipFile, zlib.error, KeyError, NotImplementedError)


def _not_a_policy(path: Path, why: str) -> ValueError:
    return ValueError(f"{path}: not a dcdac-jax policy file: {why}; {_EXPECTED}")


def _member(path: Path, z, name: str) -> np.ndarray:
    """Member ``name`` of the open archive ``z``; ``ValueError`` (not numpy's) if unreadable."""
    try:
        return z[name]
    except ValueError:  # an object array: numpy refuses it without allow_pickle
        raise _not_a_policy(path, f"member {name!r} holds Python objects, not numbers") from None
    except _UNREADABLE as e:
        raise _not_a_policy(path, f"member {name!r} is unreadable ({type(e).__name__}: {e})") from None


def _read_meta(path: Path, z) -> dict[str, Any]:
    members = list(z.files)
    if _META not in members:
        if "__meta__" in members:
            raise _not_a_policy(path, "it looks like a demonstration dataset (a '__meta__' member)")
        shown = ", ".join(repr(m) for m in members[:5]) + (", ..." if len(members) > 5 else "")
        raise _not_a_policy(path, f"no {_META!r} member (it holds {shown or 'nothing'})")
    raw = _member(path, z, _META)
    try:
        meta = json.loads(raw.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise _not_a_policy(path, f"its {_META!r} member is not JSON") from None
    if not isinstance(meta, dict) or meta.get("format") != EXPORT_FORMAT:
        fmt = meta.get("format") if isinstance(meta, dict) else None
        raise _not_a_policy(path, f"its meta format is {fmt!r}, not {EXPORT_FORMAT!r}")
    hidden = meta.get("hidden")
    if not isinstance(meta.get("scenario"), str) or not (
        isinstance(hidden, list) and all(isinstance(h, int) and h > 0 for h in hidden)
    ):
        raise _not_a_policy(path, "its meta lacks a scenario name or a list of hidden sizes")
    try:
        parse_scenario(meta["scenario"])
    except ValueError as e:
        raise _not_a_policy(path, f"its meta scenario is invalid ({e})") from None
    return meta


def _shapes(tree) -> dict[str, tuple[int, ...]]:
    """Each leaf's shape by its ``/``-joined path (``params/torso_0/kernel``)."""
    return {"/".join(str(getattr(k, "key", k)) for k in p): tuple(np.shape(x))
            for p, x in jax.tree_util.tree_leaves_with_path(tree)}  # fmt: skip


def _check_structure(path: Path, policy: Policy) -> None:
    """The parameters are the network of the meta's scenario and hidden sizes, with one leading
    agent axis (``A`` copies or 1 shared)."""
    a, d = policy.obs_shape
    want = _shapes(jax.eval_shape(lambda: policy.net.init(jax.random.key(0), jnp.zeros((d,)))))
    got = _shapes(policy.params)
    copies = {shape[0] for shape in got.values() if shape}
    lead = copies.pop() if len(copies) == 1 else None
    if set(got) != set(want) or lead not in (1, a) or any(got[k] != (lead, *want[k]) for k in want):
        wrong = sorted(set(got) ^ set(want)) or sorted(k for k in want if got[k][1:] != want[k]) or sorted(got)
        raise _not_a_policy(
            path,
            f"its parameters are not the {policy.scenario} network with hidden sizes {list(policy.hidden)} "
            f"and {'1 copy' if a == 1 else f'1 (shared) or {a} copies'} (first mismatch: {wrong[0]!r})",
        )


def _load_export(path: Path) -> Policy:
    try:
        z = np.load(path, allow_pickle=False)
    except PermissionError:
        raise
    except _UNREADABLE as e:
        why = "neither a zip archive nor an .npy array" if isinstance(e, ValueError) else f"{type(e).__name__}: {e}"
        raise _not_a_policy(path, f"not an .npz archive ({why})") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise _not_a_policy(path, f"a single .npy array of shape {np.shape(z)}, not an .npz archive")
    with z:
        meta = _read_meta(path, z)
        flat = {k[2:]: jnp.asarray(_member(path, z, k)) for k in z.files if k.startswith("p:")}
    if not flat:
        raise _not_a_policy(path, "no parameter arrays ('p:<name>' members)")
    params = traverse_util.unflatten_dict(flat, sep="/")
    policy = _checked(Policy(str(meta["scenario"]), tuple(meta["hidden"]), params, str(path)))
    _check_structure(path, policy)
    return policy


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
