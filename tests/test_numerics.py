"""Numerics of long runs: huge rewards and many consecutive updates keep the rule base finite and bounded."""

import warnings
from typing import Any

import numpy as np
import pytest
import torch as th
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.utils import LinearSchedule

from sb3_friq import FRIQ
from sb3_friq.friq import DIVERGENCE_CHECK_EVERY, DIVERGENCE_FACTOR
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


class _StopAt(BaseCallback):
    """Stops learn() after ``steps`` steps, so that the schedules keep the full budget's pace."""

    def __init__(self, steps: int):
        super().__init__()
        self.steps = steps

    def _on_step(self) -> bool:
        return self.num_timesteps < self.steps


def _replay_mountain_car(gradient_steps: int, **kwargs: Any) -> FRIQ:
    # friq.yml's MountainCar-v0 entry of issue 12's sixth round, spelled out: 13 x 13 cores, minibatches of 32, gamma 1.
    return FRIQ(
        "FiveRuleBase",
        make_vec_env("MountainCar-v0", n_envs=1, seed=100),
        learning_rate=LinearSchedule(0.5, 0.0, 1.0),
        gamma=1.0,
        replay=True,
        batch_size=32,
        gradient_steps=gradient_steps,
        exploration_initial_eps=0.0,
        exploration_final_eps=0.0,
        policy_kwargs=dict(
            state_cores=[np.linspace(-1.2, 0.6, 13).tolist(), np.linspace(-0.07, 0.07, 13).tolist()],
            scaling=["ruspini", "ruspini", 100.0],
            q_init=0.0,
        ),
        seed=100,
        **kwargs,
    )


@pytest.mark.slow
def test_diverging_replay_updates_warn_once():
    # Two minibatches per step with gamma 1 diverge on this seed (benchmarks/q_range.py: 9.2e12 by 10,000 steps, where
    # every true value is negative); the warning says so instead of leaving the user with a policy that reads noise.
    model = _replay_mountain_car(gradient_steps=2)
    with pytest.warns(UserWarning, match="diverging") as record:
        model.learn(120_000, callback=_StopAt(5_000))
    assert sum("diverging" in str(warning.message) for warning in record) == 1
    assert float(np.abs(model.policy.q_array).max()) > DIVERGENCE_FACTOR * model.value_bound()


@pytest.mark.slow
def test_a_target_rule_base_keeps_the_diverging_updates_bounded():
    # The same two minibatches per step, their bootstrap values read from a copy of the consequents taken every 200
    # steps (target_update_interval): without it the consequents pass 1e8 by 5,000 steps (the test above).
    model = _replay_mountain_car(gradient_steps=2, target_update_interval=200)
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=".*diverging")
        model.learn(120_000, callback=_StopAt(5_000))
    assert model._train_calls >= DIVERGENCE_CHECK_EVERY
    assert float(np.abs(model.policy.q_array).max()) < 0.1 * model.value_bound()


def test_bounded_replay_updates_do_not_warn():
    model = _replay_mountain_car(gradient_steps=1)
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=".*diverging")
        model.learn(120_000, callback=_StopAt(5_000))
    assert model._train_calls >= DIVERGENCE_CHECK_EVERY  # the check ran
    # Rewards of -1 for at most 5,000 steps so far: no value beyond 5,000 (and these stay far inside it).
    assert model.value_bound() == pytest.approx(5_000.0)
    assert float(np.abs(model.policy.q_array).max()) < 0.1 * model.value_bound()


def test_value_bound_with_a_discount():
    model = FRIQ(
        "FiveRuleBase",
        "CartPole-v1",
        gamma=0.9,
        policy_kwargs=dict(state_cores=[[-1.0, 1.0], [-1.0, 1.0], [-0.2, 0.2], [-1.0, 1.0]], q_init=3.0),
        seed=0,
    )
    assert model.value_bound() == pytest.approx(3.0)  # nothing seen yet: q_init only
    model.learn(50)
    assert model.value_bound() == pytest.approx(3.0 + 1.0 / (1.0 - 0.9))  # rewards of 1, horizon 1 / (1 - gamma)
