"""Callbacks for FRIQ: a TensorBoard picture of the rule base over a 2-D slice of the state space."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Image

#: Colours of the greedy-action panel, one per action core (cycled when there are more cores), RGB in [0, 1].
ACTION_COLOURS = np.array(
    [
        [0.12, 0.47, 0.71],  # blue
        [1.00, 0.50, 0.05],  # orange
        [0.17, 0.63, 0.17],  # green
        [0.84, 0.15, 0.16],  # red
        [0.58, 0.40, 0.74],  # purple
        [0.55, 0.34, 0.29],  # brown
        [0.89, 0.47, 0.76],  # pink
        [0.50, 0.50, 0.50],  # grey
        [0.74, 0.74, 0.13],  # olive
        [0.09, 0.75, 0.81],  # cyan
    ]
)
#: Ends of the max-Q colour ramp: lowest value dark blue, highest yellow.
_Q_LOW, _Q_HIGH = np.array([0.27, 0.00, 0.33]), np.array([0.99, 0.91, 0.15])


class RuleBaseSliceCallback(BaseCallback):
    """
    Every ``log_freq`` environment steps, log an image of the rule base over two chosen state dimensions, the
    others held fixed: on the left the greedy action core (``ACTION_COLOURS[u]`` for core ``u``), on the right
    ``max_u Q~(s, A_u)`` (dark blue = lowest value of the slice, yellow = highest). The first chosen dimension
    runs left to right, the second bottom to top. Logged with SB3's :class:`~stable_baselines3.common.logger.Image`
    under ``tag`` (TensorBoard only), followed by a logger dump as SB3's ``EvalCallback`` does.
    The last picture is also kept in ``image``, ``greedy`` and ``max_q``.

    :param dims: the two observation dimensions of the slice, e.g. ``(2, 3)`` for CartPole's pole angle and
        angular velocity
    :param fixed: values of all observation dimensions (those in ``dims`` are ignored); default: the middle
        core of each dimension
    :param ranges: ``((low, high), (low, high))`` of the two dimensions; default: their outermost cores
    :param resolution: grid points per dimension (the image is ``resolution`` x ``2 * resolution + 1`` pixels
        before magnification)
    :param log_freq: environment steps between pictures (counted over all envs); also one at the end of
        training
    :param pixels: magnification, each grid point drawn as ``pixels`` x ``pixels`` pixels
    :param tag: the TensorBoard tag
    :param verbose: 0 or 1
    """

    def __init__(
        self,
        dims: tuple[int, int],
        fixed: Sequence[float] | None = None,
        ranges: tuple[tuple[float, float], tuple[float, float]] | None = None,
        resolution: int = 48,
        log_freq: int = 5_000,
        pixels: int = 4,
        tag: str = "rule_base/slice",
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if len(dims) != 2 or dims[0] == dims[1] or min(dims) < 0:
            raise ValueError(f"dims must be two different observation dimensions, got {dims!r}")
        if not isinstance(resolution, int) or resolution < 2:
            raise ValueError(f"resolution must be an integer >= 2, got {resolution!r}")
        if not isinstance(log_freq, int) or log_freq < 1:
            raise ValueError(f"log_freq must be an integer >= 1, got {log_freq!r}")
        if not isinstance(pixels, int) or pixels < 1:
            raise ValueError(f"pixels must be an integer >= 1, got {pixels!r}")
        if ranges is not None and any(not (low < high) for low, high in ranges):
            raise ValueError(f"each range must be (low, high) with low < high, got {ranges!r}")
        self.dims = (int(dims[0]), int(dims[1]))
        self.fixed = None if fixed is None else [float(v) for v in fixed]
        self.ranges = ranges
        self.resolution = resolution
        self.log_freq = log_freq
        self.pixels = pixels
        self.tag = tag
        self._last_logged = 0
        self.image: np.ndarray | None = None
        self.greedy: np.ndarray | None = None
        self.max_q: np.ndarray | None = None

    def _init_callback(self) -> None:
        n_dims = self.model.policy.n_state_dims
        if max(self.dims) >= n_dims:
            raise ValueError(f"dims {self.dims} out of range for a {n_dims}-dimensional observation")
        if self.fixed is not None and len(self.fixed) != n_dims:
            raise ValueError(f"fixed needs {n_dims} values (one per observation dimension), got {len(self.fixed)}")
        self._last_logged = self.num_timesteps

    def slice_observations(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        The grid of observations of the slice.

        :return: the observations ``[resolution ** 2, n_dims]`` (second dimension slowest), and the values along
            the first and the second chosen dimension
        """
        policy = self.model.policy
        cores = [np.asarray(c, dtype=np.float64) for c in policy.state_cores]
        base = np.array(self.fixed if self.fixed is not None else [c[len(c) // 2] for c in cores], dtype=np.float64)
        ranges = self.ranges or tuple((float(cores[d][0]), float(cores[d][-1])) for d in self.dims)
        xs = np.linspace(ranges[0][0], ranges[0][1], self.resolution)
        ys = np.linspace(ranges[1][0], ranges[1][1], self.resolution)
        obs = np.tile(base, (self.resolution**2, 1))
        grid_y, grid_x = np.meshgrid(ys, xs, indexing="ij")
        obs[:, self.dims[0]] = grid_x.ravel()
        obs[:, self.dims[1]] = grid_y.ravel()
        return obs, xs, ys

    def render(self) -> np.ndarray:
        """
        Compute the slice of the current rule base and draw it.

        :return: the image, ``[H, W, 3]`` float32 in [0, 1]
        """
        obs, _, _ = self.slice_observations()
        with th.no_grad():
            q = self.model.policy.q_values(th.as_tensor(obs)).cpu().numpy()
        shape = (self.resolution, self.resolution)
        # Row 0 of an image is its top: flip so that the second dimension grows upwards.
        self.greedy = q.argmax(axis=1).reshape(shape)[::-1].copy()
        self.max_q = q.max(axis=1).reshape(shape)[::-1].copy()
        actions = ACTION_COLOURS[self.greedy % len(ACTION_COLOURS)]
        low, high = float(self.max_q.min()), float(self.max_q.max())
        level = (self.max_q - low) / (high - low) if high > low else np.zeros(shape)
        values = _Q_LOW + level[..., None] * (_Q_HIGH - _Q_LOW)
        gap = np.ones((self.resolution, 1, 3))
        image = np.concatenate([actions, gap, values], axis=1)
        image = np.repeat(np.repeat(image, self.pixels, axis=0), self.pixels, axis=1)
        self.image = image.astype(np.float32)
        return self.image

    def _log(self) -> None:
        image = self.render()
        self.logger.record(self.tag, Image(image, "HWC"), exclude=("stdout", "log", "json", "csv"))
        self.logger.dump(self.num_timesteps)
        self._last_logged = self.num_timesteps
        if self.verbose >= 1:
            print(f"RuleBaseSliceCallback: slice over dimensions {self.dims} logged at step {self.num_timesteps}")

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last_logged >= self.log_freq:
            self._log()
        return True

    def _on_training_end(self) -> None:
        if self.num_timesteps != self._last_logged:
            self._log()
