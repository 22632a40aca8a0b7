"""
Validation of FRIQ's hyperparameters, shared by the constructor and ``FRIQ.load`` (whose file bypasses the constructor).
Every mistake is a ``ValueError`` that names the parameter. NumPy scalars (from Optuna, YAML or NumPy code) are
accepted wherever a Python number is, and returned as Python numbers, so that saved models store plain JSON.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np


def is_real(value: Any) -> bool:
    """A real number (Python or NumPy scalar), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def is_integral(value: Any) -> bool:
    """An integer (Python or NumPy), or a float with an integral value such as YAML's ``1e5``; not a bool."""
    if not is_real(value):
        return False
    if isinstance(value, numbers.Integral):
        return True
    return math.isfinite(float(value)) and float(value) == int(value)


def _fraction(name: str, value: Any) -> float:
    if not is_real(value) or not math.isfinite(float(value)) or not 0 <= float(value) <= 1:
        raise ValueError(f"{name} must be in [0, 1], got {value!r}")
    return float(value)


def _count(name: str, value: Any, minimum: int) -> int:
    if not is_integral(value) or int(value) < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _number(name: str, value: Any) -> float:
    if not is_real(value) or not math.isfinite(float(value)):
        raise ValueError(f"{name} must be a number, and finite, got {value!r}")
    return float(value)


def _learning_rate(value: Any) -> float | Callable[[float], float]:
    if callable(value):
        return value  # a schedule: train() checks each alpha it gives
    return _fraction("learning_rate (alpha)", value)  # 0 freezes the rule base (rl_zoo3's enjoy, DQN's users)


def _train_freq(value: Any) -> int | tuple[int, str]:
    if isinstance(value, tuple | list) and len(value) == 2:
        frequency, unit = value
        unit = getattr(unit, "value", unit)  # SB3's TrainFreq holds a TrainFrequencyUnit
        if unit not in ("step", "episode"):
            raise ValueError(f"train_freq must be an integer >= 1 or (n, 'step' | 'episode'), got {value!r}")
        return (_count("train_freq", frequency, 1), str(unit))
    return _count("train_freq", value, 1)


def _gradient_steps(value: Any) -> int:
    if not is_integral(value) or int(value) < -1:
        raise ValueError(f"gradient_steps must be an integer >= 0, or -1 (one per collected transition), got {value!r}")
    return int(value)


def _seed(value: Any) -> int | None:
    if value is None:
        return None
    if not is_integral(value) or not 0 <= int(value) < 2**32:
        # The range of NumPy's global seed, which SB3 sets from it.
        raise ValueError(f"seed must be None or an integer between 0 and 2**32 - 1, got {value!r}")
    return int(value)


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def _update_style(value: Any) -> str:
    if value not in ("reference", "gradient"):
        raise ValueError(f"update_style must be 'reference' or 'gradient', got {value!r}")
    return str(value)


def _construction(value: Any) -> str:
    if value not in ("sb3", "reference"):
        raise ValueError(f"construction must be 'sb3' (SB3's loop) or 'reference' (the FRIRL loop), got {value!r}")
    return str(value)


def _update_threshold(value: Any) -> float:
    if not is_real(value) or not 0 <= float(value) < 1:
        raise ValueError(f"update_threshold must be a number in [0, 1), got {value!r}")
    return float(value)


def _min_division(value: Any) -> float | list[float] | None:
    if value is None:
        return None
    divisions = [value] if is_real(value) else value
    try:
        valid = len(divisions) > 0 and all(is_real(v) and float(v) > 0 for v in divisions)
    except TypeError:
        valid = False
    if not valid:
        raise ValueError(f"min_division must be None, a number > 0 or one number > 0 per antecedent, got {value!r}")
    return float(value) if is_real(value) else [float(v) for v in divisions]


def _core_quantiles(value: Any) -> tuple[float, float]:
    try:
        low, high = value
        valid = is_real(low) and is_real(high) and 0 <= float(low) < float(high) <= 1
    except (TypeError, ValueError):
        valid = False
    if not valid:
        raise ValueError(f"core_quantiles must be (low, high) with 0 <= low < high <= 1, got {value!r}")
    return (float(low), float(high))


def _trace_kind(value: Any) -> str:
    if value not in ("accumulating", "replacing"):
        raise ValueError(f"trace_kind must be 'accumulating' or 'replacing', got {value!r}")
    return str(value)


def _action_gap(value: Any) -> float:
    # Advantage learning keeps the optimal policy only for beta < 1 (Bellemare et al., 2016, Theorem 2).
    if not is_real(value) or not 0 <= float(value) < 1:
        raise ValueError(f"action_gap must be in [0, 1), got {value!r}")
    return float(value)


def _alpha_half_visits(value: Any) -> float | None:
    if value is None:
        return None
    if not is_real(value) or not 0 < float(value) < math.inf:
        raise ValueError(f"alpha_half_visits must be None or a positive finite number of visits, got {value!r}")
    return float(value)


