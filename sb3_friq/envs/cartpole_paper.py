"""The cart-pole of the FRIQ paper (after José Antonio Martín H.'s discrete SARSA cart-pole), docs/method.md section 7."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

GRAVITY = 9.8
CART_MASS = 1.0
POLE_MASS = 0.1
TOTAL_MASS = CART_MASS + POLE_MASS
POLE_HALF_LENGTH = 0.5
POLE_MASS_LENGTH = POLE_MASS * POLE_HALF_LENGTH
FORCE_PER_ACTION = 10.0  # force = action * 10 N, action in [-1, 1]
TAU = 0.02  # explicit Euler step, seconds
X_LIMIT = 4.0  # failure when |x| > 4
THETA_LIMIT = math.radians(45.0)  # failure when |theta| > 45 degrees
SUCCESS_STEPS = 1000
THETA_STEP = math.radians(3.0)  # theta cores every 3 degrees ...
THETA_CLIP = math.radians(12.0)  # ... from -12 to 12 degrees

INITIAL_STATES = {"framework": (1.0, 0.0, 0.0, 0.0), "martin": (0.0, 0.0, 0.0, 0.01)}
QUANTIZERS = (None, "two_s1", "three_s1", "martin")


def _sign(value: float) -> float:
    return float(np.sign(value))  # 0 stays 0


def quantize(state: np.ndarray, mode: str | None) -> np.ndarray:
    """
    The observation the agent sees (docs/method.md section 7).

    - ``None``: the raw state ``(x, x_dot, theta, theta_dot)``;
    - ``"two_s1"`` / ``"three_s1"``: the reference framework's quantisation, ``x_dot -> round`` clipped to
      [-1, 1], ``theta -> floor(theta / 3 deg) * 3 deg`` clipped to +-12 deg, ``theta_dot -> sign``; ``x`` is
      snapped to {-1, 1} (``x >= 0 -> 1``) for two s1 states, and to {-1, 0, 1} by rounding (``|x| < 0.5 -> 0``)
      for three. docs/method.md section 7 gives ``sign(x)`` for the framework, but ``x`` is exactly 0 only at the start of an
      episode, so three s1 states need a band around 0: rounding, as for ``x_dot``, is the reading used here;
    - ``"martin"``: Martín's original, ``x``, ``x_dot`` and ``theta_dot`` by sign, ``theta`` to the nearest
      3-degree core, clipped to +-12 deg.

    :param state: the raw state
    :param mode: one of ``QUANTIZERS``
    :return: float64 observation
    """
    x, x_dot, theta, theta_dot = (float(v) for v in state)
    if mode is None:
        return np.array([x, x_dot, theta, theta_dot], dtype=np.float64)
    if mode == "martin":
        theta_q = min(max(round(theta / THETA_STEP), -4), 4) * THETA_STEP
        return np.array([_sign(x), _sign(x_dot), theta_q, _sign(theta_dot)], dtype=np.float64)
    x_dot_q = min(max(float(round(x_dot)), -1.0), 1.0)
    theta_q = min(max(math.floor(theta / THETA_STEP), -4), 4) * THETA_STEP
    if mode == "two_s1":
        x_q = 1.0 if x >= 0 else -1.0
    else:
        x_q = min(max(float(round(x)), -1.0), 1.0)
    return np.array([x_q, x_dot_q, theta_q, _sign(theta_dot)], dtype=np.float64)


class CartPolePaperEnv(gym.Env):
    """
    The paper's cart-pole: classic dynamics with explicit Euler (tau = 0.02 s), action in [-1, 1] as 10 N of
    force, failure at ``|x| > 4`` or ``|theta| > 45 deg``, shaped reward, success after 1000 steps.

    Reward per step ``10 - 1000 theta^2 - 5 |x| - 10 theta_dot`` (theta_dot with its sign, as the reference);
    on failure ``-10000 - 50 |x| - 100 |theta|`` and the episode terminates. Reaching 1000 steps truncates the
    episode with ``info["is_success"] = True`` (SB3's Monitor then reports ``rollout/success_rate``).

    :param initial_state: ``"framework"`` = (1, 0, 0, 0) or ``"martin"`` = (0, 0, 0, 0.01), or 4 numbers
    :param quantize: ``None``, ``"two_s1"``, ``"three_s1"`` or ``"martin"`` (see :func:`quantize`)
    :param raw_first_observation: the first observation of an episode is the raw start state, not its quantisation (as
        the authors' FRIRL framework does; the same for the framework's start (1, 0, 0, 0))
    :param action_dtype: ``np.float32`` (default) or ``np.float64`` (the FRIRL framework's forces are float64 sums)
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(
        self,
        initial_state: str | tuple[float, ...] = "framework",
        quantize: str | None = None,
        raw_first_observation: bool = False,
        action_dtype: type = np.float32,
    ) -> None:
        if isinstance(initial_state, str):
            if initial_state not in INITIAL_STATES:
                raise ValueError(f"initial_state must be one of {sorted(INITIAL_STATES)} or 4 numbers, got {initial_state!r}")
            start = INITIAL_STATES[initial_state]
        else:
            start = tuple(float(v) for v in initial_state)
            if len(start) != 4 or not all(math.isfinite(v) for v in start):
                raise ValueError(f"initial_state needs 4 finite numbers (x, x_dot, theta, theta_dot), got {initial_state!r}")
        if quantize not in QUANTIZERS:
            raise ValueError(f"quantize must be one of {QUANTIZERS}, got {quantize!r}")
        if np.dtype(action_dtype) not in (np.dtype(np.float32), np.dtype(np.float64)):
            raise ValueError(f"action_dtype must be np.float32 or np.float64, got {action_dtype!r}")
        self.initial_state = np.array(start, dtype=np.float64)
        self.quantize = quantize
        self.raw_first_observation = bool(raw_first_observation)
        high = np.array([2 * X_LIMIT, np.inf, 2 * THETA_LIMIT, np.inf])
        # float64 so that quantised observations equal the rule cores exactly (exact hits of docs/method.md section 5).
        self.observation_space = spaces.Box(-high, high, dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=action_dtype)
        self.state = self.initial_state.copy()
        self.steps = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """
        Put the cart-pole back in its initial state (the start is deterministic; ``seed`` only seeds ``np_random``).

        :param seed: seed of the environment's random generator
        :param options: unused
        :return: the (quantised) first observation and an empty info dict
        """
        super().reset(seed=seed)
        self.state = self.initial_state.copy()
        self.steps = 0
        return quantize(self.state, None if self.raw_first_observation else self.quantize), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        """
        One explicit Euler step of 0.02 s with the force ``10 N * action`` (docs/method.md section 7).

        :param action: a number in [-1, 1] (clipped), or an array holding one
        :return: ``(observation, reward, terminated, truncated, info)``: terminated on failure (``|x| > 4`` or
            ``|theta| > 45`` degrees), truncated after 1000 steps without failure; ``info["state"]`` is the
            unquantised state, and at the end of an episode ``info["is_success"]`` says whether it lasted 1000 steps
        """
        value = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        x, x_dot, theta, theta_dot = self.state
        force = FORCE_PER_ACTION * value
        cos_theta, sin_theta = math.cos(theta), math.sin(theta)
        temp = (force + POLE_MASS_LENGTH * theta_dot * theta_dot * sin_theta) / TOTAL_MASS
        theta_acc = (GRAVITY * sin_theta - cos_theta * temp) / (
            POLE_HALF_LENGTH * (4.0 / 3.0 - POLE_MASS * cos_theta * cos_theta / TOTAL_MASS)
        )
        x_acc = temp - POLE_MASS_LENGTH * theta_acc * cos_theta / TOTAL_MASS
        # Explicit Euler: positions move with the old velocities.
        x, x_dot = x + TAU * x_dot, x_dot + TAU * x_acc
        theta, theta_dot = theta + TAU * theta_dot, theta_dot + TAU * theta_acc
        self.state = np.array([x, x_dot, theta, theta_dot], dtype=np.float64)
        self.steps += 1

        failed = bool(abs(x) > X_LIMIT or abs(theta) > THETA_LIMIT)
        if failed:
            reward = -10000.0 - 50.0 * abs(x) - 100.0 * abs(theta)
        else:
            reward = 10.0 - 1000.0 * theta * theta - 5.0 * abs(x) - 10.0 * theta_dot
        truncated = not failed and self.steps >= SUCCESS_STEPS
        info: dict[str, Any] = {"state": self.state.copy()}
        if failed or truncated:
            info["is_success"] = truncated
        return quantize(self.state, self.quantize), float(reward), failed, truncated, info
