"""
Checks of what a FRIQ model file holds, before and after the model is rebuilt from it (``FRIQ.load``,
``FRIQ.set_parameters``): a file is outside FRIQ's control, so nothing in it is trusted to be well-formed. Every problem
is a ``ValueError`` naming the entry; nothing is changed when a check fails.
"""

from __future__ import annotations

import inspect
import math
from collections import deque
from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_friq.construction import RulePlaces
from sb3_friq.hyperparameters import HYPERPARAMETERS, check_hyperparameters, is_integral, is_real
from sb3_friq.persistence import plain
from sb3_friq.policies import SETTINGS_KEY, FiveRuleBase, check_action_space, check_observation_space

#: Counters of a saved model (integers >= 0).
_COUNTERS = (
    "num_timesteps", "_total_timesteps", "_num_timesteps_at_start", "_episode_num", "_n_updates", "_positions_written",
    "_positions_trained", "_hit_count", "_stat_count", "_episodes_logged", "verbose",
)  # fmt: skip
#: The settings :meth:`FiveRuleBase.settings` reports, as older files' ``policy_kwargs`` hold them.
_SETTING_NAMES = (
    "state_cores", "action_cores", "scaling", "lam", "labels", "hit_tolerance", "neighbourhood", "construct", "nearest_rules",
)  # fmt: skip


def _fail(name: str, problem: str) -> None:
    raise ValueError(f"{name}: {problem}; the file is damaged or was not written by FRIQ")


def check_model_data(
    algorithm: type, data: dict[str, Any], overridden: set[str], name: str = "the model file"
) -> dict[str, Any]:
    """
    Check the ``data`` entry of a model file before a model is built from it.

    :param algorithm: the algorithm class loading it (``FRIQ``)
    :param data: the decoded entry
    :param overridden: names the caller replaces (``custom_objects``, keyword arguments): not checked here
    :param name: how to name the file in errors
    :return: the data, hyperparameters as Python values
    """
    for key in ("policy_class", "observation_space", "action_space"):
        if key not in data:
            _fail(name, f"the model data has no {key!r}")
    for key in data:
        if key in overridden:
            continue
        if not isinstance(key, str) or not key.isidentifier():
            _fail(name, f"the model data has the entry {key!r}, which is no attribute name")
        attribute = inspect.getattr_static(algorithm, key, None)
        if callable(attribute) or isinstance(attribute, property | classmethod | staticmethod):
            _fail(name, f"the model data's entry {key!r} would replace the method or property {algorithm.__name__}.{key}")
    policy_class = data["policy_class"]
    if isinstance(policy_class, str):
        policy_class = getattr(algorithm, "policy_aliases", {}).get(policy_class, policy_class)
    if not (isinstance(policy_class, type) and issubclass(policy_class, FiveRuleBase)):
        _fail(name, f"the policy class is {policy_class!r}, not a FiveRuleBase")
    checked = dict(data, policy_class=policy_class)
    for key, check in (("observation_space", check_observation_space), ("action_space", check_action_space)):
        if key not in overridden:
            if not isinstance(data[key], spaces.Space):
                _fail(name, f"the {key} is {data[key]!r}, not a Gymnasium space")
            try:
                check(data[key])
            except ValueError as error:
                raise ValueError(f"{name}: {error}") from error
    policy_kwargs = data.get("policy_kwargs", {})
    if "policy_kwargs" not in overridden and not isinstance(policy_kwargs, dict):
        _fail(name, f"policy_kwargs is {policy_kwargs!r}, not a dict")
    own = {key: value for key, value in data.items() if key in HYPERPARAMETERS and key not in overridden}
    try:
        checked.update(check_hyperparameters(own))
    except ValueError as error:
        raise ValueError(f"{name}: {error}") from error
    learning_rate = checked.get("learning_rate")
    if callable(learning_rate) and "learning_rate" not in overridden:
        for progress in (1.0, 0.0):
            try:
                value = float(learning_rate(progress))
            except Exception as error:
                raise ValueError(f"{name}: the learning-rate schedule fails at progress {progress}: {error!r}") from error
            if not 0.0 <= value <= 1.0:
                _fail(name, f"the learning-rate schedule gives alpha = {value} at progress {progress}, outside [0, 1]")
    for key in _COUNTERS:
        if key in data and key not in overridden and not (is_integral(data[key]) and int(data[key]) >= 0):
            _fail(name, f"{key} is {data[key]!r}, not an integer >= 0")
    for key in _COUNTERS:
        if key in checked and key not in overridden:
            checked[key] = int(checked[key])
    if "n_envs" in data and "n_envs" not in overridden and not (is_integral(data["n_envs"]) and int(data["n_envs"]) >= 1):
        _fail(name, f"n_envs is {data['n_envs']!r}, not an integer >= 1")
    if checked.get("_positions_trained", 0) > checked.get("_positions_written", 0):
        _fail(name, "more replay-buffer positions are marked as learnt than were written")
    for key, low, high in (("exploration_rate", 0.0, 1.0), ("_current_progress_remaining", -math.inf, math.inf)):
        if key in data and key not in overridden and not (is_real(data[key]) and low <= float(data[key]) <= high):
            _fail(name, f"{key} is {data[key]!r}")
    if "_td_abs_sum" in data and "_td_abs_sum" not in overridden and not (is_real(data["_td_abs_sum"])):
        _fail(name, f"_td_abs_sum is {data['_td_abs_sum']!r}")
    for key in ("tensorboard_log",):
        if data.get(key) is not None and key not in overridden and not isinstance(data[key], str):
            _fail(name, f"{key} is {data[key]!r}, not a path")
    for key in ("ep_info_buffer", "ep_success_buffer"):
        if data.get(key) is not None and key not in overridden and not isinstance(data[key], deque):
            _fail(name, f"{key} is {type(data[key]).__name__}, not a deque")
    for key in ("_last_obs", "_last_original_obs", "_last_episode_starts"):
        value = data.get(key)
        if value is not None and key not in overridden:
            if not isinstance(value, np.ndarray) or value.dtype.kind not in "biuf":
                _fail(name, f"{key} is {type(value).__name__}, not an array of numbers")
            if not np.isfinite(value.astype(np.float64)).all():
                _fail(name, f"{key} holds NaN or inf")
    rng_state = data.get("_saved_rng_state")
    if rng_state is not None and "_saved_rng_state" not in overridden:
        try:
            np.random.RandomState().set_state(rng_state)
        except Exception as error:
            raise ValueError(f"{name}: the saved random state is unusable ({error}); the file is damaged") from error
    places = data.get("rule_places")
    if places is not None and "rule_places" not in overridden and not isinstance(places, RulePlaces):
        _fail(name, f"rule_places is {type(places).__name__}, not RulePlaces")
    return checked


