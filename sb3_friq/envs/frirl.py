"""
The mountain car and acrobot of the authors' FRIRL framework (``docs/method.md`` section 6), not Gymnasium's: their own
dynamics, rewards (-10 per step, +1000 at the goal), 1000-step limit, and observations quantised to the places of the
reference's rule bases. The first observation of an episode is the raw start state, as in the reference.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

MAX_STEPS = 1000
STEP_REWARD = -10.0
GOAL_REWARD = 1000.0


def quantize_to_places(value: float, first: float, spacing: float, count: int) -> float:
    """
    The place ``first + i * spacing`` nearest to ``value``, ``i = round((value - first) / spacing)`` clipped to
    ``0 .. count - 1`` (Python's ``round``: exactly halfway goes to the even index).
    """
    index = min(max(round((value - first) / spacing), 0), count - 1)
    return first + index * spacing


class _FrirlEnv(gym.Env):
    """The parts both tasks share: 3 actions (torque or force -1, 0, +1), a 1000-step limit, success at the goal."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}
    start: tuple[float, ...]

    def __init__(self) -> None:
        self.action_space = spaces.Discrete(3)  # 0, 1, 2: -1, 0, +1
        self.state = np.array(self.start, dtype=np.float64)
        self.steps = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """
        Back to the fixed start (``seed`` only seeds ``np_random``).

        :return: the raw start state (not quantised, as the reference's first observation) and an empty info dict
        """
        super().reset(seed=seed)
        self.state = np.array(self.start, dtype=np.float64)
        self.steps = 0
        return self.state.copy(), {}

    def _action_value(self, action: Any) -> float:
        index = int(np.asarray(action).reshape(-1)[0])
        if not self.action_space.contains(index):
            raise ValueError(f"action must be 0, 1 or 2 (-1, 0, +1), got {action!r}")
        return float(index - 1)

    def _finish(self, reached_goal: bool) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.steps += 1
        truncated = not reached_goal and self.steps >= MAX_STEPS
        info: dict[str, Any] = {"state": self.state.copy()}
        if reached_goal or truncated:
            info["is_success"] = reached_goal
        reward = GOAL_REWARD if reached_goal else STEP_REWARD
        return self.quantize(self.state), reward, reached_goal, truncated, info

    def quantize(self, state: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class FrirlMountainCarEnv(_FrirlEnv):
    """
    The reference's mountain car: ``v' = 0.999 (v + 0.001 a - 0.0025 cos(3 p))`` clipped to [-0.07, 0.07],
    ``p' = p + v'``, a wall at -1.5 (``p' = -1.5, v' = 0``), no right wall; -10 per step, +1000 and the end at
    ``p' >= 0.45``; start (-0.5, 0). Observations ``(p, v)`` quantised to ``p`` in {-1.5, -1.295, ..., 0.345} and ``v``
    in {-0.07, -0.042, ..., 0.07}.
    """

    start = (-0.5, 0.0)
    POSITION_PLACES = (-1.5, 0.205, 10)  # first, spacing, count
    VELOCITY_PLACES = (-0.07, 0.028, 6)

    def __init__(self) -> None:
        super().__init__()
        self.observation_space = spaces.Box(np.array([-1.5, -0.07]), np.array([0.45 + 0.07, 0.07]), dtype=np.float64)

    def quantize(self, state: np.ndarray) -> np.ndarray:
        """The observation: the position and velocity places nearest to the state."""
        return np.array(
            [quantize_to_places(state[0], *self.POSITION_PLACES), quantize_to_places(state[1], *self.VELOCITY_PLACES)]
        )

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        """:param action: 0, 1 or 2 (force -1, 0, +1)"""
        force = self._action_value(action)
        position, velocity = float(self.state[0]), float(self.state[1])
        velocity = 0.999 * (velocity + 0.001 * force - 0.0025 * math.cos(3.0 * position))
        velocity = min(max(velocity, -0.07), 0.07)
        position = position + velocity
        if position <= -1.5:
            position, velocity = -1.5, 0.0
        self.state = np.array([position, velocity])
        return self._finish(position >= 0.45)


class FrirlAcrobotEnv(_FrirlEnv):
    """
    The reference's acrobot (Sutton and Barto's two-link arm: masses 1, lengths 1, centres of mass 0.5, inertias 1,
    g = 9.8, torque -1, 0, +1 on the second joint). Per step the angular accelerations are computed once, then 4
    explicit-Euler sub-steps of 0.05 s each update the velocities, clip them (``theta1_dot`` to +-4 pi, ``theta2_dot`` to
    +-9 pi) and then the angles; the angles are then clipped (not wrapped) to [-pi, pi]. Goal ``-cos(theta1) -
    cos(theta2) >= 1`` (``theta2`` as if absolute, as the reference), -10 per step, +1000 at the goal; start (0, 0, 0, 0).
    Observations ``(theta1, theta2, theta1_dot, theta2_dot)`` quantised to the angles {-pi/2, -pi/4, 0, pi/4, pi/2} and
    the velocities {-pi/4, 0, pi/4}.
    """

    start = (0.0, 0.0, 0.0, 0.0)
    ANGLE_PLACES = (-math.pi / 2, math.pi / 4, 5)
    VELOCITY_PLACES = (-math.pi / 4, math.pi / 4, 3)
    SUBSTEPS, DT = 4, 0.05
    MAX_VELOCITY_1, MAX_VELOCITY_2 = 4 * math.pi, 9 * math.pi
    M1 = M2 = 1.0
    L1 = 1.0
    LC1 = LC2 = 0.5
    I1 = I2 = 1.0
    GRAVITY = 9.8

    def __init__(self) -> None:
        super().__init__()
        high = np.array([math.pi, math.pi, self.MAX_VELOCITY_1, self.MAX_VELOCITY_2])
        self.observation_space = spaces.Box(-high, high, dtype=np.float64)

    def quantize(self, state: np.ndarray) -> np.ndarray:
        """The observation: the angle and velocity places nearest to the state."""
        return np.array(
            [quantize_to_places(v, *self.ANGLE_PLACES) for v in state[:2]]
            + [quantize_to_places(v, *self.VELOCITY_PLACES) for v in state[2:]]
        )

    def accelerations(self, state: np.ndarray, torque: float) -> tuple[float, float]:
        """Sutton and Barto's angular accelerations ``(theta1_ddot, theta2_ddot)``."""
        theta1, theta2, velocity1, velocity2 = (float(v) for v in state)
        m1, m2, l1, lc1, lc2, i1, i2, g = self.M1, self.M2, self.L1, self.LC1, self.LC2, self.I1, self.I2, self.GRAVITY
        d1 = m1 * lc1 * lc1 + m2 * (l1 * l1 + lc2 * lc2 + 2 * l1 * lc2 * math.cos(theta2)) + i1 + i2
        d2 = m2 * (lc2 * lc2 + l1 * lc2 * math.cos(theta2)) + i2
        phi2 = m2 * lc2 * g * math.cos(theta1 + theta2 - math.pi / 2)
        phi1 = (
            -m2 * l1 * lc2 * velocity2 * velocity2 * math.sin(theta2)
            - 2 * m2 * l1 * lc2 * velocity2 * velocity1 * math.sin(theta2)
            + (m1 * lc1 + m2 * l1) * g * math.cos(theta1 - math.pi / 2)
            + phi2
        )
        acceleration2 = (torque + d2 / d1 * phi1 - m2 * l1 * lc2 * velocity1 * velocity1 * math.sin(theta2) - phi2) / (
            m2 * lc2 * lc2 + i2 - d2 * d2 / d1
        )
        acceleration1 = -(d2 * acceleration2 + phi1) / d1
        return acceleration1, acceleration2

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        """:param action: 0, 1 or 2 (torque -1, 0, +1)"""
        torque = self._action_value(action)
        acceleration1, acceleration2 = self.accelerations(self.state, torque)
        theta1, theta2, velocity1, velocity2 = (float(v) for v in self.state)
        for _ in range(self.SUBSTEPS):
            velocity1 = min(max(velocity1 + self.DT * acceleration1, -self.MAX_VELOCITY_1), self.MAX_VELOCITY_1)
            theta1 = theta1 + self.DT * velocity1
            velocity2 = min(max(velocity2 + self.DT * acceleration2, -self.MAX_VELOCITY_2), self.MAX_VELOCITY_2)
            theta2 = theta2 + self.DT * velocity2
        theta1, theta2 = min(max(theta1, -math.pi), math.pi), min(max(theta2, -math.pi), math.pi)
        self.state = np.array([theta1, theta2, velocity1, velocity2])
        return self._finish(-math.cos(theta1) - math.cos(theta2) >= 1.0)
