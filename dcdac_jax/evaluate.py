"""Policy evaluation: run a policy on L lanes until N episodes have ended, count the outcomes.

A policy is ``policy(key, state, obs) -> int32 [A]`` for one lane (vmapped here). Built-ins:
``scripted`` (the demonstrator), ``random`` (uniform over the 12 actions); a trained one is
``dcdac_jax.policies.load_policy(run_dir).lane_policy()``. The goal rate comes with a 95% Wilson interval.

A run's evaluations: :func:`evaluate_run` (its ``eval.json``), :func:`evaluate_demonstrator`
(computed once per sweep) and :func:`final_evaluation` (the end of ``dcdac train``: the trained
team and the demonstrator side by side, ``curves.png`` redrawn with the demonstrator's line).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np

from dcdac_jax.demo.policy import scripted_actions
from dcdac_jax.files import read_csv, write_json
from dcdac_jax.logs import open_logs, plot_curves, run_title
from dcdac_jax.rollout import lane_policy, reset_lanes, rollout
from dcdac_jax.run_dir import read_run
from dcdac_jax.soccer import GOAL, NUM_OUTCOMES, OUTCOME_NAMES, Env
from dcdac_jax.soccer.actions import random_policy

RUN_ITSELF = "trained:."
"""The policy name a run's own ``eval.json`` gives its trained team (the run directory it is in)."""


