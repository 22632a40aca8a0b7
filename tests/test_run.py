"""Smoke runs in the style of sb3-contrib's test_run.py, each checking an outcome."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common.env_util import make_vec_env

from sb3_friq import FRIQ, FiveRuleBase
from tests.envs import GridWorld

SMALL_CARTPOLE = dict(state_cores=3, scaling=["ruspini"] * 4 + [10.0])


@pytest.mark.parametrize("replay", [False, True])
def test_cartpole_smoke(replay):
    model = FRIQ("FiveRuleBase", "CartPole-v1", replay=replay, learning_starts=50, policy_kwargs=SMALL_CARTPOLE, seed=1)
    assert model.policy.n_rules == 3**4 * 2
    q_before = model.policy.rule_q.clone()
    model.learn(300)
    assert model.num_timesteps == 300
    assert model._n_updates > 0
    assert not np.allclose(model.policy.rule_q.numpy(), q_before.numpy())


def test_default_cartpole_derives_cores_from_data(capsys):
    model = FRIQ("FiveRuleBase", "CartPole-v1", verbose=1, seed=0)
    out = capsys.readouterr().out
    assert "state cores from" in out
    cores = model.policy_kwargs["state_cores"]
    assert len(cores) == 4 and all(len(c) == 5 and np.all(np.diff(c) > 0) for c in cores)
    # CartPole's velocity bounds are infinite: its cores must come from data, well inside +-10.
    assert max(abs(c) for dim in cores for c in dim) < 10
    assert model.policy.n_rules == 5**4 * 2


def test_two_envs_with_time_limit_and_all_gradient_steps():
    env = make_vec_env(lambda: TimeLimit(GridWorld(4), max_episode_steps=10), n_envs=2, seed=0)
    model = FRIQ(
        "FiveRuleBase",
        env,
        gradient_steps=-1,
        policy_kwargs=dict(state_cores=[[0, 1, 2, 3], [0, 1, 2, 3]]),
        seed=0,
    )
    model.learn(200)
    assert model.num_timesteps == 200
    # Online mode: every transition of both envs is used exactly once.
    assert model._n_updates == 200
    # Episodes ended by the time limit: the greedy agent then learnt the way to the goal.
    model.learn(2000)
    obs = env.reset()
    for _ in range(6):
        obs, _, dones, _ = env.step(model.predict(obs, deterministic=True)[0])
    assert dones.all()


def test_replay_gradient_steps_minus_one_counts_transitions():
    env = make_vec_env(lambda: TimeLimit(GridWorld(3), max_episode_steps=10), n_envs=2, seed=0)
    model = FRIQ("FiveRuleBase", env, replay=True, gradient_steps=-1, train_freq=4, policy_kwargs=dict(state_cores=3), seed=0)
    model.learn(80)
    # Each train() after a 4-step rollout of 2 envs makes 8 minibatch updates.
    assert model._n_updates == 80


def test_box_actions_use_cores_only():
    env = gym.make("Pendulum-v1")
    model = FRIQ(
        "FiveRuleBase",
        env,
        learning_starts=20,
        policy_kwargs=dict(state_cores=3, action_cores=[-2.0, 0.0, 2.0]),
        seed=0,
    )
    assert isinstance(model.policy, FiveRuleBase) and model.policy.n_rules == 3**3 * 3
    model.learn(200)
    actions = np.unique(model.replay_buffer.actions[:200])
    # Buffer actions are stored scaled to [-1, 1]: the cores -2, 0, 2 are -1, 0, 1.
    assert set(actions.tolist()) <= {-1.0, 0.0, 1.0} and len(actions) == 3
    action, _ = model.predict(env.observation_space.sample(), deterministic=True)
    assert action.shape == (1,) and float(action[0]) in (-2.0, 0.0, 2.0)


def test_predict_exploration():
    model = FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=SMALL_CARTPOLE, seed=0)
    obs = np.zeros((200, 4), dtype=np.float32)
    model.exploration_rate = 1.0
    random_actions, _ = model.predict(obs)
    assert set(random_actions.tolist()) == {0, 1}
    greedy, _ = model.predict(obs, deterministic=True)
    assert len(set(greedy.tolist())) == 1
    single, _ = model.predict(obs[0], deterministic=True)
    assert np.ndim(single) == 0 and single == greedy[0]


def test_cartpole_preset_builds_the_documented_rule_base():
    from sb3_friq.presets import preset

    # Since issue 12's twenty-third round: the package defaults with the mean from a tenth of learn() on.
    kwargs = preset("CartPole-v1")
    model = FRIQ("FiveRuleBase", "CartPole-v1", seed=0, **kwargs)
    assert model.policy.n_rules == 5**4 * 2 and model.averaging_start == 0.1 and model.trace_decay == 0.9
    assert model.gamma == 0.99 and np.all(model.policy.rule_q.numpy() == pytest.approx(100.0))
    # alpha decays linearly from 0.5 at the start to 0 at the end of training.
    assert model.lr_schedule(1.0) == pytest.approx(0.5) and model.lr_schedule(0.0) == pytest.approx(0.0)
    # The hand-placed preset before it: 5 * 5 * 7 * 7 cores times 2 actions, q_init 20.
    hand_placed = preset("CartPole-v1", hand_placed=True)
    model = FRIQ("FiveRuleBase", "CartPole-v1", seed=0, **hand_placed)
    assert model.policy.n_rules == 5 * 5 * 7 * 7 * 2 and model.trace_decay == 0.0
    assert model.gamma == 0.95 and np.all(model.policy.rule_q.numpy() == 20.0)
    kwargs["averaging_start"], hand_placed["policy_kwargs"]["q_init"] = 0.9, -1.0
    assert preset("CartPole-v1")["averaging_start"] == 0.1  # a fresh copy each time
    assert preset("CartPole-v1", hand_placed=True)["policy_kwargs"]["q_init"] == 20.0
    with pytest.raises(ValueError, match="no FRIQ preset"):
        preset("Pong-v5")


def test_warm_up_backlog_is_learnt_in_order_and_train_without_news_is_a_no_op():
    model = FRIQ("FiveRuleBase", "CartPole-v1", learning_starts=1500, policy_kwargs=dict(state_cores=3), seed=0)
    model.learn(1600)
    # The 1500 warm-up transitions are learnt too (in chunks), once each.
    assert model._n_updates == 1600
    q = model.policy.rule_q.clone()
    model.train(gradient_steps=1, batch_size=32)
    assert model._n_updates == 1600 and th.equal(model.policy.rule_q, q)


def test_the_callers_policy_kwargs_are_not_changed():
    # Cores placed on data used to be written into the caller's dict, so the next model got the first one's cores.
    shared = dict(state_cores=3)
    model = FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=shared, seed=0)
    assert shared == dict(state_cores=3)
    assert isinstance(model.policy_kwargs["state_cores"], list)
