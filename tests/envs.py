"""Small deterministic environments for the tests."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class GridWorld(gym.Env):
    """
    A ``size x size`` grid: observation ``(x, y)`` as floats on integer points, 4 actions
    (left, right, down, up), reward -1 per step and 0 on reaching the far corner (terminates).
    Every observation lies on the cores ``0..size-1`` of a full grid: FRIQ then sees only exact hits.
    """

    moves = ((-1, 0), (1, 0), (0, -1), (0, 1))

    def __init__(self, size: int = 4, continuous_action: bool = False) -> None:
        self.size = size
        self.observation_space = spaces.Box(0.0, float(size - 1), shape=(2,), dtype=np.float32)
        # A Box action in [-1, 1] whose 4 cores are -1, -1/3, 1/3, 1 stands for the same 4 moves.
        self.continuous_action = continuous_action
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32) if continuous_action else spaces.Discrete(4)
        self.position = np.zeros(2, dtype=np.int64)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.position = np.zeros(2, dtype=np.int64)
        return self.position.astype(np.float32), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self.continuous_action:
            index = int(np.argmin(np.abs(np.array([-1.0, -1 / 3, 1 / 3, 1.0]) - float(np.asarray(action).reshape(-1)[0]))))
        else:
            index = int(action)
        self.position = np.clip(self.position + np.array(self.moves[index]), 0, self.size - 1)
        at_goal = bool(np.all(self.position == self.size - 1))
        return self.position.astype(np.float32), 0.0 if at_goal else -1.0, at_goal, False, {}


class ScriptedEnv(gym.Env):
    """Plays back fixed observations and rewards whatever the action: for checking single updates by hand."""

    def __init__(self, observations: np.ndarray, rewards: list[float], terminal_at: int | None = None) -> None:
        self.observations = np.asarray(observations, dtype=np.float32)
        self.rewards = rewards
        self.terminal_at = terminal_at
        dim = self.observations.shape[1]
        self.observation_space = spaces.Box(-10.0, 10.0, shape=(dim,), dtype=np.float32)
        self.action_space = spaces.Discrete(2)
        self.t = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t = 0
        return self.observations[0].copy(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        reward = self.rewards[self.t]
        self.t += 1
        terminated = self.terminal_at is not None and self.t >= self.terminal_at
        return self.observations[self.t % len(self.observations)].copy(), reward, terminated, False, {}


class RandomRewardEnv(gym.Env):
    """
    Observations on the cores 0, 1, 2 of a 2-D grid half of the time, anywhere in [-0.5, 2.5]^2 otherwise;
    rewards uniform in [-reward_scale, reward_scale]; never terminates (wrap it in a TimeLimit).
    """

    def __init__(self, reward_scale: float = 1e12) -> None:
        self.reward_scale = reward_scale
        self.observation_space = spaces.Box(-0.5, 2.5, shape=(2,), dtype=np.float64)
        self.action_space = spaces.Discrete(2)

    def _observation(self) -> np.ndarray:
        if self.np_random.random() < 0.5:
            return self.np_random.integers(0, 3, size=2).astype(np.float64)
        return self.np_random.uniform(-0.5, 2.5, size=2)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        return self._observation(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        reward = float(self.np_random.uniform(-self.reward_scale, self.reward_scale))
        return self._observation(), reward, False, False, {}


def record_replay_batches(model: Any) -> list[tuple]:
    """Make ``model`` keep, in order, every minibatch its replay updates sample (``FRIQ._sample_replay``)."""
    batches: list[tuple] = []
    sample = model._sample_replay

    def recording_sample(batch_size: int) -> tuple:
        batch = sample(batch_size)
        batches.append(batch)
        return batch

    model._sample_replay = recording_sample
    return batches