def _target_update_interval(value: Any) -> int | None:
    if value is None:
        return None
    if not is_integral(value) or int(value) < 1:
        raise ValueError(f"target_update_interval must be None or an integer number of steps >= 1, got {value!r}")
    return int(value)


def _averaging_start(value: Any) -> float | None:
    if value is None:
        return None
    if not is_real(value) or not 0 <= float(value) < 1:
        raise ValueError(
            f"averaging_start must be None or a fraction of learn()'s progress in [0, 1) (e.g. 0.75), got {value!r}"
        )
    return float(value)


def _learning_rate_fraction(value: Any) -> float:
    if not is_real(value) or not 0 < float(value) <= 1:
        raise ValueError(
            f"learning_rate_fraction must be a fraction of learn()'s progress in (0, 1] (e.g. 0.75), got {value!r}"
        )
    return float(value)


def _consequent_bounds(value: Any) -> tuple[float, float] | None:
    if value is None:
        return None
    bounds = tuple(np.asarray(value).ravel()) if isinstance(value, (tuple, list, np.ndarray)) else None
    if bounds is None or len(bounds) != 2 or not all(is_real(b) and np.isfinite(float(b)) for b in bounds):
        raise ValueError(f"consequent_bounds must be None or two finite numbers (low, high), got {value!r}")
    low, high = float(bounds[0]), float(bounds[1])
    if not low < high:
        raise ValueError(f"consequent_bounds needs low < high, got {value!r}")
    return low, high


_CHECKS: dict[str, Callable[[Any], Any]] = {
    "learning_rate": _learning_rate,
    "gamma": lambda v: _fraction("gamma", v),
    "exploration_fraction": lambda v: _fraction("exploration_fraction", v),
    "exploration_initial_eps": lambda v: _fraction("exploration_initial_eps", v),
    "exploration_final_eps": lambda v: _fraction("exploration_final_eps", v),
    "trace_decay": lambda v: _fraction("trace_decay", v),
    "alpha_half_visits": _alpha_half_visits,
    "action_gap": _action_gap,
    "trace_kind": _trace_kind,
    "target_update_interval": _target_update_interval,
    "double_q": lambda v: _flag("double_q", v),
    "averaging_start": _averaging_start,
    "learning_rate_fraction": _learning_rate_fraction,
    "consequent_bounds": _consequent_bounds,
    "buffer_size": lambda v: _count("buffer_size", v, 1),
    "batch_size": lambda v: _count("batch_size", v, 1),
    "learning_starts": lambda v: _count("learning_starts", v, 0),
    "train_freq": _train_freq,
    "gradient_steps": _gradient_steps,
    "n_steps": lambda v: _count("n_steps", v, 1),
    "watkins_n_step": lambda v: _flag("watkins_n_step", v),
    "replay": lambda v: _flag("replay", v),
    "core_samples": lambda v: _count("core_samples", v, 1),
    "core_quantiles": _core_quantiles,
    "qdiff_pos_boundary": lambda v: _number("qdiff_pos_boundary", v),
    "qdiff_neg_boundary": lambda v: _number("qdiff_neg_boundary", v),
    "min_division": _min_division,
    "update_threshold": _update_threshold,
    "update_style": _update_style,
    "construction": _construction,
    "stats_window_size": lambda v: _count("stats_window_size", v, 1),
    "seed": _seed,
}

#: The hyperparameters :func:`check_hyperparameters` knows.
HYPERPARAMETERS = frozenset(_CHECKS)


def check_hyperparameters(values: Mapping[str, Any]) -> dict[str, Any]:
    """
    Check FRIQ's hyperparameters and return them as Python values (NumPy scalars become Python numbers).

    :param values: some or all of the names in :data:`HYPERPARAMETERS` (other names are returned unchanged)
    :return: the checked values, by name
    :raises ValueError: naming the first parameter out of range, and what it must be
    """
    checked = {name: (_CHECKS[name](value) if name in _CHECKS else value) for name, value in values.items()}
    negative, positive = checked.get("qdiff_neg_boundary"), checked.get("qdiff_pos_boundary")
    if negative is not None and positive is not None and negative > positive:
        raise ValueError(f"need qdiff_neg_boundary <= qdiff_pos_boundary, got {negative!r} and {positive!r}")
    if checked.get("alpha_half_visits") is not None and checked.get("replay"):
        raise ValueError("alpha_half_visits counts each rule's visits in the order they happen: it needs replay=False")
    if checked.get("trace_decay", 0.0) > 0 and checked.get("replay"):
        raise ValueError(
            "trace_decay > 0 (Watkins's Q(lambda)) follows each env's transitions in order: it needs replay=False"
        )
    if checked.get("n_steps", 1) > 1 and not checked.get("replay"):
        raise ValueError(
            "n_steps > 1 (n-step returns from the replay buffer) needs replay=True; online updates get multi-step targets "
            "from trace_decay (Watkins's Q(lambda))"
        )
    if checked.get("double_q") and checked.get("target_update_interval") is None:
        raise ValueError(
            "double_q=True reads the bootstrap value from the target rule base: set target_update_interval too (e.g. 1000)"
        )
    return checked
