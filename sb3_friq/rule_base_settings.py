"""
Parsing and validation of a FIVE rule base's settings (``docs/method.md`` sections 2-3): the spaces, the cores, the
scaling functions, explicit rules and labels. Every user mistake is a ``ValueError`` that names the setting.
No SB3 import.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces

from sb3_friq.five import ConstantScaling, PiecewiseLinearScaling, RuspiniScaling, Scaling, UniverseScaling

#: Cores per state dimension when only bounds are known.
DEFAULT_CORES_PER_DIMENSION = 5
#: The rules FRIQ's derived cores may use in all (:func:`default_core_count`): CartPole-v1's measured default, 5 cores on
#: each of its 4 dimensions times 2 actions.
DEFAULT_RULE_BUDGET = 1250
#: ... and at most this many cores per dimension (the most any ``friq.yml`` entry uses; not measured beyond).
MAX_DEFAULT_CORES = 25
#: Derived cores keep :data:`DEFAULT_CORES_PER_DIMENSION` per dimension while their full grid stays within this many
#: rules (Acrobot-v1's 6 observation dimensions: 5^6 x 3 = 46,875); beyond it, fewer cores (down to 2), with a warning.
MAX_DEFAULT_GRID_RULES = 100_000
#: The largest full grid a rule base builds: 10 million rules hold about 1 GB of float64 antecedents on 12 dimensions,
#: before the engine's own arrays. A larger one is refused with a ValueError instead of exhausting the memory.
MAX_GRID_RULES = 10_000_000
#: Action cores of a 1-D Box action space when none are given (``docs/method.md`` section 2 leaves the count open).
DEFAULT_BOX_ACTION_CORES = 11
#: Bounds at or beyond this magnitude count as unbounded: Gymnasium spaces often use float32 max, 1e30 or the like
#: instead of inf, and cores spread evenly over such bounds would put all real data into one cell.
UNBOUNDED = 1e10
#: The largest magnitude FRIQ accepts for a consequent, ``q_init`` or a reward: far below float64's 1.8e308, so that
#: discounted sums of rewards and FIVE's arithmetic on them cannot overflow.
MAX_MAGNITUDE = 1e100

ScalingSpec = str | float | dict[str, Any] | tuple[Sequence[float], Sequence[float]]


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
    if observation_space.shape[0] == 0:
        raise ValueError(f"FRIQ needs at least one observation dimension, got the empty space {observation_space}")
    low, high = observation_space.low.astype(np.float64), observation_space.high.astype(np.float64)
    if np.any(np.isnan(low) | np.isnan(high)) or np.any(low > high):
        dims = np.nonzero(np.isnan(low) | np.isnan(high) | (low > high))[0].tolist()
        raise ValueError(
            f"the observation space's bounds need low <= high; dimension(s) {dims} have low {low[dims].tolist()}, "
            f"high {high[dims].tolist()}"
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
        if not np.issubdtype(action_space.dtype, np.floating):
            # The action cores lie anywhere between the bounds, and SB3 stores actions in the space's dtype: an integer
            # Box would round the stored actions, and learning would credit the wrong action cores.
            raise ValueError(
                f"FRIQ needs a floating-point Box action space (its action cores lie between the bounds), got dtype "
                f"{action_space.dtype} in {action_space}: use Discrete(n) for integer actions, or a float32 Box"
            )
        if not (np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))):
            raise ValueError(f"FRIQ needs finite bounds on a Box action space, got {action_space}")
        if not float(action_space.low[0]) < float(action_space.high[0]):
            raise ValueError(
                f"FRIQ needs low < high on a Box action space (the action cores lie between them), got low = "
                f"{float(action_space.low[0])!r} and high = {float(action_space.high[0])!r}: with one possible action "
                "there is nothing to learn"
            )
        return action_space
    raise ValueError(f"FRIQ supports Discrete and 1-D Box action spaces, got {action_space}")


def check_cores(cores: Any, name: str) -> tuple[float, ...]:
    """
    Validate one dimension's cores: finite, at least two, strictly increasing.

    :param cores: a sequence of numbers
    :param name: how to name the dimension in errors
    :return: the cores as a tuple of floats
    """
    if isinstance(cores, str | bytes | dict) or np.ndim(cores) == 0:
        raise ValueError(f"cores of {name} must be a sequence of numbers, got {cores!r}")
    if any(isinstance(v, bool | np.bool_) for v in np.asarray(cores, dtype=object).reshape(-1)):
        raise ValueError(f"cores of {name} must be numbers, not bools, got {cores!r}")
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


def check_no_zero_width_bounds(space: spaces.Box) -> None:
    """
    Refuse bounded dimensions with ``low == high`` before counted cores are spread over the bounds.

    :param space: the observation space
    """
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)
    flat = np.nonzero(bounded_dimensions(space) & (low == high))[0].tolist()
    if flat:
        raise ValueError(
            f"observation dimension(s) {flat} have zero-width bounds (low == high = {low[flat].tolist()}): cores cannot be "
            "spread over them; pass state_cores explicitly, or drop the constant dimension(s) with a wrapper"
        )


def default_core_count(n_state_dims: int, n_action_cores: int) -> int:
    """
    Cores per state dimension for the cores FRIQ derives itself: the most that keep the full grid within
    :data:`DEFAULT_RULE_BUDGET` rules, at least :data:`DEFAULT_CORES_PER_DIMENSION` and at most
    :data:`MAX_DEFAULT_CORES`. Tasks with few state dimensions get finer partitions (MountainCar-v0: 20 x 20 x 3
    rules instead of 5 x 5 x 3); from 4 dimensions on (CartPole-v1) the count stays 5.

    :param n_state_dims: observation dimensions
    :param n_action_cores: candidate actions (rules per grid cell)
    """
    if n_state_dims < 1 or n_action_cores < 1:
        raise ValueError(f"need at least one state dimension and one action core, got {n_state_dims} and {n_action_cores}")
    count = DEFAULT_CORES_PER_DIMENSION
    # Integer arithmetic: a float root (625 ** 0.25) could round the boundary case to the wrong side.
    while count < MAX_DEFAULT_CORES and (count + 1) ** n_state_dims * n_action_cores <= DEFAULT_RULE_BUDGET:
        count += 1
    if count**n_state_dims * n_action_cores > MAX_DEFAULT_GRID_RULES:
        # Many dimensions (a frame stack, a robot's joints): a full grid grows as count ** dimensions.
        wanted, wanted_count = count**n_state_dims * n_action_cores, count
        while count > 2 and count**n_state_dims * n_action_cores > MAX_DEFAULT_GRID_RULES:
            count -= 1
        warnings.warn(
            f"{n_state_dims} state dimensions: a full grid of {wanted_count} cores per dimension would "
            f"have {wanted:,} rules, so FRIQ derives {count} per dimension ({count**n_state_dims * n_action_cores:,} "
            "rules). A full FIVE grid grows exponentially with the dimensions: give state_cores yourself, or grow the "
            "rule base where it is needed (construct=True)",
            stacklevel=3,
        )
    return count


def check_grid_size(core_counts: Sequence[int]) -> None:
    """
    Refuse a full grid of more than :data:`MAX_GRID_RULES` rules before anything is allocated.

    :param core_counts: the number of cores of each antecedent (the state dimensions', then the action cores')
    """
    rules = math.prod(int(n) for n in core_counts)
    if rules > MAX_GRID_RULES:
        counts = " x ".join(str(int(n)) for n in core_counts)
        raise ValueError(
            f"the full grid of these cores has {counts} = {rules:,} rules, more than the {MAX_GRID_RULES:,} a rule base "
            f"builds ({len(core_counts) - 1} state dimensions): give fewer state_cores per dimension, fewer action_cores, "
            "or grow the rule base where it is needed (construct=True)"
        )


def core_counts(state_cores: Any, n_dims: int) -> list[int] | None:
    """
    Cores per dimension when ``state_cores`` gives counts (``None``, an int, or one int per dimension);
    ``None`` when it gives the cores themselves.

    :param state_cores: the ``state_cores`` argument of :class:`FiveRuleBase`
    :param n_dims: number of state dimensions (the observation's, each angle pair as one)
    """
    if isinstance(state_cores, bool | np.bool_) or (
        isinstance(state_cores, Sequence) and any(isinstance(c, bool | np.bool_) for c in state_cores)
    ):
        raise ValueError(
            f"state_cores takes counts of cores (int >= 2) or sequences of cores, not bools, got state_cores={state_cores!r}"
        )
    if state_cores is None:
        counts = [DEFAULT_CORES_PER_DIMENSION] * n_dims
    elif isinstance(state_cores, int | np.integer):
        counts = [int(state_cores)] * n_dims
    elif isinstance(state_cores, Sequence) and all(isinstance(c, int | np.integer) for c in state_cores):
        if len(state_cores) != n_dims:
            raise ValueError(
                f"state_cores needs one count per state dimension ({n_dims}: the observation's, with each of angle_pairs "
                f"as one angle), got {list(state_cores)}"
            )
        counts = [int(c) for c in state_cores]
    else:
        return None
    if min(counts) < 2:
        raise ValueError(f"every dimension needs at least 2 cores, got state_cores={state_cores!r}")
    return counts


def build_scaling(spec: ScalingSpec, cores: tuple[float, ...], name: str) -> Scaling:
    """Turn one dimension's scaling specification into a scaling function (docs/method.md section 3)."""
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
    if isinstance(spec, dict) and "universe" in spec:
        return _universe_scaling(spec, name)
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


def _universe_scaling(spec: dict[str, Any], name: str) -> UniverseScaling:
    """``{"factor": k, "universe": (low, high, n)}``: a constant factor on a fixed universe grid (FRIRL's "fixres")."""
    if set(spec) - {"factor", "universe"}:
        raise ValueError(f"universe scaling of {name} takes the keys 'factor' and 'universe', got {sorted(spec)}")
    factor = spec.get("factor", 1.0)
    if isinstance(factor, bool) or not isinstance(factor, int | float | np.floating | np.integer):
        raise ValueError(f"universe scaling factor of {name} must be a number > 0, got {factor!r}")
    universe = spec["universe"]
    if not (isinstance(universe, tuple | list) and len(universe) == 3):
        raise ValueError(f"universe of {name} must be (low, high, number of points), got {universe!r}")
    low, high, count = universe
    if isinstance(count, bool) or not isinstance(count, int | np.integer) or count < 2:
        raise ValueError(f"universe of {name} needs an integer number of points >= 2, got {count!r}")
    if not all(isinstance(v, int | float | np.floating | np.integer) and not isinstance(v, bool) for v in (low, high)):
        raise ValueError(f"universe of {name} needs numeric ends, got {universe!r}")
    if not (math.isfinite(float(low)) and math.isfinite(float(high)) and float(low) < float(high)):
        raise ValueError(f"universe of {name} needs finite ends with low < high, got {universe!r}")
    if not (math.isfinite(float(factor)) and float(factor) > 0):
        raise ValueError(f"universe scaling factor of {name} must be finite and > 0, got {factor!r}")
    return UniverseScaling(float(factor), float(low), float(high), int(count))


def rule_keys(points: np.ndarray) -> np.ndarray:
    """Rule points with "don't care" (NaN) replaced by inf, so that equal points compare equal (NaN != NaN)."""
    return np.where(np.isnan(points), np.inf, points)


def make_action_cores(action_space: spaces.Discrete | spaces.Box, action_cores: Sequence[float] | None) -> tuple[float, ...]:
    """
    The candidate actions ``A_1..A_U`` (``docs/method.md`` section 2).

    :param action_space: checked with :func:`check_action_space`
    :param action_cores: ``None`` for the defaults (Discrete: ``0..n-1``; Box: ``linspace(low, high, 11)``)
    """
    if isinstance(action_space, spaces.Discrete):
        n = int(action_space.n)
        if action_cores is None:
            return tuple(float(i) for i in range(n))
        cores = check_cores(action_cores, "the action")
        if len(cores) != n:
            raise ValueError(f"a Discrete({n}) action space needs exactly {n} action cores, got {len(cores)}")
        return cores
    low, high = float(action_space.low[0]), float(action_space.high[0])
    if action_cores is None:
        return tuple(float(v) for v in np.linspace(low, high, DEFAULT_BOX_ACTION_CORES))
    cores = check_cores(action_cores, "the action")
    if cores[0] < low or cores[-1] > high:
        raise ValueError(f"action cores must lie within the action bounds [{low}, {high}], got {list(cores)}")
    return cores


def make_state_cores(
    space: spaces.Box, state_cores: Sequence[Sequence[float]] | int | None, rule_points: th.Tensor | None
) -> tuple[tuple[float, ...], ...]:
    """
    The cores of every state dimension (``docs/method.md`` section 2).

    :param space: the observation space
    :param state_cores: the ``state_cores`` argument of :class:`~sb3_friq.policies.FiveRuleBase`
    :param rule_points: an explicit rule base's points, whose values define the cores when ``state_cores`` is ``None``
    """
    n_state_dims = int(space.shape[0])
    if state_cores is None and rule_points is not None:
        # A sparse rule base defines its partitions by the values its rules use.
        return tuple(
            check_cores(_defined(np.unique(rule_points[:, n].numpy())), f"observation dimension {n} (from the rules)")
            for n in range(n_state_dims)
        )
    counts = core_counts(state_cores, n_state_dims)
    if counts is not None:
        low, high = space.low.astype(np.float64), space.high.astype(np.float64)
        unbounded = np.nonzero(~bounded_dimensions(space))[0].tolist()
        if unbounded:
            raise ValueError(
                f"observation dimensions {unbounded} have no finite bounds to spread cores over (bounds at or beyond "
                f"+-{UNBOUNDED:g} count as unbounded): pass state_cores explicitly (one sequence per dimension), or let "
                "FRIQ derive them from data"
            )
        check_no_zero_width_bounds(space)
        return tuple(
            check_cores(np.linspace(low[n], high[n], counts[n]), f"observation dimension {n}") for n in range(n_state_dims)
        )
    if isinstance(state_cores, str | bool | int | float) or not isinstance(state_cores, Sequence | np.ndarray):
        raise ValueError(
            f"state_cores must be None, a count of cores (int >= 2), one count per dimension, or one sequence of cores "
            f"per observation dimension ({n_state_dims}), got {state_cores!r}"
        )
    if len(state_cores) != n_state_dims:
        raise ValueError(
            f"state_cores needs one sequence of cores per observation dimension ({n_state_dims}), got {state_cores!r}"
        )
    return tuple(check_cores(cores, f"observation dimension {n}") for n, cores in enumerate(state_cores))


def make_scalings(
    scaling: str | Sequence[ScalingSpec] | dict[str, ScalingSpec], cores: Sequence[tuple[float, ...]]
) -> tuple[Scaling, ...]:
    """
    One scaling function per antecedent (``docs/method.md`` section 3).

    :param scaling: the ``scaling`` argument of :class:`~sb3_friq.policies.FiveRuleBase`
    :param cores: the cores of every antecedent (states, then the action)
    """
    n_antecedents = len(cores)
    n_state_dims = n_antecedents - 1
    names = [f"observation dimension {n}" for n in range(n_state_dims)] + ["the action"]
    if isinstance(scaling, str):
        specs: Sequence[ScalingSpec] = [scaling] * n_antecedents
    elif isinstance(scaling, dict) and set(scaling) <= {"state", "action"} and scaling:
        # {"state": spec for every state dimension, "action": spec}; a missing key means "ruspini".
        specs = [scaling.get("state", "ruspini")] * n_state_dims + [scaling.get("action", "ruspini")]
    elif isinstance(scaling, dict):
        raise ValueError(
            f"a scaling dict takes the keys 'state' and 'action' (one spec each), got {sorted(scaling)}; piecewise "
            "scaling of one dimension goes in the list form"
        )
    elif not isinstance(scaling, Sequence):
        raise ValueError(
            f"scaling must be 'ruspini', one entry per antecedent or {{'state': ..., 'action': ...}}, got {scaling!r}"
        )
    else:
        specs = scaling
        if len(specs) != n_antecedents:
            raise ValueError(
                f"scaling needs one entry per antecedent ({n_state_dims} state dimensions + the action = "
                f"{n_antecedents}), got {len(specs)}"
            )
    return tuple(build_scaling(spec, c, name) for spec, c, name in zip(specs, cores, names))


def check_rules(rules: dict[str, Any], n_antecedents: int, q_init: float) -> tuple[th.Tensor, th.Tensor]:
    """
    Validate an explicit rule base ``{"points": [R, m], "q": [R]}``: shapes, finiteness (NaN only for a "don't care"
    state antecedent) and distinct points.

    :return: float64 points and consequents
    """
    if not isinstance(rules, dict) or "points" not in rules:
        raise ValueError("rules must be a dict with 'points' ([R, m] antecedent core values) and optionally 'q' ([R])")
    try:
        points = np.asarray(rules["points"], dtype=np.float64)
        q = np.asarray(rules.get("q", np.full(len(points), q_init)), dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"rules['points'] and rules['q'] must be numbers: {error}") from error
    if points.ndim != 2 or points.shape[1] != n_antecedents or len(points) == 0:
        raise ValueError(
            f"rules['points'] must have shape [R >= 1, {n_antecedents}] (state dimensions + action), got {points.shape}"
        )
    if q.shape != (len(points),):
        raise ValueError(f"rules['q'] must have one consequent per rule ({len(points)}), got shape {q.shape}")
    # NaN in a state antecedent means "don't care" (matches any value); the action must always be given.
    state_part = points[:, :-1]
    finite_actions = np.all(np.isfinite(points[:, -1]))
    if not (finite_actions and np.all(np.isfinite(state_part) | np.isnan(state_part)) and np.all(np.isfinite(q))):
        raise ValueError(
            "rules must have finite consequents, finite actions and finite state antecedents (NaN only for a "
            "'don't care' state antecedent)"
        )
    if np.any(np.abs(q) > MAX_MAGNITUDE):
        k = int(np.argmax(np.abs(q) > MAX_MAGNITUDE))
        raise ValueError(f"rule consequents must lie within +-{MAX_MAGNITUDE:g}; rule {k + 1} has q = {q[k]!r}")
    check_distinct_points(points)
    return th.tensor(points), th.tensor(q)


def check_distinct_points(points: np.ndarray, note: str = "") -> None:
    """
    Refuse rules that repeat a point ("don't care" NaN counts as a value of its own).

    :param points: ``[R, m]`` antecedents
    :param note: why the points may coincide, added to the error
    """
    unique, counts = np.unique(rule_keys(points), axis=0, return_counts=True)
    if np.any(counts > 1):
        duplicate = unique[counts > 1][0]
        duplicate = np.where(np.isinf(duplicate), np.nan, duplicate)
        raise ValueError(f"rules must not repeat a point{note}; duplicated: {duplicate.tolist()}")


def check_rules_fit(points: np.ndarray, cores: Sequence[tuple[float, ...]]) -> np.ndarray:
    """
    Check that rules belong to a rule base with these cores: every state antecedent ("don't care" NaN aside) within its
    dimension's outermost cores, every action antecedent one of the action cores (values within ``1e-9`` of the
    span are put exactly on the bound or core). Rules from another rule base, a damaged file or a mistyped value fail
    here instead of giving silently wrong conclusions.

    :param points: ``[R, m]`` float64 antecedents
    :param cores: the cores of every antecedent (states, then the action)
    :return: the points, with action values snapped onto their cores
    :raises ValueError: naming the first rule (1-based) and antecedent that does not fit, or a point that two rules share
        once snapped
    """
    points = np.array(points, dtype=np.float64)
    names = [f"observation dimension {n}" for n in range(len(cores) - 1)] + ["the action"]
    for n, dim_cores in enumerate(cores[:-1]):
        low, high = dim_cores[0], dim_cores[-1]
        tolerance = 1e-9 * (high - low)
        values = points[:, n]
        outside = ~np.isnan(values) & ((values < low - tolerance) | (values > high + tolerance))
        if outside.any():
            k = int(np.argmax(outside))
            raise ValueError(
                f"rule {k + 1} has {names[n]} = {values[k]!r}, outside that dimension's cores [{low!r}, {high!r}]: rules "
                "must lie within the outermost cores (these rules belong to another rule base, or state_cores must be wider)"
            )
        points[:, n] = np.where(np.isnan(values), values, np.clip(values, low, high))
    action_cores = np.asarray(cores[-1], dtype=np.float64)
    tolerance = 1e-9 * (action_cores[-1] - action_cores[0])
    nearest = np.abs(points[:, -1, None] - action_cores[None, :]).argmin(axis=1)
    off = np.abs(points[:, -1] - action_cores[nearest]) > tolerance
    if off.any():
        k = int(np.argmax(off))
        raise ValueError(
            f"rule {k + 1} has the action {points[k, -1]!r}, which is not one of the action cores {action_cores.tolist()}: "
            "every rule's action antecedent must be an action core"
        )
    points[:, -1] = action_cores[nearest]
    # Values within 1e-9 of a bound or an action core were just put on it: two rules that differed only by that now
    # coincide, and would give a rule base that no file of it could load.
    check_distinct_points(points, " (once values within 1e-9 of a bound or an action core are put on it)")
    return points


def check_labels(
    labels: Sequence[Sequence[str]] | None, cores: Sequence[tuple[float, ...]]
) -> tuple[tuple[str, ...], ...] | None:
    """Linguistic labels: one list per antecedent with one label per core (or ``None``)."""
    if labels is None:
        return None
    if len(labels) != len(cores):
        raise ValueError(f"labels needs one list per antecedent ({len(cores)}), got {len(labels)}")
    for n, (dim_labels, dim_cores) in enumerate(zip(labels, cores)):
        if len(dim_labels) != len(dim_cores):
            raise ValueError(f"labels of dimension {n} need one label per core ({len(dim_cores)}), got {len(dim_labels)}")
    return tuple(tuple(str(label) for label in dim_labels) for dim_labels in labels)


def _defined(values: np.ndarray) -> np.ndarray:
    return values[~np.isnan(values)]
