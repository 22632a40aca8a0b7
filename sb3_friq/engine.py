"""
One FIVE inference engine (``docs/method.md`` sections 3-5): every conclusion, weight and update of sb3_friq goes
through it. No SB3 import.

The engine classifies each observation once into a typed *plan*, the weights (9)/(10) of every action core in the
cheapest exact form; a plan does not depend on the consequents, so one plan serves every conclusion, greedy choice and
update (11) at that observation until the rules change (plans are memoised per observation value):

* :class:`HitPlan`: the observation sits on a state grid point of a full grid (an exact hit, section 4), so
  ``Q~(s, A_u) = q[start + u]``, cost ``O(U)``;
* :class:`WindowPlan`: full grid with ``neighbourhood``: only the rules of a window around the nearest grid point
  weigh (an approximation, bounded in :meth:`sb3_friq.grid.GridIndex.window`);
* :class:`FactoredPlan`: full grid without a hit: one Shepard weight per grid point and distinct action distance;
* :class:`DensePlan`: any rule base (sparse, "don't care" antecedents, huge coordinates), ``[U, R]`` weights; the
  Takagi-Sugeno weight model (paper (4), (5)) gives dense plans too. With ``nearest_rules`` a dense plan keeps only the
  ``k`` rules nearest each action core's point, ``[U, K]`` weights over their union (a local interpolation for rule
  bases that are no full grid, e.g. reduced ones, beyond the paper).

Where no rule is hit, a conclusion is evaluated as ``c + sum_k w_k (q_k - c)`` with ``c`` one consequent of the
plan: the same value as (9) up to rounding, and exactly ``c`` when the consequents are equal, so that ties (every
consequent at an optimistic ``q_init``) are exact and every path takes the first maximum.

Backends, chosen once per engine: ``"numba"`` (compiled kernels of :mod:`sb3_friq.kernels`, NumPy arrays; the default
on the CPU when numba is installed), ``"numpy"`` (the reference path: plans built with torch, applied with NumPy) and
``"torch"`` (tensors on the rules' device, e.g. a GPU).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch as th

from sb3_friq import five, kernels
from sb3_friq.angles import observation_angles
from sb3_friq.five import ConstantScaling, RuspiniScaling, Scaling, UniverseScaling
from sb3_friq.grid import GridIndex

#: Beyond this magnitude of vague coordinates squared distances could overflow float64: use the rescaled path.
LARGE_COORDINATE = 1e150
#: Memory for memoised plans (quantised observations repeat, and the s' of one step is the s of the next).
PLAN_CACHE_BYTES = 64 * 2**20
#: Largest number of dense weights ``[U, R]`` computed in one batch (bounds memory with 10^6 rules).
DENSE_BATCH_ELEMENTS = 2**21
BACKENDS = ("numba", "numpy", "torch")

_EMPTY_RULES = np.zeros(0, dtype=np.int64)
_FAST_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))
#: States up to this magnitude take the fused grid kernel when the scalings are moderate (see _moderate_scalings).
_LARGE_STATE = 1e100


def _nbytes(array: Any) -> int:
    return 0 if array is None else int(array.nbytes)  # NumPy arrays and torch tensors both have nbytes


@dataclass(eq=False, slots=True)
class Plan:
    """
    The weights of one observation ``s`` for every action core. ``q`` passed to the methods is the consequent array
    of the plan's backend (NumPy on the CPU, a tensor for the torch backend).

    :param hits: ``[U]`` whether ``(s, A_u)`` hits a rule exactly
    """

    hits: Any

    #: ``>= 0`` for a grid hit (the rule of ``(grid point, A_1)``), else -1
    start = -1

    def q_values(self, q: Any) -> Any:
        """``Q~(s, A_u)`` (9) for every action core, ``[U]``."""
        raise NotImplementedError

    def q_value(self, q: Any, action: int) -> float:
        """``Q~(s, A_a)`` (9)."""
        return float(self.q_values(q)[action])

    def add(self, q: Any, action: int, step: float) -> None:
        """``q_k += step * w_k(s, A_a)`` in place: update (11) with ``step = alpha * td_error``."""
        raise NotImplementedError

    def action_weights(self, action: int) -> tuple[Any, Any]:
        """The rules that weigh on ``Q~(s, A_a)`` and their weights (10): ``(indices, weights)``; indices ``None``
        means every rule in order."""
        raise NotImplementedError

    def dense_weights(self, action: int, n_rules: int) -> np.ndarray:
        """The weights (10) of ``(s, A_a)`` over all ``n_rules`` rules, as a float64 NumPy array."""
        indices, weights = self.action_weights(action)
        weights = weights.cpu().numpy() if isinstance(weights, th.Tensor) else np.asarray(weights, dtype=np.float64)
        if indices is None:
            return np.array(weights, dtype=np.float64)
        dense = np.zeros(n_rules)
        np.add.at(dense, indices.cpu().numpy() if isinstance(indices, th.Tensor) else indices, weights)
        return dense

    @property
    def nbytes(self) -> int:
        """Memory held by the plan's arrays."""
        return 64 + _nbytes(self.hits)


@dataclass(eq=False, slots=True)
class HitPlan(Plan):
    """An exact hit on a full grid's state grid point: the hit rules are ``start .. start + U - 1``."""

    start: int = 0  # type: ignore[misc]

    def q_values(self, q: Any) -> Any:
        return q[self.start : self.start + len(self.hits)]

    def q_value(self, q: Any, action: int) -> float:
        return float(q[self.start + action])

    def add(self, q: Any, action: int, step: float) -> None:
        q[self.start + action] += step  # the hit rule's weight is exactly 1, the others' 0

    def action_weights(self, action: int) -> tuple[Any, Any]:
        return np.array([self.start + action]), np.ones(1)


