"""Cores FRIQ places itself: loose bounds found by a random rollout (sb3_friq.core_placement)."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_friq import FRIQ
from sb3_friq.core_placement import MIN_TERMINATIONS, loose_bounds
from sb3_friq.rule_base_settings import default_core_count


def _episodes(rng: np.random.Generator, n: int, limit: float) -> tuple[np.ndarray, np.ndarray]:
    """Live observations of a random walk in dimension 0 that ends beyond +-limit; dimension 1 is noise in [-1, 1]."""
    live, terminal = [], []
    for _ in range(n):
        x = 0.0
        while True:
            x += rng.normal(0.0, 0.2)
            observation = np.array([x, rng.uniform(-1, 1)])
            if abs(x) > limit:
                terminal.append(observation)
                break
            live.append(observation)
    return np.array(live), np.array(terminal)


def test_a_dimension_that_ends_episodes_inside_its_bounds_is_loose():
    live, terminal = _episodes(np.random.default_rng(0), 40, limit=1.0)
    loose = loose_bounds(live, terminal, np.array([-4.0, -1.0]), np.array([4.0, 1.0]))
    assert loose.tolist() == [True, False]


def test_bounds_the_live_data_fill_are_not_loose():
    live, terminal = _episodes(np.random.default_rng(0), 40, limit=1.0)
    assert not loose_bounds(live, terminal, np.array([-1.1, -1.0]), np.array([1.1, 1.0])).any()


def test_too_few_terminations_say_nothing():
    live, terminal = _episodes(np.random.default_rng(0), MIN_TERMINATIONS - 1, limit=1.0)
    assert not loose_bounds(live, terminal, np.array([-4.0, -1.0]), np.array([4.0, 1.0])).any()
    live, terminal = _episodes(np.random.default_rng(0), MIN_TERMINATIONS, limit=1.0)
    assert loose_bounds(live, terminal, np.array([-4.0, -1.0]), np.array([4.0, 1.0]))[0]


def test_infinite_bounds_are_never_loose():
    live, terminal = _episodes(np.random.default_rng(0), 40, limit=1.0)
    assert not loose_bounds(live, terminal, np.array([-np.inf, -1.0]), np.array([np.inf, 1.0])).any()


def test_cartpole_angle_cores_move_inside_the_failure_limits(capsys):
    th.set_num_threads(1)
    model = FRIQ("FiveRuleBase", "CartPole-v1", verbose=1, seed=0)
    assert "dimension(s) [2]: episodes end well inside the bounds" in capsys.readouterr().out
    cores = model.policy.state_cores
    # The pole angle (bounds +-0.419) ends an episode at +-0.2095: all five cores lie inside the failure limits.
    assert max(abs(c) for c in cores[2]) < 0.2095 and len(cores[2]) == 5
    # A random cart never leaves +-2.4: its position keeps evenly spread cores over the bounds.
    assert np.allclose(cores[0], np.linspace(-4.8, 4.8, 5))


@pytest.mark.parametrize("env_id, count", [("MountainCar-v0", 20), ("Acrobot-v1", 5), ("Pendulum-v1", 5)])
def test_envs_whose_random_episodes_rarely_terminate_keep_their_bounds(env_id, count):
    model = FRIQ("FiveRuleBase", env_id, seed=0)
    space = gym.make(env_id).observation_space
    assert isinstance(space, spaces.Box)
    for n, cores in enumerate(model.policy.state_cores):
        assert np.allclose(cores, np.linspace(space.low[n], space.high[n], count))


@pytest.mark.parametrize(
    "n_state_dims, n_action_cores, count",
    [(4, 2, 5), (2, 3, 20), (2, 11, 10), (3, 11, 5), (6, 3, 5), (3, 2, 8), (1, 2, 25), (1, 1000, 5)],
)
def test_the_default_count_spends_cartpoles_rule_budget(n_state_dims, n_action_cores, count):
    # The most cores per dimension whose full grid stays within 1250 rules (CartPole-v1: 5^4 x 2), from 5 to 25.
    assert default_core_count(n_state_dims, n_action_cores) == count
    assert (
        count == 5
        or count == 25
        or count**n_state_dims * n_action_cores <= 1250 < (count + 1) ** n_state_dims * n_action_cores
    )


def test_few_state_dimensions_get_finer_default_grids_and_given_settings_keep_theirs():
    assert FRIQ("FiveRuleBase", "CartPole-v1", seed=0).policy.n_rules == 5**4 * 2  # CartPole-v1's default is unchanged
    assert FRIQ("FiveRuleBase", "MountainCar-v0", seed=0).policy.n_rules == 20 * 20 * 3
    # Box actions count their action cores: 11 by default, 3 given.
    assert [len(c) for c in FRIQ("FiveRuleBase", "MountainCarContinuous-v0", seed=0).policy.state_cores] == [10, 10]
    three = FRIQ("FiveRuleBase", "MountainCarContinuous-v0", seed=0, policy_kwargs=dict(action_cores=[-1.0, 0.0, 1.0]))
    assert [len(c) for c in three.policy.state_cores] == [20, 20]
    # A given count, construction (its cores are places for rules) and Takagi-Sugeno keep their counts.
    assert [
        len(c) for c in FRIQ("FiveRuleBase", "MountainCar-v0", seed=0, policy_kwargs=dict(state_cores=7)).policy.state_cores
    ] == [7, 7]
    constructing = FRIQ("FiveRuleBase", "MountainCar-v0", seed=0, policy_kwargs=dict(construct=True))
    assert [len(c) for c in constructing.policy.state_cores] == [5, 5]
    assert [len(c) for c in FRIQ("TakagiSugenoRuleBase", "MountainCar-v0", seed=0).policy.state_cores] == [5, 5]


def test_the_default_count_rejects_empty_spaces():
    with pytest.raises(ValueError, match="at least one state dimension"):
        default_core_count(0, 2)


@pytest.mark.parametrize("seed", [0, 1])
def test_the_rollout_does_not_change_what_learning_sees(seed):
    # The env is re-seeded after the rollout: learning from counted cores follows the same episodes as from the same
    # cores given explicitly.
    th.set_num_threads(1)
    # (Each model is built right before it learns: SB3 seeds NumPy's global generator at construction, not in learn.)
    derived = FRIQ("FiveRuleBase", "CartPole-v1", seed=seed).policy
    cores, q_init = derived.state_cores, derived.q_init
    counted = FRIQ("FiveRuleBase", "CartPole-v1", seed=seed).learn(600)
    explicit = FRIQ("FiveRuleBase", "CartPole-v1", seed=seed, policy_kwargs=dict(state_cores=cores, q_init=q_init))
    explicit.learn(600)
    assert counted.policy.state_cores == cores
    assert th.equal(counted.policy.rule_q, explicit.policy.rule_q)
    assert not th.equal(counted.policy.rule_q, th.full_like(counted.policy.rule_q, q_init))


def test_q_init_is_optimistic_from_the_rollout_rewards(capsys):
    # CartPole pays +1 a step: q_init = 1 / (1 - gamma), an upper bound of every return.
    assert FRIQ("FiveRuleBase", "CartPole-v1", seed=0).policy.q_init == pytest.approx(100.0)
    model = FRIQ("FiveRuleBase", "CartPole-v1", gamma=0.9, seed=0, verbose=1)
    assert model.policy.q_init == pytest.approx(10.0) and "q_init = 10" in capsys.readouterr().out
    assert th.all(model.policy.rule_q == model.policy.q_init)
    assert model.policy_kwargs["q_init"] == model.policy.q_init  # saved, so that load() rebuilds the same rule base
    # Every reward negative (-1 a step): 0, the return of an episode that ends at once, is the optimistic bound.
    assert FRIQ("FiveRuleBase", "MountainCar-v0", seed=0).policy.q_init == 0.0
    # gamma = 1 has no such bound: the largest reward seen.
    assert FRIQ("FiveRuleBase", "CartPole-v1", gamma=1.0, seed=0).policy.q_init == 1.0


def test_given_settings_are_kept_and_explicit_cores_skip_the_rollout():
    assert FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=dict(q_init=3.0), seed=0).policy.q_init == 3.0
    # Explicit cores: FRIQ never steps the env before learning, so q_init keeps the policy's default.
    explicit = FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=dict(state_cores=[[-1.0, 1.0]] * 4), seed=0)
    assert explicit.policy.q_init == 0.0 and explicit.env.envs[0].get_total_steps() == 0
    assert FRIQ("TakagiSugenoRuleBase", "CartPole-v1", seed=0).policy.q_init == pytest.approx(100.0)


def test_discrete_actions_get_their_own_rules_by_default():
    model = FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=dict(state_cores=3), seed=0)
    assert model.policy_kwargs["scaling"] == {"action": 100.0}
    # A state on the grid: each action's conclusion is its own rule's consequent, not a mix of both actions' rules.
    q = model.policy.rule_q.clone()
    q[1::2] = 7.0
    model.policy.set_rules(model.policy.rule_points, q)
    np.testing.assert_allclose(model.policy.q_values(np.zeros((1, 4), dtype=np.float32)).numpy(), [[100.0, 7.0]])
    given = FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=dict(state_cores=3, scaling="ruspini"), seed=0)
    assert given.policy_kwargs["scaling"] == "ruspini"
    # Box actions keep Ruspini scaling (neighbouring action cores may share what they learnt).
    assert "scaling" not in FRIQ("FiveRuleBase", "Pendulum-v1", seed=0).policy_kwargs


def test_the_default_alpha_decays_from_one_half_to_zero():
    model = FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=dict(state_cores=3), seed=0)
    assert model.lr_schedule(1.0) == pytest.approx(0.5) and model.lr_schedule(0.5) == pytest.approx(0.25)
    assert model.lr_schedule(0.0) == pytest.approx(0.0)
    with pytest.warns(UserWarning, match="trace_kind='replacing' acts only with trace_decay > 0"):
        FRIQ("FiveRuleBase", "CartPole-v1", trace_decay=0.0, trace_kind="replacing", policy_kwargs=dict(state_cores=3), seed=0)


def test_takagi_sugeno_gets_no_action_scaling():
    model = FRIQ("TakagiSugenoRuleBase", "CartPole-v1", policy_kwargs=dict(state_cores=3), seed=0)
    assert "scaling" not in model.policy_kwargs
