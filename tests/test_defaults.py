"""FRIQ's env-derived defaults of the rule base (issue 12)."""

import numpy as np
from stable_baselines3.common.env_util import make_vec_env

from sb3_friq import FRIQ
from sb3_friq.friq import DISCRETE_ACTION_SCALING
from tests.envs import GridWorld


def test_discrete_actions_get_a_large_action_scaling_by_default():
    model = FRIQ("FiveRuleBase", GridWorld(3))
    assert model.policy_kwargs["scaling"] == {"action": DISCRETE_ACTION_SCALING}
    assert model.policy.scaling == {"action": DISCRETE_ACTION_SCALING}
    # Off the grid, another action's rule weighs (d / 100)^m relative to one of the chosen action's at state distance d:
    # the conclusion is (nearly) the chosen action's own; with Ruspini action scaling the other actions weigh much more.
    state = np.array([[0.5, 0.25]])
    plan = model.policy.action_weight_plans(state)[0]
    other_actions = 1 - plan.dense_weights(1, model.policy.n_rules).reshape(-1, 4)[:, 1].sum()
    assert 0 < other_actions < 1e-5
    ruspini = FRIQ("FiveRuleBase", GridWorld(3), policy_kwargs=dict(scaling="ruspini")).policy
    assert 1 - ruspini.action_weight_plans(state)[0].dense_weights(1, ruspini.n_rules).reshape(-1, 4)[:, 1].sum() > 0.1


def test_given_scaling_box_actions_and_takagi_sugeno_keep_their_own():
    assert FRIQ("FiveRuleBase", GridWorld(3), policy_kwargs=dict(scaling="ruspini")).policy.scaling == "ruspini"
    assert "scaling" not in FRIQ("FiveRuleBase", GridWorld(3, continuous_action=True)).policy_kwargs
    assert "scaling" not in FRIQ("TakagiSugenoRuleBase", GridWorld(3)).policy_kwargs


def test_defaults_do_not_leak_into_the_callers_dict_and_survive_load(tmp_path):
    kwargs = dict(q_init=1.0)
    model = FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=kwargs, seed=0)
    assert kwargs == dict(q_init=1.0)  # neither the scaling nor the cores placed on data
    model.save(tmp_path / "m")
    loaded = FRIQ.load(tmp_path / "m", env=make_vec_env("CartPole-v1", n_envs=1))
    assert loaded.policy.scaling == {"action": DISCRETE_ACTION_SCALING}
    np.testing.assert_array_equal(loaded.policy.rule_q.numpy(), model.policy.rule_q.numpy())


def test_a_model_saved_without_the_default_loads_as_it_was_saved(tmp_path):
    model = FRIQ("FiveRuleBase", GridWorld(3), policy_kwargs=dict(scaling="ruspini"))
    del model.policy_kwargs["scaling"]  # as a model saved before the default existed: Ruspini, and no scaling saved
    model.save(tmp_path / "m")
    loaded = FRIQ.load(tmp_path / "m")
    assert "scaling" not in loaded.policy_kwargs and loaded.policy.scaling == "ruspini"
