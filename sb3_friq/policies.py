"""The FIVE rule-base policy: holds the rules, answers Q~(s, a) and explains itself."""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule

from sb3_friq import five
from sb3_friq.five import ConstantScaling, PiecewiseLinearScaling, RuspiniScaling, Scaling
from sb3_friq.grid import GridIndex

#: Cores per state dimension when only bounds are known.
DEFAULT_CORES_PER_DIMENSION = 5
#: Action cores of a 1-D Box action space when none are given (spec section 2 leaves the count open).
DEFAULT_BOX_ACTION_CORES = 11
#: Bounds at or beyond this magnitude count as unbounded (Gymnasium spaces often use float32 max instead of inf).
UNBOUNDED = 1e30
#: Beyond this magnitude of vague coordinates squared distances could overflow float64: use the rescaled path.
_LARGE_COORDINATE = 1e150
#: Memory for memoised per-observation weights (quantised observations repeat, so their weights are reused).
PLAN_CACHE_BYTES = 64 * 2**20
#: Largest number of dense weights ``[U, R]`` computed in one batch (bounds memory with 10^6 rules).
_DENSE_BATCH_ELEMENTS = 2**21

ScalingSpec = str | float | dict[str, Sequence[float]] | tuple[Sequence[float], Sequence[float]]


def check_observation_space(observation_space: spaces.Space) -> spaces.Box:
    """
    FIVE works on real vectors: accept a flat ``Box`` only.

    :param observation_space: the space to check
    :return: the same space
    """
    if not isinstance(observation_space, spaces.Box):
        raise ValueError(
            f"FRIQ needs a Box observation space (a vector of real state variables), got {observation_space}. "
            "Flatten or encode other spaces with a wrapper first."
        )
    if len(observation_space.shape) != 1:
        raise ValueError(
            f"FRIQ needs a flat (1-D) Box observation space, got shape {observation_space.shape}; "
            "image-shaped or multi-dimensional observations need a wrapper such as gymnasium.wrappers.FlattenObservation."
        )
    return observation_space


def check_action_space(action_space: spaces.Space) -> spaces.Discrete | spaces.Box:
    """
    The action is one antecedent dimension: accept ``Discrete`` and 1-D ``Box``.

    :param action_space: the space to check
    :return: the same space
    """
    if isinstance(action_space, spaces.Discrete):
        if action_space.n < 2:
            raise ValueError(f"FRIQ needs at least 2 discrete actions, got {action_space}")
        return action_space
    if isinstance(action_space, spaces.Box):
        if action_space.shape != (1,):
            raise ValueError(
                f"FRIQ supports Box action spaces of shape (1,) only (one action antecedent), got shape "
                f"{action_space.shape}. Use a Discrete space or one action dimension."
            )
        if not (np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))):
            raise ValueError(f"FRIQ needs finite bounds on a Box action space, got {action_space}")
        return action_space
    raise ValueError(f"FRIQ supports Discrete and 1-D Box action spaces, got {action_space}")


def check_cores(cores: Any, name: str) -> tuple[float, ...]:
    """
    Validate one dimension's cores: finite, at least two, strictly increasing.

    :param cores: a sequence of numbers
    :param name: how to name the dimension in errors
    :return: the cores as a tuple of floats
    """
    try:
        values = np.asarray(cores, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"cores of {name} must be a sequence of numbers, got {cores!r}") from error
    if values.ndim != 1:
        raise ValueError(f"cores of {name} must be a flat sequence of numbers, got shape {values.shape}")
    if len(values) < 2:
        raise ValueError(f"{name} needs at least 2 cores, got {len(values)}: {values.tolist()}")
    if not np.all(np.isfinite(values)):
        raise ValueError(f"cores of {name} must be finite, got {values.tolist()}")
    if not np.all(np.diff(values) > 0):
        raise ValueError(f"cores of {name} must be strictly increasing (no duplicates), got {values.tolist()}")
    return tuple(float(v) for v in values)


def bounded_dimensions(space: spaces.Box) -> np.ndarray:
    """
    Which dimensions of a Box have finite bounds that cores can be spread over.

    :param space: the observation space
    :return: boolean ``[N]``
    """
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)
    return np.isfinite(low) & np.isfinite(high) & (np.abs(low) < UNBOUNDED) & (np.abs(high) < UNBOUNDED)


def core_counts(state_cores: Any, n_dims: int) -> list[int] | None:
    """
    Cores per dimension when ``state_cores`` gives counts (``None``, an int, or one int per dimension);
    ``None`` when it gives the cores themselves.

    :param state_cores: the ``state_cores`` argument of :class:`FiveRuleBase`
    :param n_dims: number of observation dimensions
    """
    if state_cores is None:
        counts = [DEFAULT_CORES_PER_DIMENSION] * n_dims
    elif isinstance(state_cores, int | np.integer) and not isinstance(state_cores, bool):
        counts = [int(state_cores)] * n_dims
    elif isinstance(state_cores, Sequence) and all(isinstance(c, int | np.integer) for c in state_cores):
        if len(state_cores) != n_dims:
            raise ValueError(f"state_cores needs one count per observation dimension ({n_dims}), got {list(state_cores)}")
        counts = [int(c) for c in state_cores]
    else:
        return None
    if min(counts) < 2:
        raise ValueError(f"every dimension needs at least 2 cores, got state_cores={state_cores!r}")
    return counts


def _build_scaling(spec: ScalingSpec, cores: tuple[float, ...], name: str) -> Scaling:
    """Turn one dimension's scaling specification into a scaling function (spec section 3)."""
    if isinstance(spec, str):
        if spec == "ruspini":
            return RuspiniScaling(cores)
        raise ValueError(f"unknown scaling {spec!r} for {name}: use 'ruspini', a factor > 0, or piecewise points")
    if isinstance(spec, bool):
        raise ValueError(f"scaling of {name} must be 'ruspini', a number > 0 or piecewise points, got {spec!r}")
    if isinstance(spec, int | float | np.floating | np.integer):
        factor = float(spec)
        if not (math.isfinite(factor) and factor > 0):
            raise ValueError(f"scaling factor of {name} must be finite and > 0, got {spec!r}")
        return ConstantScaling(factor)
    if isinstance(spec, dict):
        if set(spec) != {"points", "values"}:
            raise ValueError(f"piecewise scaling of {name} needs exactly the keys 'points' and 'values', got {sorted(spec)}")
        points, values = spec["points"], spec["values"]
    elif isinstance(spec, tuple | list) and len(spec) == 2:
        points, values = spec
    else:
        raise ValueError(f"scaling of {name} must be 'ruspini', a number > 0 or (points, values), got {spec!r}")
    xs = check_cores(points, f"the piecewise scaling points of {name}")
    ss = np.asarray(values, dtype=np.float64)
    if ss.shape != (len(xs),):
        raise ValueError(f"piecewise scaling of {name} needs one value per point: {len(xs)} points, values {ss.tolist()}")
    if not (np.all(np.isfinite(ss)) and np.all(ss >= 0) and np.any(ss > 0)):
        raise ValueError(f"piecewise scaling values of {name} must be finite, >= 0 and not all 0, got {ss.tolist()}")
    return PiecewiseLinearScaling(xs, tuple(float(s) for s in ss))


