"""FRIQ leaves the caller's policy_kwargs alone (found while measuring the defaults of issue 12)."""

import numpy as np
from stable_baselines3.common.env_util import make_vec_env

from sb3_friq import FRIQ


def test_data_cores_do_not_leak_into_the_callers_dict_and_survive_load(tmp_path):
    kwargs = dict(q_init=1.0)
    model = FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=kwargs, seed=0)
    assert kwargs == dict(q_init=1.0)  # the cores placed on data went into the model's own copy
    assert "state_cores" in model.policy_kwargs
    model.save(tmp_path / "m")
    loaded = FRIQ.load(tmp_path / "m", env=make_vec_env("CartPole-v1", n_envs=1))
    assert loaded.policy.state_cores == model.policy.state_cores
    np.testing.assert_array_equal(loaded.policy.rule_q.numpy(), model.policy.rule_q.numpy())