@dataclasses.dataclass(frozen=True)
class EvalResult:
    scenario: str
    policy: str
    episodes: int
    outcomes: dict  # name -> count
    goal_rate: float
    ci95: tuple  # Wilson interval of the goal rate
    mean_length: float
    kick_fault_rate: float  # fraction of agent-steps with a kick action but no ball

    def as_row(self) -> dict:
        d = dataclasses.asdict(self)
        d["ci95_low"], d["ci95_high"] = d.pop("ci95")
        d.update({f"n_{k}": v for k, v in d.pop("outcomes").items()})
        return d


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a binomial proportion."""
    if n == 0:
        return (float("nan"), float("nan"))
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (centre - half, centre + half)


def interval_text(low: float, high: float) -> str:
    """A rate's interval as printed, ``"0.123-0.456"``: clamped to [0, 1], where float rounding
    can put the bound of a rate of 0 or 1 just outside (``-0.000``)."""
    return f"{max(float(low), 0.0):.3f}-{min(float(high), 1.0):.3f}"


def scripted_policy(env: Env, params):
    """The scripted demonstrator as a one-lane policy (the same function for equal ``env`` and
    ``params``, so its evaluation program is built once per process)."""
    try:
        return _scripted_policy(env, params)  # pyright: ignore[reportArgumentType]  (hashable at run time)
    except TypeError:  # parameters that cannot be hashed (arrays): a policy of their own
        return _scripted_policy.__wrapped__(env, params)


@functools.lru_cache(maxsize=32)
def _scripted_policy(env: Env, params):
    return lambda key, state, obs: scripted_actions(key, state, params, env)


def make_episode_rounds(env: Env, policy: Callable, lanes: int, steps: int, params=None):
    """jit: ``key -> (outcome, episode_length, kick_fault)`` ``[T, L(, A)]`` of ``steps`` cycles of
    ``lanes`` freshly reset lanes (the environment parameters are compile-time constants; a
    policy that is a ``jax.tree_util.Partial``, as a trained one is, is an argument). The jitted
    program is kept per environment, parameters, sizes (and policy, unless it is an argument),
    so evaluations of one process trace and lower it once."""
    params = env.default_params if params is None else params
    partial = isinstance(policy, jax.tree_util.Partial)
    try:
        jitted = _rounds_program(env, lanes, steps, params, None if partial else policy)  # pyright: ignore[reportArgumentType]
    except TypeError:  # unhashable parameters or policy: a program of their own
        jitted = _rounds_program.__wrapped__(env, lanes, steps, params, None if partial else policy)
    if partial:
        return lambda key: jitted(key, policy)
    return jitted


@functools.lru_cache(maxsize=32)
def _rounds_program(env: Env, lanes: int, steps: int, params, policy: Callable | None):
    """``jax.jit`` of the rounds: ``(key, policy)`` when ``policy`` is None (an argument), else
    ``key`` with ``policy`` closed over."""

    def run(key, pol):
        k0, k1 = jax.random.split(key)
        obs, state = reset_lanes(env, k0, lanes, params)
        _, tr = rollout(env, lane_policy(pol, lanes), params, state, obs, k1, steps)
        return tr.outcome, tr.episode_length, tr.kick_fault

    if policy is None:
        return jax.jit(run)
    return jax.jit(lambda key: run(key, policy))


def evaluate(
    env: Env,
    policy: Callable,
    episodes: int,
    key,
    *,
    name: str = "policy",
    lanes: int = 256,
    params=None,
    max_rounds: int = 100,
    progress: Callable | None = None,
) -> EvalResult:
    """Run rounds of ``lanes`` x ``max_trial_time`` steps until ``episodes`` episodes ended.

    Every lane starts fresh each round. To avoid a length bias (taking the first N episodes to
    end over-samples short ones), each round keeps the first ``j`` episodes of *every* lane,
    ``j`` = the fewest any lane finished in that round (at least 1: an episode lasts at most
    ``max_trial_time`` cycles); the episodes of one lane are independent draws.
    """
    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    if not isinstance(lanes, int) or lanes < 1:
        raise ValueError(f"lanes must be an integer >= 1, got {lanes!r}")
    params = env.default_params if params is None else params
    steps = int(params.max_trial_time)
    run = make_episode_rounds(env, policy, lanes, steps, params)
    outcomes, lengths, faults, agent_steps = [], [], 0, 0
    for r in range(max_rounds):
        oc, ln, kf = jax.device_get(run(jax.random.fold_in(key, r)))  # [T, L], [T, L], [T, L, A]
        ended = oc > 0
        j = int(ended.sum(axis=0).min())
        rank = np.cumsum(ended, axis=0)  # episode number (1-based) at each step, per lane
        keep = ended & (rank <= j)
        # lane-major, then time order within a lane
        outcomes.append(oc.T[keep.T])
        lengths.append(ln.T[keep.T])
        faults += int(np.count_nonzero(kf))
        agent_steps += int(kf.size)
        done = sum(len(o) for o in outcomes)
        if progress is not None:
            progress(min(done, episodes), episodes)
        if done >= episodes:
            break
    oc = np.concatenate(outcomes)[:episodes]
    ln = np.concatenate(lengths)[:episodes]
    counts = np.bincount(oc, minlength=NUM_OUTCOMES)
    n = int(len(oc))
    goals = int(counts[GOAL])
    return EvalResult(
        scenario=env.name,
        policy=name,
        episodes=n,
        outcomes={OUTCOME_NAMES[i]: int(counts[i]) for i in range(1, NUM_OUTCOMES)},
        goal_rate=goals / max(n, 1),
        ci95=wilson_interval(goals, n),
        mean_length=float(ln.mean()) if n else float("nan"),
        kick_fault_rate=faults / max(agent_steps, 1),
    )


def format_result(res: EvalResult) -> str:
    parts = ", ".join(f"{k} {v}" for k, v in res.outcomes.items())
    return (
        f"{res.scenario} {res.policy}: goal rate {res.goal_rate:.3f} (95% CI {interval_text(*res.ci95)}) over "
        f"{res.episodes} episodes; {parts}; mean length {res.mean_length:.1f} cycles; "
        f"kick faults {100 * res.kick_fault_rate:.2f}% of agent-steps"
    )


DEMONSTRATOR_EVAL_SEED = 999
"""``jax.random.key(DEMONSTRATOR_EVAL_SEED)``: the key of every evaluation of the scripted demonstrator."""


def policy_eval_seed(seed: int) -> int:
    """The evaluation seed of a trained policy from its run's training ``seed``: ``1000 + seed``
    (apart from the training keys, which start at ``key(seed)``)."""
    return 1000 + int(seed)


def policy_eval_key(seed: int) -> jax.Array:
    """The key of a trained policy's evaluation: ``jax.random.key(policy_eval_seed(seed))``."""
    return jax.random.key(policy_eval_seed(seed))


