"""Train the attackers of half-field offense with a JaxMARL-style IPPO script.

This is what a JaxMARL user's own training script looks like on this environment: the env is
a ``jaxmarl`` ``MultiAgentEnv`` (``dcdac_jax.adapters.jaxmarl.HFOJaxMARL``), wrapped in JaxMARL's
``LogWrapper``, vmapped over lanes, with one shared actor-critic for all attackers (flax,
optax, distrax) and PPO updates, all in one ``jax.jit``-ed ``train(key)``. Needs the ``jaxmarl``
extra (``pip install -e ".[jaxmarl]"``).

    python examples/jaxmarl_ippo.py --scenario HFO-1v0-v0 --updates 300
    python examples/jaxmarl_ippo.py --scenario MPE_simple_spread_v3   # any JaxMARL-registered env
"""

from __future__ import annotations

import argparse
import time

import distrax
import flax.linen as nn
import jax
import jax.numpy as jnp
import jaxmarl
import numpy as np
import optax
from jaxmarl.registration import registered_envs
from jaxmarl.wrappers.baselines import LogWrapper

from dcdac_jax.adapters.jaxmarl import HFOJaxMARL


class ActorCritic(nn.Module):
    num_actions: int

    @nn.compact
    def __call__(self, x):
        h = nn.relu(nn.Dense(64)(x))
        h = nn.relu(nn.Dense(64)(h))
        return nn.Dense(self.num_actions, kernel_init=nn.initializers.orthogonal(0.01))(h), nn.Dense(1)(h)[..., 0]


def make_env(scenario, **env_overrides):
    """Half-field offense through this package's JaxMARL adapter, or any environment JaxMARL
    registers (e.g. ``MPE_simple_spread_v3``) by its name."""
    if scenario in registered_envs:
        return jaxmarl.make(scenario, **env_overrides)
    return HFOJaxMARL(scenario, **env_overrides)


def make_train(scenario="HFO-1v0-v0", num_envs=32, num_steps=32, updates=100, lr=2.5e-4, gamma=0.99, lam=0.95,
               clip=0.2, ent=0.01, epochs=4, minibatches=4, **env_overrides):  # fmt: skip
    env = LogWrapper(make_env(scenario, **env_overrides))
    agents = env.agents
    num_actions = env.action_space(agents[0]).n
    obs_dim = env.observation_space(agents[0]).shape[0]
    net = ActorCritic(num_actions)
    tx = optax.chain(optax.clip_by_global_norm(0.5), optax.adam(lr, eps=1e-5))

    def batchify(d):  # {agent: [E, ...]} -> [A * E, ...]
        return jnp.concatenate([d[a] for a in agents], axis=0)

    def unbatchify(x):
        return {a: x[i * num_envs : (i + 1) * num_envs] for i, a in enumerate(agents)}

    def train(key):
        key, k_net, k_env = jax.random.split(key, 3)
        params = net.init(k_net, jnp.zeros((obs_dim,)))
        opt = tx.init(params)
        obs, state = jax.vmap(env.reset)(jax.random.split(k_env, num_envs))

        def env_step(carry, _):
            params, obs, state, key = carry
            key, k_act, k_step = jax.random.split(key, 3)
            x = batchify(obs)
            logits, value = net.apply(params, x)
            pi = distrax.Categorical(logits=logits)
            action = pi.sample(seed=k_act)
            obs2, state, reward, done, info = jax.vmap(env.step)(jax.random.split(k_step, num_envs), state,
                                                                  unbatchify(action))  # fmt: skip
            tr = (x, action, pi.log_prob(action), value, batchify(reward), batchify(done),
                  info["returned_episode_returns"].T.reshape(-1), info["returned_episode"].T.reshape(-1))  # fmt: skip
            return (params, obs2, state, key), tr

        def update(carry, _):
            params, opt, obs, state, key = carry
            (params, obs, state, key), (x, a, logp, v, r, d, ret, ended) = jax.lax.scan(
                env_step, (params, obs, state, key), None, num_steps
            )
            _, last_v = net.apply(params, batchify(obs))

            def gae_step(acc, t):
                gae, next_v = acc
                delta = r[t] + gamma * next_v * (1 - d[t]) - v[t]
                gae = delta + gamma * lam * (1 - d[t]) * gae
                return (gae, v[t]), gae

            _, adv = jax.lax.scan(gae_step, (jnp.zeros_like(last_v), last_v), jnp.arange(num_steps), reverse=True)
            targets = adv + v
            data = jax.tree.map(lambda z: z.reshape((-1,) + z.shape[2:]), (x, a, logp, adv, targets))

            def epoch(c, k):
                params, opt = c
                perm = jax.random.permutation(k, data[0].shape[0]).reshape(minibatches, -1)

                def mb(c, idx):
                    params, opt = c
                    xb, ab, lb, advb, tb = jax.tree.map(lambda z: z[idx], data)
                    advb = (advb - advb.mean()) / (advb.std() + 1e-8)

                    def loss(p):
                        logits, val = net.apply(p, xb)
                        pi = distrax.Categorical(logits=logits)
                        ratio = jnp.exp(pi.log_prob(ab) - lb)
                        pg = -jnp.minimum(ratio * advb, jnp.clip(ratio, 1 - clip, 1 + clip) * advb).mean()
                        return pg + 0.5 * jnp.square(val - tb).mean() - ent * pi.entropy().mean()

                    grads = jax.grad(loss)(params)
                    upd, opt = tx.update(grads, opt)
                    return (optax.apply_updates(params, upd), opt), None

                return jax.lax.scan(mb, (params, opt), perm)[0], None

            key, k_ep = jax.random.split(key)
            (params, opt), _ = jax.lax.scan(epoch, (params, opt), jax.random.split(k_ep, epochs))
            mean_return = jnp.sum(ret * ended) / jnp.maximum(jnp.sum(ended), 1)
            return (params, opt, obs, state, key), (mean_return, jnp.sum(ended) / len(agents))

        carry, (returns, episodes) = jax.lax.scan(update, (params, opt, obs, state, key), None, updates)
        return carry[0], returns, episodes

    return train


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="HFO-1v0-v0")
    ap.add_argument("--updates", type=int, default=300)
    ap.add_argument("--envs", type=int, default=32)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    train = jax.jit(make_train(args.scenario, num_envs=args.envs, updates=args.updates))
    t0 = time.perf_counter()
    _, returns, episodes = jax.block_until_ready(train(jax.random.key(args.seed)))
    returns, episodes = np.asarray(returns), np.asarray(episodes)
    k = max(1, len(returns) // 10)
    print(f"{args.scenario}: {args.updates} updates x {args.envs} envs x 32 steps in {time.perf_counter() - t0:.1f} s; "
          f"mean episode return (LogWrapper) first 10% {returns[:k].mean():.3f} -> last 10% {returns[-k:].mean():.3f}; "
          f"{int(episodes.sum())} episodes")  # fmt: skip


if __name__ == "__main__":
    main()