def _largest_magnitude(values: th.Tensor) -> float:
    """``max |values|``, through NumPy on the CPU (one call instead of three tensor operations)."""
    if values.device.type == "cpu":
        return float(np.abs(values.numpy()).max()) if values.numel() else 0.0
    return float(values.abs().max()) if values.numel() else 0.0


def _defined(values: np.ndarray) -> np.ndarray:
    return values[~np.isnan(values)]


def rule_keys(points: np.ndarray) -> np.ndarray:
    """Rule points with "don't care" (NaN) replaced by inf, so that equal points compare equal (NaN != NaN)."""
    return np.where(np.isnan(points), np.inf, points)


@dataclass(frozen=True)
class WeightPlan:
    """
    The normalised weights (9)/(10) of one observation ``s`` for every action core, in the cheapest exact form;
    they do not depend on the consequents, so one plan serves every update and greedy choice at ``s`` until the
    rules change. Arrays are NumPy on the CPU (one array call per use) and torch elsewhere; ``q`` must match.

    - ``start >= 0``: an exact hit on a full grid; ``Q~(s, A_u) = q[start + u]``, cost ``O(U)``;
    - ``delta_index`` given: a full grid without a hit, factored (:meth:`sb3_friq.grid.GridIndex.factored_weights`):
      ``weights`` is ``[K, J]``, ``delta_index`` ``[U, U]`` and ``inverse_normalisers`` ``[U]``;
    - ``rules`` given: only those rules weigh (a neighbourhood window), ``weights`` is ``[U, K]``;
    - otherwise ``weights`` is the dense ``[U, R]``.
    """

    start: int
    weights: Any = None
    rules: Any = None
    hits: Any = None
    delta_index: Any = None
    inverse_normalisers: Any = None

    def _factored_rows(self, action: int) -> Any:
        """The factored weights of ``(s, A_a)`` as ``[J, U]`` (grid point, rule's action core): rule order."""
        return self.weights[self.delta_index[action]].T * self.inverse_normalisers[action]

    def q_values(self, q: Any) -> Any:
        """``Q~(s, A_u)`` for every action core (9), ``[U]``."""
        if self.start >= 0:
            return q[self.start : self.start + len(self.hits)]
        if self.delta_index is not None:
            n_actions = len(self.hits)
            per_delta = self.weights @ q.reshape(-1, n_actions)  # [K, U]: sum_j W[k, j] q[j * U + u']
            columns = self.delta_index.new_tensor(range(n_actions)) if isinstance(q, th.Tensor) else np.arange(n_actions)
            return per_delta[self.delta_index, columns].sum(-1) * self.inverse_normalisers
        if self.rules is None:
            return self.weights @ q
        return self.weights @ q[self.rules]

    def q_value(self, q: Any, action: int) -> float:
        """``Q~(s, A_a)`` (9)."""
        if self.start >= 0:
            return float(q[self.start + action])
        if self.delta_index is not None:
            return float(self.q_values(q)[action])  # one small matrix product: cheaper than gathering [U, J]
        if self.rules is None:
            return float(self.weights[action] @ q)
        return float(self.weights[action] @ q[self.rules])

    def add(self, q: Any, action: int, step: float) -> None:
        """``q_k += step * w_k(s, A_a)`` in place: update (11) with ``step = alpha * td_error``."""
        if self.start >= 0:
            q[self.start + action] += step  # the hit rule's weight is exactly 1, the others' 0
        elif self.delta_index is not None:
            grid_q = q.reshape(-1, len(self.hits))  # a view: [J, U]
            scale = step * float(self.inverse_normalisers[action])
            if grid_q.shape[0] < 4096:
                grid_q += scale * self.weights[self.delta_index[action]].T
            else:  # large grids: one fused multiply-add per action core, no [U, J] temporary
                tensor_q = grid_q if isinstance(grid_q, th.Tensor) else th.from_numpy(grid_q)
                for column, delta in enumerate(self.delta_index[action].tolist()):
                    row = self.weights[delta]
                    tensor_q[:, column].add_(row if isinstance(row, th.Tensor) else th.from_numpy(row), alpha=scale)
        elif self.rules is None:
            if isinstance(q, th.Tensor):
                q.add_(self.weights[action], alpha=step)
            else:
                # The same fused multiply-add on the same memory, without NumPy's temporary array of R values.
                th.from_numpy(q).add_(th.from_numpy(self.weights[action]), alpha=step)
        else:
            q[self.rules] += step * self.weights[action]  # window rules are distinct

    def action_weights(self, action: int) -> tuple[Any, Any]:
        """
        The rules that weigh on ``Q~(s, A_a)`` and their weights (10): ``(indices, weights)``, indices ``None``
        for every rule in order.
        """
        if self.start >= 0:
            return np.array([self.start + action]), np.ones(1)
        if self.delta_index is not None:
            return None, self._factored_rows(action).reshape(-1)
        return self.rules, self.weights[action]

    @property
    def nbytes(self) -> int:
        """Memory held by the plan's arrays."""
        arrays = (
            a for a in (self.weights, self.rules, self.hits, self.delta_index, self.inverse_normalisers) if a is not None
        )
        return 64 + sum(int(a.nbytes) if hasattr(a, "nbytes") else a.numel() * a.element_size() for a in arrays)


