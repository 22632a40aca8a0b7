"""
The FIVE rule-base policy, SB3's side of a rule base: it holds the rules (buffers that save, load and move with the
policy), changes them (insert, remove, replace) and answers through one :class:`~sb3_friq.engine.FiveEngine`, which
is rebuilt whenever the rules change. Settings are parsed in :mod:`sb3_friq.rule_base_settings`.
"""

from __future__ import annotations

import json
import math
import pathlib
import pickle
import warnings
from collections import namedtuple
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.common.utils import get_device

from sb3_friq import engine as five_engine
from sb3_friq import five
from sb3_friq.angles import angle_space, check_angle_pairs, doubtful_angle_pairs
from sb3_friq.engine import FiveEngine, Plan, TakagiSugenoEngine
from sb3_friq.five import Scaling
from sb3_friq.persistence import UnsafeModelError, atomic_save, decode_space, encode_space, pickles_python_objects, plain
from sb3_friq.rule_base_settings import (  # noqa: F401  (re-exported: the public names of version 0.1)
    DEFAULT_BOX_ACTION_CORES,
    DEFAULT_CORES_PER_DIMENSION,
    MAX_MAGNITUDE,
    UNBOUNDED,
    ScalingSpec,
    bounded_dimensions,
    check_action_space,
    check_cores,
    check_grid_size,
    check_labels,
    check_observation_space,
    check_rules,
    check_rules_fit,
    core_counts,
    make_action_cores,
    make_scalings,
    make_state_cores,
    rule_keys,
)

#: Memory for memoised plans; read when a rule base's engine is built.
PLAN_CACHE_BYTES = five_engine.PLAN_CACHE_BYTES

#: Compatibility name of version 0.1: plans are typed now (:mod:`sb3_friq.engine`).
WeightPlan = Plan

#: Marks a policy file written by :meth:`FiveRuleBase.save` (pickle-free).
POLICY_FILE_FORMAT = "sb3_friq policy"
POLICY_FILE_VERSION = 1

#: What :meth:`FiveRuleBase.load_state_dict` returns, as torch's ``load_state_dict`` does.
IncompatibleKeys = namedtuple("IncompatibleKeys", ["missing_keys", "unexpected_keys"])


#: Where a rule base's state dict keeps its settings, in torch's state-dict metadata.
SETTINGS_KEY = "sb3_friq settings"


def settings_differences(saved: Any, current: Mapping[str, Any]) -> list[str]:
    """
    The names of the :meth:`FiveRuleBase.settings` in which two rule bases differ (numbers compared to a relative
    ``1e-9``: cores recomputed from bounds may differ in the last bits between NumPy versions).

    :param saved: settings read from a file (anything: a damaged file differs everywhere)
    :param current: a rule base's settings
    """
    if not isinstance(saved, Mapping):
        return sorted(current)

    def same(a: Any, b: Any) -> bool:
        if isinstance(a, bool) or isinstance(b, bool) or a is None or b is None or isinstance(a, str) or isinstance(b, str):
            return a == b
        if isinstance(a, int | float) and isinstance(b, int | float):
            return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
        if isinstance(a, list) and isinstance(b, list):
            return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
        if isinstance(a, dict) and isinstance(b, dict):
            return a.keys() == b.keys() and all(same(a[key], b[key]) for key in a)
        return False

    return sorted(str(key) for key in set(saved) | set(current) if not same(saved.get(key), current.get(key)))


def _is_number(value: Any) -> bool:
    """A real number (Python or NumPy scalar), not a bool."""
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool | np.bool_)


def checked_neighbourhood(neighbourhood: Any) -> int | None:
    """``neighbourhood`` as an int (cores on each side of the window) or ``None``; a ``ValueError`` otherwise."""
    if neighbourhood is not None and (
        isinstance(neighbourhood, bool) or not isinstance(neighbourhood, int | np.integer) or neighbourhood < 1
    ):
        raise ValueError(f"neighbourhood must be None or an integer >= 1 (cores on each side), got {neighbourhood!r}")
    return None if neighbourhood is None else int(neighbourhood)


def checked_nearest_rules(nearest_rules: Any) -> int | None:
    """``nearest_rules`` as an int (rules per conclusion) or ``None``; a ``ValueError`` otherwise."""
    if nearest_rules is not None and (
        isinstance(nearest_rules, bool) or not isinstance(nearest_rules, int | np.integer) or nearest_rules < 1
    ):
        raise ValueError(f"nearest_rules must be None or an integer >= 1 (rules per conclusion), got {nearest_rules!r}")
    return None if nearest_rules is None else int(nearest_rules)


def checked_lam(lam: Any) -> float:
    """The Shepard power as a float, finite and > 0; a ``ValueError`` otherwise."""
    if not _is_number(lam) or not (math.isfinite(float(lam)) and float(lam) > 0):
        raise ValueError(f"lam (the Shepard power) must be finite and > 0, got {lam!r}")
    return float(lam)


#: What ``answer_interpolation`` may set, and how each value is checked.
ANSWER_INTERPOLATION_KEYS = {
    "neighbourhood": checked_neighbourhood,
    "nearest_rules": checked_nearest_rules,
    "lam": checked_lam,
}


def checked_answer_interpolation(answer_interpolation: Any) -> dict[str, Any] | None:
    """
    ``answer_interpolation`` checked: ``None``, or a mapping from some of :data:`ANSWER_INTERPOLATION_KEYS` to values
    each checked as the constructor checks it (an empty mapping is ``None``).

    :raises ValueError: for another type, an unknown key or a bad value
    """
    if answer_interpolation is None:
        return None
    if not isinstance(answer_interpolation, Mapping):
        raise ValueError(
            f"answer_interpolation must be None or a dict with some of {sorted(ANSWER_INTERPOLATION_KEYS)}, "
            f"got {answer_interpolation!r}"
        )
    unknown = sorted(str(key) for key in answer_interpolation if key not in ANSWER_INTERPOLATION_KEYS)
    if unknown:
        raise ValueError(f"answer_interpolation sets only {sorted(ANSWER_INTERPOLATION_KEYS)}, got unknown key(s) {unknown}")
    checked = {str(key): ANSWER_INTERPOLATION_KEYS[key](value) for key, value in answer_interpolation.items()}
    return checked or None


