"""Observation wrappers that give a rule base coordinates it can place cores on."""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class CosSinToAngle(gym.ObservationWrapper):
    """
    Replace each ``(cos theta, sin theta)`` pair of a flat Box observation by the angle ``theta`` in
    ``[-pi, pi]`` (``atan2``), in the place of the cosine; the other dimensions keep their order. A grid of
    cores over ``theta`` covers the circle with one dimension instead of a 2-D grid of which only the unit circle
    is ever visited. Acrobot-v1 with ``pairs=[[0, 1], [2, 3]]`` becomes ``(theta1, theta2, dtheta1, dtheta2)``.
    Usable from an rl_zoo3 file as ``env_wrapper: [{sb3_friq.wrappers.CosSinToAngle: {pairs: [[0, 1], [2, 3]]}}]``.

    :param env: the environment (flat Box observations)
    :param pairs: ``[cos index, sin index]`` per angle
    """

    def __init__(self, env: gym.Env, pairs: Sequence[Sequence[int]]) -> None:
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, spaces.Box) or len(space.shape) != 1:
            raise ValueError(f"CosSinToAngle needs a flat Box observation space, got {space}")
        n = space.shape[0]
        used = [int(i) for pair in pairs for i in pair]
        if any(len(pair) != 2 for pair in pairs) or len(set(used)) != len(used) or not all(0 <= i < n for i in used):
            raise ValueError(f"pairs must be distinct [cos, sin] indices below {n}, got {pairs!r}")
        self.pairs = [(int(c), int(s)) for c, s in pairs]
        sines = {s for _, s in self.pairs}
        self._cos_to_sin = dict(self.pairs)
        self._order = [i for i in range(n) if i not in sines]
        low = np.array([-np.pi if i in self._cos_to_sin else space.low[i] for i in self._order], dtype=np.float32)
        high = np.array([np.pi if i in self._cos_to_sin else space.high[i] for i in self._order], dtype=np.float32)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        """
        :param observation: the wrapped env's observation
        :return: the observation with angles
        """
        values = [
            np.arctan2(observation[self._cos_to_sin[i]], observation[i]) if i in self._cos_to_sin else observation[i]
            for i in self._order
        ]
        return np.asarray(values, dtype=np.float32)


class ExactRewardInfo(gym.Wrapper):
    """
    Put each step's reward, as the float64 the env returned, into ``info["exact_reward"]``. SB3's vectorised envs and
    replay buffer keep rewards as float32; ``FRIQ(construction="reference")`` learns from this float64 value when it is
    there, as the authors' FRIRL framework (float64 throughout) does. ``sb3_friq.frirl.run_reference`` wraps its envs
    with it.

    :param env: the environment
    """

    def step(self, action: object) -> tuple[object, float, bool, bool, dict]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        info = dict(info, exact_reward=float(reward))
        return observation, reward, terminated, truncated, info
