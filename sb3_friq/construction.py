"""
Incremental construction of a rule base during learning (docs/method.md section 6, after the authors' FRIRL framework).

Learning starts from the ``2^m`` corner rules. After each transition FRIQ computes
``Qdiff = alpha * (target - Q~(s, a))``; a large ``Qdiff`` inserts a rule at the observed point (snapped to the
"possible places" of each dimension, see :class:`RulePlaces`) with ``q = Q~(s, a) + Qdiff``; otherwise the rules
whose weight exceeds a threshold are updated. :class:`StopOnRuleBaseConvergence` stops learning once the rule base
has settled. The update itself is :func:`construction_updates`, which ``FRIQ.train`` calls.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_friq.policies import rule_keys


def corner_points(cores: Sequence[Sequence[float]]) -> np.ndarray:
    """
    The ``2^m`` corner points: every combination of the smallest and largest core of each antecedent dimension,
    in ``itertools.product`` order.

    :param cores: per antecedent dimension (states, then the action), its cores
    :return: ``[2^m, m]``
    """
    return np.array(list(itertools.product(*((min(c), max(c)) for c in cores))), dtype=np.float64)


class RulePlaces:
    """
    Where construction may put rules: per antecedent dimension a sorted list of "possible places", starting as
    that dimension's cores and refined as rules are inserted (docs/method.md section 6).

    An observed value between two neighbouring places ``p_i < p_i+1`` in the middle half of their interval, when
    half their spacing is at least the dimension's minimum division, makes the midpoint a new place and snaps to
    it; any other value snaps to the nearer place, exactly halfway to the upper one (values outside the outermost places
    to the outermost place).

    :param cores: per antecedent dimension, its cores (the initial places)
    :param min_division: per dimension, the smallest spacing refinement may create (``inf``: never refine)
    """

    def __init__(self, cores: Sequence[Sequence[float]], min_division: Sequence[float]) -> None:
        if len(min_division) != len(cores):
            raise ValueError(f"min_division needs one value per antecedent ({len(cores)}), got {len(min_division)}")
        for n, value in enumerate(min_division):
            if not (isinstance(value, int | float) and value > 0 and not math.isnan(value)):
                raise ValueError(f"min_division of dimension {n} must be a number > 0 (inf: no refinement), got {value!r}")
        self.places = [sorted(float(v) for v in c) for c in cores]
        self.min_division = [float(v) for v in min_division]

    def snap(self, point: Sequence[float]) -> np.ndarray:
        """
        Snap a point to the places, refining them where the rule above allows.

        :param point: ``[m]`` observed antecedent values (state, then action)
        :return: ``[m]`` the snapped point
        """
        snapped = []
        for n, value in enumerate(point):
            places = self.places[n]
            value = float(value)
            if value <= places[0] or value >= places[-1]:
                snapped.append(places[0] if value <= places[0] else places[-1])
                continue
            right = bisect.bisect_left(places, value)
            low, high = places[right - 1], places[right]
            middle, gap = 0.5 * (low + high), high - low
            if abs(value - middle) <= 0.25 * gap and 0.5 * gap >= self.min_division[n]:
                places.insert(right, middle)
                snapped.append(middle)
            else:
                snapped.append(low if value - low < high - value else high)  # halfway: the upper place
        return np.array(snapped, dtype=np.float64)


class StopOnRuleBaseConvergence(BaseCallback):
    """
    Stop ``learn()`` once the rule base has converged (the reference's test, docs/method.md section 6): two consecutive
    episodes alike in rule count, steps and reward, that reward strictly above ``good_reward``, and no rule's consequent
    moved by ``q_tolerance`` or more during the last episode. Meant for greedy learning (epsilon 0) with one env
    wrapped in a ``Monitor`` (``make_vec_env`` and FRIQ's own wrapping do that).

    :param good_reward: an episode reward must be strictly above this to count as good
    :param q_tolerance: largest change of a rule's consequent over the episode (reference 250)
    :param verbose: 1 prints when it stops
    """

    def __init__(self, good_reward: float, q_tolerance: float = 250.0, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.good_reward = float(good_reward)
        self.q_tolerance = float(q_tolerance)
        self.episodes: list[tuple[int, int, float]] = []
        self.converged_at: int | None = None
        self._snapshot: dict[tuple[float, ...], float] = {}

    def _rules(self) -> dict[tuple[float, ...], float]:
        policy = self.model.policy
        points = rule_keys(policy.rule_points.cpu().numpy())
        return dict(zip(map(tuple, points), policy.rule_q.cpu().numpy().tolist()))

    def _on_training_start(self) -> None:
        self._snapshot = self._rules()

    def _on_step(self) -> bool:
        infos: list[dict[str, Any]] = self.locals.get("infos", [])
        episode = infos[0].get("episode") if infos else None
        if episode is None:
            return True
        rules = self._rules()
        moved = max((abs(q - self._snapshot[key]) for key, q in rules.items() if key in self._snapshot), default=0.0)
        self._snapshot = rules
        record = (len(rules), int(episode["l"]), float(episode["r"]))
        previous = self.episodes[-1] if self.episodes else None
        self.episodes.append(record)
        # The update of this step's transition is still to come (train() follows the step); it does not change the
        # episode just finished, so comparing here is the reference's end-of-episode test.
        if previous == record and record[2] > self.good_reward and moved < self.q_tolerance:
            self.converged_at = len(self.episodes)
            if self.verbose >= 1:
                print(f"StopOnRuleBaseConvergence: converged after {len(self.episodes)} episodes, {record[0]} rules")
            return False
        return True


def construction_updates(
    model: Any,
    obs: np.ndarray,
    actions: list[int],
    next_obs: np.ndarray,
    rewards: list[float],
    bootstrap: list[float],
    alpha: float,
) -> tuple[float, int]:
    """
    Incremental construction (``docs/method.md`` section 6), transition by transition: insert a rule where
    ``Qdiff = alpha * (target - Q~(s, a))`` leaves ``[qdiff_neg_boundary, qdiff_pos_boundary]`` and no rule
    sits at the snapped point, with ``q = Q~(s, a) + Qdiff``; else update the rules weighing more than
    ``update_threshold``.

    :param model: the :class:`~sb3_friq.FRIQ` model (its policy, places and construction settings)
    :param obs: ``[T, N]`` observations, oldest first
    :param actions: the ``T`` action-core indices
    :param next_obs: ``[T, N]`` next observations
    :param rewards: the ``T`` rewards
    :param bootstrap: per transition ``gamma * (1 - terminated)``
    :param alpha: the learning rate
    :return: the sum of ``|td_error|`` and the number of exact hits
    """
    policy, places = model.policy, model.rule_places
    assert places is not None
    td_abs_sum, hit_count = 0.0, 0
    for i, action in enumerate(actions):
        # Re-planned per transition: an insertion changes every weight (the memo keeps repeated observations cheap).
        plan, next_plan = policy.action_weight_plans(np.stack([obs[i], next_obs[i]]))
        q = policy.q_array
        q_sa = plan.q_value(q, action)
        td_error = rewards[i] + bootstrap[i] * float(next_plan.q_values(q).max()) - q_sa
        q_diff = alpha * td_error
        td_abs_sum += abs(td_error)
        hit_count += bool(plan.hits[action])
        if q_diff > model.qdiff_pos_boundary or q_diff < model.qdiff_neg_boundary:
            point = places.snap([*obs[i].tolist(), policy.action_cores[action]])
            if not policy.has_rule(point):
                policy.insert_rules(point, q_sa + q_diff)
                continue
        rules, weights = _rules_to_update(plan, action, model.update_threshold)
        q_np = policy.rule_q.cpu().numpy() if not policy.plans_use_numpy else q
        if model.update_style == "reference":
            q_np[rules] = q_sa + q_diff * weights
        else:
            q_np[rules] += q_diff * weights
        if not policy.plans_use_numpy:
            policy.rule_q.copy_(th.as_tensor(q_np))
    return td_abs_sum, hit_count


def reference_construction_update(
    model: Any, obs: np.ndarray, action: int, next_obs: np.ndarray, reward: float, alpha: float, episode_over: bool
) -> tuple[float, bool]:
    """
    One transition of the authors' FRIRL construction loop (``construction="reference"``; ``docs/method.md`` section 6),
    which differs from :func:`construction_updates` in four ways:

    1. the greedy action ``a'`` at ``s'`` (first maximum) is chosen on the rule base *before* the update, the target is
       ``r + gamma Q~(s', a')``, and that ``a'`` is the action executed next (kept in ``model._reference_next_action``
       unless the episode is over);
    2. every step bootstraps, the failure step too (the reference's failure observation is an ordinary point);
    3. after an insertion the newest rule is left out of the updates (the weighted ones and the exact hit) until an
       insertion attempt finds a rule already at its snapped point;
    4. an inserted rule's consequent is ``Q~(snapped point, a) + Qdiff``, with ``Qdiff`` computed at the observation.

    :param model: the :class:`~sb3_friq.FRIQ` model
    :param obs: ``[N]`` the observation acted on
    :param action: its action-core index
    :param next_obs: ``[N]`` the next observation (the last one of the episode when it ended)
    :param reward: the reward
    :param alpha: the learning rate
    :param episode_over: the episode ended (terminated or truncated): no next action is kept
    :return: ``|td_error|`` and whether ``(s, a)`` hit a rule exactly
    """
    policy, places = model.policy, model.rule_places
    assert places is not None
    pair = np.empty((2, len(obs)), dtype=np.float64)  # one call plans both (cheaper than np.stack)
    pair[0], pair[1] = obs, next_obs
    plan, next_plan = policy.action_weight_plans(pair)
    q = policy.q_array
    next_values = np.asarray(next_plan.q_values(q) if policy.plans_use_numpy else next_plan.q_values(q).cpu().numpy())
    next_action = int(next_values.argmax())  # the first maximum
    q_sa = float(plan.q_value(q, action))
    td_error = reward + model.gamma * float(next_values[next_action]) - q_sa
    q_diff = alpha * td_error
    model._reference_next_action = None if episode_over else next_action
    hit = bool(plan.hits[action])
    if q_diff > model.qdiff_pos_boundary or q_diff < model.qdiff_neg_boundary:
        point = places.snap([*obs.tolist(), policy.action_cores[action]])
        if not policy.has_rule(point):
            snapped_plan = policy.action_weight_plans(point[None, :-1])[0]
            policy.insert_rules(point, float(snapped_plan.q_value(policy.q_array, action)) + q_diff)
            model._reference_skipped_rule = tuple(point.tolist())
            model._reference_skipped_index = policy.n_rules - 1  # insert_rules appends
            return abs(td_error), hit
        model._reference_skipped_rule = None
    rules, weights = _rules_to_update(plan, action, model.update_threshold)
    values = q_sa + q_diff * weights
    if model._reference_skipped_rule is not None:
        skipped = _rule_index(policy, model._reference_skipped_rule, model._reference_skipped_index)
        keep = rules != skipped
        rules, values = rules[keep], values[keep]
    if policy.plans_use_numpy:
        q[rules] = values
    else:
        policy.rule_q[th.as_tensor(rules, device=policy.rule_q.device)] = th.as_tensor(values, device=policy.rule_q.device)
    return abs(td_error), hit


def _rules_to_update(plan: Any, action: int, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """The rules whose normalised weight at ``(s, action)`` exceeds ``threshold``, and those weights (NumPy)."""
    indices, weights = plan.action_weights(action)
    if not isinstance(weights, np.ndarray):  # torch plans (GPU)
        weights = weights.cpu().numpy()
        indices = None if indices is None else indices.cpu().numpy()
    selected = np.nonzero(weights > threshold)[0]
    return (selected if indices is None else indices[selected]), weights[selected]


def _rule_index(policy: Any, point: tuple[float, ...], guess: int = -1) -> int:
    """The index of the rule at ``point`` (-1 when none is there, e.g. after a reduction); ``guess`` is tried first."""
    points = policy.rule_points
    if 0 <= guess < len(points) and tuple(points[guess].tolist()) == point:
        return guess
    matches = np.nonzero((rule_keys(policy.rule_points.cpu().numpy()) == rule_keys(np.asarray(point))).all(axis=1))[0]
    return int(matches[0]) if len(matches) else -1