def check_loaded_model(model: Any, data: Mapping[str, Any], overridden: set[str], name: str = "the model file") -> None:
    """
    Check a model rebuilt from a file against what the file says: the construction places and the last observations
    (the rules were checked by :meth:`FiveRuleBase.load_state_dict`, with the settings they were saved with).

    :param model: the rebuilt ``FRIQ`` model, rules loaded
    :param data: the file's checked data
    :param overridden: names the caller replaced
    :param name: how to name the file in errors
    """
    policy: FiveRuleBase = model.policy
    places = model.rule_places
    if "rule_places" not in overridden and places is not None:
        m = policy.n_antecedents
        try:
            lists = [np.asarray(p, dtype=np.float64) for p in places.places]
            divisions = np.asarray(places.min_division, dtype=np.float64)
            valid = (
                len(lists) == m
                and divisions.shape == (m,)
                and bool(np.all(divisions > 0))
                and all(p.ndim == 1 and len(p) >= 2 and np.isfinite(p).all() and np.all(np.diff(p) > 0) for p in lists)
                and all(np.isclose(p[0], cores[0]) and np.isclose(p[-1], cores[-1]) for p, cores in zip(lists, policy.cores))
            )
        except (AttributeError, TypeError, ValueError):
            valid = False
        if not valid:
            _fail(name, "the construction places (rule_places) do not fit the rule base's cores")
    # Visit counts (alpha_half_visits) divide every later step: finite, non-negative, one per rule (or none yet).
    visits = getattr(model, "rule_visits", None)
    if "rule_visits" not in overridden and visits is not None:
        try:
            counts = visits.cpu().numpy() if hasattr(visits, "cpu") else np.asarray(visits, dtype=np.float64)
            valid = counts.shape == (policy.n_rules,) and bool(np.isfinite(counts).all()) and bool((counts >= 0).all())
        except (AttributeError, TypeError, ValueError):
            valid = False
        if not valid:
            _fail(name, "the visit counts (rule_visits) are not one finite, non-negative number per rule")
        model.rule_visits = np.asarray(counts, dtype=np.float64)  # the checked values (a file may hold a list)
    # Eligibility traces (trace_decay) scale every later step of their env: finite, one per rule, for each env (a
    # different number of envs than saved starts from empty traces).
    traces = getattr(model, "_traces", None)
    if "_traces" not in overridden and traces is not None:
        try:
            arrays = [
                trace.cpu().numpy() if hasattr(trace, "cpu") else np.asarray(trace, dtype=np.float64) for trace in traces
            ]
            valid = isinstance(traces, list) and all(
                a.shape == (policy.n_rules,) and bool(np.isfinite(a).all()) for a in arrays
            )
        except (AttributeError, TypeError, ValueError):
            valid = False
        if not valid:
            _fail(name, "the eligibility traces (_traces) are not one finite number per rule for each env")
        model._traces = [np.asarray(a, dtype=np.float64) for a in arrays]  # the checked values (a file may hold lists)
    # The target rule base's consequents (target_update_interval) are the bootstrap values of later updates.
    target = getattr(model, "_target_q", None)
    if "_target_q" not in overridden and target is not None:
        try:
            values = target.cpu().numpy() if hasattr(target, "cpu") else np.asarray(target, dtype=np.float64)
            valid = values.shape == (policy.n_rules,) and bool(np.isfinite(values).all())
        except (AttributeError, TypeError, ValueError):
            valid = False
        if not valid:
            _fail(name, "the target rule base (_target_q) is not one finite consequent per rule")
        model._target_q = np.asarray(values, dtype=np.float64)
    # A save inside the averaging window: the consequents a continued learn() goes on from, the window's sum and count.
    resume = getattr(model, "_resume_q", None)
    if "_resume_q" not in overridden and resume is not None:
        average_sum = getattr(model, "_resume_average_sum", None)
        count = getattr(model, "_resume_average_count", 0)
        try:
            arrays = [np.asarray(a, dtype=np.float64) for a in (resume, average_sum)]
            valid = (
                all(a.shape == (policy.n_rules,) and bool(np.isfinite(a).all()) for a in arrays)
                and isinstance(count, int | np.integer)
                and int(count) >= 1
            )
        except (TypeError, ValueError):
            valid = False
        if not valid:
            problem = "the averaging window saved with it (_resume_q, _resume_average_sum, _resume_average_count)"
            _fail(name, f"{problem} does not fit the rules")
        model._resume_q, model._resume_average_sum, model._resume_average_count = arrays[0], arrays[1], int(count)
    # The last observations are used only when learning continues without a reset (force_reset=False).
    for key in ("_last_obs", "_last_original_obs") if getattr(model, "_last_obs", None) is not None else ():
        value = getattr(model, key, None)
        if value is not None and key not in overridden and value.shape != (model.n_envs, policy.n_observation_dims):
            _fail(name, f"{key} has shape {value.shape}, not ({model.n_envs}, {policy.n_observation_dims})")


