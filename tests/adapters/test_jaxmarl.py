"""The JaxMARL adapter (dcdac_jax/adapters/jaxmarl.py) is a real ``MultiAgentEnv``; JaxMARL's own
``LogWrapper`` runs on it unchanged, jitted and vmapped; a PPO script written the way JaxMARL's IPPO
baselines are (batchify / unbatchify of agents x lanes, every info leaf reshaped to the actors)
trains on it; the example training script runs."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import distrax
import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

pytest.importorskip("jaxmarl")
from jaxmarl.environments.multi_agent_env import MultiAgentEnv  # noqa: E402
from jaxmarl.environments.spaces import Box, Discrete  # noqa: E402
from jaxmarl.wrappers.baselines import LogWrapper  # noqa: E402

from dcdac_jax.adapters.jaxmarl import HFOJaxMARL  # noqa: E402
from dcdac_jax.soccer import make_env  # noqa: E402


def test_is_a_multi_agent_env_with_dict_api():
    env = HFOJaxMARL("HFO-2v2-v0")
    assert isinstance(env, MultiAgentEnv) and env.name == "HFO-2v2-v0"
    assert env.agents == ["agent_0", "agent_1"] and env.num_agents == 2
    assert env.agent_classes == {"attacker": ["agent_0", "agent_1"]}
    for a in env.agents:
        assert isinstance(env.observation_space(a), Box) and env.observation_space(a).shape == (85,)
        assert isinstance(env.action_space(a), Discrete) and env.action_space(a).n == 12
    obs, state = env.reset(jax.random.key(0))
    assert set(obs) == set(env.agents) and obs["agent_0"].shape == (85,)
    avail = env.get_avail_actions(state)
    assert set(avail) == set(env.agents) and bool(jnp.all(avail["agent_1"])) and avail["agent_1"].shape == (12,)
    assert bool(env.observation_space("agent_0").contains(obs["agent_0"]))
    obs, state, rewards, dones, infos = env.step(jax.random.key(1), state, {"agent_0": 3, "agent_1": 10})
    assert set(rewards) == set(env.agents) and set(dones) == {"agent_0", "agent_1", "__all__"}
    assert all(d.shape == () and d.dtype == jnp.bool_ for d in dones.values())
    assert all(r.shape == () and r.dtype == jnp.float32 for r in rewards.values())
    # JaxMARL's convention: every info leaf is per agent, [num_agents]
    assert set(infos) == {"outcome", "episode_length", "terminated", "truncated", "kick_fault"}
    assert all(x.shape == (2,) for x in infos.values()), {k: x.shape for k, x in infos.items()}
    assert int(infos["episode_length"][0]) == int(infos["episode_length"][1]) == 1


def test_actions_of_shape_scalar_or_one_are_the_same_step():
    env = HFOJaxMARL("HFO-2v2-v0")
    obs, state = env.reset(jax.random.key(0))
    step = env.step_env  # eager: the dictionaries become one [A] array on the host, one compiled step
    scalar = step(jax.random.key(1), state, {"agent_0": jnp.int32(3), "agent_1": jnp.int32(10)})
    column = step(jax.random.key(1), state, {"agent_0": jnp.array([3]), "agent_1": jnp.array([10])})
    python = step(jax.random.key(1), state, {"agent_0": 3, "agent_1": 10})
    for other in (column, python):
        jax.tree.map(np.testing.assert_array_equal, scalar, other)
    ref = env.hfo.step_env(jax.random.key(1), state, jnp.array([3, 10], jnp.int32), env.params)
    np.testing.assert_array_equal(column[2]["agent_1"], ref[2][1])
    with pytest.raises(ValueError, match=r"agent_0 must have shape \(\) or \(1,\).*got \(2,\)"):
        env.step_env(jax.random.key(1), state, {"agent_0": jnp.array([3, 4]), "agent_1": 10})


def test_step_env_is_the_simulators_step_and_auto_reset_is_jaxmarls():
    env = HFOJaxMARL("1v1", max_trial_time=3)
    hfo = make_env("1v1", max_trial_time=3)
    obs, state = env.reset(jax.random.key(0))
    o2, s2, r2, d2, i2 = jax.jit(env.step_env)(jax.random.key(1), state, {"agent_0": jnp.int32(5)})
    o_ref, s_ref, r_ref, te, tr, _ = jax.jit(hfo.step_env)(jax.random.key(1), state, jnp.array([5], jnp.int32))
    np.testing.assert_array_equal(o2["agent_0"], o_ref[0])
    np.testing.assert_array_equal(r2["agent_0"], r_ref[0])
    # JaxMARL's step: after the 3-cycle clock ends the episode, the state is a fresh reset
    step = jax.jit(env.step)
    for t in range(3):
        obs, state, rew, dones, infos = step(jax.random.key(10 + t), state, {"agent_0": jnp.int32(11)})
    assert bool(dones["__all__"]) and bool(jnp.all(infos["truncated"]))
    np.testing.assert_array_equal(infos["episode_length"], [3])
    assert int(state.time) == 0  # reset by JaxMARL's auto-reset


def test_log_wrapper_jitted_and_vmapped():
    env = LogWrapper(HFOJaxMARL("1v0", max_trial_time=5))
    lanes = 4
    obs, state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.key(0), lanes))
    step = jax.jit(jax.vmap(env.step))
    idle = {"agent_0": jnp.full((lanes,), 11, jnp.int32)}  # SHOOT without the ball: no command
    for t in range(5):
        obs, state, rew, dones, info = step(jax.random.split(jax.random.key(t + 1), lanes), state, idle)
    assert obs["agent_0"].shape == (lanes, 58)
    assert bool(jnp.all(dones["__all__"])) and bool(jnp.all(info["returned_episode"]))
    np.testing.assert_array_equal(info["returned_episode_lengths"], 5)  # the 5-cycle clock, every lane
    np.testing.assert_allclose(info["returned_episode_returns"][:, 0], state.returned_episode_returns[:, 0])


class TinyActorCritic(nn.Module):
    num_actions: int

    @nn.compact
    def __call__(self, x):
        h = nn.tanh(nn.Dense(16)(x))
        return distrax.Categorical(logits=nn.Dense(self.num_actions)(h)), nn.Dense(1)(h)[..., 0]


def make_baseline_style_ippo(scenario, num_envs, num_steps, updates, epochs=2, minibatches=2, **overrides):
    """``train(key)`` of an IPPO script in the pattern of JaxMARL's feed-forward IPPO baselines: one
    network shared by the agents, observations batchified agent-major to ``[num_agents * num_envs, D]``,
    sampled actions unbatchified to ``{agent: [num_envs, 1]}`` (so each lane's action has shape
    ``(1,)``), every info leaf reshaped to ``[num_agents * num_envs]``, GAE and clipped PPO epochs
    over shuffled minibatches. Returns the initial and trained parameters, the per-update losses
    ``[updates, epochs, minibatches]`` and the rollouts ``[updates, num_steps, ...]``."""
    env = LogWrapper(HFOJaxMARL(scenario, **overrides))
    agents, num_agents = env.agents, env.num_agents
    num_actors = num_agents * num_envs
    net = TinyActorCritic(env.action_space(agents[0]).n)
    tx = optax.chain(optax.clip_by_global_norm(0.5), optax.adam(1e-3))
    gamma, lam, clip = 0.99, 0.95, 0.2

    def batchify(x):
        return jnp.stack([x[a] for a in agents]).reshape((num_actors, -1))

    def unbatchify(x):
        x = x.reshape((num_agents, num_envs, -1))
        return {a: x[i] for i, a in enumerate(agents)}

    def train(key):
        key, k_net, k_env = jax.random.split(key, 3)
        params0 = net.init(k_net, jnp.zeros(env.observation_space(agents[0]).shape))
        obs, state = jax.vmap(env.reset)(jax.random.split(k_env, num_envs))

        def env_step(carry, _):
            params, state, obs, key = carry
            key, k_act, k_step = jax.random.split(key, 3)
            x = batchify(obs)
            pi, value = net.apply(params, x)
            action = pi.sample(seed=k_act)
            obs, state, reward, done, info = jax.vmap(env.step)(
                jax.random.split(k_step, num_envs), state, unbatchify(action)
            )
            info = jax.tree.map(lambda z: z.reshape((num_actors,)), info)
            tr = dict(obs=x, action=action, logp=pi.log_prob(action), value=value,
                      reward=batchify(reward).squeeze(), done=batchify(done).squeeze(), info=info)  # fmt: skip
            return (params, state, obs, key), tr

        def update(carry, _):
            params, opt, state, obs, key = carry
            (params, state, obs, key), traj = jax.lax.scan(env_step, (params, state, obs, key), None, num_steps)
            _, last_v = net.apply(params, batchify(obs))

            def gae_step(acc, t):
                gae, next_v = acc
                not_done = 1.0 - traj["done"][t]
                delta = traj["reward"][t] + gamma * next_v * not_done - traj["value"][t]
                gae = delta + gamma * lam * not_done * gae
                return (gae, traj["value"][t]), gae

            _, adv = jax.lax.scan(gae_step, (jnp.zeros_like(last_v), last_v), jnp.arange(num_steps), reverse=True)
            batch = (traj["obs"], traj["action"], traj["logp"], adv, adv + traj["value"])
            batch = jax.tree.map(lambda z: z.reshape((num_steps * num_actors,) + z.shape[2:]), batch)

            def loss_fn(p, xb, ab, lb, advb, tb):
                pi, v = net.apply(p, xb)
                ratio = jnp.exp(pi.log_prob(ab) - lb)
                advb = (advb - advb.mean()) / (advb.std() + 1e-8)
                actor = -jnp.minimum(ratio * advb, jnp.clip(ratio, 1 - clip, 1 + clip) * advb).mean()
                critic = 0.5 * jnp.square(v - tb).mean()
                entropy = pi.entropy().mean()
                return actor + 0.5 * critic - 0.01 * entropy, (actor, critic, entropy)

            def epoch(c, k):
                perm = jax.random.permutation(k, num_steps * num_actors).reshape((minibatches, -1))

                def minibatch(c, idx):
                    params, opt = c
                    (total, (actor, critic, entropy)), grads = jax.value_and_grad(loss_fn, has_aux=True)(
                        params, *jax.tree.map(lambda z: z[idx], batch)
                    )
                    upd, opt = tx.update(grads, opt, params)
                    losses = dict(total=total, actor=actor, critic=critic, entropy=entropy)
                    return (optax.apply_updates(params, upd), opt), losses

                return jax.lax.scan(minibatch, c, perm)

            key, k_ep = jax.random.split(key)
            (params, opt), losses = jax.lax.scan(epoch, (params, opt), jax.random.split(k_ep, epochs))
            return (params, opt, state, obs, key), (losses, traj)

        init = (params0, tx.init(params0), state, obs, key)
        (params, *_), (losses, traj) = jax.lax.scan(update, init, None, updates)
        return params0, params, losses, traj

    return env, train


# slow: the example script below trains the same way in the default suite, and the per-agent infos
# are test_is_a_multi_agent_env_with_dict_api's
@pytest.mark.slow
def test_baseline_style_ippo_trains_with_per_agent_infos():
    num_envs, num_steps, updates, epochs, minibatches, clock = 4, 16, 3, 2, 2, 8
    env, train = make_baseline_style_ippo("HFO-2v2-v0", num_envs, num_steps, updates, epochs, minibatches,
                                          max_trial_time=clock)  # fmt: skip
    params0, params, losses, traj = jax.block_until_ready(jax.jit(train)(jax.random.key(0)))
    a, actors = env.num_agents, env.num_agents * num_envs
    assert traj["obs"].shape == (updates, num_steps, actors, 85)
    assert traj["action"].shape == traj["reward"].shape == traj["done"].shape == (updates, num_steps, actors)
    info_keys = {"outcome", "episode_length", "terminated", "truncated", "kick_fault",
                 "returned_episode_returns", "returned_episode_lengths", "returned_episode"}  # fmt: skip
    assert set(traj["info"]) == info_keys
    assert all(x.shape == (updates, num_steps, actors) for x in traj["info"].values())
    for name, x in losses.items():
        assert x.shape == (updates, epochs, minibatches) and bool(jnp.all(jnp.isfinite(x))), name
    assert bool(jnp.all((losses["entropy"] > 0) & (losses["entropy"] <= np.log(12) + 1e-5)))
    moved = jax.tree.map(lambda p, q: bool(jnp.any(p != q)) and bool(jnp.all(jnp.isfinite(q))), params0, params)
    assert all(jax.tree.leaves(moved))

    # the info reshape is lane-major ([num_envs, num_agents] flattened), batchify agent-major
    steps = updates * num_steps
    info = {k: np.asarray(x).reshape((steps, num_envs, a)) for k, x in traj["info"].items()}
    reward = np.asarray(traj["reward"]).reshape((steps, a, num_envs)).transpose(0, 2, 1)
    done = np.asarray(traj["done"]).reshape((steps, a, num_envs)).transpose(0, 2, 1)
    ended = info["returned_episode"]
    np.testing.assert_array_equal(ended, done)
    assert ended.all(axis=-1).sum() >= num_envs * (steps // clock) and (ended.all(-1) == ended.any(-1)).all()
    np.testing.assert_array_equal(info["episode_length"][ended], info["returned_episode_lengths"][ended])
    # each agent's logged return is the sum of its own rewards over the episode that just ended
    running, returns = np.zeros((num_envs, a), np.float32), []
    for t in range(steps):
        running += reward[t]
        np.testing.assert_allclose(info["returned_episode_returns"][t][ended[t]], running[ended[t]], rtol=1e-5,
                                   atol=1e-5)  # fmt: skip
        returns += list(running[ended[t].all(-1)])
        running[ended[t]] = 0.0
    returns = np.array(returns)
    assert returns.shape[1] == a and bool(np.any(returns[:, 0] != returns[:, 1]))  # agents' own rewards


def test_example_training_script_runs():
    path = Path(__file__).parents[2] / "examples" / "jaxmarl_ippo.py"
    spec = importlib.util.spec_from_file_location("jaxmarl_ippo", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # flax modules are dataclasses: their module must be importable
    spec.loader.exec_module(mod)
    train = jax.jit(mod.make_train("HFO-1v0-v0", num_envs=4, num_steps=8, updates=3, max_trial_time=10))
    params, returns, episodes = train(jax.random.key(0))
    assert returns.shape == (3,) and bool(jnp.all(jnp.isfinite(returns)))
    assert float(episodes.sum()) >= 4 * 2  # 3 x 8 cycles of 4 lanes with a 10-cycle clock: 2 endings each
    assert all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree.leaves(params))
    # the same script builds any JaxMARL-registered environment by its name (the benchmarks' yardstick)
    mpe = mod.make_env("MPE_simple_spread_v3")
    assert not isinstance(mpe, HFOJaxMARL) and len(mpe.agents) == 3
    assert isinstance(mod.make_env("HFO-2v2-v0"), HFOJaxMARL)
