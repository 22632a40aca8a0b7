"""Observation wrappers that give a rule base coordinates it can place cores on."""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_friq.angles import angle_space, check_angle_pairs, observation_angles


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
        self.pairs = list(check_angle_pairs(pairs, space.shape[0]))
        self.observation_space = angle_space(space, self.pairs)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        """
        :param observation: the wrapped env's observation
        :return: the observation with angles
        """
        return observation_angles(np.asarray(observation), self.pairs).astype(np.float32)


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