def check_same_rule_base(
    policy_kwargs: Mapping[str, Any],
    data: Mapping[str, Any],
    params: Mapping[str, Any],
    observation_space: Any,
    action_space: Any,
) -> None:
    """
    For ``set_parameters(path)``: the file's rules must come from a model with the same spaces; a file of sb3_friq 0.1,
    whose state dict carries no rule-base settings, must also have the same ``policy_kwargs`` settings (newer files are
    checked by :meth:`FiveRuleBase.load_state_dict` itself).

    :param policy_kwargs: the model's ``policy_kwargs``
    :param data: the file's data (``observation_space``, ``action_space``, ``policy_kwargs``)
    :param params: the file's state dicts
    :param observation_space: the model's
    :param action_space: the model's
    """
    for key, own in (("observation_space", observation_space), ("action_space", action_space)):
        if key in data and data[key] != own:
            raise ValueError(f"the file's {key} {data[key]} differs from the model's {own}: use FRIQ.load for that model")
    metadata = getattr(params.get("policy"), "_metadata", None)
    if isinstance(metadata, Mapping) and SETTINGS_KEY in metadata.get("", {}):
        return
    kwargs = data.get("policy_kwargs") or {}
    names = [key for key in _SETTING_NAMES if key in kwargs or key in policy_kwargs]
    differ = [key for key in names if plain(kwargs.get(key), key) != plain(policy_kwargs.get(key), key)]
    if differ:
        raise ValueError(
            f"the file's rules belong to a rule base with other {', '.join(differ)} than this model's: set_parameters only "
            "takes rules of the same rule base (use FRIQ.load to get the saved model as it was)"
        )
