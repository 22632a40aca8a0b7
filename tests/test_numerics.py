"""Numerics of long runs: huge rewards and many consecutive updates keep the rule base finite and bounded."""

import numpy as np
import pytest
import torch as th
from gymnasium.wrappers import TimeLimit

from sb3_friq import FRIQ
from tests.envs import RandomRewardEnv


@pytest.mark.slow
@pytest.mark.parametrize("lam", [3.0, 50.0])
def test_a_million_updates_with_rewards_of_1e12(lam):
    reward_scale, gamma, steps = 1e12, 0.9, 1_000_000
    model = FRIQ(
        "FiveRuleBase",
        TimeLimit(RandomRewardEnv(reward_scale), max_episode_steps=1000),
        learning_rate=1.0,  # the largest alpha allowed
        gamma=gamma,
        exploration_initial_eps=1.0,  # random action cores: the loop is not slowed by greedy choices
        exploration_final_eps=1.0,
        buffer_size=100_000,
        train_freq=(100_000, "step"),  # online mode: each train() applies (11) to 100,000 transitions in order
        policy_kwargs=dict(state_cores=[[0.0, 1.0, 2.0], [0.0, 1.0, 2.0]], lam=lam),
        seed=0,
    )
    model.learn(steps)
    q = model.policy.rule_q
    assert model._n_updates == steps
    assert th.isfinite(q).all()
    # Values of a return with |r| <= R and discount gamma lie within R / (1 - gamma).
    assert float(q.abs().max()) <= reward_scale / (1 - gamma)
    assert float(q.abs().max()) > reward_scale  # it did learn something of that size
    # Exact hits are still detected at these magnitudes (observations on the cores).
    on_cores = th.tensor([[0.0, 0.0], [1.0, 2.0], [2.0, 1.0]], dtype=th.float64)
    weights, hits = model.policy.update_weights(on_cores, th.tensor([0, 1, 0]))
    assert hits.all() and th.equal(weights.max(dim=1).values, th.ones(3, dtype=th.float64))
    q_values = model.policy.q_values(th.tensor(np.random.default_rng(0).uniform(-0.5, 2.5, (100, 2))))
    assert th.isfinite(q_values).all() and float(q_values.abs().max()) <= float(q.abs().max())
