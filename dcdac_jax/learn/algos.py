"""The learners by family: which train on demonstrations, which take PPO-style passes, which act
on-policy, which follow the run's beta controller (``TrainConfig.algo`` is one of :data:`ALGOS`)."""

ALGOS = ("dcdac", "impala", "bc", "ippo", "dcdac-ppo", "dcdac-appo")
DEMO_ALGOS = ("dcdac", "bc", "dcdac-ppo", "dcdac-appo")
"""The algorithms that train on a demonstration buffer."""
PPO_ALGOS = ("ippo", "dcdac-ppo", "dcdac-appo")
"""The algorithms whose RL term is a clipped surrogate over ``ppo_epochs`` passes of
``ppo_minibatches`` minibatches (IPPO and DCDAC-PPO on-policy with GAE, DCDAC-APPO on lagged
workers with V-trace)."""
ON_POLICY_ALGOS = ("bc", "ippo", "dcdac-ppo")
"""The algorithms whose workers all act on the current parameters (no policy lag)."""
BETA_ALGOS = ("dcdac", "dcdac-ppo", "dcdac-appo")
"""The algorithms whose demonstration weight is the run's beta controller (``TrainConfig.beta``)."""
DEMO_MODES = ("weight", "sample")
LR_SCHEDULES = ("constant", "linear", "linear_off")
