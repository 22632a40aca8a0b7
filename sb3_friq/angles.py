"""
Angles from (cosine, sine) pairs of an observation: the arithmetic behind
:class:`sb3_friq.wrappers.CosSinToAngle` and the rule bases that learn on angles (``FiveRuleBase(angle_pairs=...)``).

A grid of cores over ``theta`` covers the circle with one dimension, where a grid over ``(cos theta, sin theta)``
spends most of its rules off the unit circle, where no observation ever lies. Each pair ``[c, s]`` becomes
``atan2(x_s, x_c)`` in ``[-pi, pi]``, in the place of ``x_c``; the sines are dropped and every other dimension keeps
its order. NumPy only (no SB3, no torch): the engine applies it to every observation before FIVE sees it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from gymnasium import spaces

#: How far from 1 ``x_c^2 + x_s^2`` may lie in every sampled observation for :func:`detect_angle_pairs` to read the
#: pair as a cosine and a sine (float32 observations of a unit vector are within about 1e-7 of it).
UNIT_CIRCLE_TOLERANCE = 1e-3


def check_angle_pairs(pairs: Sequence[Sequence[int]] | None, n_dims: int) -> tuple[tuple[int, int], ...]:
    """
    ``pairs`` as a tuple of ``(cos index, sin index)`` tuples, checked.

    :param pairs: ``[cos index, sin index]`` per angle (``None`` or empty: none)
    :param n_dims: the observation's size
    :raises ValueError: for indices that are not distinct integers in ``[0, n_dims)``, or pairs of another length
    """
    if pairs is None:
        return ()
    if isinstance(pairs, str):
        raise ValueError(
            f"angle pairs must be a list of [cos index, sin index] pairs, got {pairs!r} (FRIQ takes angle_pairs='auto' "
            "and finds the pairs on its random rollout; a rule base needs them named)"
        )
    try:
        listed = [list(pair) for pair in pairs]
    except TypeError:
        raise ValueError(f"angle pairs must be a list of [cos index, sin index] pairs, got {pairs!r}") from None
    used = [i for pair in listed for i in pair]
    integral = all(isinstance(i, int | np.integer) and not isinstance(i, bool) for i in used)
    if (
        any(len(pair) != 2 for pair in listed)
        or not integral
        or len(set(used)) != len(used)
        or not all(0 <= i < n_dims for i in used)
    ):
        raise ValueError(f"angle pairs must be distinct [cos, sin] indices below {n_dims}, got {pairs!r}")
    return tuple((int(c), int(s)) for c, s in listed)


def angle_order(pairs: Sequence[tuple[int, int]], n_dims: int) -> list[int]:
    """The observation dimensions that remain, in order: each pair's cosine stands for its angle, its sine is dropped."""
    sines = {s for _, s in pairs}
    return [i for i in range(n_dims) if i not in sines]


def observation_angles(observations: np.ndarray, pairs: Sequence[tuple[int, int]]) -> np.ndarray:
    """
    Observations with each (cos, sin) pair replaced by its angle, in the observations' own float dtype (float32
    observations give float32 angles, as :class:`~sb3_friq.wrappers.CosSinToAngle` returns them).

    :param observations: ``[..., D]`` NumPy array
    :param pairs: checked pairs (:func:`check_angle_pairs`)
    :return: ``[..., D - len(pairs)]``
    """
    if observations.dtype.kind != "f":
        observations = observations.astype(np.float64)
    order = angle_order(pairs, observations.shape[-1])
    states = np.ascontiguousarray(observations[..., order])  # a copy, in C order (the compiled kernels' layout)
    for c, s in pairs:
        states[..., order.index(c)] = np.arctan2(observations[..., s], observations[..., c])
    return states


def angle_observations(states: np.ndarray, pairs: Sequence[tuple[int, int]]) -> np.ndarray:
    """
    The inverse of :func:`observation_angles`: observations ``[..., N + len(pairs)]`` (float64) with ``cos theta`` and
    ``sin theta`` for each angle ``theta`` of ``states`` ``[..., N]``, e.g. to ask a rule base on angles about states.
    Angles are clipped to ``[-pi, pi]``, so that each end of the axis comes back on its own side.

    :param states: ``[..., N]`` states
    :param pairs: checked pairs (:func:`check_angle_pairs`); none: the states are the observations
    """
    states = np.asarray(states, dtype=np.float64)
    if not pairs:
        return states
    n_dims = states.shape[-1] + len(pairs)
    order = angle_order(pairs, n_dims)
    observations = np.zeros((*states.shape[:-1], n_dims))
    observations[..., order] = states
    for c, s in pairs:
        # Clipped to [-pi, pi] first: float32's pi (an angle core at the bound) is a little above pi, and its sine
        # would turn it into an angle near -pi, the other end of the axis.
        angle = np.clip(states[..., order.index(c)], -np.pi, np.pi)
        observations[..., c], observations[..., s] = np.cos(angle), np.sin(angle)
    return observations