#: How the warning starts when a rule base built with ``neighbourhood`` stops being a full grid (then exact FIVE answers).
WINDOW_LOST_WARNING = "neighbourhood acts on full grids only"
#: What keeps a local interpolation once the window stops acting.
NEAREST_RULES_HINT = "build the rule base with nearest_rules=k to answer from the k nearest rules instead"
#: Why a Shepard power well below the number of antecedents is doubtful over every rule.
LOW_LAMBDA_WARNING = "Shepard interpolation then lets distant rules weigh on every conclusion"


class FiveRuleBase(BasePolicy):
    """
    Policy whose action-value function is a FIVE fuzzy rule base (``docs/method.md`` sections 2-4).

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
    :param lam: Shepard power lambda (default: ``m``, the number of antecedents). Over every rule a lambda well
        below ``m`` lets far rules weigh on every conclusion (it warns); with ``neighbourhood`` only the window's rules
        weigh in, and a small lambda (e.g. 2) makes the conclusion a smooth blend of them instead of nearly the
        nearest rule's value
    :param q_init: initial consequent of every generated rule
    :param rules: an explicit (sparse) rule base ``{"points": [[...] * m] * R, "q": [...] * R}`` in original
        units instead of the full grid (``q`` optional, default ``q_init``)
    :param labels: optional linguistic labels, one list per dimension with one label per core
    :param hit_tolerance: exact-hit tolerance in vague-environment units (docs/method.md section 4)
    :param construct: start from the ``2^m`` corner rules (smallest and largest core of every dimension) and let
        FRIQ insert rules during learning (incremental construction, docs/method.md section 6; see
        :mod:`sb3_friq.construction`); the cores are then the places where rules may go
    :param neighbourhood: ``None`` (default): exact FIVE over every rule. An int ``h >= 1``, full grids only: the
        conclusions and weights (every path: :meth:`q_values`, ``predict``, the updates, ``explain``) use only the
        rules within ``h`` cores of the observation's nearest core in every dimension (with all action cores), an
        approximation for very large rule bases whose error is bounded in :meth:`sb3_friq.grid.GridIndex.window`
        (the bound grows as ``lam`` falls); with a small ``lam`` it is a local interpolation of its own, not an
        approximation of exact FIVE. Once rules are removed or replaced (a reduction) the rule base is no full grid:
        then ``nearest_rules`` answers if given, else exact FIVE over every rule (it warns)
    :param nearest_rules: ``None`` (default): every rule weighs in. An int ``k >= 1``: each conclusion and update
        weight of ``(s, A_u)`` comes from the ``k`` rules nearest that point in the vague environment only, Shepard
        interpolation over those (a local interpolation for any rule base, beyond the paper; ``k >= R``: exact FIVE).
        With ``neighbourhood`` it takes over where the window stops acting, so that a reduced rule base keeps a local
        interpolation like the window it learnt with (e.g. ``k = 3^N``, the window's state points for ``h = 1``).
        Without ``neighbourhood`` every observation off the rules costs ``O(U R)``, as on a sparse rule base
    :param answer_interpolation: ``None`` (default): the greedy answers (``predict``, :meth:`greedy_indices`) come from
        the interpolation the rules learn with. A dict with any of ``neighbourhood``, ``nearest_rules`` and ``lam``:
        the greedy answers come from the learnt consequents under those settings instead (the keys not given as the rules
        learn: ``dict(neighbourhood=None)`` with ``nearest_rules=k`` answers from the k nearest rules), while
        the updates, FRIQ's own actions during ``learn()``, :meth:`q_values`, :meth:`rule_weights` and :meth:`explain`
        keep the learning interpolation; :meth:`answer_q_values` gives the values behind the answers. E.g.
        ``dict(neighbourhood=None)`` without ``nearest_rules``: learn within the window, answer by exact FIVE over every
        rule (issue 12, fifteenth round: friq.yml's Acrobot-v1). The window answers on full grids only; on other rules
        an answer ``neighbourhood`` warns once and the answers come from ``nearest_rules`` or every rule
    :param angle_pairs: ``[cos index, sin index]`` pairs of the observation that the rules see as one angle each,
        ``atan2(sin, cos)`` in ``[-pi, pi]`` in the place of the cosine (:mod:`sb3_friq.angles`, what
        :class:`~sb3_friq.wrappers.CosSinToAngle` does to an env): the state dimensions (``state_cores``, ``rules``,
        ``labels``, the rules table) are then the observation's with each pair's sine dropped, while every method still
        takes the env's observations. ``None`` (default): the observations are the states. FRIQ finds the pairs itself
        with ``angle_pairs="auto"`` (see its docstring). Not with ``construct=True``; the RL Zoo's ``-optimize`` sampler
        does not know it (its ``friq.yml`` entries use the ``CosSinToAngle`` wrapper)
    """

    rule_points: th.Tensor
    rule_q: th.Tensor
    action_values: th.Tensor
    #: The engine class: FIVE here, membership products in :class:`TakagiSugenoRuleBase`.
    engine_class: type[FiveEngine] = FiveEngine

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
        nearest_rules: int | None = None,
        answer_interpolation: Mapping[str, Any] | None = None,
        angle_pairs: Sequence[Sequence[int]] | None = None,
        **kwargs: Any,
    ) -> None:
        check_observation_space(observation_space)
        check_action_space(action_space)
        super().__init__(observation_space, action_space, **kwargs)
        #: The observation's size, and the (cos, sin) pairs the rules see as angles.
        self.n_observation_dims = int(observation_space.shape[0])
        self.angle_pairs = check_angle_pairs(angle_pairs, self.n_observation_dims)
        for doubt in doubtful_angle_pairs(observation_space, self.angle_pairs):  # type: ignore[arg-type]
            warnings.warn(f"angle_pairs {doubt}: the rules see each pair's angle only, not its radius", stacklevel=2)
        #: The Box of the states the rules live in: the observation space, with an angle in [-pi, pi] for each pair.
        self.state_space = angle_space(observation_space, self.angle_pairs)  # type: ignore[arg-type]
        self.n_state_dims = int(self.state_space.shape[0])
        self.n_antecedents = self.n_state_dims + 1

        if not _is_number(q_init) or not abs(float(q_init)) <= MAX_MAGNITUDE:
            raise ValueError(f"q_init must be a finite number within +-{MAX_MAGNITUDE:g}, got {q_init!r}")
        if not _is_number(hit_tolerance) or not (math.isfinite(hit_tolerance) and hit_tolerance >= 0):
            raise ValueError(f"hit_tolerance must be a finite number >= 0, got {hit_tolerance!r}")
        self.nearest_rules = checked_nearest_rules(nearest_rules)
        self.q_init = float(q_init)
        self.hit_tolerance = float(hit_tolerance)
        self.neighbourhood = checked_neighbourhood(neighbourhood)
        self.lam = checked_lam(self.n_antecedents if lam is None else lam)
        self.answer_interpolation = checked_answer_interpolation(answer_interpolation)
        if self._lam_is_low() and self.neighbourhood is None and self.nearest_rules is None:
            # With a neighbourhood (or the nearest rules) only the window's rules weigh in, so a small lam smooths within
            # it (issue 12, twelfth round: friq.yml's Acrobot-v1 and MountainCar-v0 use lam 2 with neighbourhood=1); over
            # every rule it lets the many far rules dominate.
            warnings.warn(
                f"lam={self.lam} is well below the number of antecedents ({self.n_antecedents}, the default): "
                + LOW_LAMBDA_WARNING,
                stacklevel=2,
            )

        if construct and rules is not None:
            raise ValueError("construct=True starts from the corner rules: do not pass rules as well")
        if construct and self.angle_pairs:
            raise ValueError(
                "construct=True inserts rules at observations, not at their angles: use angle_pairs=None with construction "
                "(or wrap the env with sb3_friq.wrappers.CosSinToAngle)"
            )
        self.construct = bool(construct)
        self.rules_inserted = 0  # counters for TensorBoard (not saved)
        self.rules_removed = 0
        self.action_cores = make_action_cores(action_space, action_cores)  # type: ignore[arg-type]
        self._action_core_array = np.asarray(self.action_cores, dtype=np.float64)
        if isinstance(action_space, spaces.Box):
            # The cores as the replay buffer stores Box actions (SB3 rescales them to [-1, 1]), in the buffer's
            # precision, so that a stored core maps back to itself.
            stored = self.scale_action(self._action_core_array.astype(action_space.dtype).reshape(-1, 1))
            self._scaled_action_cores = np.asarray(stored, dtype=np.float64).reshape(-1)
            #: The cores as stored in the buffer (dtype of the action space) and the index of each stored value.
            self.stored_action_cores = np.asarray(stored, dtype=action_space.dtype).reshape(-1)
            self.stored_action_index = {float(v): i for i, v in reversed(list(enumerate(self.stored_action_cores)))}
        rule_points, rule_q = check_rules(rules, self.n_antecedents, self.q_init) if rules is not None else (None, None)
        self.state_cores = make_state_cores(self.state_space, state_cores, rule_points)
        self.cores = (*self.state_cores, self.action_cores)
        self.scaling = scaling
        self.scalings: tuple[Scaling, ...] = make_scalings(scaling, self.cores)
        self.labels = check_labels(labels, self.cores)
        if rule_points is not None:
            rule_points = th.as_tensor(check_rules_fit(rule_points.numpy(), self.cores))

        if rule_points is None:
            if self.construct:
                check_grid_size([2] * len(self.cores))  # the corner rules, before they are allocated
                rule_points = th.cartesian_prod(*(th.tensor([min(c), max(c)], dtype=th.float64) for c in self.cores))
            else:
                check_grid_size([len(cores) for cores in self.cores])  # before the grid is allocated
                rule_points = self._full_grid()
            rule_q = th.full((len(rule_points),), self.q_init, dtype=th.float64)
        self.register_buffer("rule_points", rule_points)
        self.register_buffer("rule_q", rule_q)
        self.register_buffer("action_values", th.tensor(self.action_cores, dtype=th.float64), persistent=False)
        self._refresh()
        if self.neighbourhood is not None and self.engine.grid is None:
            raise ValueError(
                "neighbourhood needs the full grid of rules (in itertools.product order, cores well apart in the vague "
                "environment); this rule base is not one"
            )

    # ------------------------------------------------------------------ the engine
    def _refresh(self) -> None:
        """Rebuild the engine from the rules (after a change of rules, device or a load); drops every memoised plan."""
        self.revision = getattr(self, "revision", 0) + 1  # lets callers tell that cached conclusions are stale
        self.action_values = self.action_values.to(self.rule_points.device)
        device = self.rule_q.device
        self.engine = self.engine_class(
            rule_points=self.rule_points,
            scalings=self.scalings,
            action_values=self.action_values,
            state_cores=self.state_cores,
            lam=self.lam,
            hit_tolerance=self.hit_tolerance,
            neighbourhood=self.neighbourhood,
            nearest_rules=self.nearest_rules,
            backend=five_engine.default_backend(device, getattr(self, "_torch_plans", False)),
            device=device,
            plan_cache_bytes=PLAN_CACHE_BYTES,
            angle_pairs=self.angle_pairs,
        )
        self._rule_key_set: set[tuple[float, ...]] | None = None
        self._answer_engine: FiveEngine | None = None  # built on first use (answer_engine), after each refresh
        self._answer_window_warned = getattr(self, "_answer_window_warned", False)
        # Plain attributes, not properties over module buffers: the learning loop reads them on every step.
        self.plans_use_numpy = self.engine.backend != "torch"
        self._q_array = self.rule_q.numpy() if self.plans_use_numpy else self.rule_q
        if self.neighbourhood is not None and self.engine.grid is None and getattr(self, "_window_acts", False):
            # Rules removed or replaced (remove_rules, set_rules, a reduction): the window needs the full grid, so from now
            # on every conclusion comes from every rule (exact FIVE), which changes the conclusions of the learnt q, unless
            # nearest_rules was asked for to stand in for the window (then nothing to warn about).
            # reduce_rule_base silences this for its candidates and warns once for the rule base it keeps.
            self._window_acts = False
            if self.nearest_rules is None:
                warnings.warn(
                    f"{WINDOW_LOST_WARNING}: these {self.n_rules} rules are not one, so every conclusion now comes from "
                    f"every rule (exact FIVE){self._low_lambda_note()} ({NEAREST_RULES_HINT})",
                    stacklevel=3,
                )
        elif self.neighbourhood is not None and self.engine.grid is not None:
            self._window_acts = True

    @property
    def answer_engine(self) -> FiveEngine:
        """
        The engine of the greedy answers: :attr:`engine` itself without ``answer_interpolation``, else an engine over the
        same rules with those settings, built on first use after each change of the rules (a reduction that replaces
        the rules many times builds it only where it answers).
        """
        if self.answer_interpolation is None:
            return self.engine
        if self._answer_engine is None or self._answer_engine.rule_points is not self.engine.rule_points:
            arguments = self._engine_arguments()
            if all(arguments[key] == value for key, value in self.answer_interpolation.items()):
                self._answer_engine = self.engine  # the same settings as learning: no second engine
                return self.engine
            self._answer_engine = self.engine_class(**{**arguments, **self.answer_interpolation})
            window = self.answer_interpolation.get("neighbourhood", self.neighbourhood)
            if window is not None and self._answer_engine.grid is None and not self._answer_window_warned:
                # As for learning: the window needs the full grid, so the answers come from nearest_rules or every rule.
                self._answer_window_warned = True
                warnings.warn(
                    f"answer_interpolation: {WINDOW_LOST_WARNING}: these {self.n_rules} rules are not one, so the "
                    f"greedy answers come from {'the nearest rules' if self._answer_engine.nearest_rules else 'every rule'}",
                    stacklevel=2,
                )
        return self._answer_engine

    def _lam_is_low(self) -> bool:
        """Whether lam is below half the antecedents, where far rules outweigh near ones over every rule."""
        return self.lam < self.n_antecedents / 2

    def _low_lambda_note(self) -> str:
        """The low-lambda warning's text for a rule base whose window stops acting (empty if lam is not low)."""
        if self._lam_is_low():
            return f", and with lam={self.lam} (below {self.n_antecedents} / 2) {LOW_LAMBDA_WARNING}"
        return ""

    def use_torch_plans(self, enabled: bool = True) -> None:
        """
        Run the engine's torch backend even on the CPU (it always runs on other devices): the online update then
        runs the same tensor code as on a GPU; tests use it to check that the backends agree.

        :param enabled: torch tensors (True) or the CPU default (False: numba kernels, or NumPy without numba)
        """
        self._torch_plans = bool(enabled)
        self._refresh()

    def use_backend(self, backend: str) -> None:
        """
        Choose the engine's backend: ``"numba"`` (compiled kernels, the CPU default where numba is installed),
        ``"numpy"`` (the reference path) or ``"torch"``.

        :param backend: one of :data:`sb3_friq.engine.BACKENDS`
        """
        if backend not in five_engine.BACKENDS:
            raise ValueError(f"backend must be one of {five_engine.BACKENDS}, got {backend!r}")
        self._torch_plans = backend == "torch"
        self._refresh()
        if backend != self.engine.backend and backend != "torch":
            self.engine = self.engine_class(**{**self._engine_arguments(), "backend": backend})
            self.plans_use_numpy = self.engine.backend != "torch"

    def _engine_arguments(self) -> dict[str, Any]:
        engine = self.engine
        return dict(
            rule_points=engine.rule_points, scalings=engine.scalings, action_values=engine.action_values,
            state_cores=engine.state_cores, lam=engine.lam, hit_tolerance=engine.hit_tolerance,
            neighbourhood=engine.neighbourhood, nearest_rules=engine.nearest_rules, backend=engine.backend,
            device=engine.device,
            plan_cache_bytes=engine.plan_cache_bytes, angle_pairs=engine.angle_pairs,
        )  # fmt: skip

    @property
    def _grid(self) -> Any:
        return self.engine.grid

    @property
    def _plan_cache(self) -> dict[bytes, Plan]:
        return self.engine.cache

    @property
    def _plan_cache_bytes(self) -> int:
        return self.engine.cache_bytes

    @property
    def rule_coordinates(self) -> th.Tensor:
        """``[R, m]`` the rules' vague coordinates (section 3)."""
        return self.engine.rule_coordinates

    def _full_grid(self) -> th.Tensor:
        """Every combination of the cores, ``[R, m]``, in ``itertools.product`` order (the action fastest)."""
        return th.cartesian_prod(*(th.tensor(cores, dtype=th.float64) for cores in self.cores)).reshape(-1, self.n_antecedents)

    def __setstate__(self, state: dict[str, Any]) -> None:
        # A copy (copy.deepcopy, pickle) gets its own rule_q: rebind q_array and the engine to it.
        super().__setstate__(state)
        self._refresh()

    def _apply(self, fn: Any, *args: Any, **kwargs: Any) -> FiveRuleBase:
        result = super()._apply(fn, *args, **kwargs)
        self._refresh()
        return result

    #: The entries of the state dict: the rules (``[R, m]`` antecedents, ``[R]`` consequents).
    STATE_KEYS = ("rule_points", "rule_q")

    def checked_state_dict(self, state_dict: Mapping[str, Any], strict: bool = True) -> tuple[th.Tensor, th.Tensor]:
        """
        Validate a state dict (``rule_points`` ``[R, m]``, ``rule_q`` ``[R]``) against this rule base without changing
        anything: shapes, dtypes, finiteness ("don't care" NaN only in state antecedents), consequents within
        ``MAX_MAGNITUDE``, distinct points, and the fit to the cores (:func:`check_rules_fit`).

        :param state_dict: what :meth:`state_dict` gives (a rule base that grew or shrank is fine)
        :param strict: both entries and nothing else; otherwise a missing entry keeps the current one (same size)
        :return: the rules as float64 CPU tensors
        :raises ValueError: naming the problem
        """
        if not isinstance(state_dict, Mapping):
            raise ValueError(f"a rule base's state dict is a mapping with {list(self.STATE_KEYS)}, got {type(state_dict)}")
        unexpected = sorted(str(key) for key in state_dict if key not in self.STATE_KEYS)
        missing = [key for key in self.STATE_KEYS if key not in state_dict]
        if strict and (unexpected or missing):
            raise ValueError(
                f"a rule base's state dict holds exactly {list(self.STATE_KEYS)}; missing {missing}, unexpected {unexpected}"
            )
        values = {}
        for key in self.STATE_KEYS:
            value = state_dict.get(key, getattr(self, key))
            if isinstance(value, th.Tensor):
                value = value.detach().cpu()
            array = np.asarray(value)
            if not (np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)):
                raise ValueError(f"{key} must hold numbers, got dtype {array.dtype}")
            values[key] = array.astype(np.float64)
        points, q = values["rule_points"], values["rule_q"]
        if points.ndim != 2 or points.shape[1] != self.n_antecedents:
            raise ValueError(
                f"rule_points must have shape [R, {self.n_antecedents}] ({self.n_state_dims} state dimensions + the action), "
                f"got {list(points.shape)}"
            )
        if q.shape != (len(points),):
            raise ValueError(f"rule_q must have one consequent per rule point ({len(points)}), got shape {list(q.shape)}")
        checked_points, checked_q = check_rules({"points": points, "q": q}, self.n_antecedents, self.q_init)
        return th.as_tensor(check_rules_fit(checked_points.numpy(), self.cores)), checked_q

    def state_dict(self, *args: Any, **kwargs: Any) -> dict[str, Any]:
        """The rules, and in the state dict's metadata the rule base's :meth:`settings` (checked when it is loaded)."""
        result = super().state_dict(*args, **kwargs)
        prefix = kwargs.get("prefix", args[1] if len(args) > 1 else "")
        metadata = getattr(result, "_metadata", None)
        if metadata is not None:
            metadata.setdefault(prefix[:-1], {})[SETTINGS_KEY] = self.settings()
        return result

    def _check_saved_settings(self, saved: Any) -> None:
        if saved is None:
            return  # a state dict without metadata (sb3_friq 0.1, or built by hand): the other checks apply
        differ = settings_differences(saved, self.settings())
        if differ:
            raise ValueError(
                f"these rules belong to a rule base with other {', '.join(differ)} than this one: every number would mean "
                "something else here (load the model they belong to, or move rules deliberately with set_rules)"
            )

    def load_state_dict(self, state_dict: Mapping[str, Any], strict: bool = True, assign: bool = False) -> Any:
        """
        Load rules saved by :meth:`state_dict`, of any size, all or nothing: everything is checked
        (:meth:`checked_state_dict`) before any rule changes, so a refused state dict leaves the rule base as it was.

        :param state_dict: ``rule_points`` and ``rule_q``
        :param strict: both entries and nothing else
        :param assign: unused (the rules are always copied onto the rule base's device)
        :return: the missing and unexpected keys, as torch's ``load_state_dict`` returns them
        """
        metadata = getattr(state_dict, "_metadata", None)
        self._check_saved_settings(metadata.get("", {}).get(SETTINGS_KEY) if isinstance(metadata, Mapping) else None)
        points, q = self.checked_state_dict(state_dict, strict)
        self.set_rules(points, q)
        missing = [key for key in self.STATE_KEYS if key not in state_dict]
        unexpected = [str(key) for key in state_dict if key not in self.STATE_KEYS]
        return IncompatibleKeys(missing, unexpected)

    def _load_from_state_dict(
        self,
        state_dict: dict[str, Any],
        prefix: str,
        local_metadata: dict[str, Any],
        strict: bool,
        missing_keys: list[str],
        unexpected_keys: list[str],
        error_msgs: list[str],
    ) -> None:
        # The rule base inside another module's state dict: checked as a whole before anything changes, any size.
        own = {key[len(prefix) :]: value for key, value in state_dict.items() if key.startswith(prefix)}
        missing_keys.extend(prefix + key for key in self.STATE_KEYS if key not in own)
        unexpected_keys.extend(prefix + key for key in own if key not in self.STATE_KEYS and "." not in key)
        self._check_saved_settings(local_metadata.get(SETTINGS_KEY) if isinstance(local_metadata, Mapping) else None)
        points, q = self.checked_state_dict({key: own[key] for key in self.STATE_KEYS if key in own}, strict=False)
        self.set_rules(points, q)

    # ------------------------------------------------------------------ changing the rules
    def set_rules(self, points: th.Tensor, q: th.Tensor) -> None:
        """
        Replace the whole rule base (used by construction and reduction).

        :param points: ``[R, m]`` antecedent values
        :param q: ``[R]`` consequents
        """
        checked_points, checked_q = check_rules(
            {"points": th.as_tensor(points).cpu(), "q": th.as_tensor(q).cpu()}, self.n_antecedents, self.q_init
        )
        checked_points = th.as_tensor(check_rules_fit(checked_points.numpy(), self.cores))
        device = self.rule_q.device
        unchanged = (
            hasattr(self, "rule_q")
            and th.equal(checked_points, self.rule_points.cpu())
            and th.equal(checked_q, self.rule_q.cpu().to(checked_q.dtype))
        )
        self.rule_points = checked_points.to(device)
        self.rule_q = checked_q.to(device)
        # Counts every replacement of the rules (not device or backend moves): per-rule state kept elsewhere (FRIQ's
        # traces and visit counts, the target copy, the averaging window) belongs to the rules it was built on, and
        # starts afresh after a change. The very same rules (remove_rules([]), a reduction that kept nothing) are none.
        if not unchanged:
            self.rule_changes = getattr(self, "rule_changes", 0) + 1
        self._refresh()

    def insert_rules(self, points: np.ndarray | th.Tensor, q: np.ndarray | th.Tensor | float) -> None:
        """
        Add rules (incremental construction); every other rule keeps its consequent.

        :param points: ``[K, m]`` (or one ``[m]``) antecedent values, NaN for a "don't care" state antecedent
        :param q: ``[K]`` consequents (or one number for all)
        :raises ValueError: when a rule already sits at one of the points
        """
        new_points = np.atleast_2d(np.asarray(points, dtype=np.float64))
        if new_points.ndim != 2 or new_points.shape[1] != self.n_antecedents:
            raise ValueError(
                f"insert_rules needs points of shape [K, {self.n_antecedents}] (the {self.n_state_dims} state antecedents and "
                f"the action), got shape {np.shape(points)}"
            )
        q_array = np.asarray(q, dtype=np.float64)
        if q_array.ndim > 1 or (q_array.ndim == 1 and len(q_array) != len(new_points)):
            raise ValueError(
                f"insert_rules needs one consequent per point ({len(new_points)}) or one for all, got shape {q_array.shape}"
            )
        new_q = np.broadcast_to(q_array, (len(new_points),))
        # Put values within 1e-9 of a bound or an action core on it first, as set_rules would: a rule 1e-12 off an
        # existing one is that rule.
        new_points = check_rules_fit(new_points, self.cores)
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
        Remove rules (reduction); the others keep their consequents and their order. FRIQ's per-rule learning state
        (traces, visit counts, the target copy, the averaging window) starts afresh after a removal, as after any
        change of the rules; removing nothing changes nothing.

        :param indices: 0-based rule indices
        :raises ValueError: for an index out of range or when no rule would be left
        """
        given = np.asarray(indices.cpu() if isinstance(indices, th.Tensor) else indices)
        if given.dtype == bool:
            raise ValueError("remove_rules takes rule indices, not a boolean mask: pass np.flatnonzero(mask)")
        whole = np.issubdtype(given.dtype, np.integer) or (
            np.issubdtype(given.dtype, np.floating) and bool(np.all(np.isfinite(given) & (given == np.round(given))))
        )
        if not whole:
            raise ValueError(f"remove_rules takes integer rule indices (0-based), got {given.tolist()}")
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

    @property
    def q_array(self) -> np.ndarray | th.Tensor:
        """``rule_q`` as the engine's array type: a NumPy view of the same memory on the CPU, else the tensor."""
        return self._q_array

    # ------------------------------------------------------------------ inference (all through the engine)
    def observation_states(self, obs: PyTorchObs | np.ndarray | Sequence[float]) -> np.ndarray:
        """
        The states the rules see: the observations themselves, or with ``angle_pairs`` each pair's angle in the place of
        its cosine, checked (shape, NaN) and snapped to the cores at the observations' precision as every conclusion
        snaps them.

        :param obs: ``[B, D]`` observations or one ``[D]``
        :return: ``[B, N]`` float64 NumPy
        """
        return self.engine.check_states(obs)

    def action_weight_plans(self, states: Any) -> list[Plan]:
        """
        The plans (weights of every action core) of observations, memoised per observation value by the engine.

        :param states: ``[B, N]`` observations (NumPy array, list or tensor)
        :return: one plan per observation
        """
        return self.engine.plans(states)

    def q_values(self, obs: PyTorchObs | np.ndarray | Sequence[float]) -> th.Tensor:
        """
        ``Q~(s, A_u)`` for every action core (9), through the same plans (so the same numbers, bit for bit) as the
        learning loop's: on a full grid an observation on a grid point costs ``O(U)``.

        :param obs: ``[B, N]`` observations or one ``[N]``: NumPy array, list or tensor
        :return: ``[B, U]`` float64, on the rules' device
        """
        values = self.engine.q_values(obs, self._q_array)
        return th.as_tensor(values, device=self.rule_q.device)

    def all_action_weights(self, obs: PyTorchObs | np.ndarray) -> tuple[th.Tensor, th.Tensor]:
        """
        Normalised weights (9)/(10) of every rule for every ``(s, A_u)``, from the plans.

        :param obs: ``[B, N]`` observations
        :return: ``[B, U, R]`` weights and ``[B, U]`` exact-hit flags
        """
        plans = self.engine.plans(obs)
        weights = np.stack([[plan.dense_weights(u, self.n_rules) for u in range(self.n_actions)] for plan in plans])
        hits = np.stack([np.asarray(plan.hits.cpu() if isinstance(plan.hits, th.Tensor) else plan.hits) for plan in plans])
        device = self.rule_q.device
        return th.as_tensor(weights.reshape(len(plans), self.n_actions, self.n_rules), device=device), th.as_tensor(
            hits, device=device
        )

    def update_weights(self, obs: PyTorchObs | np.ndarray, action_index: Any) -> tuple[th.Tensor, th.Tensor]:
        """
        The update weights ``dQ~(s, a)/dq_k`` (10) and whether each pair was an exact hit.

        :param obs: ``[B, N]`` observations
        :param action_index: ``[B]`` indices into the action cores
        :return: ``[B, R]`` weights and ``[B]`` exact-hit flags
        """
        weights, hits = self._dense_weights(self.engine, obs, action_index)
        device = self.rule_q.device
        return th.as_tensor(weights, device=device), th.as_tensor(hits, device=device)

    def _dense_weights(
        self, engine: FiveEngine, obs: PyTorchObs | np.ndarray, action_index: Any
    ) -> tuple[np.ndarray, np.ndarray]:
        """``engine``'s ``[B, R]`` weights (10) of every rule for ``(s, A_a)`` and its ``[B]`` exact-hit flags."""
        plans = engine.plans(obs)
        indices = self._check_action_indices(action_index, len(plans))
        weights = np.stack([plan.dense_weights(a, self.n_rules) for plan, a in zip(plans, indices)]).reshape(-1, self.n_rules)
        return weights, np.array([bool(plan.hits[a]) for plan, a in zip(plans, indices)], dtype=bool)

    def rule_weights(self, obs: PyTorchObs | np.ndarray, action_index: Any) -> th.Tensor:
        """
        The normalised update weights (10) of every rule for ``(s, A_a)``: 1 for the hit rule on an exact hit.

        :param obs: ``[B, N]`` observations
        :param action_index: ``[B]`` indices into the action cores
        :return: ``[B, R]``, each row non-negative and summing to 1
        """
        return self.update_weights(obs, action_index)[0]

    def answer_rule_weights(self, obs: PyTorchObs | np.ndarray, action_index: Any) -> th.Tensor:
        """
        The normalised weights (10) of every rule in the greedy answers' conclusion for ``(s, A_a)``: :meth:`rule_weights`
        without ``answer_interpolation``, else the weights under it (how much :meth:`answer_q_values` leans on each rule).

        :param obs: ``[B, N]`` observations
        :param action_index: ``[B]`` indices into the action cores
        :return: ``[B, R]``, each row non-negative and summing to 1
        """
        return th.as_tensor(self._dense_weights(self.answer_engine, obs, action_index)[0], device=self.rule_q.device)

    def _check_action_indices(self, action_index: Any, batch: int) -> list[int]:
        given = np.asarray(action_index.cpu() if isinstance(action_index, th.Tensor) else action_index).reshape(-1)
        integral_floats = np.issubdtype(given.dtype, np.floating) and bool(np.all(given == np.round(given)))
        whole = np.issubdtype(given.dtype, np.integer) or integral_floats
        if given.dtype == bool or not whole:
            raise ValueError(f"action indices must be integers in [0, {self.n_actions}), got {given.tolist()}")
        indices = given.astype(np.int64)
        if len(indices) == 1 and batch > 1:
            indices = np.repeat(indices, batch)
        if len(indices) != batch:
            raise ValueError(f"need one action index per observation ({batch}), got {len(indices)}")
        if len(indices) and (indices.min() < 0 or indices.max() >= self.n_actions):
            raise ValueError(f"action indices must be in [0, {self.n_actions}), got {indices.tolist()}")
        return indices.tolist()

    def set_training_mode(self, mode: bool) -> None:
        # A rule base has no dropout or batch norm: only the flag (SB3 calls this around every rollout and update,
        # and torch's recursive Module.train costs more than a FRIQ step on a small rule base).
        self.__dict__["training"] = mode  # not Module.__setattr__, which looks for parameters and buffers first

    def greedy_indices(self, obs: PyTorchObs | np.ndarray) -> np.ndarray:
        """
        Greedy action-core indices, the first maximum on ties (section 5): as the learning loop chooses them, or under
        ``answer_interpolation`` where it is set (the answers of ``predict``).
        """
        return self.answer_engine.greedy_indices(obs, self._q_array)

    def answer_q_values(self, obs: PyTorchObs | np.ndarray | Sequence[float]) -> th.Tensor:
        """
        The values behind the greedy answers, ``Q~(s, A_u)`` for every action core: :meth:`q_values` without
        ``answer_interpolation``, else the learnt consequents under it.

        :param obs: ``[B, N]`` observations or one ``[N]``
        :return: ``[B, U]`` float64, on the rules' device
        """
        return th.as_tensor(self.answer_engine.q_values(obs, self._q_array), device=self.rule_q.device)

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
        # Greedy over the action cores, the first maximum on ties (section 5), as the learning loop chooses; the values are
        # the answer engine's (answer_interpolation), which is the learning engine unless that is set.
        index = th.as_tensor(self.greedy_indices(observation), device=self.rule_q.device)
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
        :param action: an environment action (Discrete: the action; Box: an action core, in float64 or in the action
            space's dtype as ``predict`` gives it, or any other value within the bounds, used as it is: exact FIVE over
            every rule, with a warning where the rule base has a window or ``nearest_rules``)
        :param threshold: smallest weight to report
        :return: dicts with ``rule``, ``weight``, ``q``, ``antecedents`` (and ``labels``)
        """
        state = self.engine.check_states(obs)
        if state.shape[0] != 1 or np.ndim(obs) not in (1, 2) or (np.ndim(obs) == 2 and np.shape(obs)[0] != 1):
            raise ValueError(f"explain takes one observation of shape [{self.n_observation_dims}], got shape {np.shape(obs)}")
        if not (isinstance(threshold, int | float | np.integer | np.floating) and math.isfinite(threshold)):
            raise ValueError(f"threshold must be a finite number, got {threshold!r}")
        core = self._explained_action_core(action)
        if core is not None:
            plan = self.engine.plans(obs)[0]  # observations, as every plan (state holds the angles of angle_pairs)
            weights_np = plan.dense_weights(core, self.n_rules)
        else:  # a Box action between the cores: FIVE from scratch at that action value
            value = th.as_tensor(np.asarray(action, dtype=np.float64).reshape(1), device=self.rule_q.device)
            with th.no_grad():
                weights, _ = self.engine.pair_weights(th.as_tensor(state, device=self.rule_q.device), value)
            weights_np = weights[0].cpu().numpy()
        points, q = self.rule_points.cpu().numpy(), self.rule_q.cpu().numpy()
        rows = []
        for k in np.nonzero(weights_np > threshold)[0]:
            row = self._rule_row(int(k), points, q)
            row["weight"] = float(weights_np[k])
            rows.append(row)
        return rows

    def _explained_action_core(self, action: Any) -> int | None:
        """The action-core index of an action to explain (``None``: a Box value between the cores)."""
        value = np.asarray(action.cpu() if isinstance(action, th.Tensor) else action)
        if value.size != 1 or not (np.issubdtype(value.dtype, np.number) and not np.issubdtype(value.dtype, np.bool_)):
            raise ValueError(f"explain needs one action (a number), got {action!r}")
        number = float(value.reshape(-1)[0])
        if isinstance(self.action_space, spaces.Discrete):
            start, n = int(self.action_space.start), int(self.action_space.n)
            if number != round(number) or not start <= number < start + n:
                raise ValueError(f"action must be one of the Discrete actions {start}..{start + n - 1}, got {action!r}")
            return int(number) - start
        low, high = float(self.action_space.low[0]), float(self.action_space.high[0])
        if not (math.isfinite(number) and low <= number <= high):
            raise ValueError(f"action must be a finite value within the action bounds [{low}, {high}], got {action!r}")
        # A core as the agent gives it (predict returns the cores in the action space's dtype, float32 1.6 is not 1.6).
        dtype = self.action_space.dtype
        own_precision = self._action_core_array.astype(dtype) == np.asarray(number).astype(dtype)
        matches = np.nonzero((self._action_core_array == number) | own_precision)[0]
        if len(matches):
            return int(matches[0])
        if self.neighbourhood is not None or self.nearest_rules is not None:
            warnings.warn(
                f"explain: the action {number!r} lies between the action cores, where the conclusion comes from exact FIVE "
                "over every rule (the neighbourhood window and nearest_rules work on the action cores, which are the only "
                "actions FRIQ takes)",
                stacklevel=3,
            )
        return None

    # ------------------------------------------------------------------ policy files
    def settings(self) -> dict[str, Any]:
        """
        What two rule bases must share for rules to move between them (plain JSON values): the class, the cores, the
        scaling, lambda, the labels, the hit tolerance, the neighbourhood, construction and the nearest rules. FRIQ saves
        it with every model, and ``set_parameters`` / ``load`` compare it with the rule base they fill.
        """
        settings = dict(
            policy=type(self).__name__, state_cores=self.state_cores, action_cores=self.action_cores,
            scaling=self.scaling, lam=self.lam, labels=self.labels, hit_tolerance=self.hit_tolerance,
            neighbourhood=self.neighbourhood, construct=self.construct, nearest_rules=self.nearest_rules,
        )  # fmt: skip
        if self.angle_pairs:  # only then: files saved before angle_pairs existed compare equal without it
            settings["angle_pairs"] = [list(pair) for pair in self.angle_pairs]
        return plain(settings, "the rule base's settings")

    def save(self, path: str | pathlib.Path) -> None:  # type: ignore[override]
        """
        Save the policy alone, pickle-free (:meth:`load` reads it without running code) and atomically (a failed save
        leaves any earlier file at ``path`` as it was): a torch file of the rules' tensors and the constructor's
        settings as JSON, the spaces included.

        :param path: the file (no suffix is added)
        """
        description = {
            name: encode_space(value) if name in ("observation_space", "action_space") else plain(value, name)
            for name, value in self._get_constructor_parameters().items()
        }
        payload = {
            "format": POLICY_FILE_FORMAT,
            "version": POLICY_FILE_VERSION,
            "policy": type(self).__name__,
            "data": json.dumps(description),
            "state_dict": {key: value.detach().cpu().clone() for key, value in self.state_dict().items()},
        }
        atomic_save(path, lambda file: th.save(payload, file), default_suffix=None)

    @classmethod
    def load(cls, path: str | pathlib.Path, device: th.device | str = "auto", trusted: bool = False) -> FiveRuleBase:  # type: ignore[override]
        """
        Load a policy saved by :meth:`save`, without running code: only tensors, numbers and strings are unpickled
        (torch's ``weights_only``). Files holding other pickled objects (SB3's ``BasePolicy.save`` format, as sb3_friq
        0.1 wrote it) are refused unless ``trusted=True``.

        :param path: the file
        :param device: where the rules go
        :param trusted: also read files with pickled objects (it can run code: only for files you trust)
        :return: the policy, its rules checked as :meth:`load_state_dict` checks them
        """
        try:
            saved = th.load(path, map_location="cpu", weights_only=True)
        except pickle.UnpicklingError as error:
            if not trusted and not pickles_python_objects(path):
                damaged = f"{str(path)!r} is not a policy file saved by {cls.__name__}.save (damaged: {error})"
                raise ValueError(damaged) from error
            if not trusted:
                raise UnsafeModelError(
                    f"{str(path)!r} holds pickled Python objects (SB3's policy format, as sb3_friq 0.1 saved it): loading "
                    "it could run code, so FRIQ does not by default. Pass trusted=True only if you trust the file, then "
                    "save it again to get the pickle-free format"
                ) from error
            try:
                saved = th.load(path, map_location="cpu", weights_only=False)
            except Exception as trusted_error:  # damaged after all: a handler's error escapes the clauses below
                raise ValueError(
                    f"{str(path)!r} is not a policy file saved by {cls.__name__}.save: {trusted_error}"
                ) from trusted_error
        except FileNotFoundError:
            raise
        except Exception as error:
            raise ValueError(f"{str(path)!r} is not a policy file saved by {cls.__name__}.save: {error}") from error
        if not isinstance(saved, dict) or "state_dict" not in saved or "data" not in saved:
            raise ValueError(f"{str(path)!r} is not a policy file saved by {cls.__name__}.save")
        if saved.get("format") == POLICY_FILE_FORMAT:
            if saved.get("policy") != cls.__name__:
                raise ValueError(f"{str(path)!r} holds a {saved.get('policy')!r} policy: load it with that class's load()")
            try:
                data = json.loads(saved["data"])
                for name in ("observation_space", "action_space"):
                    data[name] = decode_space(data[name])
            except (TypeError, KeyError, ValueError) as error:
                raise ValueError(f"{str(path)!r} has unreadable policy settings: {error}") from error
        else:
            data = dict(saved["data"])  # trusted SB3-format file
        policy = cls(**data)
        policy.load_state_dict(saved["state_dict"])
        return policy.to(get_device(device))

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
            nearest_rules=self.nearest_rules,
            answer_interpolation=self.answer_interpolation,
            angle_pairs=[list(pair) for pair in self.angle_pairs] or None,
        )
        # The rules themselves travel in the state dict, which resizes on load (see _load_from_state_dict).
        return data


class TakagiSugenoRuleBase(FiveRuleBase):
    """
    The paper's baseline, FQ-learning with a 0-order Takagi-Sugeno model (paper (3)-(5), ``docs/method.md`` section 1):
    ``Q~(s, a) = sum over the full grid of prod_n mu_n(s_n) * mu_u(a) * q``, and the update weight of a rule is that
    product (:class:`~sb3_friq.engine.TakagiSugenoEngine`). Ruspini triangular memberships on the cores; the rule base
    is always the full grid, so there is no ``scaling``, ``lam``, ``rules``, ``construct``, ``neighbourhood`` or
    ``nearest_rules``.
    ``set_rules`` takes new consequents for the same grid points (other points are refused).

    :param observation_space: flat ``Box``
    :param action_space: ``Discrete(n)`` or ``Box`` of shape ``(1,)``
    :param lr_schedule: unused, accepted for SB3
    :param state_cores: as :class:`FiveRuleBase`
    :param action_cores: as :class:`FiveRuleBase`
    :param q_init: initial consequent of every rule
    :param labels: optional linguistic labels
    """

    engine_class = TakagiSugenoEngine

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule | None = None,
        state_cores: Sequence[Sequence[float]] | int | None = None,
        action_cores: Sequence[float] | None = None,
        q_init: float = 0.0,
        labels: Sequence[Sequence[str]] | None = None,
        **kwargs: Any,
    ) -> None:
        for name in ("rules", "construct", "neighbourhood", "nearest_rules", "answer_interpolation"):
            if kwargs.pop(name, None) not in (None, False):
                raise ValueError(
                    f"TakagiSugenoRuleBase takes no {name}: membership products need the full grid of rules "
                    "(use FiveRuleBase for sparse, constructed or windowed rule bases)"
                )
        ignored = [name for name in ("scaling", "lam", "hit_tolerance") if kwargs.pop(name, None) not in (None, "ruspini")]
        if ignored:
            warnings.warn(
                f"TakagiSugenoRuleBase ignores {', '.join(ignored)}: membership products have no vague environment "
                "or Shepard power",
                stacklevel=2,
            )
        super().__init__(
            observation_space, action_space, lr_schedule, state_cores=state_cores, action_cores=action_cores,
            q_init=q_init, labels=labels, **kwargs,
        )  # fmt: skip

    def set_rules(self, points: th.Tensor, q: th.Tensor) -> None:
        if not th.equal(th.as_tensor(points, dtype=th.float64).cpu(), self._full_grid()):
            raise ValueError(
                "TakagiSugenoRuleBase keeps the full grid: set_rules takes new consequents for the same grid points, "
                "rules cannot be inserted, removed or moved"
            )
        super().set_rules(points, q)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        for name in ("scaling", "lam", "hit_tolerance", "neighbourhood", "construct", "nearest_rules", "answer_interpolation"):
            data.pop(name, None)
        return data


ruspini_memberships = five_engine.ruspini_memberships
