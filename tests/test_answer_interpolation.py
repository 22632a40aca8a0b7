"""answer_interpolation: learn with one interpolation (e.g. the neighbourhood window), answer greedily with another."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_friq import FRIQ, FiveRuleBase
from sb3_friq.reduction import greedy_observations, rule_usage
from tests.envs import GridWorld

BOX2 = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float64)
CORES = [np.linspace(-1.0, 1.0, 7).tolist()] * 2
WINDOW = dict(state_cores=CORES, neighbourhood=1, lam=2.0, scaling=["ruspini", "ruspini", 100.0])
#: The same window on GridWorld(size=3)'s bounds [0, 2].
GRID_WINDOW = dict(WINDOW, state_cores=7)


def with_random_consequents(policy: FiveRuleBase, seed: int = 0) -> FiveRuleBase:
    policy.rule_q.copy_(th.as_tensor(np.random.default_rng(seed).normal(size=policy.n_rules)))
    return policy


def every_rule_twin(policy: FiveRuleBase, **settings) -> FiveRuleBase:
    """The same rules and consequents, exact FIVE over every rule (no window)."""
    return FiveRuleBase(
        BOX2, policy.action_space, state_cores=CORES, lam=settings.get("lam", 2.0), scaling=["ruspini", "ruspini", 100.0],
        rules={"points": policy.rule_points.tolist(), "q": policy.rule_q.tolist()},
    )  # fmt: skip


def test_answers_come_from_the_answer_interpolation_and_learning_values_from_the_window():
    states = np.random.default_rng(1).uniform(-1.0, 1.0, size=(200, 2))
    window = with_random_consequents(FiveRuleBase(BOX2, spaces.Discrete(3), **WINDOW))
    answering = with_random_consequents(
        FiveRuleBase(BOX2, spaces.Discrete(3), answer_interpolation=dict(neighbourhood=None), **WINDOW)
    )
    exact = every_rule_twin(answering)
    # The learning values are the window's, bit for bit; the answers and their values are every rule's.
    assert th.equal(answering.q_values(states), window.q_values(states))
    th.testing.assert_close(answering.answer_q_values(states), exact.q_values(states), rtol=0, atol=1e-12)
    assert np.array_equal(answering.greedy_indices(states), exact.q_values(states).argmax(dim=1).numpy())
    actions, _ = answering.predict(states, deterministic=True)
    assert np.array_equal(actions, exact.q_values(states).argmax(dim=1).numpy())
    # The two interpolations disagree on some states here, so the test tells them apart.
    assert not np.array_equal(answering.greedy_indices(states), window.greedy_indices(states))
    # Without answer_interpolation the answers are the learning values' argmax.
    assert th.equal(window.answer_q_values(states), window.q_values(states))


def test_answer_interpolation_may_change_lam_alone():
    states = np.random.default_rng(2).uniform(-1.0, 1.0, size=(50, 2))
    policy = with_random_consequents(FiveRuleBase(BOX2, spaces.Discrete(2), answer_interpolation=dict(lam=4.0), **WINDOW))
    sharper = with_random_consequents(FiveRuleBase(BOX2, spaces.Discrete(2), **{**WINDOW, "lam": 4.0}))
    th.testing.assert_close(policy.answer_q_values(states), sharper.q_values(states), rtol=0, atol=1e-12)
    assert policy.lam == 2.0 and policy.engine.lam == 2.0 and policy.answer_engine.lam == 4.0


def test_learning_is_unchanged_by_answer_interpolation_and_predict_answers_with_it():
    # FRIQ's own actions (and so every update) use the learning interpolation: the same rule base, bit for bit.
    window = dict(state_cores=5, neighbourhood=1, lam=2.0, scaling=["ruspini"] * 4 + [100.0])
    models = []
    for extra in ({}, {"answer_interpolation": {"neighbourhood": None}}):
        model = FRIQ("FiveRuleBase", "CartPole-v1", replay=True, batch_size=8, policy_kwargs=dict(window, **extra), seed=3)
        models.append(model.learn(600))
    assert th.equal(models[0].policy.rule_q, models[1].policy.rule_q)
    assert not th.all(models[0].policy.rule_q == models[0].policy.q_init)
    states = np.random.default_rng(4).normal(scale=[1.0, 1.0, 0.1, 1.0], size=(300, 4))
    answered, _ = models[1].predict(states, deterministic=True)
    assert np.array_equal(answered, models[1].policy.answer_q_values(states).argmax(dim=1).numpy())
    learnt, _ = models[0].predict(states, deterministic=True)
    assert np.array_equal(learnt, models[0].policy.q_values(states).argmax(dim=1).numpy())


def test_exploring_predict_answers_greedily_with_the_answer_interpolation():
    policy_kwargs = dict(GRID_WINDOW, answer_interpolation=dict(neighbourhood=None))
    model = FRIQ("FiveRuleBase", GridWorld(size=3), policy_kwargs=policy_kwargs, seed=0)
    with_random_consequents(model.policy, seed=5)
    model.exploration_rate = 1e-9  # the exploring path, which never explores here
    states = np.random.default_rng(6).uniform(0.0, 2.0, size=(40, 2)).astype(np.float32)
    answers = model.policy.answer_q_values(states).argmax(dim=1).numpy()
    learning = model.policy.q_values(states).argmax(dim=1).numpy()
    assert not np.array_equal(answers, learning)
    for state, answer in zip(states, answers):
        action, _ = model.predict(state, deterministic=False)
        assert int(action) == int(answer)


def test_the_answer_engine_follows_a_change_of_rules():
    # lam 4 for the answers: once the window stops acting, the learning values are exact FIVE with lam 2, so the
    # answers can only equal the lam-4 twin if they still come from an answer engine, rebuilt for the new rules.
    policy = with_random_consequents(
        FiveRuleBase(BOX2, spaces.Discrete(2), answer_interpolation=dict(neighbourhood=None, lam=4.0), **WINDOW)
    )
    states = np.random.default_rng(7).uniform(-1.0, 1.0, size=(60, 2))
    before = policy.answer_q_values(states)  # builds the answer engine for the full grid
    with pytest.warns(UserWarning, match="neighbourhood acts on full grids only"):
        policy.remove_rules([3, 40])
    exact = every_rule_twin(policy, lam=4.0)
    assert policy.n_rules == 96
    answers = policy.answer_q_values(states)
    th.testing.assert_close(answers, exact.q_values(states), rtol=0, atol=1e-12)
    assert not th.allclose(answers, before) and not th.allclose(answers, policy.q_values(states))


def test_answer_interpolation_survives_save_and_load(tmp_path):
    policy_kwargs = dict(GRID_WINDOW, answer_interpolation=dict(neighbourhood=None, lam=3.0))
    model = FRIQ("FiveRuleBase", GridWorld(size=3), policy_kwargs=policy_kwargs, seed=0)
    with_random_consequents(model.policy, seed=8)
    states = np.random.default_rng(9).uniform(0.0, 2.0, size=(30, 2)).astype(np.float32)
    model.save(tmp_path / "model")
    loaded = FRIQ.load(tmp_path / "model", env=GridWorld(size=3))
    assert loaded.policy.answer_interpolation == {"neighbourhood": None, "lam": 3.0}
    assert np.array_equal(loaded.predict(states, deterministic=True)[0], model.predict(states, deterministic=True)[0])
    model.policy.save(tmp_path / "policy")
    alone = FiveRuleBase.load(tmp_path / "policy")
    assert alone.answer_interpolation == {"neighbourhood": None, "lam": 3.0}
    assert th.equal(alone.answer_q_values(states), model.policy.answer_q_values(states))


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("every_rule", "answer_interpolation must be None or a dict"),
        (dict(window=1), r"unknown key\(s\) \['window'\]"),
        (dict(neighbourhood=0), "neighbourhood must be None or an integer >= 1"),
        (dict(nearest_rules=2.5), "nearest_rules must be None or an integer >= 1"),
        (dict(lam=-1.0), r"lam \(the Shepard power\) must be finite and > 0"),
        (dict(lam="2"), r"lam \(the Shepard power\) must be finite and > 0"),
    ],
)
def test_bad_answer_interpolation_is_refused(value, message):
    with pytest.raises(ValueError, match=message):
        FiveRuleBase(BOX2, spaces.Discrete(2), answer_interpolation=value, **WINDOW)


def test_takagi_sugeno_takes_no_answer_interpolation():
    with pytest.raises(ValueError, match="TakagiSugenoRuleBase takes no answer_interpolation"):
        FRIQ("TakagiSugenoRuleBase", GridWorld(size=3), policy_kwargs=dict(state_cores=3, answer_interpolation={"lam": 2.0}))


def test_answer_settings_equal_to_the_learning_ones_share_the_learning_engine():
    policy = FiveRuleBase(BOX2, spaces.Discrete(2), answer_interpolation=dict(neighbourhood=1, lam=2.0), **WINDOW)
    assert policy.answer_engine is policy.engine
    other = FiveRuleBase(BOX2, spaces.Discrete(2), answer_interpolation=dict(lam=3.0), **WINDOW)
    assert other.answer_engine is not other.engine


def test_an_answer_window_on_rules_that_are_no_grid_warns_once_and_answers_from_every_rule():
    full = FiveRuleBase(BOX2, spaces.Discrete(2), state_cores=CORES, lam=2.0, scaling=["ruspini", "ruspini", 100.0])
    keep = np.arange(full.n_rules) != 5
    rules = {"points": full.rule_points[keep].tolist(), "q": np.random.default_rng(3).normal(size=int(keep.sum())).tolist()}
    settings = dict(state_cores=CORES, lam=2.0, scaling=["ruspini", "ruspini", 100.0], rules=rules)
    policy = FiveRuleBase(BOX2, spaces.Discrete(2), answer_interpolation=dict(neighbourhood=1, lam=3.0), **settings)
    exact = FiveRuleBase(BOX2, spaces.Discrete(2), **{**settings, "lam": 3.0})
    states = np.random.default_rng(4).uniform(-1.0, 1.0, size=(40, 2))
    with pytest.warns(UserWarning, match="answer_interpolation: neighbourhood acts on full grids only"):
        answers = policy.answer_q_values(states)
    th.testing.assert_close(answers, exact.q_values(states), rtol=0, atol=1e-12)
    policy.remove_rules([0])  # a new answer engine, and no second warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        policy.answer_q_values(states)


def test_answer_rule_weights_are_the_answer_interpolations_and_rule_usage_counts_them():
    states = np.random.default_rng(5).uniform(-1.0, 1.0, size=(40, 2))
    answering = with_random_consequents(
        FiveRuleBase(BOX2, spaces.Discrete(3), answer_interpolation=dict(neighbourhood=None), **WINDOW)
    )
    exact = every_rule_twin(answering)
    actions = answering.greedy_indices(states)
    weights = answering.answer_rule_weights(states, actions)
    th.testing.assert_close(weights, exact.rule_weights(states, actions), rtol=0, atol=1e-12)
    # The conclusion they weigh is the answer's value: (9) is linear in the consequents.
    answered = answering.answer_q_values(states)[np.arange(len(states)), actions]
    th.testing.assert_close(weights @ answering.rule_q.double(), answered, rtol=0, atol=1e-9)
    # Every rule weighs in an every-rule answer, and the window's weights leave most rules at 0.
    assert bool((weights > 0).all()) and bool((answering.rule_weights(states, actions) == 0).any())
    window = with_random_consequents(FiveRuleBase(BOX2, spaces.Discrete(3), **WINDOW))
    assert th.equal(window.answer_rule_weights(states, actions), window.rule_weights(states, actions))

    # rule_usage sums the answers' weights of the greedy answers along the greedy path; the learning weights there
    # would leave rules at 0 that every answer leans on.
    env = Wander()
    usage = rule_usage(answering, env, episodes=2, seed=0, max_steps=15)
    path = greedy_observations(answering, env, 2, 0, 15)
    expected = answering.answer_rule_weights(path, answering.greedy_indices(path)).sum(dim=0).numpy()
    np.testing.assert_allclose(usage, expected, rtol=1e-12)
    assert (usage > 0).all()
    learning = answering.rule_weights(path, answering.greedy_indices(path)).sum(dim=0).numpy()
    assert (learning == 0).any()


class Wander(gym.Env):
    """Off-core observations in [-1, 1]^2: each action moves by its own step, from a seeded start."""

    observation_space = BOX2
    action_space = spaces.Discrete(3)
    moves = np.array([[0.13, 0.05], [-0.11, 0.09], [0.07, -0.15]])

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.state = self.np_random.uniform(-0.9, 0.9, size=2)
        return self.state.copy(), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.state = np.clip(self.state + self.moves[int(action)], -1.0, 1.0)
        return self.state.copy(), 0.0, False, False, {}