def demonstrator_eval_key() -> jax.Array:
    """The key of every evaluation of the scripted demonstrator (``DEMONSTRATOR_EVAL_SEED``)."""
    return jax.random.key(DEMONSTRATOR_EVAL_SEED)


def trained_lane_policy(source, env: Env, greedy: bool = False):
    """One-lane policy ``(key, state, obs) -> actions`` of a trained policy (a run's newest good
    checkpoint, an exported policy file, or ``"pretrained:<scenario>"``) for ``env``;
    ``ValueError`` when its parameters are not finite or it was trained on another scenario."""
    from dcdac_jax.policies import load_policy

    policy = load_policy(source)
    if policy.scenario != env.name:
        raise ValueError(f"{source}: trained on {policy.scenario}, not {env.name}")
    return policy.lane_policy(greedy)


def evaluate_run(run_dir, episodes: int, key, name: str, extra: dict | None = None, *, lanes: int = 256) -> dict:
    """Evaluate a run's newest good checkpoint on ``episodes`` fresh episodes (``lanes`` at a time)
    and write its ``eval.json``: the ``EvalResult.as_row()`` of the policy, plus ``extra``.
    Returns the row."""
    run_dir = Path(run_dir)
    env = read_run(run_dir)[0].make_env()
    row = evaluate(env, trained_lane_policy(run_dir, env), episodes, key, name=name, lanes=lanes).as_row()
    row |= extra or {}
    write_json(run_dir / "eval.json", row)
    return row


def evaluate_scripted(env: Env, episodes: int, *, lanes: int = 256) -> EvalResult:
    """The scripted demonstrator on ``episodes`` fresh episodes of ``env`` (``lanes`` at a time),
    with :func:`demonstrator_eval_key` (so every report of it on a scenario is the same number).
    The result is kept in the result cache (:mod:`dcdac_jax.result_cache`): a later evaluation
    with the same code and settings reads it instead of playing the episodes again."""
    from dcdac_jax.result_cache import cached_json, env_settings

    def play() -> dict:
        policy = scripted_policy(env, env.default_params)
        return evaluate(env, policy, episodes, demonstrator_eval_key(), name="scripted", lanes=lanes).as_row()

    def settings() -> dict:  # TypeError for parameters that are not plain scalars: not cached
        return {**env_settings(env, env.default_params), "episodes": episodes, "lanes": lanes,
                "seed": DEMONSTRATOR_EVAL_SEED}  # fmt: skip

    row, _ = cached_json("scripted-eval", settings, play)
    return result_from_row(row)


def result_from_row(row: dict) -> EvalResult:
    """The :class:`EvalResult` of an ``EvalResult.as_row()`` dict (extra keys ignored)."""
    outcomes = {name: int(row[f"n_{name}"]) for name in OUTCOME_NAMES[1:]}
    return EvalResult(
        scenario=row["scenario"],
        policy=row["policy"],
        episodes=int(row["episodes"]),
        outcomes=outcomes,
        goal_rate=float(row["goal_rate"]),
        ci95=(float(row["ci95_low"]), float(row["ci95_high"])),
        mean_length=float(row["mean_length"]),
        kick_fault_rate=float(row["kick_fault_rate"]),
    )


def evaluate_demonstrator(env: Env, episodes: int, path) -> dict:
    """:func:`evaluate_scripted`'s ``EvalResult.as_row()`` on ``env``, computed once and kept in
    ``path`` (a sweep's or experiment's ``demonstrator.json``)."""
    path = Path(path)
    if not path.exists():
        write_json(path, evaluate_scripted(env, episodes).as_row())
    return json.loads(path.read_text())