@dataclass(eq=False, slots=True)
class FactoredPlan(Plan):
    """
    A full grid without a hit (:meth:`sb3_friq.grid.GridIndex.factored_weights`): the weight of rule ``j * U + v``
    for ``(s, A_u)`` is ``weights[delta_index[u, v], j] * inverse_normalisers[u]``.

    :param weights: ``[K, J]`` one weight per distinct action distance and grid point
    :param delta_index: ``[U, U]``
    :param inverse_normalisers: ``[U]``
    :param anchor: the rule whose consequent shifts the conclusion (the nearest grid point, first action core)
    :param compiled: apply with the numba kernels
    """

    weights: Any = None
    delta_index: Any = None
    inverse_normalisers: Any = None
    anchor: int = 0
    compiled: bool = False

    def q_values(self, q: Any) -> Any:
        if self.compiled:
            return kernels.factored_q_values(
                self.weights, q, self.delta_index, self.inverse_normalisers, self.anchor, np.empty(len(self.hits))
            )
        n_actions = len(self.hits)
        c = q[self.anchor]
        per_delta = self.weights @ (q.reshape(-1, n_actions) - c)  # [K, U]: sum_j W[k, j] (q[j * U + v] - c)
        if isinstance(q, th.Tensor):
            columns = th.arange(n_actions, device=q.device)
        else:
            columns = np.arange(n_actions)
        return per_delta[self.delta_index, columns].sum(-1) * self.inverse_normalisers + c

    def q_value(self, q: Any, action: int) -> float:
        if self.compiled:
            return kernels.factored_q_value(self.weights, q, self.delta_index, self.inverse_normalisers, self.anchor, action)
        return float(self.q_values(q)[action])

    def add(self, q: Any, action: int, step: float) -> None:
        if self.compiled:
            kernels.factored_add(self.weights, q, self.delta_index, self.inverse_normalisers, action, step)
            return
        grid_q = q.reshape(-1, len(self.hits))  # a view: [J, U]
        scale = step * float(self.inverse_normalisers[action])
        if grid_q.shape[0] < 4096:
            grid_q += scale * self.weights[self.delta_index[action]].T
        else:  # large grids: one fused multiply-add per action core, no [U, J] temporary
            tensor_q = grid_q if isinstance(grid_q, th.Tensor) else th.from_numpy(grid_q)
            for column, delta in enumerate(self.delta_index[action].tolist()):
                row = self.weights[delta]
                tensor_q[:, column].add_(row if isinstance(row, th.Tensor) else th.from_numpy(row), alpha=scale)

    @property
    def nbytes(self) -> int:
        return 96 + _nbytes(self.weights) + _nbytes(self.inverse_normalisers) + _nbytes(self.hits)

    def action_weights(self, action: int) -> tuple[Any, Any]:
        # [J, U] in rule order (grid point, rule's action core), flattened.
        return None, (self.weights[self.delta_index[action]].T * self.inverse_normalisers[action]).reshape(-1)


@dataclass(eq=False, slots=True)
class RowsPlan(Plan):
    """
    Weights ``[U, K]`` over the rules ``rules`` (a neighbourhood window) or over every rule (``rules`` ``None``).

    :param anchor: the rule (index into ``q``) whose consequent shifts the conclusions of actions without a hit
    """

    weights: Any = None
    rules: Any = None
    anchor: int = 0
    compiled: bool = False

    def q_values(self, q: Any) -> Any:
        if self.compiled:
            rules = _EMPTY_RULES if self.rules is None else self.rules
            return kernels.rows_q_values(self.weights, q, rules, self.hits, self.anchor, np.empty(len(self.hits)))
        local_q = q if self.rules is None else q[self.rules]
        c = q[self.anchor]
        shifted = self.weights @ (local_q - c) + c
        if bool(self.hits.any()):
            # On an exact hit the plain sum, so that the hit rule's consequent comes back exactly (tabular Q-learning).
            plain = self.weights @ local_q
            return th.where(self.hits, plain, shifted) if isinstance(q, th.Tensor) else np.where(self.hits, plain, shifted)
        return shifted

    def add(self, q: Any, action: int, step: float) -> None:
        if self.compiled:
            kernels.rows_add(self.weights, q, _EMPTY_RULES if self.rules is None else self.rules, action, step)
        elif self.rules is not None:
            q[self.rules] += step * self.weights[action]  # window rules are distinct
        elif isinstance(q, th.Tensor):
            q.add_(self.weights[action], alpha=step)
        else:
            # The same fused multiply-add on the same memory, without NumPy's temporary array of R values.
            th.from_numpy(q).add_(th.from_numpy(self.weights[action]), alpha=step)

    def action_weights(self, action: int) -> tuple[Any, Any]:
        return self.rules, self.weights[action]

    @property
    def nbytes(self) -> int:
        return 96 + _nbytes(self.weights) + _nbytes(self.rules) + _nbytes(self.hits)


#: A neighbourhood window's plan.
WindowPlan = RowsPlan
#: A plan with weights over every rule.
DensePlan = RowsPlan


@dataclass
class GridLayout:
    """A full grid's arrays for the compiled kernels (NumPy, float64)."""

    core_coordinates: np.ndarray  # [N, K_max], +inf padded
    counts: np.ndarray  # [N]
    strides: np.ndarray  # [N]
    action_deltas: np.ndarray  # [K]
    delta_index: np.ndarray  # [U, U]
    n_points: int


