"""
Where FRIQ puts the cores it places itself (``state_cores`` given as counts): which bounded dimensions of an
observation space are *loose*, i.e. wider than the region the env actually lets an episode live in.

Gymnasium often declares bounds wider than the env's termination limits: CartPole-v1's pole angle is bounded by
+-0.419 rad but an episode ends at +-0.2095, so five cores spread evenly over the bounds leave three inside the region
that matters. A random rollout shows it: episodes terminate when that dimension leaves the range the live
observations fill. Such a dimension gets its cores on quantiles of the data, as an unbounded one does.
"""

from __future__ import annotations

import numpy as np

#: Terminations needed before a dimension can be judged: fewer say too little about where episodes end.
MIN_TERMINATIONS = 10
#: A dimension terminates episodes if at least this fraction of the terminal observations leave its live range.
TERMINATING_FRACTION = 0.25
#: ... and its bounds are loose if the live range covers less than this fraction of their width.
LOOSE_COVERAGE = 0.75


def loose_bounds(live: np.ndarray, terminal: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """
    Per dimension, whether the random rollout ended episodes by leaving a range well inside the bounds.

    A dimension is loose when (1) at least ``MIN_TERMINATIONS`` episodes terminated (truncations do not count),
    (2) at least ``TERMINATING_FRACTION`` of the terminal observations lie outside the range ``[min, max]`` of the
    live observations in that dimension (the termination happened there), and (3) that range covers less than
    ``LOOSE_COVERAGE`` of the bounds' width. Unbounded dimensions are never loose (they take data cores anyway).

    :param live: observations the agent acted on, ``[N, D]``
    :param terminal: observations at which episodes terminated, ``[T, D]``
    :param low: lower bounds of the observation space, ``[D]``
    :param high: upper bounds, ``[D]``
    :return: a boolean array ``[D]``
    """
    live = np.asarray(live, dtype=np.float64)
    terminal = np.asarray(terminal, dtype=np.float64).reshape(-1, live.shape[1])
    low, high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    if len(terminal) < MIN_TERMINATIONS:
        return np.zeros(live.shape[1], dtype=bool)
    live_low, live_high = live.min(axis=0), live.max(axis=0)
    left = ((terminal < live_low) | (terminal > live_high)).mean(axis=0)
    with np.errstate(invalid="ignore", over="ignore"):
        coverage = (live_high - live_low) / (high - low)  # nan or 0 for infinite bounds
    finite = np.isfinite(low) & np.isfinite(high)
    return finite & (left >= TERMINATING_FRACTION) & (coverage < LOOSE_COVERAGE)