class FiveRuleBase(BasePolicy):
    """
    Policy whose action-value function is a FIVE fuzzy rule base (spec sections 2-4).

    Rule ``k`` is a point ``a_k`` in the ``m = N + 1`` antecedent dimensions (N state variables, then the
    action) with a singleton consequent ``q_k``. The default rule base is the full grid over the cores in
    ``itertools.product`` order (first state dimension slowest, action fastest); rule numbers shown to
    users are 1-based in that order.

    :param observation_space: flat ``Box``
    :param action_space: ``Discrete(n)`` (n >= 2) or ``Box`` of shape ``(1,)``
    :param lr_schedule: unused (FRIQ's learning rate lives in the algorithm), accepted for SB3
    :param state_cores: one strictly increasing sequence per observation dimension, or counts (an int for
        every dimension, or one int per dimension) of cores spread evenly over finite bounds. ``None``: the
        cores of ``rules`` if given, else ``DEFAULT_CORES_PER_DIMENSION`` per dimension over the bounds.
        For unbounded observations FRIQ places counted cores on quantiles of data before it builds the policy.
    :param action_cores: the candidate actions ``A_1..A_U`` as antecedent values. Discrete: ``n`` values
        (default ``0..n-1``, the action indices). Box: values within the bounds (default
        ``linspace(low, high, 11)``).
    :param scaling: ``"ruspini"`` for every dimension, or one entry per dimension (states, then action):
        ``"ruspini"``, a constant factor ``> 0``, or piecewise-linear ``{"points": [...], "values": [...]}``;
        or ``{"state": spec, "action": spec}`` (either key optional, default ``"ruspini"``), e.g.
        ``{"action": 100.0}`` to keep discrete actions from interpolating into each other
    :param lam: Shepard power lambda (default: ``m``, the number of antecedents)
    :param q_init: initial consequent of every generated rule
    :param rules: an explicit (sparse) rule base ``{"points": [[...] * m] * R, "q": [...] * R}`` in original
        units instead of the full grid (``q`` optional, default ``q_init``)
    :param labels: optional linguistic labels, one list per dimension with one label per core
    :param hit_tolerance: exact-hit tolerance in vague-environment units (spec section 4)
    :param construct: start from the ``2^m`` corner rules (smallest and largest core of every dimension) and let
        FRIQ insert rules during learning (incremental construction, spec section 6; see
        :mod:`sb3_friq.construction`); the cores are then the places where rules may go
    :param neighbourhood: ``None`` (default): exact FIVE over every rule. An int ``h >= 1``, full grids only: the
        conclusions of :meth:`q_values` and the online update use only the rules within ``h`` cores of the
        observation's nearest core in every dimension (with all action cores), an approximation for very large
        rule bases whose error is bounded in :meth:`sb3_friq.grid.GridIndex.window`; ``rule_weights``,
        ``update_weights``, ``explain`` and ``replay=True`` stay exact
    """

    rule_points: th.Tensor
    rule_q: th.Tensor
    rule_coordinates: th.Tensor
    action_values: th.Tensor
    action_coordinates: th.Tensor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule | None = None,
        state_cores: Sequence[Sequence[float]] | int | None = None,
        action_cores: Sequence[float] | None = None,
        scaling: str | Sequence[ScalingSpec] | dict[str, ScalingSpec] = "ruspini",
        lam: float | None = None,
        q_init: float = 0.0,
        rules: dict[str, Any] | None = None,
        labels: Sequence[Sequence[str]] | None = None,
        hit_tolerance: float = five.HIT_TOLERANCE,
        neighbourhood: int | None = None,
        construct: bool = False,
        **kwargs: Any,
    ) -> None:
        check_observation_space(observation_space)
        check_action_space(action_space)
        super().__init__(observation_space, action_space, **kwargs)
        self.n_state_dims = int(observation_space.shape[0])
        self.n_antecedents = self.n_state_dims + 1

        if not (isinstance(q_init, int | float) and math.isfinite(q_init)):
            raise ValueError(f"q_init must be a finite number, got {q_init!r}")
        if not (isinstance(hit_tolerance, int | float) and math.isfinite(hit_tolerance) and hit_tolerance >= 0):
            raise ValueError(f"hit_tolerance must be a finite number >= 0, got {hit_tolerance!r}")
        if neighbourhood is not None and (
            isinstance(neighbourhood, bool) or not isinstance(neighbourhood, int | np.integer) or neighbourhood < 1
        ):
            raise ValueError(f"neighbourhood must be None or an integer >= 1 (cores on each side), got {neighbourhood!r}")
        self.q_init = float(q_init)
        self.hit_tolerance = float(hit_tolerance)
        self.neighbourhood = None if neighbourhood is None else int(neighbourhood)
        self.lam = float(self.n_antecedents if lam is None else lam)
        if not (math.isfinite(self.lam) and self.lam > 0):
            raise ValueError(f"lam (the Shepard power) must be finite and > 0, got {lam!r}")
        if self.lam < self.n_antecedents / 2:
            warnings.warn(
                f"lam={self.lam} is well below the number of antecedents ({self.n_antecedents}, the default): "
                "Shepard interpolation then lets distant rules weigh on every conclusion",
                stacklevel=2,
            )

        if construct and rules is not None:
            raise ValueError("construct=True starts from the corner rules: do not pass rules as well")
        self.construct = bool(construct)
        self.rules_inserted = 0  # counters for TensorBoard (not saved)
        self.rules_removed = 0
        self.action_cores = self._make_action_cores(action_cores)
        self._action_core_array = np.asarray(self.action_cores, dtype=np.float64)
        if isinstance(action_space, spaces.Box):
            # The cores as the replay buffer stores Box actions (SB3 rescales them to [-1, 1]), in the buffer's
            # precision, so that a stored core maps back to itself.
            stored = self.scale_action(self._action_core_array.astype(action_space.dtype).reshape(-1, 1))
            self._scaled_action_cores = np.asarray(stored, dtype=np.float64).reshape(-1)
        rule_points, rule_q = self._check_rules(rules) if rules is not None else (None, None)
        self.state_cores = self._make_state_cores(state_cores, rule_points)
        self.cores = (*self.state_cores, self.action_cores)
        self.scaling = scaling
        self.scalings = self._make_scalings(scaling)
        self.labels = self._check_labels(labels)

        if rule_points is None:
            if self.construct:
                rule_points = th.cartesian_prod(*(th.tensor([min(c), max(c)], dtype=th.float64) for c in self.cores))
            else:
                rule_points = self._full_grid()
            rule_q = th.full((len(rule_points),), self.q_init, dtype=th.float64)
        self.register_buffer("rule_points", rule_points)
        self.register_buffer("rule_q", rule_q)
        # Derived state, rebuilt from the above whenever the rules change or are loaded.
        self.register_buffer("rule_coordinates", th.empty(0, self.n_antecedents, dtype=th.float64), persistent=False)
        self.register_buffer("action_values", th.tensor(self.action_cores, dtype=th.float64), persistent=False)
        self.register_buffer("action_coordinates", th.empty(0, dtype=th.float64), persistent=False)
        self.register_buffer("_action_squared_distance", th.empty(0, 0, dtype=th.float64), persistent=False)
        self._refresh()
        if self.neighbourhood is not None and self._grid is None:
            raise ValueError(
                "neighbourhood needs the full grid of rules (in itertools.product order, cores well apart in the vague "
                "environment); this rule base is not one"
            )

    # ------------------------------------------------------------------ construction and validation
    def _make_action_cores(self, action_cores: Sequence[float] | None) -> tuple[float, ...]:
        if isinstance(self.action_space, spaces.Discrete):
            n = int(self.action_space.n)
            if action_cores is None:
                return tuple(float(i) for i in range(n))
            cores = check_cores(action_cores, "the action")
            if len(cores) != n:
                raise ValueError(f"a Discrete({n}) action space needs exactly {n} action cores, got {len(cores)}")
            return cores
        low, high = float(self.action_space.low[0]), float(self.action_space.high[0])
        if action_cores is None:
            return tuple(float(v) for v in np.linspace(low, high, DEFAULT_BOX_ACTION_CORES))
        cores = check_cores(action_cores, "the action")
        if cores[0] < low or cores[-1] > high:
            raise ValueError(f"action cores must lie within the action bounds [{low}, {high}], got {list(cores)}")
        return cores

    def _make_state_cores(
        self, state_cores: Sequence[Sequence[float]] | int | None, rule_points: th.Tensor | None
    ) -> tuple[tuple[float, ...], ...]:
        space = self.observation_space
        assert isinstance(space, spaces.Box)
        if state_cores is None and rule_points is not None:
            # A sparse rule base defines its partitions by the values its rules use.
            return tuple(
                check_cores(_defined(np.unique(rule_points[:, n].numpy())), f"observation dimension {n} (from the rules)")
                for n in range(self.n_state_dims)
            )
        counts = core_counts(state_cores, self.n_state_dims)
        if counts is not None:
            low, high = space.low.astype(np.float64), space.high.astype(np.float64)
            unbounded = np.nonzero(~bounded_dimensions(space))[0].tolist()
            if unbounded:
                raise ValueError(
                    f"observation dimensions {unbounded} have no finite bounds to spread cores over: pass state_cores "
                    "explicitly (one sequence per dimension), or let FRIQ derive them from data"
                )
            return tuple(
                check_cores(np.linspace(low[n], high[n], counts[n]), f"observation dimension {n}")
                for n in range(self.n_state_dims)
            )
        if isinstance(state_cores, str) or len(state_cores) != self.n_state_dims:
            raise ValueError(
                f"state_cores needs one sequence of cores per observation dimension ({self.n_state_dims}), got {state_cores!r}"
            )
        return tuple(check_cores(cores, f"observation dimension {n}") for n, cores in enumerate(state_cores))

    def _make_scalings(self, scaling: str | Sequence[ScalingSpec] | dict[str, ScalingSpec]) -> tuple[Scaling, ...]:
        names = [f"observation dimension {n}" for n in range(self.n_state_dims)] + ["the action"]
        if isinstance(scaling, str):
            specs: Sequence[ScalingSpec] = [scaling] * self.n_antecedents
        elif isinstance(scaling, dict) and set(scaling) <= {"state", "action"} and scaling:
            # {"state": spec for every state dimension, "action": spec}; a missing key means "ruspini".
            specs = [scaling.get("state", "ruspini")] * self.n_state_dims + [scaling.get("action", "ruspini")]
        elif isinstance(scaling, dict):
            raise ValueError(
                f"a scaling dict takes the keys 'state' and 'action' (one spec each), got {sorted(scaling)}; piecewise "
                "scaling of one dimension goes in the list form"
            )
        else:
            specs = scaling
            if len(specs) != self.n_antecedents:
                raise ValueError(
                    f"scaling needs one entry per antecedent ({self.n_state_dims} state dimensions + the action = "
                    f"{self.n_antecedents}), got {len(specs)}"
                )
        return tuple(_build_scaling(spec, cores, name) for spec, cores, name in zip(specs, self.cores, names))

    def _check_rules(self, rules: dict[str, Any]) -> tuple[th.Tensor, th.Tensor]:
        if not isinstance(rules, dict) or "points" not in rules:
            raise ValueError("rules must be a dict with 'points' ([R, m] antecedent core values) and optionally 'q' ([R])")
        points = np.asarray(rules["points"], dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != self.n_antecedents or len(points) == 0:
            raise ValueError(
                f"rules['points'] must have shape [R >= 1, {self.n_antecedents}] (state dimensions + action), "
                f"got {points.shape}"
            )
        q = np.asarray(rules.get("q", np.full(len(points), self.q_init)), dtype=np.float64)
        if q.shape != (len(points),):
            raise ValueError(f"rules['q'] must have one consequent per rule ({len(points)}), got shape {q.shape}")
        # NaN in a state antecedent means "don't care" (matches any value); the action must always be given.
        state_part = points[:, :-1]
        if not (
            np.all(np.isfinite(points[:, -1]))
            and np.all(np.isfinite(state_part) | np.isnan(state_part))
            and np.all(np.isfinite(q))
        ):
            raise ValueError(
                "rules must have finite consequents, finite actions and finite state antecedents (NaN only for a "
                "'don't care' state antecedent)"
            )
        unique, counts = np.unique(rule_keys(points), axis=0, return_counts=True)
        if np.any(counts > 1):
            duplicate = unique[counts > 1][0]
            duplicate = np.where(np.isinf(duplicate), np.nan, duplicate)
            raise ValueError(f"rules must not repeat a point; duplicated: {duplicate.tolist()}")
        return th.tensor(points), th.tensor(q)

    def _check_labels(self, labels: Sequence[Sequence[str]] | None) -> tuple[tuple[str, ...], ...] | None:
        if labels is None:
            return None
        if len(labels) != self.n_antecedents:
            raise ValueError(f"labels needs one list per antecedent ({self.n_antecedents}), got {len(labels)}")
        for n, (dim_labels, cores) in enumerate(zip(labels, self.cores)):
            if len(dim_labels) != len(cores):
                raise ValueError(f"labels of dimension {n} need one label per core ({len(cores)}), got {len(dim_labels)}")
        return tuple(tuple(str(label) for label in dim_labels) for dim_labels in labels)

    def _refresh(self) -> None:
        """Recompute everything derived from the rules (after a change of rules, device or a load)."""
        self.revision = getattr(self, "revision", 0) + 1  # lets callers tell that cached conclusions are stale
        self.rule_coordinates = five.vague_coordinates(self.rule_points, self.scalings)
        self.action_coordinates = self.scalings[-1].coordinates(self.action_values.to(self.rule_points.device))
        self.action_values = self.action_values.to(self.rule_points.device)
        # Squared distance along the action antecedent, [U, R]: the action half of the factored (8).
        action_diff = self.action_coordinates.unsqueeze(-1) - self.rule_coordinates[:, -1]
        self._action_squared_distance = action_diff * action_diff
        # Largest magnitude among the rules' and the action cores' coordinates, for the overflow test in _weights.
        self._dont_care = bool(self.rule_coordinates.isnan().any())
        self._max_rule_coordinate = max(
            float(self.rule_coordinates.nan_to_num(nan=0.0).abs().max()) if self.n_rules else 0.0,
            float(self.action_coordinates.abs().max()),
        )
        self._grid = self._grid_index()
        self._rule_key_set: set[tuple[float, ...]] | None = None
        self._plan_cache: dict[bytes, WeightPlan] = {}
        self._plan_cache_bytes = 0
        # Plain attributes, not properties over module buffers: the learning loop reads them on every step.
        self.plans_use_numpy = self.rule_q.device.type == "cpu" and not getattr(self, "_torch_plans", False)
        self._q_array = self.rule_q.numpy() if self.plans_use_numpy else self.rule_q
        hit_flags = th.ones(self.n_actions, dtype=th.bool, device=self.rule_q.device)
        self._all_hit = hit_flags.numpy() if self.plans_use_numpy else hit_flags
        self._no_hit = ~self._all_hit

    def _full_grid(self) -> th.Tensor:
        """Every combination of the cores, ``[R, m]``, in ``itertools.product`` order (the action fastest)."""
        return th.cartesian_prod(*(th.tensor(cores, dtype=th.float64) for cores in self.cores)).reshape(-1, self.n_antecedents)

    def _grid_index(self) -> GridIndex | None:
        """The full-grid index when the rules are the full grid in product order (fast exact hits), else ``None``."""
        device = self.rule_points.device
        if self.n_rules != math.prod(len(cores) for cores in self.cores) or self._max_rule_coordinate > _LARGE_COORDINATE:
            return None
        if not th.equal(self.rule_points, self._full_grid().to(device)):
            return None
        state_core_coordinates = [
            scaling.coordinates(th.tensor(cores, dtype=th.float64, device=device))
            for scaling, cores in zip(self.scalings[:-1], self.state_cores)
        ]
        if not GridIndex.usable([*state_core_coordinates, self.action_coordinates], self.hit_tolerance):
            return None
        # Rules 0..U-1 sit on the first grid point with every action core: their columns are the [U, U] action table.
        return GridIndex(
            state_core_coordinates, self._action_squared_distance[:, : self.n_actions], self.hit_tolerance, self.neighbourhood
        )

    def __setstate__(self, state: dict[str, Any]) -> None:
        # A copy (copy.deepcopy, pickle) gets its own rule_q: rebind q_array and the derived state to it.
        super().__setstate__(state)
        self._refresh()

    def _apply(self, fn: Any, *args: Any, **kwargs: Any) -> FiveRuleBase:
        result = super()._apply(fn, *args, **kwargs)
        self._refresh()
        return result

    def _load_from_state_dict(self, state_dict: dict[str, Any], prefix: str, *args: Any, **kwargs: Any) -> None:
        # A rule base that grew or shrank: take the saved size instead of failing on a size mismatch.
        for name in ("rule_points", "rule_q"):
            saved = state_dict.get(prefix + name)
            if saved is not None and saved.shape != getattr(self, name).shape:
                setattr(self, name, th.empty_like(saved, device=getattr(self, name).device))
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)
        self._refresh()

    def set_rules(self, points: th.Tensor, q: th.Tensor) -> None:
        """
        Replace the whole rule base (used by construction and reduction).

        :param points: ``[R, m]`` antecedent values
        :param q: ``[R]`` consequents
        """
        checked_points, checked_q = self._check_rules({"points": th.as_tensor(points).cpu(), "q": th.as_tensor(q).cpu()})
        device = self.rule_q.device
        self.rule_points = checked_points.to(device)
        self.rule_q = checked_q.to(device)
        self._refresh()

    def insert_rules(self, points: np.ndarray | th.Tensor, q: np.ndarray | th.Tensor | float) -> None:
        """
        Add rules (incremental construction); every other rule keeps its consequent.

        :param points: ``[K, m]`` (or one ``[m]``) antecedent values, NaN for a "don't care" state antecedent
        :param q: ``[K]`` consequents (or one number for all)
        :raises ValueError: when a rule already sits at one of the points
        """
        new_points = np.atleast_2d(np.asarray(points, dtype=np.float64))
        q_array = np.asarray(q, dtype=np.float64)
        if q_array.ndim > 1 or (q_array.ndim == 1 and len(q_array) != len(new_points)):
            raise ValueError(
                f"insert_rules needs one consequent per point ({len(new_points)}) or one for all, got shape {q_array.shape}"
            )
        new_q = np.broadcast_to(q_array, (len(new_points),))
        for row in new_points:
            if self.has_rule(row):
                raise ValueError(f"a rule already sits at {row.tolist()}: update its consequent instead of inserting")
        self.set_rules(th.cat([self.rule_points.cpu(), th.tensor(new_points)]), th.cat([self.rule_q.cpu(), th.tensor(new_q)]))
        self.rules_inserted += len(new_points)

    def has_rule(self, point: Sequence[float] | np.ndarray) -> bool:
        """
        Whether a rule sits exactly at ``point``.

        :param point: ``[m]`` antecedent values (NaN for "don't care")
        """
        if self._rule_key_set is None:
            self._rule_key_set = {tuple(row) for row in rule_keys(self.rule_points.cpu().numpy()).tolist()}
        return tuple(rule_keys(np.asarray(point, dtype=np.float64)).tolist()) in self._rule_key_set

    def remove_rules(self, indices: Sequence[int] | np.ndarray | th.Tensor) -> None:
        """
        Remove rules (reduction); the others keep their consequents and their order.

        :param indices: 0-based rule indices
        :raises ValueError: for an index out of range or when no rule would be left
        """
        given = np.asarray(indices.cpu() if isinstance(indices, th.Tensor) else indices)
        if given.dtype == bool:
            raise ValueError("remove_rules takes rule indices, not a boolean mask: pass np.flatnonzero(mask)")
        index = np.unique(given.astype(np.int64).reshape(-1))
        if len(index) and (index.min() < 0 or index.max() >= self.n_rules):
            raise ValueError(f"rule indices must be in [0, {self.n_rules}), got {index.tolist()}")
        keep = np.ones(self.n_rules, dtype=bool)
        keep[index] = False
        if not keep.any():
            raise ValueError("cannot remove every rule: a rule base needs at least one rule")
        keep_tensor = th.as_tensor(keep, device=self.rule_q.device)
        self.set_rules(self.rule_points[keep_tensor], self.rule_q[keep_tensor])
        self.rules_removed += len(index)

    # ------------------------------------------------------------------ properties
    @property
    def device(self) -> th.device:
        """The rules' device (the policy has no parameters, so SB3's default would always say CPU)."""
        return self.rule_q.device

    @property
    def n_rules(self) -> int:
        """Number of rules in the rule base."""
        return int(self.rule_q.shape[0])

    @property
    def n_actions(self) -> int:
        """Number of candidate actions (action cores)."""
        return len(self.action_cores)

    # ------------------------------------------------------------------ inference
    def _state_tensor(self, obs: PyTorchObs) -> th.Tensor:
        assert isinstance(obs, th.Tensor)
        state = obs.to(device=self.rule_q.device, dtype=th.float64).reshape(-1, self.n_state_dims)
        finite = th.isfinite(state)
        if not bool(finite.all()):
            bad = sorted({int(n) for n in th.nonzero(~finite)[:, 1]})
            raise ValueError(f"observation has NaN or inf in dimension(s) {bad}: {state[~finite].tolist()}")
        return state

    def _state_squared_distance(self, state_coordinates: th.Tensor) -> th.Tensor:
        """Squared distance along the state antecedents, ``[B, R]``: the state half of the factored (8)."""
        return five.squared_scaled_distance(state_coordinates, self.rule_coordinates[:, :-1], self._dont_care)

    def _weights(self, state: th.Tensor, action_values: th.Tensor | None, per_row: bool) -> tuple[th.Tensor, th.Tensor]:
        """
        Normalised weights (9)/(10) for states ``[B, N]`` paired with actions.

        :param action_values: ``None``: every action core for every state, result ``[B, U, R]``; else ``[B]``
            action values, one per state (``per_row=True``), result ``[B, R]``
        :return: weights and a boolean exact-hit flag per pair
        """
        state_coordinates = five.vague_coordinates(state, self.scalings[:-1])
        largest = float(state_coordinates.abs().max()) if state_coordinates.numel() else 0.0
        if action_values is None:
            action_coordinates = self.action_coordinates  # the cores: already counted in _max_rule_coordinate
        else:
            action_coordinates = self.scalings[-1].coordinates(action_values)
            largest = max(largest, float(action_coordinates.abs().max()))
        if largest + self._max_rule_coordinate > _LARGE_COORDINATE:
            return self._weights_rescaled(state_coordinates, action_coordinates, per_row)
        # (8) factored: squared state distance [B, R] plus squared action distance ([U, R] is precomputed).
        state_part = self._state_squared_distance(state_coordinates)
        if action_values is None:
            squared_distance = state_part.unsqueeze(1) + self._action_squared_distance
        else:
            action_diff = action_coordinates.unsqueeze(-1) - self.rule_coordinates[:, -1]
            squared_distance = state_part + action_diff * action_diff
        return five.shepard_weights_and_hits(squared_distance, self.lam, self.hit_tolerance)

    def _weights_rescaled(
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
        tolerance = self.hit_tolerance / scale
        weights, hits = five.shepard_weights_and_hits(squared_distance, self.lam, tolerance)
        if not per_row:
            weights, hits = weights.reshape(batch, -1, self.n_rules), hits.reshape(batch, -1)
        return weights, hits

    def q_values(self, obs: PyTorchObs) -> th.Tensor:
        """
        ``Q~(s, A_u)`` for every action core (9). On a full grid, observations that hit a grid point cost
        ``O(U)`` (their conclusion is the hit rule's consequent) and, with ``neighbourhood``, the others use only
        the window's rules; every other case is exact FIVE over all rules.

        :param obs: ``[B, N]`` observations (or one ``[N]``)
        :return: ``[B, U]`` float64
        """
        state = self._state_tensor(obs)
        q = self.rule_q
        out = th.empty(state.shape[0], self.n_actions, dtype=th.float64, device=q.device)
        dense_rows = th.arange(state.shape[0], device=q.device)
        grid = self._grid
        if grid is not None and state.shape[0] > 0:
            coordinates = five.vague_coordinates(state, self.scalings[:-1])
            if float(coordinates.abs().max()) <= _LARGE_COORDINATE:
                starts, nearest = grid.hit_starts(coordinates)
                hit = starts >= 0
                out[hit] = q[starts[hit].unsqueeze(1) + th.arange(self.n_actions, device=q.device)]
                dense_rows = dense_rows[~hit]
                if grid.neighbourhood is not None and len(dense_rows):
                    rules, squared_distance = grid.window(coordinates[dense_rows], nearest[dense_rows])
                    weights, _ = five.shepard_weights_and_hits(squared_distance, self.lam, self.hit_tolerance)
                    out[dense_rows] = (weights * q[rules].unsqueeze(1)).sum(-1)
                elif len(dense_rows):
                    # No hit on these rows: Shepard weights (9) over distances built per dimension, as in _make_plans.
                    for chunk in th.split(dense_rows, self._dense_batch_rows):
                        squared_distance = grid.squared_distances(coordinates[chunk])
                        weights = th.softmax(squared_distance.log_().mul_(-0.5 * self.lam), dim=-1)
                        out[chunk] = five.interpolate(weights, q)
                dense_rows = dense_rows[:0]
        for chunk in th.split(dense_rows, self._dense_batch_rows) if len(dense_rows) else ():
            weights, _ = self._weights(state[chunk], None, per_row=False)
            out[chunk] = five.interpolate(weights, q)
        return out

    @property
    def _dense_batch_rows(self) -> int:
        """Observations per batch of dense ``[B, U, R]`` weights."""
        return max(1, _DENSE_BATCH_ELEMENTS // max(1, self.n_actions * self.n_rules))

    def use_torch_plans(self, enabled: bool = True) -> None:
        """
        Keep :class:`WeightPlan` arrays as torch tensors even on the CPU (they always are on other devices).
        The online update then runs the same tensor code as on a GPU; tests use it to check both paths agree.

        :param enabled: torch tensors (True) or NumPy arrays on the CPU (False, the default)
        """
        self._torch_plans = bool(enabled)
        self._refresh()

    @property
    def q_array(self) -> np.ndarray | th.Tensor:
        """``rule_q`` as the plans' array type: a NumPy view of the same memory on the CPU, else the tensor."""
        return self._q_array

    def action_weight_plans(self, states: np.ndarray) -> list[WeightPlan]:
        """
        The weights of every action core for each observation, memoised per observation value: the weights do
        not depend on the consequents, and quantised observations (or ``s'`` of one step and ``s`` of the next)
        repeat. The memo holds up to ``PLAN_CACHE_BYTES`` and is cleared whenever the rules change.

        :param states: ``[B, N]`` observations
        :return: one plan per observation
        """
        states = np.ascontiguousarray(states, dtype=np.float64).reshape(-1, self.n_state_dims)
        cache = self._plan_cache
        keys = [row.tobytes() for row in states]
        missing: dict[bytes, int] = {}
        for i, key in enumerate(keys):
            if key not in cache and key not in missing:
                missing[key] = i
        if not missing:
            return [cache[key] for key in keys]
        new_plans = dict(zip(missing, self._make_plans(states[list(missing.values())])))
        # The answer is collected before any eviction: a plan evicted below may still be one asked for here.
        plans = [new_plans[key] if key in new_plans else cache[key] for key in keys]
        for key, plan in new_plans.items():
            cache[key] = plan
            self._plan_cache_bytes += plan.nbytes
        while self._plan_cache_bytes > PLAN_CACHE_BYTES and len(cache) > 1:
            self._plan_cache_bytes -= cache.pop(next(iter(cache))).nbytes  # oldest first
        return plans

    def _make_plans(self, states: np.ndarray) -> list[WeightPlan]:
        with th.no_grad():
            if not np.isfinite(states).all():
                self._state_tensor(th.as_tensor(states))  # raises, naming the dimensions
            state = th.from_numpy(states).to(self.rule_q.device)
            convert = (lambda t: t.cpu().numpy()) if self.plans_use_numpy else (lambda t: t)
            plans: list[WeightPlan | None] = [None] * len(states)
            dense_rows = th.arange(len(states), device=state.device)
            grid = self._grid
            if grid is not None:
                coordinates = five.vague_coordinates(state, self.scalings[:-1])
                if _largest_magnitude(coordinates) <= _LARGE_COORDINATE:
                    starts, nearest = grid.hit_starts(coordinates)
                    starts_list = starts.tolist()
                    missed = [i for i, start in enumerate(starts_list) if start < 0]
                    for i, start in enumerate(starts_list):
                        if start >= 0:
                            plans[i] = WeightPlan(start=start, hits=self._all_hit)
                    if len(missed) < len(states):
                        dense_rows = th.tensor(missed, dtype=th.long, device=state.device)
                        coordinates, nearest = coordinates[dense_rows], nearest[dense_rows]
                    if grid.neighbourhood is not None and missed:
                        # No hit on these rows (the nearest grid point is beyond the tolerance): plain Shepard weights.
                        rules, squared_distance = grid.window(coordinates, nearest)
                        weights = th.softmax(squared_distance.log_().mul_(-0.5 * self.lam), dim=-1)
                        for j, i in enumerate(missed):
                            plans[i] = WeightPlan(-1, convert(weights[j]), convert(rules[j]), self._no_hit)
                    elif missed:
                        # No hit anywhere on these rows (the nearest grid point is beyond the tolerance): plain Shepard
                        # weights (9) over distances built per dimension.
                        rows = th.arange(len(missed), device=state.device)
                        delta_index = convert(grid.action_delta_index)
                        for chunk in th.split(rows, self._dense_batch_rows):
                            block = coordinates[chunk] if len(missed) > len(chunk) else coordinates
                            weights, normalisers = grid.factored_weights(block, self.lam)
                            inverse = convert(normalisers.reciprocal_())
                            for j, r in enumerate(chunk.tolist()):
                                plans[missed[r]] = WeightPlan(
                                    -1, convert(weights[j]), None, self._no_hit, delta_index, inverse[j]
                                )
                    dense_rows = dense_rows[:0]
            for chunk in th.split(dense_rows, self._dense_batch_rows) if len(dense_rows) else ():
                weights, hits = self._weights(state[chunk], None, per_row=False)
                for j, i in enumerate(chunk.tolist()):
                    plans[i] = WeightPlan(-1, convert(weights[j]), None, convert(hits[j]))
        return plans  # type: ignore[return-value]

    def all_action_weights(self, obs: PyTorchObs) -> tuple[th.Tensor, th.Tensor]:
        """
        Normalised weights (9)/(10) of every rule for every ``(s, A_u)``; they do not depend on the consequents,
        so the learning loop computes them once per transition and reuses them across its updates.

        :param obs: ``[B, N]`` observations
        :return: ``[B, U, R]`` weights and ``[B, U]`` exact-hit flags
        """
        return self._weights(self._state_tensor(obs), None, per_row=False)

    def update_weights(self, obs: PyTorchObs, action_index: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """
        The update weights ``dQ~(s, a)/dq_k`` (10) and whether each pair was an exact hit.

        :param obs: ``[B, N]`` observations
        :param action_index: ``[B]`` indices into the action cores
        :return: ``[B, R]`` weights and ``[B]`` exact-hit flags
        """
        action_index = th.as_tensor(action_index, device=self.rule_q.device).long().reshape(-1)
        return self._weights(self._state_tensor(obs), self.action_values[action_index], per_row=True)

    def rule_weights(self, obs: PyTorchObs, action_index: th.Tensor) -> th.Tensor:
        """
        The normalised update weights (10) of every rule for ``(s, A_a)``: 1 for the hit rule on an exact hit.

        :param obs: ``[B, N]`` observations
        :param action_index: ``[B]`` indices into the action cores
        :return: ``[B, R]``, each row non-negative and summing to 1
        """
        return self.update_weights(obs, action_index)[0]

    def action_from_index(self, action_index: np.ndarray) -> np.ndarray:
        """
        Environment actions for action-core indices.

        :param action_index: ``[B]`` integer indices
        :return: ``[B]`` ints for Discrete, ``[B, 1]`` float32 core values for Box
        """
        if isinstance(self.action_space, spaces.Discrete):
            return np.asarray(action_index, dtype=np.int64) + int(self.action_space.start)
        return np.asarray(self.action_cores, dtype=self.action_space.dtype)[np.asarray(action_index)].reshape(-1, 1)

    def action_index(self, actions: np.ndarray | th.Tensor) -> th.Tensor:
        """
        Action-core indices of environment actions (Box: the nearest core).

        :param actions: ``[B]`` or ``[B, 1]`` environment actions
        :return: ``[B]`` long tensor
        """
        actions_np = actions.cpu().numpy() if isinstance(actions, th.Tensor) else np.asarray(actions)
        return th.as_tensor(self.action_index_array(actions_np), device=self.rule_q.device)

    def action_index_array(self, actions: np.ndarray, scaled: bool = False) -> np.ndarray:
        """
        :meth:`action_index` in NumPy (the learning loop's form).

        :param actions: ``[B]`` or ``[B, 1]`` environment actions
        :param scaled: Box actions as the replay buffer stores them, rescaled to [-1, 1]
        :return: ``[B]`` int64 indices
        """
        actions = np.asarray(actions).reshape(-1)
        if isinstance(self.action_space, spaces.Discrete):
            return actions.astype(np.int64) - int(self.action_space.start)
        cores = self._scaled_action_cores if scaled else self._action_core_array
        # The first nearest core on ties, as argmin.
        return np.abs(actions.astype(np.float64)[:, None] - cores).argmin(axis=1)

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        # Greedy over the action cores; argmax returns the first maximum on ties (spec section 5).
        index = self.q_values(observation).argmax(dim=1)
        if isinstance(self.action_space, spaces.Discrete):
            return index + int(self.action_space.start)
        return self.action_values[index].to(th.float32).unsqueeze(1)

    def forward(self, obs: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self._predict(obs, deterministic=deterministic)

    # ------------------------------------------------------------------ interpretability
    def _antecedent_labels(self, point: np.ndarray) -> list[str] | None:
        if self.labels is None:
            return None
        names = []
        for value, cores, dim_labels in zip(point, self.cores, self.labels):
            if math.isnan(value):
                names.append("any")  # "don't care"
                continue
            nearest = int(np.argmin(np.abs(np.asarray(cores) - value)))
            names.append(dim_labels[nearest] if math.isclose(cores[nearest], value, abs_tol=1e-12) else f"{value:g}")
        return names

    def _rule_row(self, k: int, points: np.ndarray, q: np.ndarray) -> dict[str, Any]:
        row: dict[str, Any] = {"rule": k + 1, "antecedents": tuple(float(v) for v in points[k]), "q": float(q[k])}
        names = self._antecedent_labels(points[k])
        if names is not None:
            row["labels"] = tuple(names)
        return row

    def rules_table(self) -> list[dict[str, Any]]:
        """
        Every rule: 1-based ``rule`` number, ``antecedents`` (state values then action), ``q``, and ``labels``
        when the rule base has linguistic labels.
        """
        points, q = self.rule_points.cpu().numpy(), self.rule_q.cpu().numpy()
        return [self._rule_row(k, points, q) for k in range(self.n_rules)]

    def explain(self, obs: np.ndarray, action: float | int | np.ndarray, threshold: float = 0.01) -> list[dict[str, Any]]:
        """
        The rules that take part in ``Q~(obs, action)``: every rule whose normalised weight exceeds
        ``threshold``, sorted by rule number.

        :param obs: one observation ``[N]``
        :param action: an environment action (Discrete: the action; Box: any value, used as it is)
        :param threshold: smallest weight to report
        :return: dicts with ``rule``, ``weight``, ``q``, ``antecedents`` (and ``labels``)
        """
        obs_tensor = th.as_tensor(np.asarray(obs, dtype=np.float64).reshape(1, -1))
        if isinstance(self.action_space, spaces.Discrete):
            value = self.action_values[self.action_index(np.asarray([action]))]
        else:
            value = th.as_tensor(np.asarray(action, dtype=np.float64).reshape(1), device=self.rule_q.device)
        with th.no_grad():
            weights, _ = self._weights(self._state_tensor(obs_tensor), value, per_row=True)
        weights_np = weights[0].cpu().numpy()
        points, q = self.rule_points.cpu().numpy(), self.rule_q.cpu().numpy()
        rows = []
        for k in np.nonzero(weights_np > threshold)[0]:
            row = self._rule_row(int(k), points, q)
            row["weight"] = float(weights_np[k])
            rows.append(row)
        return rows

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            state_cores=[list(c) for c in self.state_cores],
            action_cores=list(self.action_cores),
            scaling=self.scaling,
            lam=self.lam,
            q_init=self.q_init,
            labels=self.labels,
            hit_tolerance=self.hit_tolerance,
            neighbourhood=self.neighbourhood,
            construct=self.construct,
        )
        # The rules themselves travel in the state dict, which resizes on load (see _load_from_state_dict).
        return data


def ruspini_memberships(x: th.Tensor, cores: th.Tensor) -> th.Tensor:
    """
    Memberships of ``x`` in a triangular Ruspini partition: each triangle peaks at its core and reaches 0 at
    the neighbouring cores; outside the outermost cores the outermost membership stays 1 (spec section 1).

    :param x: ``[B]`` values
    :param cores: ``[K]`` strictly increasing cores
    :return: ``[B, K]`` memberships, each row summing to 1
    """
    right = th.searchsorted(cores, x.contiguous()).clamp(1, len(cores) - 1)
    position = (right - 1).to(x.dtype) + (x - cores[right - 1]) / (cores[right] - cores[right - 1])
    position = position.clamp(0, len(cores) - 1)
    return (1.0 - (position.unsqueeze(-1) - th.arange(len(cores), dtype=x.dtype, device=x.device)).abs()).clamp_min(0.0)


class TakagiSugenoRuleBase(FiveRuleBase):
    """
    The paper's baseline, FQ-learning with a 0-order Takagi-Sugeno model (paper (3)-(5), spec section 1):
    ``Q~(s, a) = sum over the full grid of prod_n mu_n(s_n) * mu_u(a) * q``, and the update weight of a rule
    is that product. Ruspini triangular memberships on the same cores; everything else as :class:`FiveRuleBase`
    (``scaling`` and ``lam`` are unused). The rule base must be the full grid.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        if kwargs.get("rules") is not None:
            raise ValueError("TakagiSugenoRuleBase needs the full grid of rules: it does not take an explicit rule base")
        if kwargs.get("construct"):
            raise ValueError("TakagiSugenoRuleBase needs the full grid of rules: construct=True is for FiveRuleBase")
        super().__init__(*args, **kwargs)

    def _refresh(self) -> None:
        super()._refresh()
        device = self.rule_points.device
        self._core_tensors = [th.tensor(cores, dtype=th.float64, device=device) for cores in self.cores]
        # Which core of each dimension every rule sits on, [R, m].
        self._rule_core_index = th.stack(
            [
                th.searchsorted(cores, self.rule_points[:, n].contiguous()).clamp(0, len(cores) - 1)
                for n, cores in enumerate(self._core_tensors)
            ],
            dim=1,
        )
        # At the action cores the action memberships are 1 for their own core, 0 elsewhere: [U, R].
        self._action_core_weight = (self._rule_core_index[:, -1] == th.arange(self.n_actions, device=device).unsqueeze(1)).to(
            th.float64
        )

    def _grid_index(self) -> GridIndex | None:
        return None  # the FIVE exact-hit shortcut does not apply to membership products: always the plain path

    def set_rules(self, points: th.Tensor, q: th.Tensor) -> None:
        raise ValueError("TakagiSugenoRuleBase keeps the full grid: rules cannot be inserted or removed")

    def _weights(self, state: th.Tensor, action_values: th.Tensor | None, per_row: bool) -> tuple[th.Tensor, th.Tensor]:
        # (4), (5): product of the memberships of every antecedent, one factor per dimension.
        state_weight = th.ones(state.shape[0], self.n_rules, dtype=th.float64, device=state.device)
        for n in range(self.n_state_dims):
            memberships = ruspini_memberships(state[:, n], self._core_tensors[n])
            state_weight = state_weight * memberships[:, self._rule_core_index[:, n]]
        if action_values is None:
            weights = state_weight.unsqueeze(1) * self._action_core_weight
        else:
            memberships = ruspini_memberships(action_values, self._core_tensors[-1])
            weights = state_weight * memberships[:, self._rule_core_index[:, -1]]
        hits = weights.amax(dim=-1) >= 1.0 - 1e-12
        return weights, hits