@dataclass
class FiveEngine:
    """
    FIVE over one rule base: classification of observations into plans, the memo, and batched conclusions.

    :param rule_points: ``[R, m]`` rule antecedents in original units (NaN: "don't care" state antecedent)
    :param scalings: ``m`` scaling functions (states, then the action)
    :param action_values: ``[U]`` the action cores
    :param state_cores: the cores of each state dimension (exact hits at float32 precision snap to them)
    :param lam: Shepard power
    :param hit_tolerance: exact-hit tolerance, vague-environment units
    :param neighbourhood: window half-width on full grids, or ``None``
    :param nearest_rules: ``k``: where no window acts, each conclusion from the ``k`` rules nearest ``(s, A_u)`` only
        (Shepard interpolation over those); ``None``: every rule
    :param backend: ``"numba"``, ``"numpy"`` or ``"torch"``
    :param device: where the rules live (torch backend)
    :param plan_cache_bytes: the memo's size
    :param angle_pairs: ``(cos index, sin index)`` pairs of the observation that the rules see as one angle each
        (:func:`sb3_friq.angles.observation_angles`): every method here takes observations, and turns them into the
        rules' states before FIVE sees them; empty: the observations are the states
    """

    rule_points: th.Tensor
    scalings: tuple[Scaling, ...]
    action_values: th.Tensor
    state_cores: tuple[tuple[float, ...], ...]
    lam: float
    hit_tolerance: float
    neighbourhood: int | None = None
    nearest_rules: int | None = None
    backend: str = "numpy"
    device: th.device = field(default_factory=lambda: th.device("cpu"))
    plan_cache_bytes: int = PLAN_CACHE_BYTES
    angle_pairs: tuple[tuple[int, int], ...] = ()

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.backend == "numba" and not kernels.NUMBA_ENABLED:
            self.backend = "numpy"
        self.n_rules = int(self.rule_points.shape[0])
        self.n_actions = int(self.action_values.shape[0])
        self.n_state_dims = len(self.scalings) - 1
        #: The observation's size: the states' plus one sine per angle.
        self.n_observation_dims = self.n_state_dims + len(self.angle_pairs)
        self.rule_coordinates = five.vague_coordinates(self.rule_points, self.scalings)
        self.action_coordinates = self.scalings[-1].coordinates(self.action_values)
        self.dont_care = bool(self.rule_coordinates.isnan().any())
        self.max_rule_coordinate = max(
            float(self.rule_coordinates.nan_to_num(nan=0.0).abs().max()) if self.n_rules else 0.0,
            float(self.action_coordinates.abs().max()),
        )
        action_diff = self.action_coordinates.unsqueeze(-1) - self.rule_coordinates[:, -1]
        self.action_squared_distance = action_diff * action_diff  # [U, R]: the action half of the factored (8)
        #: The k of nearest_rules where it selects (fewer rules than k: every rule weighs in, exact FIVE).
        self.nearest = self.nearest_rules if self.nearest_rules is not None and self.nearest_rules < self.n_rules else None
        # A full grid's factored plans weigh every rule, so a k-nearest rule base without a window takes dense plans
        # (exact hits are found there too).
        self.grid = None if self.nearest is not None and self.neighbourhood is None else self._grid_index()
        if self.grid is not None:
            self.nearest = None  # the neighbourhood window acts: nearest_rules stands in for it once it stops
        # Insertion-ordered with O(1) removal of the oldest (a dict's iterator would rescan the deleted slots).
        self.cache: OrderedDict[bytes, Plan] = OrderedDict()
        self.cache_bytes = 0
        # Exact hits at the observation's precision: the cores per state dimension, padded with +inf.
        width = max(len(c) for c in self.state_cores)
        self._cores = np.full((self.n_state_dims, width), np.inf)
        for n, cores in enumerate(self.state_cores):
            self._cores[n, : len(cores)] = cores
        self._core_counts = np.array([len(c) for c in self.state_cores], dtype=np.int64)
        self._rounded_cores: dict[np.dtype, np.ndarray] = {}
        self._compiled = self.backend == "numba"
        self._kernel_scalings = self._kernel_scaling_arrays()
        self.layout = self._grid_layout() if self.grid is not None else None
        # The fused kernel needs coordinates of moderate size: states below _LARGE_STATE have them when every
        # state scaling's factor (or Ruspini slope) is moderate; others take the dense path one by one.
        self._fused_grid_plans = (
            self._compiled and self.layout is not None and self._kernel_scalings is not None and self.neighbourhood is None
            and self._moderate_scalings()
        )  # fmt: skip
        self._rule_coordinates_np = self.rule_coordinates.cpu().numpy()
        self._action_coordinates_np = self.action_coordinates.cpu().numpy()
        lam = self.lam
        self._integer_lam = int(lam) if float(lam).is_integer() and 0 < lam <= 31 else 0  # see kernels._shepard_power
        hits = th.ones(self.n_actions, dtype=th.bool, device=self.device)
        self._all_hit = hits if self.backend == "torch" else hits.cpu().numpy()
        self._no_hit = ~self._all_hit

    # ------------------------------------------------------------------ set-up
    def _grid_index(self) -> GridIndex | None:
        """The full-grid index when the rules are the full grid in product order (fast exact hits), else ``None``."""
        cores = (*self.state_cores, tuple(self.action_values.tolist()))
        if self.n_rules != math.prod(len(c) for c in cores) or self.max_rule_coordinate > LARGE_COORDINATE:
            return None
        full = th.cartesian_prod(*(th.tensor(c, dtype=th.float64) for c in cores)).reshape(-1, len(cores))
        if not th.equal(self.rule_points.cpu(), full):
            return None
        state_core_coordinates = [
            scaling.coordinates(th.tensor(c, dtype=th.float64, device=self.device))
            for scaling, c in zip(self.scalings[:-1], self.state_cores)
        ]
        if not GridIndex.usable([*state_core_coordinates, self.action_coordinates], self.hit_tolerance):
            return None
        # Rules 0..U-1 sit on the first grid point with every action core: their columns are the [U, U] action table.
        return GridIndex(
            state_core_coordinates, self.action_squared_distance[:, : self.n_actions], self.hit_tolerance, self.neighbourhood
        )

    def _kernel_scaling_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """Per state dimension: kind (0 Ruspini, 1 constant, 2 universe: first point and step in place of the cores,
        the number of points as the count), padded cores, counts, factors; ``None`` if another scaling (piecewise-linear)
        needs the torch path for coordinates."""
        state_scalings = self.scalings[:-1]
        if not all(isinstance(s, RuspiniScaling | ConstantScaling | UniverseScaling) for s in state_scalings):
            return None
        width = max([len(s.cores) for s in state_scalings if isinstance(s, RuspiniScaling)] or [2])
        cores = np.full((self.n_state_dims, width), np.inf)
        counts = np.full(self.n_state_dims, 2, dtype=np.int64)
        kinds = np.zeros(self.n_state_dims, dtype=np.int64)
        factors = np.ones(self.n_state_dims)
        for n, s in enumerate(state_scalings):
            if isinstance(s, RuspiniScaling):
                cores[n, : len(s.cores)] = s.cores
                counts[n] = len(s.cores)
            elif isinstance(s, UniverseScaling):
                kinds[n], factors[n], counts[n] = 2, s.factor, s.points
                cores[n, :2] = s.low, s.step
            else:
                kinds[n], factors[n] = 1, s.factor
        return kinds, cores, counts, factors

    def _moderate_scalings(self) -> bool:
        """Whether a state below ``_LARGE_STATE`` in magnitude always has vague coordinates below ``LARGE_COORDINATE``."""
        assert self._kernel_scalings is not None
        kinds, cores, counts, factors = self._kernel_scalings
        for n in range(self.n_state_dims):
            if kinds[n] == 2:  # bounded by the universe
                last = float(cores[n, 0] + (counts[n] - 1) * cores[n, 1])
                if not abs(float(factors[n])) * max(abs(float(cores[n, 0])), abs(last)) < LARGE_COORDINATE:
                    return False
                continue
            if kinds[n] == 1:
                slope = abs(float(factors[n]))
            else:
                row = cores[n, : counts[n]]
                slope = 1.0 / float(np.diff(row).min())
            if not slope * 2 * _LARGE_STATE + counts[n] < LARGE_COORDINATE:
                return False
        return True

    def _grid_layout(self) -> GridLayout:
        grid = self.grid
        assert grid is not None
        padded = grid._padded.cpu().numpy().copy()
        return GridLayout(
            core_coordinates=padded,
            counts=np.array(grid.counts, dtype=np.int64),
            strides=grid.strides.cpu().numpy().astype(np.int64),
            action_deltas=grid.action_deltas.cpu().numpy().copy(),
            delta_index=grid.action_delta_index.cpu().numpy().astype(np.int64).copy(),
            n_points=math.prod(grid.counts),
        )

    # ------------------------------------------------------------------ observations
    def check_states(self, states: Any) -> np.ndarray:
        """
        Observations as a float64 ``[B, N]`` NumPy array of states (angles for ``angle_pairs``, computed in the
        observations' precision), each value equal to a core at its own precision replaced by that core (a float32
        ``0.2`` hits the core ``0.2``, section 4).

        :param states: observations: NumPy array, list or tensor, ``[B, D]`` or one ``[D]``
        :raises ValueError: for a wrong size or NaN/inf values, naming the (observation) dimensions
        """
        if isinstance(states, th.Tensor):
            states = states.detach().cpu().numpy()
        array = states if type(states) is np.ndarray else np.asarray(states)
        dtype = array.dtype
        # The learning loop's float32/float64 arrays skip the kind check.
        if dtype not in _FAST_DTYPES and dtype.kind not in "biuf":
            raise ValueError(f"observations must be numbers, got an array of {dtype}")
        if array.ndim == 0 or array.ndim > 2 or array.shape[-1] != self.n_observation_dims:
            raise ValueError(
                f"observations must have shape [{self.n_observation_dims}] or [batch, {self.n_observation_dims}] "
                f"(the observation space's size), got shape {array.shape}"
            )
        values = array.astype(np.float64).reshape(-1, self.n_observation_dims)  # always a copy: snapping writes
        if not np.isfinite(values.sum()) and not np.isfinite(values).all():  # one reduction when all is well
            finite = np.isfinite(values)
            bad = sorted({int(n) for n in np.nonzero(~finite)[1]})
            raise ValueError(f"observation has NaN or inf in dimension(s) {bad}: {values[~finite].tolist()}")
        if self.angle_pairs:
            # The angles in the observations' own precision (float32 observations: float32 angles, as CosSinToAngle
            # gives them), so that both routes reach the same states and the same snapped cores.
            own = array.reshape(-1, self.n_observation_dims)
            angles = observation_angles(own if dtype.kind == "f" else values, self.angle_pairs)
            values = np.ascontiguousarray(angles, dtype=np.float64)
        if dtype != np.float64 and dtype.kind == "f" and len(values):
            values = self._snap_to_cores(values, dtype)
        return values

    def _snap_to_cores(self, values: np.ndarray, dtype: np.dtype) -> np.ndarray:
        rounded = self._rounded_cores.get(dtype)
        if rounded is None:
            # Rounding is monotonic, so each row stays sorted (+inf padding included).
            rounded = self._rounded_cores[dtype] = self._cores.astype(dtype).astype(np.float64)
        if self._compiled:
            return kernels.snap_to_cores(values, rounded, self._cores, self._core_counts)
        for n in range(self.n_state_dims):
            row, count = rounded[n, : self._core_counts[n]], self._core_counts[n]
            index = np.searchsorted(row, values[:, n]).clip(0, count - 1)
            equal = row[index] == values[:, n]
            values[equal, n] = self._cores[n, index[equal]]
        return values

    def state_coordinates(self, states: np.ndarray) -> np.ndarray:
        """Vague coordinates (section 3) of checked ``[B, N]`` states, as NumPy."""
        if self._compiled and self._kernel_scalings is not None:
            return kernels.coordinates(states, *self._kernel_scalings)
        return five.vague_coordinates(th.from_numpy(states), self.scalings[:-1]).numpy()

    # ------------------------------------------------------------------ plans
    def plans(self, states: Any) -> list[Plan]:
        """
        One plan per observation, memoised per observation value (its bytes in its own dtype, so a memoised value was
        checked once already): the memo holds up to ``plan_cache_bytes`` and is dropped with the engine when the rules
        change.

        :param states: ``[B, N]`` or ``[N]`` observations (NumPy array, list or tensor; checked by :meth:`check_states`)
        """
        array = states if type(states) is np.ndarray and states.dtype in _FAST_DTYPES else None
        if array is None or array.ndim not in (1, 2) or array.shape[-1] != self.n_observation_dims:
            array = self._as_array(states)
        if array.ndim == 1:
            array = array.reshape(1, -1)
        cache = self.cache
        prefix = array.dtype.char.encode()
        keys = [prefix + row.tobytes() for row in array]
        missing: dict[bytes, int] = {}
        for i, key in enumerate(keys):
            if key not in cache and key not in missing:
                missing[key] = i
        if not missing:
            return [cache[key] for key in keys]
        new_plans = dict(zip(missing, self._make_plans(self.check_states(array[list(missing.values())]))))
        # The answer is collected before any eviction: a plan evicted below may still be one asked for here.
        plans = [new_plans[key] if key in new_plans else cache[key] for key in keys]
        for key, plan in new_plans.items():
            cache[key] = plan
            self.cache_bytes += plan.nbytes
        self._evict()
        return plans

    def plan_of(self, observation: np.ndarray) -> Plan:
        """
        :meth:`plans` of one observation, a ``[N]`` or ``[1, N]`` float32/float64 NumPy array (the learning loop's):
        the same memo and the same plan, with less bookkeeping.
        """
        if observation.size != self.n_observation_dims or observation.dtype not in _FAST_DTYPES:
            return self.plans(observation)[0]
        key = observation.dtype.char.encode() + observation.tobytes()
        plan = self.cache.get(key)
        if plan is None:
            plan = None
            if self._fused_grid_plans and not self.angle_pairs:
                plan = self._fused_plan_of(observation)  # NaN or inf comes back as None, for check_states to name
            elif self._fused_grid_plans and np.isfinite(observation).all():
                # The kernel takes states: the angles first, in the observation's precision (as check_states computes
                # them). Only finite observations: atan2 of an inf is finite, and check_states must refuse it.
                plan = self._fused_plan_of(observation_angles(observation.reshape(-1), self.angle_pairs))
            if plan is None:
                plan = self._make_plans(self.check_states(observation.reshape(1, -1)))[0]
            self.cache[key] = plan
            self.cache_bytes += plan.nbytes
            if self.cache_bytes > self.plan_cache_bytes and len(self.cache) > 1:
                self._evict()
        return plan

    def _fused_plan_of(self, observation: np.ndarray) -> Plan | None:
        """The plan of one raw observation from one kernel call (check, snapping, classification, weights); ``None``
        when the general path must take it (NaN or inf to be named, huge states)."""
        layout = self.layout
        assert layout is not None and self._kernel_scalings is not None
        dtype = observation.dtype
        snap = dtype != np.float64
        rounded = self._rounded_cores.get(dtype) if snap else self._cores
        if rounded is None:
            rounded = self._rounded_cores[dtype] = self._cores.astype(dtype).astype(np.float64)
        weights = np.empty((len(layout.action_deltas), layout.n_points))
        status, point, inverse = kernels.raw_grid_plan(
            observation.reshape(-1), snap, rounded, self._cores, self._core_counts, *self._kernel_scalings,
            layout.core_coordinates, layout.counts, layout.strides, layout.action_deltas, layout.delta_index,
            0.5 * self.lam, self._integer_lam, self.hit_tolerance * self.hit_tolerance, _LARGE_STATE, weights,
        )  # fmt: skip
        if status == 1:
            return HitPlan(self._all_hit, start=int(point) * self.n_actions)
        if status == 0:
            return FactoredPlan(self._no_hit, weights, layout.delta_index, inverse, int(point) * self.n_actions, True)
        return None

    def _evict(self) -> None:
        cache = self.cache
        while self.cache_bytes > self.plan_cache_bytes and len(cache) > 1:
            self.cache_bytes -= cache.popitem(last=False)[1].nbytes  # oldest first

    def _as_array(self, states: Any) -> np.ndarray:
        """Array-likes as a NumPy array of their own float dtype (ints and bools as float64), shape-checked."""
        if isinstance(states, th.Tensor):
            states = states.detach().cpu().numpy()
        array = np.asarray(states)
        if array.dtype.kind not in "biuf":
            raise ValueError(f"observations must be real numbers, got an array of {array.dtype}")
        if array.dtype not in _FAST_DTYPES:
            array = array.astype(array.dtype if array.dtype.kind == "f" else np.float64)
        if array.ndim == 0 or array.ndim > 2 or array.shape[-1] != self.n_observation_dims:
            raise ValueError(
                f"observations must have shape [{self.n_observation_dims}] or [batch, {self.n_observation_dims}] "
                f"(the observation space's size), got shape {array.shape}"
            )
        return np.ascontiguousarray(array)

    def _make_plans(self, states: np.ndarray) -> list[Plan]:
        """Classify each (checked) observation once and build its plan."""
        if self._fused_grid_plans:
            return self._compiled_grid_plans(states)
        with th.no_grad():
            plans: list[Plan | None] = [None] * len(states)
            rest = list(range(len(states)))
            if self.grid is not None:
                coordinates = self.state_coordinates(states)
                small = np.abs(coordinates).max(axis=1) <= LARGE_COORDINATE
                if small.all():
                    self._grid_plans(coordinates, rest, plans)
                    return plans  # type: ignore[return-value]
                grid_rows = [i for i in rest if small[i]]
                rest = [i for i in rest if not small[i]]
                if grid_rows:
                    self._grid_plans(coordinates[grid_rows], grid_rows, plans)
            if rest:
                self._dense_plans(states[rest], rest, plans)
        return plans  # type: ignore[return-value]

    def _compiled_grid_plans(self, states: np.ndarray) -> list[Plan]:
        """The compiled path of a full grid without a window: one kernel call per observation (coordinates, nearest
        grid point, factored weights); observations whose coordinates are too large go through the dense path."""
        layout = self.layout
        assert layout is not None and self._kernel_scalings is not None
        kinds, scaling_cores, scaling_counts, factors = self._kernel_scalings
        n_actions, shape = self.n_actions, (len(layout.action_deltas), layout.n_points)
        tolerance_squared = self.hit_tolerance * self.hit_tolerance
        half_lam, integer_lam = 0.5 * self.lam, self._integer_lam
        plans: list[Plan] = []
        for state in states:
            weights = np.empty(shape)
            status, point, inverse = kernels.grid_plan(
                state, kinds, scaling_cores, scaling_counts, factors, layout.core_coordinates, layout.counts,
                layout.strides, layout.action_deltas, layout.delta_index, half_lam, integer_lam, tolerance_squared,
                _LARGE_STATE, weights,
            )  # fmt: skip
            if status == 1:
                plans.append(HitPlan(self._all_hit, start=int(point) * n_actions))
            elif status == 0:
                plans.append(FactoredPlan(self._no_hit, weights, layout.delta_index, inverse, int(point) * n_actions, True))
            else:
                plans.append(self._dense_plan_of(state))
        return plans

    def _dense_plan_of(self, state: np.ndarray) -> Plan:
        single: list[Plan | None] = [None]
        with th.no_grad():
            self._dense_plans(state.reshape(1, -1), [0], single)
        assert single[0] is not None
        return single[0]

    def _grid_plans(self, coordinates: np.ndarray, rows: list[int], plans: list[Plan | None]) -> None:
        grid, layout = self.grid, self.layout
        assert grid is not None and layout is not None
        n_actions = self.n_actions
        if self._compiled:
            points, squared = kernels.nearest_grid_points(coordinates, layout.core_coordinates, layout.counts, layout.strides)
            nearest_indices = None
        else:
            nearest_indices, squared_t = grid.nearest(th.from_numpy(coordinates).to(self.device))
            points = (nearest_indices * grid.strides).sum(dim=1).cpu().numpy()
            squared = squared_t.cpu().numpy()
        hit = squared <= self.hit_tolerance * self.hit_tolerance
        missed = []
        for j, i in enumerate(rows):
            if hit[j]:
                plans[i] = HitPlan(self._all_hit, start=int(points[j]) * n_actions)
            else:
                missed.append(j)
        if not missed:
            return
        if grid.neighbourhood is not None:
            self._window_plans(coordinates[missed], [rows[j] for j in missed], plans)
        elif self._compiled:
            half_lam = 0.5 * self.lam
            for j in missed:
                weights = np.empty((len(layout.action_deltas), layout.n_points))
                inverse, nearest_point = kernels.factored_weights(
                    coordinates[j], layout.core_coordinates, layout.counts, layout.action_deltas, layout.delta_index,
                    half_lam, self._integer_lam, weights,
                )  # fmt: skip
                plans[rows[j]] = FactoredPlan(
                    self._no_hit, weights, layout.delta_index, inverse, int(nearest_point) * n_actions, compiled=True
                )
        else:
            convert = self._convert
            delta_index = convert(grid.action_delta_index)
            block = th.from_numpy(coordinates[missed]).to(self.device)
            batch_rows = max(1, DENSE_BATCH_ELEMENTS // max(1, len(grid.action_deltas) * layout.n_points))
            for first in range(0, len(missed), batch_rows):
                chunk = block[first : first + batch_rows]
                weights, normalisers = grid.factored_weights(chunk, self.lam)
                nearest_points = weights[:, 0].argmax(dim=1)  # A[u, u] = 0: delta 0 is among the K
                inverse = normalisers.reciprocal_()
                for b in range(len(chunk)):
                    plans[rows[missed[first + b]]] = FactoredPlan(
                        self._no_hit,
                        convert(weights[b]),
                        delta_index,
                        convert(inverse[b]),
                        int(nearest_points[b]) * n_actions,
                    )

    def _window_plans(self, coordinates: np.ndarray, rows: list[int], plans: list[Plan | None]) -> None:
        grid, layout = self.grid, self.layout
        assert grid is not None and layout is not None
        if self._compiled:
            width = grid.window_size
            action_squared = grid.action_squared_distance.cpu().numpy()
            sizes = np.asarray(grid.window_sizes, dtype=np.int64)
            half_lam = 0.5 * self.lam
            for b, i in enumerate(rows):
                weights = np.empty((self.n_actions, width))
                rules = np.empty(width, dtype=np.int64)
                anchor = kernels.window_plan(
                    coordinates[b], layout.core_coordinates, layout.counts, layout.strides, sizes, action_squared,
                    half_lam, self._integer_lam, weights, rules,
                )  # fmt: skip
                plans[i] = RowsPlan(self._no_hit, weights, rules, int(anchor), compiled=True)
            return
        tensor = th.from_numpy(coordinates).to(self.device)
        nearest_indices, _ = grid.nearest(tensor)
        rules, squared_distance = grid.window(tensor, nearest_indices)
        # No hit on these rows (the nearest grid point is beyond the tolerance): plain Shepard weights (9).
        weights = th.softmax(squared_distance.log_().mul_(-0.5 * self.lam), dim=-1)
        anchors = rules.gather(1, weights[:, 0].argmax(dim=1, keepdim=True)).squeeze(1).tolist()
        convert = self._convert
        for b, i in enumerate(rows):
            plans[i] = RowsPlan(self._no_hit, convert(weights[b]), convert(rules[b]), int(anchors[b]), self._compiled)

    def _dense_plans(self, states: np.ndarray, rows: list[int], plans: list[Plan | None]) -> None:
        """Dense ``[U, R]`` plans: sparse rule bases, don't-care antecedents, coordinates too large for the grid path."""
        coordinates = None
        if self._compiled:
            coordinates = self.state_coordinates(states)
            largest = float(np.abs(coordinates).max()) if coordinates.size else 0.0
            if largest + self.max_rule_coordinate <= LARGE_COORDINATE:
                half_lam = 0.5 * self.lam
                for b, i in enumerate(rows):
                    weights = np.empty((self.n_actions, self.n_rules))
                    hits = np.empty(self.n_actions, dtype=np.bool_)
                    anchor = kernels.dense_weights(
                        coordinates[b], self._rule_coordinates_np, self._action_coordinates_np, half_lam,
                        self._integer_lam, self.hit_tolerance, weights, hits,
                    )  # fmt: skip
                    if self.nearest is not None:
                        plans[i] = self._nearest_plan(hits, th.from_numpy(weights))
                    else:
                        plans[i] = RowsPlan(hits, weights, None, int(anchor), compiled=True)
                return
        batch_rows = max(1, DENSE_BATCH_ELEMENTS // max(1, self.n_actions * self.n_rules))
        tensor = th.from_numpy(states).to(self.device)
        for first in range(0, len(rows), batch_rows):
            weights, hits = self._every_rule_weights(tensor[first : first + batch_rows], None)
            if self.nearest is not None:
                for b in range(weights.shape[0]):
                    plans[rows[first + b]] = self._nearest_plan(self._convert(hits[b]), weights[b])
                continue
            anchors = weights[:, 0].argmax(dim=1).tolist()
            for b in range(weights.shape[0]):
                plans[rows[first + b]] = RowsPlan(self._convert(hits[b]), self._convert(weights[b]), None, int(anchors[b]))

    def _nearest_plan(self, hits: Any, weights: th.Tensor) -> RowsPlan:
        """The plan over the ``k`` rules nearest each action core's point, from its ``[U, R]`` weights over every rule."""
        assert self.nearest is not None
        rules, local = five.nearest_rules_weights(weights, self.nearest)
        # The anchor is action 0's nearest rule, as the dense plan's: its largest weight, the lowest rule of equal ones
        # (rules is sorted), found among the k kept instead of sorting every rule's weight again.
        anchor = int(rules[int(local[0].argmax())])
        return RowsPlan(hits, self._convert(local), self._convert(rules), anchor, self._compiled)

    def _convert(self, tensor: th.Tensor) -> Any:
        return tensor if self.backend == "torch" else tensor.cpu().numpy()

    # ------------------------------------------------------------------ dense weights (any action value)
    def pair_weights(self, states: th.Tensor, action_values: th.Tensor | None) -> tuple[th.Tensor, th.Tensor]:
        """
        Normalised weights (9)/(10) from scratch, for checked float64 states ``[B, N]`` (torch, on the rules' device),
        over the ``k`` nearest rules of each pair with ``nearest_rules`` (where no window acts).

        :param action_values: ``None``: every action core, result ``[B, U, R]``; else ``[B]`` action values (any,
            not only cores), result ``[B, R]``
        :return: weights and a boolean exact-hit flag per pair
        """
        weights, hits = self._every_rule_weights(states, action_values)
        if self.nearest is not None:
            weights = five.keep_nearest_rules(weights, self.nearest)
        return weights, hits

    def _every_rule_weights(self, states: th.Tensor, action_values: th.Tensor | None) -> tuple[th.Tensor, th.Tensor]:
        """:meth:`pair_weights` over every rule."""
        state_coordinates = five.vague_coordinates(states, self.scalings[:-1])
        largest = float(state_coordinates.abs().max()) if state_coordinates.numel() else 0.0
        if action_values is None:
            action_coordinates = self.action_coordinates
        else:
            action_coordinates = self.scalings[-1].coordinates(action_values)
            largest = max(largest, float(action_coordinates.abs().max()))
        if largest + self.max_rule_coordinate > LARGE_COORDINATE:
            return self._rescaled_weights(state_coordinates, action_coordinates, action_values is not None)
        # (8) factored: squared state distance [B, R] plus squared action distance.
        state_part = five.squared_scaled_distance(state_coordinates, self.rule_coordinates[:, :-1], self.dont_care)
        if action_values is None:
            squared_distance = state_part.unsqueeze(1) + self.action_squared_distance
        else:
            action_diff = action_coordinates.unsqueeze(-1) - self.rule_coordinates[:, -1]
            squared_distance = state_part + action_diff * action_diff
        return five.shepard_weights_and_hits(squared_distance, self.lam, self.hit_tolerance)

    def _rescaled_weights(
        self, state_coordinates: th.Tensor, action_coordinates: th.Tensor, per_row: bool
    ) -> tuple[th.Tensor, th.Tensor]:
        """The plain, overflow-free path for enormous coordinates (see :func:`five.rescaled_squared_distance`)."""
        batch = state_coordinates.shape[0]
        if per_row:
            points = th.cat([state_coordinates, action_coordinates.reshape(batch, 1)], dim=1)
        else:
            n_actions = action_coordinates.shape[0]
            points = th.cat(
                [state_coordinates.repeat_interleave(n_actions, 0), action_coordinates.repeat(batch).unsqueeze(1)], dim=1
            )
        squared_distance, scale = five.rescaled_squared_distance(points, self.rule_coordinates)
        weights, hits = five.shepard_weights_and_hits(squared_distance, self.lam, self.hit_tolerance / scale)
        if not per_row:
            weights, hits = weights.reshape(batch, -1, self.n_rules), hits.reshape(batch, -1)
        return weights, hits

    # ------------------------------------------------------------------ batched answers
    def q_values(self, states: Any, q: Any) -> np.ndarray:
        """``Q~(s, A_u)`` for every observation and action core, through the same plans as the learning loop (so the
        same numbers, bit for bit), ``[B, U]`` float64 NumPy."""
        plans = self.plans(states)
        out = np.empty((len(plans), self.n_actions))
        for b, plan in enumerate(plans):
            values = plan.q_values(q)
            out[b] = values.cpu().numpy() if isinstance(values, th.Tensor) else values
        return out

    def greedy_indices(self, states: Any, q: Any) -> np.ndarray:
        """Greedy action-core indices, the first maximum on ties (section 5)."""
        plans = self.plans(states)
        if self.backend != "torch" and len(plans) > 1:
            starts = np.fromiter((plan.start for plan in plans), dtype=np.int64, count=len(plans))
            if starts.min() >= 0:  # every observation an exact grid hit: one gather for all envs
                return q[starts[:, None] + np.arange(self.n_actions)].argmax(axis=1)
        return np.array([int(plan.q_values(q).argmax()) for plan in plans], dtype=np.int64)


@dataclass
class TakagiSugenoEngine(FiveEngine):
    """
    The paper's baseline weight model, FQ-learning's 0-order Takagi-Sugeno model (paper (3)-(5), ``docs/method.md``
    section 1): the weight of a full-grid rule is the product of the Ruspini memberships of every antecedent. Plans
    are dense; ``scalings`` and ``lam`` are not used.
    """

    def __post_init__(self) -> None:
        super().__post_init__()
        self.grid = None  # the FIVE exact-hit shortcut does not apply to membership products
        self.layout = None
        self._fused_grid_plans = False
        cores = (*self.state_cores, tuple(self.action_values.tolist()))
        self._core_tensors = [th.tensor(c, dtype=th.float64, device=self.device) for c in cores]
        self._rule_core_index = th.stack(
            [
                th.searchsorted(c, self.rule_points[:, n].contiguous()).clamp(0, len(c) - 1)
                for n, c in enumerate(self._core_tensors)
            ],
            dim=1,
        )
        # At the action cores the action memberships are 1 for their own core, 0 elsewhere: [U, R].
        self._action_core_weight = (
            self._rule_core_index[:, -1] == th.arange(self.n_actions, device=self.device).unsqueeze(1)
        ).to(th.float64)

    def _make_plans(self, states: np.ndarray) -> list[Plan]:
        with th.no_grad():
            weights, hits = self.pair_weights(th.from_numpy(states).to(self.device), None)
            anchors = weights[:, 0].argmax(dim=1).tolist()
            convert = self._convert
            return [RowsPlan(convert(hits[b]), convert(weights[b]), None, int(anchors[b])) for b in range(len(states))]

    def pair_weights(self, states: th.Tensor, action_values: th.Tensor | None) -> tuple[th.Tensor, th.Tensor]:
        # (4), (5): product of the memberships of every antecedent, one factor per dimension.
        state_weight = th.ones(states.shape[0], self.n_rules, dtype=th.float64, device=states.device)
        for n in range(self.n_state_dims):
            memberships = ruspini_memberships(states[:, n], self._core_tensors[n])
            state_weight = state_weight * memberships[:, self._rule_core_index[:, n]]
        if action_values is None:
            weights = state_weight.unsqueeze(1) * self._action_core_weight
        else:
            memberships = ruspini_memberships(action_values, self._core_tensors[-1])
            weights = state_weight * memberships[:, self._rule_core_index[:, -1]]
        hits = weights.amax(dim=-1) >= 1.0 - 1e-12
        return weights, hits


def ruspini_memberships(x: th.Tensor, cores: th.Tensor) -> th.Tensor:
    """
    Memberships of ``x`` in a triangular Ruspini partition: each triangle peaks at its core and reaches 0 at the
    neighbouring cores; outside the outermost cores the outermost membership stays 1 (``docs/method.md`` section 1).

    :param x: ``[B]`` values
    :param cores: ``[K]`` strictly increasing cores
    :return: ``[B, K]`` memberships, each row summing to 1
    """
    right = th.searchsorted(cores, x.contiguous()).clamp(1, len(cores) - 1)
    position = (right - 1).to(x.dtype) + (x - cores[right - 1]) / (cores[right] - cores[right - 1])
    position = position.clamp(0, len(cores) - 1)
    return (1.0 - (position.unsqueeze(-1) - th.arange(len(cores), dtype=x.dtype, device=x.device)).abs()).clamp_min(0.0)


def default_backend(device: th.device, torch_plans: bool = False) -> str:
    """The backend for rules on ``device``: numba on the CPU when available, else NumPy; torch elsewhere."""
    if device.type != "cpu" or torch_plans:
        return "torch"
    return "numba" if kernels.NUMBA_ENABLED else "numpy"


def nearest_index(values: Sequence[float], x: float) -> int:
    """Index of the value nearest to ``x`` (the first on ties)."""
    return int(np.argmin(np.abs(np.asarray(values, dtype=np.float64) - x)))
