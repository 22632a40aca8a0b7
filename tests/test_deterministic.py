"""Two runs with the same seed give the same result."""

import numpy as np
import pytest

from sb3_friq import FRIQ


@pytest.mark.parametrize("replay", [False, True])
@pytest.mark.parametrize("n_envs", [1, 2])
def test_same_seed_same_run(replay, n_envs):
    def run():
        from stable_baselines3.common.env_util import make_vec_env

        env = make_vec_env("CartPole-v1", n_envs=n_envs, seed=0)
        model = FRIQ("FiveRuleBase", env, replay=replay, learning_starts=20, policy_kwargs=dict(state_cores=3), seed=0)
        model.learn(400)
        obs = np.random.default_rng(0).normal(scale=0.1, size=(100, 4)).astype(np.float32)
        actions, _ = model.predict(obs, deterministic=False)
        return model.policy.rule_q.numpy().copy(), actions.sum(), model.replay_buffer.rewards.sum()

    q_1, actions_1, rewards_1 = run()
    q_2, actions_2, rewards_2 = run()
    assert np.array_equal(q_1, q_2)
    assert actions_1 == actions_2 and rewards_1 == rewards_2
    assert np.abs(q_1).sum() > 0
