"""
FIVE: Fuzzy rule Interpolation based on the Vague Environment, in pure torch and batched.

Everything here follows ``docs/method.md`` sections 3-5 and the paper's equations (6), (8)-(11).
No Stable-Baselines3 import: this module is the mathematics only, so that it can be tested and
reused (policies, reduction, tools) on its own.

Conventions:

* a rule base has ``R`` rules over ``m`` antecedent dimensions (state dimensions plus the action);
* ``coordinates`` are points mapped into the vague environment (``v_n(x)`` of docs/method.md section 3);
* distances are passed around *squared* because the squared distance of a full-grid rule base
  factors into a state part and an action part (the policy uses that); only the Shepard weights
  take the square root, implicitly, through the power ``lambda / 2``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import torch as th

#: Two points are an *exact hit* (docs/method.md section 4) when their scaled distance, in vague-environment
#: units, is at most this. With Ruspini scaling one unit is the spacing of neighbouring cores, so 1e-9 is far
#: below any meaningful difference and far above float64 rounding. It is below float32 resolution, though: a
#: float32 observation hits a core only if the core is exactly representable in float32 (0, 1, 0.5, 0.25 ...),
#: which is why the paper's cart-pole has float64 observations. Near misses still get a weight of ~1.
HIT_TOLERANCE = 1e-9


@dataclass(frozen=True)
class _CachedTensors:
    """Keeps tensor copies of a scaling's constants per (dtype, device): building them costs more than using them."""

    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False, hash=False)

    def _tensor(self, name: str, values: tuple[float, ...], like: th.Tensor) -> th.Tensor:
        key = (name, like.dtype, like.device)
        tensor = self._cache.get(key)
        if tensor is None:
            tensor = self._cache[key] = th.as_tensor(values, dtype=like.dtype, device=like.device)
        return tensor

    def __getstate__(self) -> dict:
        # Pickle the definition, not the cache.
        return {k: v for k, v in self.__dict__.items() if k != "_cache"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        object.__setattr__(self, "_cache", {})


@dataclass(frozen=True)
class RuspiniScaling(_CachedTensors):
    """
    Scaling derived from a triangular Ruspini partition (docs/method.md section 3, item 1).

    On ``[c_i, c_i+1]`` the scaling is the membership slope ``1 / (c_i+1 - c_i)`` so ``v(c_i) = i``;
    outside the outermost cores the outermost segment's slope continues (linear extrapolation).

    :param cores: strictly increasing core points, at least two
    """

    cores: tuple[float, ...]

    def coordinates(self, x: th.Tensor) -> th.Tensor:
        cores = self._tensor("cores", self.cores, x)
        # Segment index 1..n-1 of the right end point; clamping extrapolates the outer segments.
        right = th.searchsorted(cores, x.contiguous()).clamp(1, len(self.cores) - 1)
        left_core = cores[right - 1]
        return (right - 1).to(x.dtype) + (x - left_core) / (cores[right] - left_core)


@dataclass(frozen=True)
class ConstantScaling:
    """
    Constant scaling factor ("steepness") ``k``: ``v(x) = k * x`` (docs/method.md section 3, item 2).

    :param factor: the factor, > 0
    """

    factor: float

    def coordinates(self, x: th.Tensor) -> th.Tensor:
        return x * self.factor


@dataclass(frozen=True)
class PiecewiseLinearScaling(_CachedTensors):
    """
    Piecewise-linear scaling function through points ``(x_j, s_j)`` (docs/method.md section 3, item 3).

    ``v`` is the exact integral of the scaling function from ``x_0``: quadratic inside a segment
    (trapezoid rule is exact there) and linear with the end slope outside the end points.

    :param points: strictly increasing ``x_j``
    :param values: scaling values ``s_j >= 0`` at those points, not all zero
    """

    points: tuple[float, ...]
    values: tuple[float, ...]

    def coordinates(self, x: th.Tensor) -> th.Tensor:
        xs = self._tensor("points", self.points, x)
        ss = self._tensor("values", self.values, x)
        widths = xs[1:] - xs[:-1]
        # v at every knot: cumulative trapezoid areas.
        knot_values = th.cat([xs.new_zeros(1), th.cumsum(0.5 * (ss[1:] + ss[:-1]) * widths, 0)])
        segment = (th.searchsorted(xs, x.contiguous()) - 1).clamp(0, len(self.points) - 2)
        x0, s0, v0 = xs[segment], ss[segment], knot_values[segment]
        slope_change = (ss[segment + 1] - s0) / widths[segment]
        t = x - x0
        inside = v0 + s0 * t + 0.5 * slope_change * t * t
        below = ss[0] * (x - xs[0])
        above = knot_values[-1] + ss[-1] * (x - xs[-1])
        return th.where(x < xs[0], below, th.where(x > xs[-1], above, inside))


@dataclass(frozen=True)
class UniverseScaling:
    """
    A constant factor on a fixed universe grid: ``v(x) = k * u(x)``, where ``u(x)`` is the point of the grid
    ``low + i (high - low) / (n - 1)``, ``i = 0 .. n - 1``, nearest to ``x`` (halfway: the upper point; beyond the ends:
    the end point). This is the authors' FRIRL "fixres" vague environment (docs/method.md section 6): every coordinate of
    a rule and of an observation is snapped to the universe before distances are taken, so distances are multiples of
    the grid step and points closer than half a step coincide (an exact hit).

    :param factor: the factor ``k``, > 0
    :param low: the first grid point
    :param high: the last grid point, > ``low``
    :param points: the number of grid points ``n``, >= 2
    """

    factor: float
    low: float
    high: float
    points: int

    @property
    def step(self) -> float:
        return (self.high - self.low) / (self.points - 1)

    def snap(self, x: th.Tensor) -> th.Tensor:
        """The universe point nearest to each value of ``x`` (same shape)."""
        index = th.floor((x - self.low) / self.step + 0.5).clamp(0, self.points - 1)
        return self.low + index * self.step

    def coordinates(self, x: th.Tensor) -> th.Tensor:
        return self.snap(x) * self.factor


Scaling = RuspiniScaling | ConstantScaling | PiecewiseLinearScaling | UniverseScaling


def vague_coordinates(points: th.Tensor, scalings: Sequence[Scaling]) -> th.Tensor:
    """
    Map points into the vague environment, one scaling function per dimension (docs/method.md section 3).

    When every dimension has a constant factor, or every one a Ruspini scaling, all dimensions are mapped
    together (a handful of tensor operations instead of a handful per dimension); the result is the same, element
    for element.

    :param points: ``[..., m]`` points in the original units
    :param scalings: ``m`` scaling functions
    :return: ``[..., m]`` vague-environment coordinates ``v_n(x_n)``
    """
    if points.shape[-1] != len(scalings):
        raise ValueError(f"points have {points.shape[-1]} dimensions but {len(scalings)} scaling functions were given")
    scalings = tuple(scalings)
    if all(isinstance(s, ConstantScaling) for s in scalings):
        return points * _stacked_factors(scalings, points.dtype, points.device)
    if len(scalings) > 1 and all(isinstance(s, RuspiniScaling) for s in scalings):
        return _ruspini_coordinates(points, scalings)
    return th.stack([scaling.coordinates(points[..., n]) for n, scaling in enumerate(scalings)], dim=-1)


@functools.lru_cache(maxsize=64)
def _stacked_factors(scalings: tuple[ConstantScaling, ...], dtype: th.dtype, device: th.device) -> th.Tensor:
    return th.tensor([s.factor for s in scalings], dtype=dtype, device=device)


@functools.lru_cache(maxsize=64)
def _padded_cores(scalings: tuple[RuspiniScaling, ...], dtype: th.dtype, device: th.device) -> tuple[th.Tensor, th.Tensor]:
    """Every dimension's cores in one ``[m, K_max]`` tensor, padded with +inf (rows stay sorted), and ``K_n - 1``."""
    width = max(len(s.cores) for s in scalings)
    padded = th.full((len(scalings), width), math.inf, dtype=dtype, device=device)
    for n, s in enumerate(scalings):
        padded[n, : len(s.cores)] = th.tensor(s.cores, dtype=dtype, device=device)
    last = th.tensor([[len(s.cores) - 1] for s in scalings], device=device)
    return padded, last


def _ruspini_coordinates(points: th.Tensor, scalings: tuple[RuspiniScaling, ...]) -> th.Tensor:
    """:meth:`RuspiniScaling.coordinates` of every dimension at once (same operations, batched over dimensions)."""
    padded, last = _padded_cores(scalings, points.dtype, points.device)
    values = points.reshape(-1, len(scalings)).T.contiguous()  # [m, B]
    right = th.minimum(th.searchsorted(padded, values).clamp_min(1), last)
    left_core = padded.gather(1, right - 1)
    coordinates = (right - 1).to(points.dtype) + (values - left_core) / (padded.gather(1, right) - left_core)
    return coordinates.T.reshape(points.shape)


def squared_scaled_distance(point_coordinates: th.Tensor, rule_coordinates: th.Tensor, dont_care: bool = False) -> th.Tensor:
    """
    Squared scaled distances (8) of ``B`` points to ``R`` rules, both in vague coordinates.

    Differences are formed explicitly (no ``|a|^2 + |b|^2 - 2ab`` expansion) so that a point on a
    rule gives exactly 0 and exact hits are not lost to cancellation.

    :param point_coordinates: ``[B, m]``
    :param rule_coordinates: ``[R, m]``; NaN marks a "don't care" antecedent (docs/method.md section 6, antecedent
        redundancy) when ``dont_care`` is set
    :param dont_care: a rule's NaN coordinate adds 0 to its distance (the rule matches any value there)
    :return: ``[B, R]``
    """
    diff = point_coordinates.unsqueeze(-2) - rule_coordinates
    if dont_care:
        diff = diff.nan_to_num(nan=0.0)
    return (diff * diff).sum(-1)


def scaled_distance(point_coordinates: th.Tensor, rule_coordinates: th.Tensor) -> th.Tensor:
    """
    Scaled distances (8) ``delta_k(x)`` of ``B`` points to ``R`` rules.

    :param point_coordinates: ``[B, m]`` vague coordinates
    :param rule_coordinates: ``[R, m]`` vague coordinates
    :return: ``[B, R]``
    """
    return squared_scaled_distance(point_coordinates, rule_coordinates).sqrt()


def rescaled_squared_distance(point_coordinates: th.Tensor, rule_coordinates: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
    """
    Squared scaled distances divided by a per-point scale, for coordinates so large (or spread so
    widely) that squaring would overflow float64 (distances up to about 1e308).

    Shepard weights only depend on ratios of distances, so ``shepard_weights(sq, lam, tol / scale)``
    on the result equals the weights of the unscaled distances.

    :param point_coordinates: ``[B, m]``
    :param rule_coordinates: ``[R, m]``
    :return: ``([B, R]`` squared distances of ``diff / scale``, ``[B, 1]`` scale per point)
    """
    diff = (point_coordinates.unsqueeze(-2) - rule_coordinates).nan_to_num(nan=0.0)  # NaN: "don't care", distance 0
    scale = diff.abs().amax(dim=(-2, -1), keepdim=True).clamp_min(th.finfo(diff.dtype).tiny)
    diff = diff / scale
    return (diff * diff).sum(-1), scale.squeeze(-1)


def exact_hits(squared_distance: th.Tensor, hit_tolerance: float | th.Tensor = HIT_TOLERANCE) -> th.Tensor:
    """
    Which rules the point hits exactly: scaled distance at most ``hit_tolerance`` (docs/method.md section 4).

    :param squared_distance: ``[..., R]`` squared scaled distances
    :param hit_tolerance: tolerance on the (unsquared) distance, vague-environment units; a tensor
        broadcastable to ``[..., 1]`` gives one tolerance per point (see :func:`rescaled_squared_distance`)
    :return: boolean ``[..., R]``
    """
    return squared_distance <= hit_tolerance * hit_tolerance


def shepard_weights(squared_distance: th.Tensor, lam: float, hit_tolerance: float | th.Tensor = HIT_TOLERANCE) -> th.Tensor:
    """
    Normalised Shepard weights of FIVE (9), which are also the update weights ``dQ~/dq_k`` of (10).

    Without an exact hit: ``w_k = delta_k^-lambda / sum_j delta_j^-lambda``. It is evaluated as a
    softmax of ``-lambda/2 * log(delta_k^2)``, which subtracts the largest logit first: the same as
    ``(delta_min / delta_k)^lambda`` normalised, and free of overflow and underflow for any lambda.
    With exact hits: the hit rules share the weight equally (their mean), the others get 0.

    :param squared_distance: ``[..., R]`` squared scaled distances (``inf`` allowed: weight 0)
    :param lam: Shepard power lambda > 0
    :param hit_tolerance: see :func:`exact_hits`
    :return: ``[..., R]`` non-negative weights summing to 1 along the last dimension
    """
    return shepard_weights_and_hits(squared_distance, lam, hit_tolerance)[0]


def shepard_weights_and_hits(
    squared_distance: th.Tensor, lam: float, hit_tolerance: float | th.Tensor = HIT_TOLERANCE
) -> tuple[th.Tensor, th.Tensor]:
    """
    :func:`shepard_weights` and, per point, whether it hit a rule exactly (docs/method.md section 4).

    Points with a hit take the cheap path (no logarithms); only the others go through the softmax.

    :return: ``[..., R]`` weights and boolean ``[...]`` exact-hit flags
    """
    hits = exact_hits(squared_distance, hit_tolerance)
    hit_points = hits.any(dim=-1)
    if bool(hit_points.all()):
        # Every point hits a rule (observations on the cores of a grid): the hit rules' mean.
        hit_weights = hits.to(squared_distance.dtype)
        return hit_weights / hit_weights.sum(dim=-1, keepdim=True), hit_points
    if not bool(hit_points.any()):
        return th.softmax((-0.5 * lam) * squared_distance.log(), dim=-1), hit_points
    # Some points hit, some do not: each kind on its own path.
    weights = hits.to(squared_distance.dtype)
    weights = weights / weights.sum(dim=-1, keepdim=True).clamp_min(1.0)
    missed = ~hit_points
    weights[missed] = th.softmax((-0.5 * lam) * squared_distance[missed].log(), dim=-1)
    return weights, hit_points


def nearest_rules_mask(weights: th.Tensor, k: int) -> th.Tensor:
    """
    The ``k`` rules nearest each point: its ``k`` largest Shepard weights (the weights fall with the distance), equal
    weights to the lower rule index, as a stable sort by descending weight would take them. ``O(R)`` per point: the
    ``k``-th largest weight from a partial selection, then every larger weight and the first of the equal ones.

    :param weights: ``[..., R]`` normalised weights (9)/(10)
    :param k: rules to keep, ``1 <= k <= R``
    :return: ``[..., R]`` boolean, exactly ``k`` set per point
    """
    kth = th.topk(weights, k, dim=-1).values[..., -1:]  # the values only: topk's order among equal ones is unspecified
    nearer = weights > kth
    tied = weights == kth
    missing = k - nearer.sum(dim=-1, keepdim=True)  # >= 1: at most k - 1 weights exceed the k-th largest
    return nearer | (tied & (th.cumsum(tied, dim=-1) <= missing))


def keep_nearest_rules(weights: th.Tensor, k: int) -> th.Tensor:
    """
    Shepard weights (9) over only the ``k`` rules nearest each point (``nearest_rules``, a package extension beyond the
    paper): the others get 0 and the ``k`` are renormalised, which is Shepard interpolation over those ``k`` rules. An
    exact hit stays an exact hit (its weight is the largest).

    :param weights: ``[..., R]`` normalised weights over every rule
    :param k: rules to keep, ``k >= 1`` (``k >= R`` keeps every rule)
    :return: ``[..., R]`` weights summing to 1, at most ``k`` of them non-zero per point
    """
    if k >= weights.shape[-1]:
        return weights
    kept = weights * nearest_rules_mask(weights, k)
    return kept / kept.sum(dim=-1, keepdim=True)


def nearest_rules_weights(weights: th.Tensor, k: int) -> tuple[th.Tensor, th.Tensor]:
    """
    :func:`keep_nearest_rules` for ``P`` points, compacted to the rules any of them keeps: the sorted union of the
    points' ``k`` nearest rules and the weights over it (0 where a rule of the union is not among a point's ``k``).

    :param weights: ``[P, R]`` normalised weights over every rule
    :param k: rules to keep per point, ``1 <= k <= R``
    :return: ``[K]`` rule indices (``k <= K <= P k``) and ``[P, K]`` weights, each row summing to 1
    """
    mask = nearest_rules_mask(weights, k)
    rules = mask.any(dim=0).nonzero().squeeze(1)
    kept = (weights * mask)[:, rules]
    return rules, kept / kept.sum(dim=1, keepdim=True)


def interpolate(weights: th.Tensor, q: th.Tensor) -> th.Tensor:
    """
    The FIVE conclusion (9): ``Q~(x) = sum_k w_k q_k`` with normalised weights.

    :param weights: ``[..., R]`` normalised weights from :func:`shepard_weights`
    :param q: ``[R]`` rule consequents
    :return: ``[...]`` conclusions, each within ``[min q, max q]``
    """
    return weights @ q


def five_conclusion(
    point_coordinates: th.Tensor,
    rule_coordinates: th.Tensor,
    q: th.Tensor,
    lam: float,
    hit_tolerance: float = HIT_TOLERANCE,
) -> th.Tensor:
    """
    FIVE inference (6), (9) for ``B`` points from scratch: distances, weights, conclusion.

    This is the plain reference path (rescaled distances, so any finite coordinates work); the
    policy uses a factored, faster path and is tested against this one.

    :param point_coordinates: ``[B, m]`` vague coordinates
    :param rule_coordinates: ``[R, m]`` vague coordinates
    :param q: ``[R]`` consequents
    :param lam: Shepard power
    :param hit_tolerance: see :func:`exact_hits`
    :return: ``[B]``
    """
    squared_distance, scale = rescaled_squared_distance(point_coordinates, rule_coordinates)
    weights = shepard_weights(squared_distance, lam, hit_tolerance / scale)
    return interpolate(weights, q)
