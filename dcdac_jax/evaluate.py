"""Policy evaluation: run a policy on L lanes until N episodes have ended, count the outcomes.

A policy is ``policy(key, state, obs) -> int32 [A]`` for one lane (vmapped here). Built-ins:
``scripted`` (the demonstrator), ``random`` (uniform over the 12 actions); a trained one is
``dcdac_jax.policies.load_policy(run_dir).lane_policy()``. The goal rate comes with a 95% Wilson interval.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import jax
import numpy as np

from dcdac_jax.demo.policy import scripted_actions
from dcdac_jax.rollout import lane_policy, reset_lanes, rollout
from dcdac_jax.soccer import GOAL, NUM_OUTCOMES, OUTCOME_NAMES, Env
from dcdac_jax.soccer.actions import random_policy as uniform_policy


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


def scripted_policy(env: Env, params):
    """The scripted demonstrator as a one-lane policy."""
    return lambda key, state, obs: scripted_actions(key, state, params, env)


def random_policy(env: Env):
    """Uniformly random high-level actions (:func:`dcdac_jax.soccer.actions.random_policy`)."""
    return uniform_policy(env.num_agents)


def make_episode_rounds(env: Env, policy: Callable, lanes: int, steps: int, params=None):
    """jit: ``key -> (outcome, episode_length, kick_fault)`` ``[T, L(, A)]`` of ``steps`` cycles of
    ``lanes`` freshly reset lanes (the environment parameters are compile-time constants; a
    policy that is a ``jax.tree_util.Partial``, as a trained one is, is an argument)."""
    params = env.default_params if params is None else params

    def run(key, pol):
        k0, k1 = jax.random.split(key)
        obs, state = reset_lanes(env, k0, lanes, params)
        _, tr = rollout(env, lane_policy(pol, lanes), params, state, obs, k1, steps)
        return tr.outcome, tr.episode_length, tr.kick_fault

    if isinstance(policy, jax.tree_util.Partial):
        jitted = jax.jit(run)
        return lambda key: jitted(key, policy)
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
    lo, hi = res.ci95
    parts = ", ".join(f"{k} {v}" for k, v in res.outcomes.items())
    return (
        f"{res.scenario} {res.policy}: goal rate {res.goal_rate:.3f} (95% CI {lo:.3f}-{hi:.3f}) over "
        f"{res.episodes} episodes; {parts}; mean length {res.mean_length:.1f} cycles; "
        f"kick faults {100 * res.kick_fault_rate:.2f}% of agent-steps"
    )
