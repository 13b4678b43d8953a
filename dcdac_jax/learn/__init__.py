"""DCDAC learner components (paper section 3, SPEC section 3).

Modules:
    networks    -- per-attacker actor-critic network, stacked on a leading agent axis.
    losses      -- pure loss functions: policy gradient (eq. 2), demonstration (eq. 4),
                   value (eq. 5), entropy (eq. 6), the fused DCDAC loss (eq. 7), and the
                   baselines' behaviour-cloning, PPO-clip and GAE.
    beta        -- the adaptive demonstration weight beta (jittable controller).
    policy_lag  -- ring buffer of the last K parameter snapshots for stale workers.
"""
