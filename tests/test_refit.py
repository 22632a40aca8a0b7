"""
Consequent refit in reduction (sb3_friq.reduction.ConsequentRefit): each candidate's consequents are the ridge
least-squares fit of the unreduced conclusions (9), which are linear in the consequents through the weights (10).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_friq.policies import FiveRuleBase
from sb3_friq.reduction import (
    HALF_GROUP_REMOVAL,
    MIN_Q,
    ConsequentRefit,
    GreedyValidator,
    ReductionStrategy,
    reduce_rule_base,
)
from tests.test_reduction import Recorder, grid_env, grid_policy, rules_of, same_rules

CORES = np.linspace(-1.0, 1.0, 9).tolist()


def curved_policy() -> FiveRuleBase:
    """A 1-D Box state on 9 cores, 2 actions: consequents of a curved function, different per action."""
    observation_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
    policy = FiveRuleBase(observation_space, spaces.Discrete(2), state_cores=[CORES])
    x, action = policy.rule_points[:, 0].numpy(), policy.rule_points[:, 1].numpy()
    policy.set_rules(policy.rule_points, th.as_tensor(np.where(action == 0, x**2, 1.0 - np.abs(x) ** 3)))
    return policy


def fit_observations(n: int = 200, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, size=(n, 1))


def squared_error(policy: FiveRuleBase, observations: np.ndarray, conclusions: np.ndarray) -> float:
    return float(((policy.q_values(observations).numpy() - conclusions) ** 2).sum())


def reference_fit(
    policy: FiveRuleBase, observations: np.ndarray, conclusions: np.ndarray, proposed: np.ndarray, ridge: float, level: float
):
    """
    The ridge problem as one stacked least-squares system, from the per-action update weights (10): per observation
    the U residuals less their mean, and sqrt(level * U) times their mean.
    """
    per_action = np.stack([policy.rule_weights(observations, np.full(len(observations), u)).numpy() for u in range(2)], 1)
    mean_weights, mean_targets = per_action.mean(axis=1), conclusions.mean(axis=1)
    scale = np.sqrt(level * policy.n_actions)
    design = np.concatenate([(per_action - mean_weights[:, None]).reshape(-1, policy.n_rules), scale * mean_weights])
    targets = np.concatenate([(conclusions - mean_targets[:, None]).reshape(-1), scale * mean_targets])
    pull = ridge * float(np.mean((design**2).sum(axis=0)))
    stacked = np.concatenate([design, np.sqrt(pull) * np.eye(policy.n_rules)])
    return np.linalg.lstsq(stacked, np.concatenate([targets, np.sqrt(pull) * proposed]), rcond=None)[0]


def first_candidate(
    policy: FiveRuleBase, refit: ConsequentRefit | None, strategy: ReductionStrategy = HALF_GROUP_REMOVAL
) -> tuple[np.ndarray, np.ndarray]:
    """The rules of the first candidate the strategy proposes (validated and rejected)."""
    recorder = Recorder(lambda points, q: len(q) == policy.n_rules)
    reduce_rule_base(policy, recorder, strategies=(strategy,), max_candidates=1, refit=refit)
    return recorder.calls[1][0], recorder.calls[1][1]


@pytest.mark.parametrize("level", [0.01, 0.3])
def test_the_refit_consequents_solve_the_weighted_least_squares_problem(level):
    policy = curved_policy()
    observations = fit_observations()
    conclusions = policy.q_values(observations).numpy()
    proposed_points, proposed_q = first_candidate(curved_policy(), None)
    points, q = first_candidate(policy, ConsequentRefit(observations=observations, ridge=1e-4, level_weight=level))
    assert np.array_equal(points, proposed_points) and len(q) == 9 and not np.allclose(q, proposed_q)
    candidate = curved_policy()
    candidate.set_rules(th.as_tensor(points), th.as_tensor(proposed_q))
    expected = reference_fit(candidate, observations, conclusions, proposed_q, ridge=1e-4, level=level)
    np.testing.assert_allclose(q, expected, rtol=1e-7, atol=1e-9)


def test_level_weight_1_is_the_plain_ridge_least_squares_fit():
    policy = curved_policy()
    observations = fit_observations()
    conclusions = policy.q_values(observations).numpy()
    _, proposed_q = first_candidate(curved_policy(), None)
    points, q = first_candidate(policy, ConsequentRefit(observations=observations, ridge=1e-4, level_weight=1.0))
    candidate = curved_policy()
    candidate.set_rules(th.as_tensor(points), th.as_tensor(proposed_q))
    rows = [candidate.rule_weights(observations, np.full(len(observations), u)).numpy() for u in range(2)]
    design, targets = np.concatenate(rows), conclusions.T.reshape(-1)  # [U * N, R], action-major
    pull = 1e-4 * float(np.mean((design**2).sum(axis=0)))
    stacked = np.concatenate([design, np.sqrt(pull) * np.eye(9)])
    expected = np.linalg.lstsq(stacked, np.concatenate([targets, np.sqrt(pull) * proposed_q]), rcond=None)[0]
    np.testing.assert_allclose(q, expected, rtol=1e-7, atol=1e-9)
    # It is the least-squares optimum: lower error than the proposed consequents and than a nudge of the fit.
    error_proposed = squared_error(candidate, observations, conclusions)
    candidate.set_rules(th.as_tensor(points), th.as_tensor(q))
    error_fit = squared_error(candidate, observations, conclusions)
    assert error_fit < 0.5 * error_proposed
    for k in range(len(q)):
        nudged = q.copy()
        nudged[k] += 1e-3
        candidate.set_rules(th.as_tensor(points), th.as_tensor(nudged))
        assert squared_error(candidate, observations, conclusions) > error_fit


def test_exact_hits_on_kept_rules_keep_their_consequents():
    # Fit observations on the cores of kept rules: every row is that rule's one-hot weight, so the fit is the
    # unreduced value of the rule itself, and rules weighed nowhere stay at the proposed consequents.
    # MIN_Q's first candidate lacks the rule (0, action 0), q = 0: every other state keeps both of its rules.
    policy = curved_policy()
    proposed_points, proposed_q = first_candidate(curved_policy(), None, MIN_Q)
    assert len(proposed_q) == 17
    both_actions = [s for s in CORES if (proposed_points[:, 0] == s).sum() == 2]
    assert len(both_actions) == 8
    observations = np.array(both_actions).reshape(-1, 1)
    points, q = first_candidate(policy, ConsequentRefit(observations=observations), MIN_Q)
    np.testing.assert_allclose(q, proposed_q, rtol=0, atol=1e-12)
    assert np.array_equal(points, proposed_points)


def test_refit_lets_a_reduction_go_further_and_keeps_the_accepted_rules_exact():
    # Validator: the conclusions (in [0, 1]) stay within 0.3 of the unreduced ones at the fit observations.
    observations = fit_observations()
    conclusions = curved_policy().q_values(observations).numpy()

    def close(points: np.ndarray, q: np.ndarray) -> bool:
        check = curved_policy()
        check.set_rules(th.as_tensor(points), th.as_tensor(q))
        return float(np.abs(check.q_values(observations).numpy() - conclusions).max()) <= 0.3

    plain = curved_policy()
    reduce_rule_base(plain, Recorder(close), strategies=(HALF_GROUP_REMOVAL, MIN_Q))
    refit_policy = curved_policy()
    recorder = Recorder(close)
    report = reduce_rule_base(
        refit_policy,
        recorder,
        strategies=(HALF_GROUP_REMOVAL, MIN_Q),
        refit=ConsequentRefit(observations=observations, level_weight=1.0, fallback=False),
    )
    assert refit_policy.n_rules < plain.n_rules < 18  # 10 and 14 rules
    assert all(candidate.refit for candidate in report.candidates)
    last_pass = [(p, v) for p, v, verdict in recorder.calls if verdict][-1]
    assert same_rules(rules_of(refit_policy), last_pass)


def test_candidates_above_max_rules_are_validated_as_proposed():
    policy = curved_policy()
    proposed = first_candidate(curved_policy(), None)
    seen = first_candidate(policy, ConsequentRefit(observations=fit_observations(), max_rules=8))  # the candidate has 9
    assert same_rules(seen, proposed)
    report = reduce_rule_base(
        curved_policy(),
        lambda p: True,
        strategies=(HALF_GROUP_REMOVAL,),
        refit=ConsequentRefit(observations=fit_observations(), max_rules=8),
    )
    assert [c.refit for c in report.candidates] == [c.rules_after <= 8 for c in report.candidates]


def test_fit_observations_from_greedy_episodes_of_the_unreduced_rule_base():
    # The grid world's greedy path (6 states from seed 0) hits rules exactly: fitting there keeps the path's values,
    # so the reduced policy takes the same path.
    policy = grid_policy()
    targets = ConsequentRefit(episodes=1, seed=0).targets(policy, GreedyValidator(grid_env))
    assert targets.observations.shape == (6, 2) and targets.conclusions.shape == (6, 4)
    np.testing.assert_array_equal(targets.conclusions, policy.q_values(targets.observations).numpy())
    validator = GreedyValidator(grid_env)
    report = reduce_rule_base(policy, validator, strategies=(HALF_GROUP_REMOVAL, MIN_Q), refit=True)
    assert report.rules_after < 64 and any(c.refit and c.accepted for c in report.candidates)
    assert validator.evaluate(policy).rewards == validator.reference.rewards
    thinned = ConsequentRefit(episodes=1, seed=0, max_observations=3).targets(grid_policy(), GreedyValidator(grid_env))
    np.testing.assert_array_equal(thinned.observations, targets.observations[[0, 2, 5]])


@pytest.mark.parametrize(
    "refit, match",
    [
        (dict(ridge=0.0), "ridge must be a finite number > 0"),
        (dict(ridge=float("nan")), "ridge must be a finite number > 0"),
        (dict(max_rules=0), "max_rules must be an integer >= 1"),
        (dict(max_observations=1.5), "max_observations must be an integer >= 1"),
        (dict(level_weight=0.0), "level_weight must be a finite number > 0"),
    ],
)
def test_bad_settings_are_refused(refit, match):
    with pytest.raises(ValueError, match=match):
        ConsequentRefit(**refit)


def test_bad_observations_and_arguments_leave_the_rules_untouched():
    policy = curved_policy()
    original = rules_of(policy)
    bad = [
        (ConsequentRefit(observations=np.zeros((5, 2))), r"non-empty \[N, 1\] array"),
        (ConsequentRefit(observations=np.array([[0.1], [np.nan]])), "must be finite"),
        ("yes", "refit must be a ConsequentRefit"),
        (ConsequentRefit(), "ConsequentRefit needs an env"),
    ]
    for refit, match in bad:
        with pytest.raises(ValueError, match=match):
            reduce_rule_base(policy, lambda p: True, strategies=(MIN_Q,), refit=refit)
        assert same_rules(rules_of(policy), original)


def test_fallback_validates_the_proposed_consequents_after_a_failed_refit():
    # A validator that accepts only consequents taken unchanged from the unreduced rule base: every refit fails.
    unreduced = {
        tuple(row): value for row, value in zip(curved_policy().rule_points.numpy().tolist(), curved_policy().rule_q.numpy())
    }

    def unchanged(points: np.ndarray, q: np.ndarray) -> bool:
        return len(q) >= 12 and all(unreduced[tuple(row)] == value for row, value in zip(points.tolist(), q))

    plain = curved_policy()
    plain_report = reduce_rule_base(plain, Recorder(unchanged), strategies=(MIN_Q,))
    observations = fit_observations()
    without = curved_policy()
    refit = ConsequentRefit(observations=observations, fallback=False)
    report = reduce_rule_base(without, Recorder(unchanged), strategies=(MIN_Q,), refit=refit)
    assert report.accepted == 0 and without.n_rules == 18
    with_fallback = curved_policy()
    recorder = Recorder(unchanged)
    report = reduce_rule_base(
        with_fallback, recorder, strategies=(MIN_Q,), refit=ConsequentRefit(observations=observations, fallback=True)
    )
    assert plain.n_rules == 12 and same_rules(rules_of(with_fallback), rules_of(plain))
    assert report.validations == 1 + 2 * report.tried == 1 + 2 * plain_report.tried
    assert not any(candidate.refit for candidate in report.candidates)
