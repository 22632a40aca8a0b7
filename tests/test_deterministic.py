"""Two runs with the same seed give the same result."""

import numpy as np
import pytest
import torch as th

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


def test_evaluations_during_learn_do_not_change_what_is_learnt() -> None:
    # benchmarks compare the same trained models under different evaluation protocols (issue 12, twenty-seventh round):
    # greedy evaluations take no random draws from the learner, so their number and episodes leave learning as it was.
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.env_util import make_vec_env

    learnt = []
    for episodes, eval_seed in ((0, 0), (2, 11), (5, 12)):
        env = make_vec_env("Acrobot-v1", seed=5)
        model = FRIQ("FiveRuleBase", env, seed=5, replay=True, batch_size=8, n_steps=4, policy_kwargs=dict(state_cores=3))
        callback = (
            None
            if episodes == 0
            else EvalCallback(make_vec_env("Acrobot-v1", seed=eval_seed), n_eval_episodes=episodes, eval_freq=500, verbose=0)
        )
        model.learn(1500, callback=callback)
        learnt.append(model.policy.rule_q.clone())
    assert th.equal(learnt[0], learnt[1]) and th.equal(learnt[0], learnt[2])
    assert not th.equal(learnt[0], th.full_like(learnt[0], learnt[0][0]))  # it learnt something
