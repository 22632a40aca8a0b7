"""
The paper's cart-pole as a NumPy-vectorised SB3 ``VecEnv``: ``n`` cart-poles stepped by one set of array
operations instead of ``n`` Python ``step()`` calls. Same dynamics, rewards, failure, 1000-step success and
quantisation as :class:`~sb3_friq.envs.cartpole_paper.CartPolePaperEnv` (tested step for step against a
``DummyVecEnv`` of it), with the episode statistics a ``Monitor`` would add.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from sb3_friq.envs import cartpole_paper as paper


def quantize_batch(states: np.ndarray, mode: str | None) -> np.ndarray:
    """
    :func:`~sb3_friq.envs.cartpole_paper.quantize` for ``[n, 4]`` states (the same rounding: half to even).

    :param states: raw states ``(x, x_dot, theta, theta_dot)``
    :param mode: ``None``, ``"two_s1"``, ``"three_s1"`` or ``"martin"``
    :return: ``[n, 4]`` float64 observations
    """
    if mode is None:
        return states.copy()
    x, x_dot, theta, theta_dot = states.T
    if mode == "martin":
        theta_q = np.clip(np.round(theta / paper.THETA_STEP), -4, 4) * paper.THETA_STEP
        return np.stack([np.sign(x), np.sign(x_dot), theta_q, np.sign(theta_dot)], axis=1)
    x_dot_q = np.clip(np.round(x_dot), -1.0, 1.0)
    theta_q = np.clip(np.floor(theta / paper.THETA_STEP), -4, 4) * paper.THETA_STEP
    x_q = np.where(x >= 0, 1.0, -1.0) if mode == "two_s1" else np.clip(np.round(x), -1.0, 1.0)
    return np.stack([x_q, x_dot_q, theta_q, np.sign(theta_dot)], axis=1)


class CartPolePaperVecEnv(VecEnv):
    """
    ``num_envs`` copies of ``sb3_friq/CartPolePaper-v0`` in one vectorised env. Finished episodes reset
    automatically (the last observation in ``info["terminal_observation"]``, ``info["TimeLimit.truncated"]`` on
    success), and ``info["episode"]`` carries the episode's reward and length as SB3's ``Monitor`` reports them.

    :param num_envs: number of cart-poles
    :param initial_state: as :class:`~sb3_friq.envs.cartpole_paper.CartPolePaperEnv`
    :param quantize: as :class:`~sb3_friq.envs.cartpole_paper.CartPolePaperEnv`
    """

    def __init__(self, num_envs: int, initial_state: str | Sequence[float] = "framework", quantize: str | None = None) -> None:
        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        # The single env validates the arguments and defines the spaces.
        template = paper.CartPolePaperEnv(initial_state=initial_state, quantize=quantize)
        self.render_mode = None
        super().__init__(num_envs, template.observation_space, template.action_space)
        self.initial_state = template.initial_state
        self.quantize = quantize
        self.state = np.tile(self.initial_state, (num_envs, 1))
        self.steps = np.zeros(num_envs, dtype=np.int64)
        self.episode_returns = np.zeros(num_envs)
        self._actions = np.zeros(num_envs)
        self._start = time.time()

    def reset(self) -> VecEnvObs:
        self.state = np.tile(self.initial_state, (self.num_envs, 1))
        self.steps[:] = 0
        self.episode_returns[:] = 0.0
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return quantize_batch(self.state, self.quantize)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.clip(np.asarray(actions, dtype=np.float64).reshape(self.num_envs, -1)[:, 0], -1.0, 1.0)

    def step_wait(self) -> VecEnvStepReturn:
        x, x_dot, theta, theta_dot = self.state.T
        force = paper.FORCE_PER_ACTION * self._actions
        cos_theta, sin_theta = np.cos(theta), np.sin(theta)
        temp = (force + paper.POLE_MASS_LENGTH * theta_dot * theta_dot * sin_theta) / paper.TOTAL_MASS
        theta_acc = (paper.GRAVITY * sin_theta - cos_theta * temp) / (
            paper.POLE_HALF_LENGTH * (4.0 / 3.0 - paper.POLE_MASS * cos_theta * cos_theta / paper.TOTAL_MASS)
        )
        x_acc = temp - paper.POLE_MASS_LENGTH * theta_acc * cos_theta / paper.TOTAL_MASS
        # Explicit Euler: positions move with the old velocities.
        x, x_dot = x + paper.TAU * x_dot, x_dot + paper.TAU * x_acc
        theta, theta_dot = theta + paper.TAU * theta_dot, theta_dot + paper.TAU * theta_acc
        self.state = np.stack([x, x_dot, theta, theta_dot], axis=1)
        self.steps += 1
        failed = (np.abs(x) > paper.X_LIMIT) | (np.abs(theta) > paper.THETA_LIMIT)
        rewards = np.where(
            failed,
            -10000.0 - 50.0 * np.abs(x) - 100.0 * np.abs(theta),
            10.0 - 1000.0 * theta * theta - 5.0 * np.abs(x) - 10.0 * theta_dot,
        )
        truncated = ~failed & (self.steps >= paper.SUCCESS_STEPS)
        dones = failed | truncated
        self.episode_returns += rewards
        observations = quantize_batch(self.state, self.quantize)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(dones).tolist():
            infos[i] = {
                "terminal_observation": observations[i].copy(),
                "TimeLimit.truncated": bool(truncated[i]),
                "is_success": bool(truncated[i]),
                "episode": {
                    "r": round(float(self.episode_returns[i]), 6),
                    "l": int(self.steps[i]),
                    "t": round(time.time() - self._start, 6),
                },
            }
        if dones.any():
            self.state[dones] = self.initial_state
            self.steps[dones] = 0
            self.episode_returns[dones] = 0.0
            observations[dones] = quantize_batch(self.initial_state.reshape(1, -1), self.quantize)
        # Rewards as DummyVecEnv keeps them (float32).
        return observations, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        pass

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        raise ValueError(f"CartPolePaperVecEnv has no per-env methods (asked for {method_name!r})")

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        # Episode statistics are reported as Monitor reports them, so callers that look for Monitor get them.
        return [issubclass(Monitor, wrapper_class)] * len(self._indices(indices))

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        # The dynamics are deterministic: nothing to seed.
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def __repr__(self) -> str:
        return f"CartPolePaperVecEnv({self.num_envs}, quantize={self.quantize!r})"