def recorded_states(observations: np.ndarray, pairs: Sequence[tuple[int, int]], dtype: np.dtype) -> np.ndarray:
    """
    Recorded observations (float64 copies of an env's observations: a rollout, a greedy path) as the rules' float64
    states, the angles computed in ``dtype``, the observations' own precision, as the engine computes them from the
    env's observations, so that a recorded state that was a core stays one.

    :param observations: ``[M, D]`` float64 values of ``dtype`` observations
    :param pairs: checked pairs (:func:`check_angle_pairs`); none: the observations themselves
    :param dtype: the observation space's dtype
    :return: ``[M, D - len(pairs)]`` float64
    """
    observations = np.asarray(observations, dtype=np.float64)
    if not pairs:
        return observations
    return observation_angles(observations.astype(dtype), pairs).astype(np.float64)


def angle_space(space: spaces.Box, pairs: Sequence[tuple[int, int]]) -> spaces.Box:
    """
    The Box the angles of ``space``'s observations lie in: ``[-pi, pi]`` for each angle, the other bounds as they were,
    in the space's dtype (a float64 space keeps its bounds, and so the cores placed on them, to the last bit).

    :param space: a flat Box observation space
    :param pairs: checked pairs (:func:`check_angle_pairs`)
    """
    if not pairs:
        return space
    angles = {c for c, _ in pairs}
    order = angle_order(pairs, space.shape[0])
    dtype = space.dtype if np.issubdtype(space.dtype, np.floating) else np.float64
    low = np.array([-np.pi if i in angles else space.low[i] for i in order], dtype=dtype)
    high = np.array([np.pi if i in angles else space.high[i] for i in order], dtype=dtype)
    return spaces.Box(low, high, dtype=dtype)


def doubtful_angle_pairs(
    space: spaces.Box, pairs: Sequence[tuple[int, int]], observations: np.ndarray | None = None
) -> list[str]:
    """
    What speaks against reading ``pairs`` as cosines and sines. The angle of a pair keeps no radius, so a pair that is
    not a unit vector loses information silently.

    :param space: the flat Box observation space
    :param pairs: checked pairs (:func:`check_angle_pairs`)
    :param observations: ``None``: the pairs with a finite bound outside ``[-1, 1]`` in the space (infinite bounds say
        nothing: MuJoCo's envs declare their cosines and sines so); ``[N, D]`` sampled observations: the pairs whose
        samples lie off the unit circle (by more than :data:`UNIT_CIRCLE_TOLERANCE`)
    :return: one line per doubtful pair (empty: none)
    """
    doubts = []
    if observations is None:
        low, high = np.asarray(space.low, dtype=np.float64), np.asarray(space.high, dtype=np.float64)
        for c, s in pairs:
            outside = [i for i in (c, s) if -np.inf < low[i] < -1.0 or 1.0 < high[i] < np.inf]
            if outside:
                doubts.append(f"[{c}, {s}]: dimension(s) {outside} have bounds beyond [-1, 1] in the observation space")
        return doubts
    data = np.asarray(observations, dtype=np.float64).reshape(-1, space.shape[0])
    for c, s in pairs:
        if len(data):
            off = float(np.abs(np.sqrt(data[:, c] ** 2 + data[:, s] ** 2) - 1.0).max())
            if off > UNIT_CIRCLE_TOLERANCE:
                doubts.append(f"[{c}, {s}]: the random rollout's observations lie up to {off:.3g} off the unit circle")
    return doubts


def detect_angle_pairs(
    space: spaces.Box, observations: np.ndarray, tolerance: float = UNIT_CIRCLE_TOLERANCE
) -> list[list[int]]:
    """
    Neighbouring dimensions ``(i, i + 1)`` that hold a cosine and a sine: both bounded by exactly ``[-1, 1]`` in the
    space, and ``x_i^2 + x_{i+1}^2`` within ``tolerance`` of 1 in every sampled observation (Pendulum-v1's
    ``(cos theta, sin theta)``, Acrobot-v1's two pairs). Read from left to right, a dimension in one pair joins no other.

    :param space: the flat Box observation space
    :param observations: ``[N, D]`` sampled observations (e.g. FRIQ's random rollout), ``N >= 1``
    :param tolerance: the largest distance from the unit circle accepted
    :return: ``[[i, i + 1], ...]`` (empty when there is none)
    """
    data = np.asarray(observations, dtype=np.float64).reshape(-1, space.shape[0])
    unit = (np.asarray(space.low) == -1.0) & (np.asarray(space.high) == 1.0)
    pairs: list[list[int]] = []
    i = 0
    while i + 1 < space.shape[0]:
        if unit[i] and unit[i + 1] and len(data):
            radius = data[:, i] ** 2 + data[:, i + 1] ** 2
            if bool(np.all(np.abs(radius - 1.0) <= tolerance)):
                pairs.append([i, i + 1])
                i += 2
                continue
        i += 1
    return pairs