def final_evaluation(
    run_dir, episodes: int = 1000, *, lanes: int = 256, log=None, tensorboard: bool = False, wandb: bool = False
) -> dict:
    """Evaluate a finished run's policy and the scripted demonstrator on ``episodes`` fresh
    episodes each (``lanes`` at a time); write ``eval.json`` (the policy's row with the demonstrator's under
    ``"demonstrator"``) and redraw ``curves.png`` with the demonstrator's line; with
    ``tensorboard`` / ``wandb`` also log both and the curves there. Returns that row."""
    run_dir = Path(run_dir)
    config, _ = read_run(run_dir)
    env = config.make_env()
    demo = evaluate_scripted(env, episodes, lanes=lanes)
    extra = {"demonstrator": demo.as_row()}
    row = evaluate_run(run_dir, episodes, policy_eval_key(config.seed), RUN_ITSELF, extra, lanes=lanes)
    plot_curves(run_dir / "metrics.csv", run_dir / "curves.png", run_title(config),
                demonstrator=(demo.goal_rate, demo.ci95))  # fmt: skip
    rows, _ = read_csv(run_dir / "metrics.csv")
    env_steps = int(float(rows[-1]["env_steps"])) if rows else 0
    policy = {k: v for k, v in row.items() if k != "demonstrator"}
    for lg in open_logs(run_dir, tensorboard=tensorboard, wandb=wandb):
        lg.evaluation({"policy": policy, "demonstrator": row["demonstrator"]}, env_steps)
        lg.image(run_dir / "curves.png", "curves_with_demonstrator")
        lg.close()
    return row


def format_comparison(row: dict) -> str:
    """One line: the trained team's goal rate and interval beside the demonstrator's (a
    :func:`final_evaluation` row)."""
    p, d = row, row["demonstrator"]
    verdict = ("above" if p["ci95_low"] > d["ci95_high"] else "below" if p["ci95_high"] < d["ci95_low"]
               else "level with")  # fmt: skip
    return (
        f"{p['scenario']}: trained team goal rate {p['goal_rate']:.3f} "
        f"(95% CI {interval_text(p['ci95_low'], p['ci95_high'])}), demonstrator {d['goal_rate']:.3f} "
        f"({interval_text(d['ci95_low'], d['ci95_high'])}), over {p['episodes']} episodes "
        f"each: {verdict} the demonstrator"
    )


def is_trained_spec(spec: str) -> bool:
    """Whether a ``--policy`` spec names a trained policy (pretrained, run directory or .npz)."""
    from dcdac_jax.policies import PRETRAINED_PREFIX

    return spec.startswith(PRETRAINED_PREFIX) or Path(spec).is_dir() or spec.endswith(".npz")


def policy_spec_scenario(spec: str) -> str | None:
    """The scenario a trained ``--policy`` was trained on (None for scripted / random): a run's
    ``config.json``, or the exported file's meta (small)."""
    if not is_trained_spec(spec):
        return None
    if Path(spec).is_dir():
        from dcdac_jax.run_dir import read_run

        return read_run(spec)[0].scenario
    from dcdac_jax.policies import load_policy

    return load_policy(spec).scenario


def policy_spec_simulator(spec: str) -> str | None:
    """The simulator (a :data:`~dcdac_jax.soccer.params.SIMULATORS` name) a trained team was
    trained in: a pretrained team's as its index entry records it, a run directory's as its
    ``config.json``'s env_overrides contain it; None for every other ``--policy`` spec."""
    from dcdac_jax.policies import PRETRAINED_PREFIX, pretrained_index

    if Path(spec).is_dir():
        from dcdac_jax.run_dir import read_run
        from dcdac_jax.soccer.params import simulator_of

        return simulator_of(read_run(spec)[0].env_overrides)
    if not spec.startswith(PRETRAINED_PREFIX):
        return None
    return pretrained_index().get(spec[len(PRETRAINED_PREFIX) :], {}).get("simulator")


def policy_from_spec(env, spec: str, greedy: bool = False):
    """``(one-lane policy, label)`` of a ``--policy`` spec: ``scripted``, ``random``,
    ``pretrained:<scenario>``, a run directory or an exported ``.npz`` (``greedy``: a trained
    policy's most likely actions)."""
    from dcdac_jax.policies import PRETRAINED_PREFIX

    if spec == "scripted":
        return scripted_policy(env, env.default_params), "scripted"
    if spec == "random":
        return random_policy(env.num_agents), "random"
    if not is_trained_spec(spec):
        raise ValueError(
            f"--policy must be one of: scripted, random, pretrained:<scenario>, a training run directory or an "
            f"exported .npz; {spec!r} is none"
        )
    label = spec if spec.startswith(PRETRAINED_PREFIX) else f"trained:{spec}"
    return trained_lane_policy(spec, env, greedy), label + (" (greedy)" if greedy else "")
