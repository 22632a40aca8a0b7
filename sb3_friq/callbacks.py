"""Callbacks for FRIQ: a TensorBoard picture of the rule base over a 2-D slice of the state space."""

from __future__ import annotations

import colorsys
import importlib.util
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Image

from sb3_friq.angles import angle_observations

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


def action_colours(n_actions: int) -> np.ndarray:
    """
    One distinct colour per action core: :data:`ACTION_COLOURS` for up to 10 cores, else evenly spaced hues (so
    that the legend never shows one colour for two actions).

    :param n_actions: the number of action cores
    :return: ``[n_actions, 3]`` RGB in [0, 1]
    """
    if n_actions <= len(ACTION_COLOURS):
        return ACTION_COLOURS[:n_actions]
    # Hues from red to purple, not round to red again, so that the first and the last core stay apart.
    return np.array([colorsys.hsv_to_rgb(0.85 * u / (n_actions - 1), 0.75, 0.9) for u in range(n_actions)])


class RuleBaseSliceCallback(BaseCallback):
    """
    Every ``log_freq`` environment steps, log an image of the rule base over two chosen state dimensions, the
    others held fixed: on the left the greedy action core (:func:`action_colours`), on the right
    ``max_u Q~(s, A_u)`` (dark blue = lowest value of the slice, yellow = highest). The first chosen dimension
    runs left to right, the second bottom to top. With matplotlib installed (the ``plots`` extra) the picture is a
    figure that explains itself: both axes named and scaled over their ranges, a legend of the action cores (their
    labels when the rule base has them), a colour bar of max Q, the fixed values of the other dimensions and the
    step in the title. Logged with SB3's :class:`~stable_baselines3.common.logger.Image` under ``tag``
    (TensorBoard only), followed by a logger dump as SB3's ``EvalCallback`` does. The last picture is also kept in
    ``image``; the bare panels (one pixel block per grid point) in ``panels``, their data in ``greedy`` and ``max_q``.

    :param dims: the two state dimensions of the slice (the observation's; with ``angle_pairs``, the rules' states),
        e.g. ``(2, 3)`` for CartPole's pole angle and angular velocity
    :param fixed: values of all state dimensions (those in ``dims`` are ignored); default: the middle
        core of each dimension
    :param ranges: ``((low, high), (low, high))`` of the two dimensions; default: their outermost cores
    :param resolution: grid points per dimension (the panels are ``resolution`` x ``2 * resolution + 1`` pixels
        before magnification)
    :param log_freq: environment steps between pictures (counted over all envs); also one at the end of
        training
    :param pixels: magnification of the bare panels, each grid point drawn as ``pixels`` x ``pixels`` pixels
    :param tag: the TensorBoard tag
    :param names: the two dimensions' names on the axes (default: ``"state dimension <d>"``)
    :param annotate: log the annotated figure (needs matplotlib; without it the bare panels are logged, with a
        warning); ``False``: the bare panels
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
        names: tuple[str, str] | None = None,
        annotate: bool = True,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if len(dims) != 2 or dims[0] == dims[1] or min(dims) < 0:
            raise ValueError(f"dims must be two different state dimensions, got {dims!r}")
        if not isinstance(resolution, int) or resolution < 2:
            raise ValueError(f"resolution must be an integer >= 2, got {resolution!r}")
        if not isinstance(log_freq, int) or log_freq < 1:
            raise ValueError(f"log_freq must be an integer >= 1, got {log_freq!r}")
        if not isinstance(pixels, int) or pixels < 1:
            raise ValueError(f"pixels must be an integer >= 1, got {pixels!r}")
        if ranges is not None and any(not (low < high) for low, high in ranges):
            raise ValueError(f"each range must be (low, high) with low < high, got {ranges!r}")
        if names is not None and (len(names) != 2 or not all(isinstance(name, str) for name in names)):
            raise ValueError(f"names must be two strings (the slice dimensions' names), got {names!r}")
        if annotate and importlib.util.find_spec("matplotlib") is None:
            warnings.warn(
                "RuleBaseSliceCallback: matplotlib is not installed, so the slice is logged without axes, legend or "
                "colour scale (pip install matplotlib, or sb3_friq[plots])",
                stacklevel=2,
            )
            annotate = False
        self.names = names
        self.annotate = annotate
        self.dims = (int(dims[0]), int(dims[1]))
        self.fixed = None if fixed is None else [float(v) for v in fixed]
        self.ranges = ranges
        self.resolution = resolution
        self.log_freq = log_freq
        self.pixels = pixels
        self.tag = tag
        self._last_logged = 0
        self.image: np.ndarray | None = None
        self.panels: np.ndarray | None = None
        self.greedy: np.ndarray | None = None
        self.max_q: np.ndarray | None = None
        self._slice: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def _init_callback(self) -> None:
        n_dims = self.model.policy.n_state_dims
        if max(self.dims) >= n_dims:
            raise ValueError(f"dims {self.dims} out of range for a {n_dims}-dimensional state")
        if self.fixed is not None and len(self.fixed) != n_dims:
            raise ValueError(f"fixed needs {n_dims} values (one per state dimension), got {len(self.fixed)}")
        self._last_logged = self.num_timesteps

    def slice_observations(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        The grid of observations of the slice.

        :return: the observations ``[resolution ** 2, D]`` (second dimension slowest; with ``angle_pairs`` the cosine
            and sine of each angle), and the values along the first and the second chosen dimension
        """
        states, xs, ys = self.slice_states()
        return angle_observations(states, self.model.policy.angle_pairs), xs, ys

    def slice_states(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        The grid of the slice in the rules' state dimensions (the observation's, without ``angle_pairs``).

        :return: the states ``[resolution ** 2, N]`` (second dimension slowest), and the values along the first and
            the second chosen dimension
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
        Compute the slice of the current rule base and draw it (:attr:`image`: the annotated figure, or the bare
        :attr:`panels` without matplotlib or with ``annotate=False``).

        :return: the image, ``[H, W, 3]`` float32 in [0, 1]
        """
        states, xs, ys = self.slice_states()
        self._slice = (states, xs, ys)  # the figure names the fixed values in the rules' dimensions
        obs = angle_observations(states, self.model.policy.angle_pairs)
        with th.no_grad():
            q = self.model.policy.q_values(th.as_tensor(obs)).cpu().numpy()
        shape = (self.resolution, self.resolution)
        # Row 0 of an image is its top: flip so that the second dimension grows upwards.
        self.greedy = q.argmax(axis=1).reshape(shape)[::-1].copy()
        self.max_q = q.max(axis=1).reshape(shape)[::-1].copy()
        actions = action_colours(self.model.policy.n_actions)[self.greedy]
        low, high = float(self.max_q.min()), float(self.max_q.max())
        level = (self.max_q - low) / (high - low) if high > low else np.zeros(shape)
        values = _Q_LOW + level[..., None] * (_Q_HIGH - _Q_LOW)
        gap = np.ones((self.resolution, 1, 3))
        panels = np.concatenate([actions, gap, values], axis=1)
        self.panels = np.repeat(np.repeat(panels, self.pixels, axis=0), self.pixels, axis=1).astype(np.float32)
        self.image = self._figure_image() if self.annotate else self.panels
        return self.image

    def action_names(self) -> list[str]:
        """The legend's names of the action cores: their labels if the rule base has them, else their values."""
        policy = self.model.policy
        if policy.labels is not None:
            return list(policy.labels[-1])
        if hasattr(policy.action_space, "n"):
            start = int(policy.action_space.start)
            return [f"action {start + u}" for u in range(policy.n_actions)]
        return [f"action {value:g}" for value in policy.action_cores]

    def figure(self) -> Any:
        """
        The last slice (:meth:`render` first) as a matplotlib figure: the greedy action with a legend of the action
        cores, max Q with a colour bar, both axes named and scaled, the fixed values and the step in the title.

        :return: a ``matplotlib.figure.Figure`` (not attached to pyplot)
        """
        from matplotlib.colors import LinearSegmentedColormap, ListedColormap
        from matplotlib.figure import Figure
        from matplotlib.patches import Patch

        if self._slice is None or self.greedy is None or self.max_q is None:
            self.render()
        assert self._slice is not None and self.greedy is not None and self.max_q is not None
        obs, xs, ys = self._slice
        extent = (float(xs[0]), float(xs[-1]), float(ys[0]), float(ys[-1]))
        colours = action_colours(self.model.policy.n_actions)
        columns = min(len(colours), 7)
        rows = -(-len(colours) // columns)
        height = 4.4 + 0.2 * rows
        figure = Figure(figsize=(10.0, height), dpi=80)
        left, right = figure.subplots(1, 2)
        left.imshow(
            self.greedy,
            cmap=ListedColormap(colours),
            vmin=-0.5,
            vmax=len(colours) - 0.5,
            extent=extent,
            aspect="auto",
            interpolation="nearest",
        )
        left.set_title("greedy action")
        shown = sorted(set(np.unique(self.greedy).tolist()))
        names = self.action_names()
        figure.legend(
            handles=[Patch(color=colours[u], label=names[u]) for u in range(len(colours))],
            title=f"greedy action ({len(shown)} of the {len(colours)} action cores appear)",
            loc="lower left",
            bbox_to_anchor=(0.06, 0.0),
            fontsize="small",
            title_fontsize="small",
            ncol=columns,
            frameon=False,
        )
        ramp = LinearSegmentedColormap.from_list("friq_max_q", [_Q_LOW, _Q_HIGH])
        low, high = float(self.max_q.min()), float(self.max_q.max())
        if high <= low:  # a flat slice: its one value in the middle of the scale
            low, high = low - 0.5, high + 0.5
        picture = right.imshow(
            self.max_q,
            cmap=ramp,
            vmin=low,
            vmax=high,
            extent=extent,
            aspect="auto",
            interpolation="nearest",
        )
        right.set_title("max_u Q~(s, A_u)")
        figure.colorbar(picture, ax=right, label="max Q")
        labels = [
            f"state dimension {d}" if self.names is None else f"{self.names[i]} (dimension {d})"
            for i, d in enumerate(self.dims)
        ]
        for axes in (left, right):
            axes.set_xlabel(labels[0])
            axes.set_ylabel(labels[1])
        others = [n for n in range(obs.shape[1]) if n not in self.dims]
        fixed = ", ".join(f"dimension {n} = {obs[0, n]:.3g}" for n in others)
        title = f"rule base slice at step {self.model.num_timesteps}" + (f"; fixed: {fixed}" if fixed else "")
        figure.suptitle(title)
        # In inches: the legend (its title and rows) and the x labels below the panels, both titles above.
        figure.subplots_adjust(
            left=0.07, right=0.93, bottom=(0.35 + 0.2 * rows + 0.6) / height, top=1 - 0.75 / height, wspace=0.3
        )
        return figure

    def _figure_image(self) -> np.ndarray:
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        figure = self.figure()
        canvas = FigureCanvasAgg(figure)
        canvas.draw()
        rgba = np.asarray(canvas.buffer_rgba())
        return (rgba[..., :3] / 255.0).astype(np.float32)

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
