"""A step with a non-finite reward or observation never reaches the replay buffer: no update sees it, and learning goes on."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_friq import FRIQ
from tests.envs import GridWorld

CORES = dict(state_cores=[[0.0, 1.0, 2.0], [0.0, 1.0, 2.0]])


class BadStepOnce(gym.Wrapper):
    """Replaces the reward (or one observation value) of the ``at``-th step since construction, once."""

    def __init__(self, env: gym.Env, at: int, reward: float | None = None, observation: float | None = None) -> None:
        super().__init__(env)
        self.at, self.reward, self.observation, self.steps = at, reward, observation, 0

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.steps += 1
        if self.steps == self.at:
            if self.reward is not None:
                reward = self.reward
            if self.observation is not None:
                obs = obs.copy()
                obs[1] = self.observation
        return obs, reward, terminated, truncated, info


def make_model(env, replay: bool) -> FRIQ:
    # A constant alpha: a run stopped at step 7 must equal six steps of another learn() (a decaying default would not).
    return FRIQ(
        "FiveRuleBase", env, learning_rate=0.3, replay=replay, batch_size=4, exploration_initial_eps=0.3, policy_kwargs=CORES,
        seed=0,
    )  # fmt: skip


@pytest.mark.parametrize("replay", [False, True])
@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf"), 1e300])
@pytest.mark.filterwarnings("ignore:overflow encountered in cast:RuntimeWarning")
def test_non_finite_reward_is_refused_before_any_update(replay, value):
    model = make_model(BadStepOnce(GridWorld(3), at=7, reward=value), replay)
    with pytest.raises(ValueError, match=r"env 0 returned a non-finite reward, -?(nan|inf), at timestep 7") as error:
        model.learn(50)
    assert "reset_num_timesteps=False" in str(error.value)
    # Exactly what six good steps give: the seventh changed nothing, and the buffer holds no trace of it.
    twin = make_model(GridWorld(3), replay)
    twin.learn(6)
    assert th.equal(model.policy.rule_q, twin.policy.rule_q)
    assert model.replay_buffer.pos == 6 and np.isfinite(model.replay_buffer.rewards).all()
    # Learning continues (the env is reset first) and every consequent stays finite.
    model.learn(200, reset_num_timesteps=False)
    assert model.num_timesteps == 207
    assert th.isfinite(model.policy.rule_q).all()
    assert not th.equal(model.policy.rule_q, twin.policy.rule_q)


def test_reward_beyond_the_limit_is_refused():
    model = make_model(BadStepOnce(GridWorld(3), at=3, reward=1e200), replay=False)
    # A float64 VecEnv keeps the value (DummyVecEnv would store it as float32, i.e. inf).
    model.env.buf_rews = model.env.buf_rews.astype(np.float64)
    with pytest.raises(ValueError, match=r"env 0 returned a reward beyond \+-1e\+100, 1e\+200, at timestep 3"):
        model.learn(10)


@pytest.mark.parametrize("replay", [False, True])
def test_nan_observation_is_refused_and_learning_continues(replay):
    model = make_model(BadStepOnce(GridWorld(3), at=5, observation=float("nan")), replay)
    message = r"env 0 returned an observation with NaN or inf in dimension\(s\) \[1\] at timestep 5"
    with pytest.raises(ValueError, match=message):
        model.learn(50)
    twin = make_model(GridWorld(3), replay)
    twin.learn(4)
    assert th.equal(model.policy.rule_q, twin.policy.rule_q)
    assert np.isfinite(model.replay_buffer.next_observations[: model.replay_buffer.pos]).all()
    # Earlier, the stale NaN observation failed the next learn() again; now the env is reset and learning goes on.
    model.learn(100, reset_num_timesteps=False)
    assert model.num_timesteps == 105 and th.isfinite(model.policy.rule_q).all()


def test_the_env_with_the_bad_step_is_named():
    env = DummyVecEnv([lambda: GridWorld(3), lambda: BadStepOnce(GridWorld(3), at=2, reward=float("nan"))])
    model = make_model(env, replay=False)
    with pytest.raises(ValueError, match=r"env 1 returned a non-finite reward, nan, at timestep 4"):
        model.learn(20)
    assert model._n_updates == 2  # the first step of both envs


class NanTerminal(gym.Wrapper):
    """The terminal observation of the first episode has an inf (the reset observation after it is fine)."""

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if terminated or truncated:
            obs = np.array([np.inf, 0.0], dtype=np.float32)
        return obs, reward, terminated, truncated, info


def test_a_non_finite_terminal_observation_is_refused():
    env = NanTerminal(gym.wrappers.TimeLimit(GridWorld(3), max_episode_steps=3))
    model = make_model(env, replay=False)
    with pytest.raises(ValueError, match=r"NaN or inf in dimension\(s\) \[0\] at timestep 3"):
        model.learn(20)
    assert model._n_updates == 2


class NanReset(gym.Wrapper):
    def reset(self, **kwargs):
        _, info = self.env.reset(**kwargs)
        return np.array([0.0, np.nan], dtype=np.float32), info


def test_a_non_finite_reset_observation_is_refused():
    model = make_model(NanReset(GridWorld(3)), replay=False)
    q_before = model.policy.rule_q.clone()
    with pytest.raises(ValueError, match=r"env 0 returned an observation with NaN or inf in dimension\(s\) \[1\] from reset"):
        model.learn(20)
    assert th.equal(model.policy.rule_q, q_before) and model.replay_buffer.pos == 0
