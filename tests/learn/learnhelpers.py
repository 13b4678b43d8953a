"""Small configurations and a scripted demonstration buffer shared by the learner tests."""

from __future__ import annotations

import jax

from dcdac_jax.demo import scripted_actions
from dcdac_jax.learn.config import TrainConfig
from dcdac_jax.learn.demo_buffer import make_demo_buffer
from dcdac_jax.rollout import lane_policy, reset_lanes, rollout

SCENARIO = "2v2"
ENV_OVR = {"max_trial_time": 20}  # short episodes so that a tiny chunk ends some


def tiny(**kw) -> TrainConfig:
    base = dict(
        scenario=SCENARIO,
        algo="dcdac",  # the V-trace learner unless a test names another
        num_lanes=8,
        rollout_len=8,
        num_workers=2,
        policy_lag=1,
        hidden=(32,),
        updates_per_chunk=2,
        demo_batch=16,
        ppo_epochs=2,
        ppo_minibatches=2,
        env_overrides=dict(ENV_OVR),
        share_params=False,  # one network per attacker: the layout these tests check ([A, ...] leaves)
        lr_schedule="constant",  # one rate unless a test names a schedule
        vtrace_lambda=1.0,  # eq. 1, the float64 references' V-trace, unless a test names a lambda
    )
    base.update(kw)
    return TrainConfig(**base)


def scripted_demo_buffer(cfg: TrainConfig, steps: int = 48, lanes: int = 4, seed: int = 1):
    """Roll the scripted demonstrator on a few lanes (``rollout``) and build a DemoBuffer."""
    env = cfg.make_env()
    p = env.default_params
    policy = lane_policy(lambda k, s, o: scripted_actions(k, s, p, env), lanes)

    @jax.jit
    def run(key):
        k0, k1 = jax.random.split(key)
        obs, st = reset_lanes(env, k0, lanes, p)
        return rollout(env, policy, p, st, obs, k1, steps)[1]

    return make_demo_buffer(jax.device_get(run(jax.random.PRNGKey(seed))), cfg.gamma)
