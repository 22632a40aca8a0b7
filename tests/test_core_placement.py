"""Cores FRIQ places itself: loose bounds found by a random rollout (sb3_friq.core_placement)."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_friq import FRIQ
from sb3_friq.core_placement import MIN_TERMINATIONS, loose_bounds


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
    # The pole angle (bounds +-0.419) ends an episode at +-0.2095: every core lies within the random rollout's range.
    assert max(abs(c) for c in cores[2]) < 0.26 and len(cores[2]) == 5
    # A random cart never leaves +-2.4: its position keeps evenly spread cores over the bounds.
    assert np.allclose(cores[0], np.linspace(-4.8, 4.8, 5))


def test_envs_that_only_truncate_keep_their_bounds():
    model = FRIQ("FiveRuleBase", "MountainCar-v0", seed=0)
    space = gym.make("MountainCar-v0").observation_space
    assert isinstance(space, spaces.Box)
    for n, cores in enumerate(model.policy.state_cores):
        assert np.allclose(cores, np.linspace(space.low[n], space.high[n], 5))


@pytest.mark.parametrize("seed", [0, 1])
def test_the_rollout_does_not_change_what_learning_sees(seed):
    # The env is re-seeded after the rollout: learning from counted cores follows the same episodes as from the same
    # cores given explicitly.
    th.set_num_threads(1)
    # (Each model is built right before it learns: SB3 seeds NumPy's global generator at construction, not in learn.)
    cores = FRIQ("FiveRuleBase", "CartPole-v1", seed=seed).policy.state_cores
    counted = FRIQ("FiveRuleBase", "CartPole-v1", seed=seed).learn(600)
    explicit = FRIQ("FiveRuleBase", "CartPole-v1", seed=seed, policy_kwargs=dict(state_cores=cores)).learn(600)
    assert counted.policy.state_cores == cores
    assert th.equal(counted.policy.rule_q, explicit.policy.rule_q)
    assert not th.equal(counted.policy.rule_q, th.zeros_like(counted.policy.rule_q))
