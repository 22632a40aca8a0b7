"""Save and load in the style of sb3-contrib's test_save_load.py."""

import numpy as np
import pytest
import torch as th
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common.env_util import make_vec_env

from sb3_friq import FRIQ, FiveRuleBase
from tests.envs import GridWorld

KWARGS = dict(state_cores=3, scaling=["ruspini"] * 4 + [10.0])


@pytest.fixture
def trained():
    model = FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=KWARGS, seed=3)
    model.learn(500)
    return model


def test_get_and_set_parameters(trained):
    params = trained.get_parameters()
    assert set(params["policy"]) == {"rule_points", "rule_q"}
    original = params["policy"]["rule_q"].clone()
    changed = {"policy": {k: v.clone() for k, v in params["policy"].items()}}
    changed["policy"]["rule_q"] += 1.0
    trained.set_parameters(changed)
    assert th.equal(trained.policy.rule_q, original + 1.0)


def test_save_load_same_greedy_actions_and_learn_after(trained, tmp_path):
    obs = np.random.default_rng(0).normal(scale=0.1, size=(100, 4)).astype(np.float32)
    actions, _ = trained.predict(obs, deterministic=True)
    trained.save(tmp_path / "model.zip")
    loaded = FRIQ.load(tmp_path / "model.zip", env=trained.get_env())
    assert th.equal(loaded.policy.rule_q, trained.policy.rule_q)
    assert np.array_equal(loaded.predict(obs, deterministic=True)[0], actions)
    assert loaded.policy_kwargs["state_cores"] == trained.policy_kwargs["state_cores"]
    q_before = loaded.policy.rule_q.clone()
    loaded.learn(200, reset_num_timesteps=False)
    assert loaded.num_timesteps == trained.num_timesteps + 200
    assert not th.equal(loaded.policy.rule_q, q_before)


def test_load_without_env_predicts(trained, tmp_path):
    trained.save(tmp_path / "model")
    loaded = FRIQ.load(tmp_path / "model")
    obs = np.zeros(4, dtype=np.float32)
    assert loaded.predict(obs, deterministic=True)[0] == trained.predict(obs, deterministic=True)[0]


def test_policy_save_and_load(trained, tmp_path):
    trained.policy.save(tmp_path / "policy.pt")
    policy = FiveRuleBase.load(tmp_path / "policy.pt")
    obs = th.as_tensor(np.random.default_rng(1).normal(scale=0.1, size=(50, 4)))
    assert th.equal(policy.q_values(obs), trained.policy.q_values(obs))


def test_resized_rule_base_round_trips(trained, tmp_path):
    # A sparse rule base (every other rule), as construction or reduction leaves it.
    keep = th.arange(0, trained.policy.n_rules, 2)
    trained.policy.set_rules(trained.policy.rule_points[keep], trained.policy.rule_q[keep] + 0.5)
    trained.save(tmp_path / "sparse.zip")
    loaded = FRIQ.load(tmp_path / "sparse.zip")
    assert loaded.policy.n_rules == len(keep)
    assert th.equal(loaded.policy.rule_points, trained.policy.rule_points)
    assert th.equal(loaded.policy.rule_q, trained.policy.rule_q)
    obs = th.as_tensor(np.random.default_rng(2).normal(scale=0.1, size=(20, 4)))
    assert th.equal(loaded.policy.q_values(obs), trained.policy.q_values(obs))


def test_set_env(tmp_path):
    env_a = make_vec_env(lambda: TimeLimit(GridWorld(3), max_episode_steps=10), n_envs=1, seed=0)
    env_b = make_vec_env(lambda: TimeLimit(GridWorld(3), max_episode_steps=10), n_envs=1, seed=1)
    model = FRIQ("FiveRuleBase", env_a, policy_kwargs=dict(state_cores=3), seed=0)
    model.learn(50)
    model.save(tmp_path / "model")
    model.set_env(env_b)
    model.learn(50, reset_num_timesteps=False)
    assert model.get_env() is env_b and model.num_timesteps == 100
    # Loading with an env of another size of vectorisation is how SB3 changes n_envs.
    env_c = make_vec_env(lambda: TimeLimit(GridWorld(3), max_episode_steps=10), n_envs=2, seed=2)
    loaded = FRIQ.load(tmp_path / "model", env=env_c)
    loaded.learn(40)
    assert loaded.n_envs == 2 and loaded._n_updates >= 40


def test_a_reduced_window_rule_base_with_nearest_rules_round_trips(tmp_path):
    # A window rule base built with nearest_rules, a rule removed (as a reduction leaves it): the file and the policy file
    # keep answering from the k nearest rules, and its rules do not go into a rule base with another k.
    kwargs = dict(state_cores=3, scaling=["ruspini"] * 4 + [100.0], neighbourhood=1, lam=2.0, nearest_rules=27)
    model = FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=kwargs, seed=4)
    model.learn(300)
    model.policy.remove_rules([0, 7])
    obs = th.as_tensor(np.random.default_rng(3).normal(scale=0.2, size=(30, 4)))
    expected = model.policy.q_values(obs)
    model.save(tmp_path / "reduced.zip")
    loaded = FRIQ.load(tmp_path / "reduced.zip")
    assert loaded.policy.nearest_rules == 27 and loaded.policy.engine.nearest == 27
    assert th.equal(loaded.policy.q_values(obs), expected)
    model.policy.save(tmp_path / "policy.pt")
    assert th.equal(FiveRuleBase.load(tmp_path / "policy.pt").q_values(obs), expected)
    other = FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=dict(kwargs, nearest_rules=8), seed=4)
    with pytest.raises(ValueError, match="nearest_rules"):
        other.set_parameters(str(tmp_path / "reduced.zip"))
    assert other.policy.n_rules == 162
