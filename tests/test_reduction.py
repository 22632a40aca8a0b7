"""Reduction of rule bases (docs/method.md section 6): strategies keep only validated candidates, restore exactly otherwise."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from gymnasium.wrappers import TimeLimit

from sb3_friq import FRIQ
from sb3_friq.policies import FiveRuleBase, TakagiSugenoRuleBase, rule_keys
from sb3_friq.reduction import (
    ANTECEDENT_REDUNDANCY,
    BUILD_UP,
    DEFAULT_STRATEGIES,
    HALF_GROUP_REMOVAL,
    KMEANS,
    MAX_Q,
    MIN_Q,
    AntecedentRedundancy,
    CoreRemoval,
    Evaluation,
    GreedyValidator,
    KMeans,
    LeastUsedRemoval,
    MinQ,
    PathPrototypes,
    SimilarRules,
    greedy_observations,
    path_prototypes,
    reduce_rule_base,
    rule_usage,
)
from tests.envs import GridWorld

SIZE = 4
#: Every strategy, with settings that give it candidates on the grid world below.
ALL_STRATEGIES = (
    MIN_Q,
    MAX_Q,
    HALF_GROUP_REMOVAL,
    AntecedentRedundancy(q_tolerance=3.0),
    SimilarRules(distance=1.5),
    SimilarRules(distance=1.5, keep="first"),
    KMEANS,
    BUILD_UP,
    LeastUsedRemoval(env=lambda: TimeLimit(GridWorld(SIZE), max_episode_steps=30), episodes=1),
    CoreRemoval(env=lambda: TimeLimit(GridWorld(SIZE), max_episode_steps=30), episodes=1),
    PathPrototypes(env=lambda: TimeLimit(GridWorld(SIZE), max_episode_steps=30), episodes=1),
)


def grid_values(policy: FiveRuleBase) -> np.ndarray:
    """Optimal action values of the grid world (reward -1 per step, 0 on the step into the goal)."""
    values = []
    for x, y, a in policy.rule_points.numpy():
        nx, ny = np.clip(np.array([x, y]) + np.array(GridWorld.moves[int(a)]), 0, SIZE - 1)
        at_goal = nx == SIZE - 1 and ny == SIZE - 1
        values.append(0.0 if at_goal else -1.0 - ((SIZE - 1 - nx) + (SIZE - 1 - ny)))
    return np.array(values)


def grid_policy() -> FiveRuleBase:
    """The full 4 x 4 x 4 grid (64 rules) holding the optimal values: greedy reaches the goal in 6 steps."""
    env = GridWorld(SIZE)
    policy = FiveRuleBase(env.observation_space, env.action_space, state_cores=[list(range(SIZE))] * 2)
    policy.set_rules(policy.rule_points, th.as_tensor(grid_values(policy)))
    return policy


def grid_env() -> TimeLimit:
    return TimeLimit(GridWorld(SIZE), max_episode_steps=30)


class SuccessGridWorld(GridWorld):
    """The grid world that says ``is_success`` at the goal."""

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = super().step(action)
        if terminated:
            info["is_success"] = True
        return obs, reward, terminated, truncated, info


def rules_of(policy: FiveRuleBase) -> tuple[np.ndarray, np.ndarray]:
    return policy.rule_points.numpy().copy(), policy.rule_q.numpy().copy()


def same_rules(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> bool:
    """Bit-for-bit the same rules (NaN "don't care" equal to NaN)."""
    return (
        a[0].shape == b[0].shape
        and np.array_equal(a[0], b[0], equal_nan=True)
        and np.array_equal(a[1], b[1])
        and a[1].dtype == b[1].dtype
    )


class Recorder:
    """A validator from a predicate that records every rule base it saw and its verdict."""

    def __init__(self, predicate: Any) -> None:
        self.predicate = predicate
        self.calls: list[tuple[np.ndarray, np.ndarray, bool]] = []

    def __call__(self, policy: FiveRuleBase) -> bool:
        points, q = rules_of(policy)
        verdict = bool(self.predicate(points, q))
        self.calls.append((points, q, verdict))
        return verdict


def has_rule(point: np.ndarray, value: float) -> Any:
    key = tuple(rule_keys(point))

    def predicate(points: np.ndarray, q: np.ndarray) -> bool:
        return any(tuple(row) == key and q[i] == value for i, row in enumerate(rule_keys(points)))

    return predicate


def check_report(report: Any, policy: FiveRuleBase, before: int) -> None:
    assert report.rules_before == before and report.rules_after == policy.n_rules
    assert sum(r.tried for r in report.strategies) == report.tried == len(report.candidates)
    assert sum(r.accepted for r in report.strategies) == report.accepted
    previous = before
    for result in report.strategies:
        assert result.rules_before == previous
        previous = result.rules_after
        mine = [c for c in report.candidates if c.strategy == result.name]
        assert len(mine) >= result.tried  # (two strategies may share a label)
    assert previous == report.rules_after
    # Accepted candidates chain: each starts from the previous one's size.
    size = before
    for candidate in report.candidates:
        assert candidate.rules_before == size
        if candidate.accepted:
            size = candidate.rules_after
        else:
            assert candidate.note
    assert size == report.rules_after
    skipped = sum(c.note == "repeats a point" for c in report.candidates)
    assert report.validations == 1 + report.tried - skipped
    text = str(report)
    assert f"{before} -> {report.rules_after} rules" in text
    for result in report.strategies:
        assert result.name in text


@pytest.mark.parametrize("strategy", ALL_STRATEGIES, ids=lambda s: s.label)
def test_never_accepts_a_candidate_that_fails_validation(strategy):
    policy = grid_policy()
    points, q = rules_of(policy)
    protected = int(np.argmin(np.abs(q)))  # the rule MIN_Q and HALF_GROUP_REMOVAL try first
    recorder = Recorder(has_rule(points[protected], q[protected]))
    report = reduce_rule_base(policy, recorder, strategies=(strategy,))

    assert has_rule(points[protected], q[protected])(*rules_of(policy))
    verdicts = [verdict for _, _, verdict in recorder.calls]
    assert verdicts[0] and sum(verdicts) == 1 + report.accepted
    assert len(recorder.calls) == report.validations
    # The policy ends with the last rule base that passed.
    last_pass = [(p, v) for p, v, verdict in recorder.calls if verdict][-1]
    assert same_rules(rules_of(policy), last_pass)
    check_report(report, policy, len(q))


@pytest.mark.parametrize("strategy", ALL_STRATEGIES, ids=lambda s: s.label)
def test_a_failing_candidate_restores_points_and_q_exactly(strategy):
    policy = grid_policy()
    rng = np.random.default_rng(0)
    policy.set_rules(policy.rule_points, policy.rule_q + th.as_tensor(rng.normal(0, 1e-3, policy.n_rules)))
    original = rules_of(policy)
    obs = th.as_tensor(rng.uniform(0, SIZE - 1, size=(20, 2)))
    q_before = policy.q_values(obs)
    recorder = Recorder(lambda points, q: points.shape == original[0].shape and np.array_equal(q, original[1]))
    report = reduce_rule_base(policy, recorder, strategies=(strategy,))
    assert report.accepted == 0 and report.tried > 0 and report.rules_after == len(original[1])
    assert same_rules(rules_of(policy), original)
    assert th.equal(policy.q_values(obs), q_before)
    # Every candidate differed from the original and was rejected.
    assert all(not verdict for _, _, verdict in recorder.calls[1:])


def test_min_q_and_max_q_remove_in_order_of_abs_q():
    policy = grid_policy()
    rng = np.random.default_rng(1)
    values = rng.permutation(np.arange(1, policy.n_rules + 1)) * rng.choice([-1.0, 1.0], policy.n_rules)
    policy.set_rules(policy.rule_points, th.as_tensor(values))
    keys = [tuple(row) for row in rule_keys(policy.rule_points.numpy())]
    for strategy, order in ((MIN_Q, np.argsort(np.abs(values))), (MAX_Q, np.argsort(-np.abs(values)))):
        work = FiveRuleBase(policy.observation_space, policy.action_space, state_cores=[list(range(SIZE))] * 2)
        work.set_rules(policy.rule_points, policy.rule_q)
        recorder = Recorder(lambda points, q: True)
        report = reduce_rule_base(work, recorder, strategies=(strategy,))
        assert work.n_rules == 1 and report.accepted == len(values) - 1
        removed = []
        for (before, _, _), (after, _, _) in zip(recorder.calls, recorder.calls[1:]):
            gone = {tuple(r) for r in rule_keys(before)} - {tuple(r) for r in rule_keys(after)}
            assert len(gone) == 1
            removed.append(keys.index(gone.pop()))
        assert removed == order[:-1].tolist()
        # The remaining rule keeps its consequent.
        assert work.rule_q.item() == values[order[-1]]


def test_half_group_removal_keeps_exactly_the_needed_rules():
    policy = grid_policy()
    values = np.linspace(0.5, 64.0, policy.n_rules)[np.random.default_rng(2).permutation(policy.n_rules)]
    policy.set_rules(policy.rule_points, th.as_tensor(values))
    needed = {tuple(row) for row, v in zip(policy.rule_points.numpy().tolist(), values) if v > 54.0}
    recorder = Recorder(lambda points, q: needed <= {tuple(row) for row in points.tolist()})
    report = reduce_rule_base(policy, recorder, strategies=(HALF_GROUP_REMOVAL,))
    assert {tuple(row) for row in policy.rule_points.numpy().tolist()} == needed
    # Far fewer candidates than removing one rule at a time.
    assert report.tried < 20 and report.strategies[0].accepted >= 1


def test_antecedent_redundancy_gives_dont_care_rules_with_the_same_conclusions():
    # 3 x 3 states, 2 actions; q depends on (y, a) only, except for y = 2, a = 1 where it depends on x too.
    observation_space = spaces.Box(0.0, 2.0, shape=(2,), dtype=np.float64)
    policy = FiveRuleBase(observation_space, spaces.Discrete(2), state_cores=[[0, 1, 2], [0, 1, 2]])
    points = policy.rule_points.numpy()
    values = 10.0 * points[:, 1] + points[:, 2] + np.where((points[:, 1] == 2) & (points[:, 2] == 1), points[:, 0], 0.0)
    policy.set_rules(policy.rule_points, th.as_tensor(values))
    states = th.as_tensor(points[::2, :2].copy())  # every grid state
    q_before = policy.q_values(states)

    report = reduce_rule_base(policy, lambda p: True, strategies=(ANTECEDENT_REDUNDANCY,))
    new_points = policy.rule_points.numpy()
    assert policy.n_rules == 5 + 3 == report.rules_after  # 5 (y, a) groups merged, the 3 rules of (y=2, a=1) kept
    dont_care = np.isnan(new_points[:, 0])
    assert dont_care.sum() == 5 and not np.isnan(new_points[:, 1:]).any()
    # Each don't-care rule carries the common q of its group; conclusions at every grid state are unchanged.
    np.testing.assert_array_equal(policy.rule_q.numpy()[dont_care], 10.0 * new_points[dont_care, 1] + new_points[dont_care, 2])
    assert th.equal(policy.q_values(states), q_before)
    # Between the cores the don't-care dimension no longer matters.
    assert th.allclose(policy.q_values(th.tensor([[0.3, 1.0]])), policy.q_values(th.tensor([[1.7, 1.0]])))


def test_antecedent_redundancy_averages_within_the_tolerance():
    observation_space = spaces.Box(0.0, 1.0, shape=(2,), dtype=np.float64)
    policy = FiveRuleBase(observation_space, spaces.Discrete(2), state_cores=[[0, 1], [0, 1]])
    points = policy.rule_points.numpy()
    values = points[:, 1] * 10 + points[:, 0] * 0.1  # the x dimension changes q by 0.1
    policy.set_rules(policy.rule_points, th.as_tensor(values))
    reduce_rule_base(policy, lambda p: True, strategies=(AntecedentRedundancy(q_tolerance=0.05),))
    assert policy.n_rules == 8  # 0.1 > tolerance: nothing merged
    reduce_rule_base(policy, lambda p: True, strategies=(AntecedentRedundancy(q_tolerance=0.1, dims=(0,)),))
    assert policy.n_rules == 4 and np.isnan(policy.rule_points.numpy()[:, 0]).all()
    np.testing.assert_allclose(np.sort(policy.rule_q.numpy()), [0.05, 0.05, 10.05, 10.05])


def sparse_policy(points: list[list[float]], q: list[float]) -> FiveRuleBase:
    observation_space = spaces.Box(-1.0, 3.0, shape=(1,), dtype=np.float64)
    return FiveRuleBase(observation_space, spaces.Discrete(2), state_cores=[[0, 1, 2]], rules={"points": points, "q": q})


@pytest.mark.parametrize(
    ("keep", "point", "value"), [("first", 0.0, 1.0), ("min_q", 0.0, 1.0), ("max_q", 0.2, 3.0), ("mean", 0.1, 2.0)]
)
def test_similar_rules_keep_options(keep, point, value):
    policy = sparse_policy([[0.0, 0], [0.2, 0], [0.2, 1], [2.0, 0]], [1.0, 3.0, 5.0, 7.0])
    report = reduce_rule_base(policy, lambda p: True, strategies=(SimilarRules(distance=0.25, keep=keep),))
    assert report.rules_after == 3
    rows = [(row["antecedents"], row["q"]) for row in policy.rules_table()]
    # The merged rule takes the first member's place; the same state with another action is not merged.
    assert rows[0][0][1] == 0.0 and rows[0][0][0] == pytest.approx(point) and rows[0][1] == pytest.approx(value)
    assert rows[1:] == [((0.2, 1.0), 5.0), ((2.0, 0.0), 7.0)]


def test_kmeans_reduces_the_rule_count_and_keeps_validation():
    policy = grid_policy()
    validator = GreedyValidator(grid_env)
    report = reduce_rule_base(policy, validator, strategies=(KMEANS,))
    assert report.rules_after < 64 and report.accepted >= 1
    assert validator(policy) and validator.last_evaluation.rewards == [-5.0]
    # Centroids have their action on an action core; the same seed gives the same clusters.
    assert set(policy.rule_points.numpy()[:, -1].tolist()) <= {0.0, 1.0, 2.0, 3.0}
    again = grid_policy()
    reduce_rule_base(again, GreedyValidator(grid_env), strategies=(KMeans(seed=0),))
    assert same_rules(rules_of(again), rules_of(policy))
    check_report(report, policy, 64)


@pytest.mark.parametrize("block", [1, 7, 500])
def test_kmeans_in_blocks_is_the_whole_distance_matrix_at_once(monkeypatch: pytest.MonkeyPatch, block: int) -> None:
    # The distances are taken in blocks of points (42,310 rules into 21,155 clusters would need 7.2 GB per matrix at
    # once): any block size gives the clusters of one block holding every distance, ties and empty clusters included.
    from sb3_friq import reduction

    rng = np.random.default_rng(4)
    for trial in range(12):
        n, d = int(rng.integers(5, 120)), int(rng.integers(1, 6))
        data = rng.normal(size=(n, d))
        if trial % 2 == 0:
            data = np.round(data * 2) / 2  # repeated points: equal distances and clusters emptied by the seeding
        k = int(rng.integers(1, n + 1))
        monkeypatch.setattr(reduction, "KMEANS_BLOCK_ELEMENTS", 10**9)
        whole = reduction._kmeans(data, k, np.random.default_rng(trial), 50)
        monkeypatch.setattr(reduction, "KMEANS_BLOCK_ELEMENTS", block)
        blocked = reduction._kmeans(data, k, np.random.default_rng(trial), 50)
        np.testing.assert_array_equal(blocked, whole)
        assert sorted(set(blocked.tolist())) == list(range(k))  # every cluster non-empty


def test_kmeans_with_explicit_ks_keeps_the_smallest_passing_k():
    policy = grid_policy()
    recorder = Recorder(lambda points, q: len(q) >= 20)
    report = reduce_rule_base(policy, recorder, strategies=(KMeans(ks=(48, 32, 16, 8)),))
    assert report.tried == 4 and [c.accepted for c in report.candidates] == [True, True, False, False]
    assert 20 <= policy.n_rules <= 32


def test_build_up_starts_from_the_max_and_min_q_rules():
    policy = grid_policy()
    q = policy.rule_q.numpy()
    keep = {int(np.argmax(q)), int(np.argmin(q))}
    needed = {tuple(policy.rule_points.numpy()[i].tolist()) for i in keep}
    recorder = Recorder(lambda points, q: needed <= {tuple(row) for row in points.tolist()})
    report = reduce_rule_base(policy, recorder, strategies=(BUILD_UP,))
    assert policy.n_rules == 2 and {tuple(row) for row in policy.rule_points.numpy().tolist()} == needed
    assert [c.accepted for c in report.candidates] == [True, False]  # 2 rules, then bisection tries 1


def test_build_up_doubles_then_bisects_to_the_smallest_passing_size():
    policy = grid_policy()
    recorder = Recorder(lambda points, q: len(q) >= 11)
    report = reduce_rule_base(policy, recorder, strategies=(BUILD_UP,))
    # Doubling: 2, 4, 8 fail and 16 passes; bisection between 8 and 16: 12 passes, 10 fails, 11 passes.
    assert [c.rules_after for c in report.candidates] == [2, 4, 8, 16, 12, 10, 11]
    assert [c.accepted for c in report.candidates] == [False, False, False, True, True, False, True]
    assert policy.n_rules == 11


def test_greedy_validation_on_the_grid_world():
    policy = grid_policy()
    validator = GreedyValidator(grid_env, episodes=2)
    report = reduce_rule_base(policy, validator, strategies=DEFAULT_STRATEGIES)
    assert validator.criterion == "reward" and validator.reference_reward == -5.0
    assert report.rules_after < 16 and validator(policy)
    assert validator.last_evaluation.lengths == [6, 6]
    check_report(report, policy, 64)


def test_greedy_validator_reads_is_success():
    env = SuccessGridWorld(SIZE)
    policy = grid_policy()
    validator = GreedyValidator(TimeLimit(env, max_episode_steps=30))
    assert validator(policy) and validator.criterion == "is_success"
    assert validator.last_evaluation.successes == [True]
    # All q equal: always the first action (left), the goal is never reached, the time limit ends the episode.
    policy.set_rules(policy.rule_points, th.zeros(policy.n_rules, dtype=th.float64))
    assert not validator(policy) and validator.last_evaluation.successes == [None]
    assert validator.last_evaluation.lengths == [30]


def cartpole_rule_base(seed: int) -> FiveRuleBase:
    """A small CartPole-v1 rule base with random consequents: greedy episodes of many lengths."""
    import gymnasium as gym

    env = gym.make("CartPole-v1")
    cores = [[-2.4, 0.0, 2.4], [-2.0, 0.0, 2.0], [-0.21, -0.05, 0.0, 0.05, 0.21], [-2.0, -0.5, 0.0, 0.5, 2.0]]
    policy = FiveRuleBase(env.observation_space, env.action_space, state_cores=cores, scaling=["ruspini"] * 4 + [100.0])
    generator = np.random.default_rng(seed)
    policy.set_rules(policy.rule_points, th.as_tensor(generator.normal(size=policy.n_rules)))
    return policy


@pytest.mark.parametrize("cache_actions", [True, False])
@pytest.mark.parametrize("max_steps", [40, 100_000])
def test_lockstep_episodes_are_the_sequential_ones(cache_actions: bool, max_steps: int) -> None:
    import gymnasium as gym

    def make_env() -> gym.Env:
        return gym.make("CartPole-v1")

    for seed in range(3):
        policy = cartpole_rule_base(seed)
        options = dict(episodes=8, seed=100 * seed, max_steps=max_steps, cache_actions=cache_actions)
        lockstep = GreedyValidator(make_env, lockstep=True, **options).evaluate(policy)
        sequential = GreedyValidator(make_env, lockstep=False, **options).evaluate(policy)
        assert lockstep == sequential
        assert len(set(lockstep.lengths)) > 1  # the episodes end at different steps: some run on without the others
        assert max(lockstep.lengths) <= max_steps
    assert max_steps > 40 or lockstep.lengths.count(40) > 0  # the step limit cuts the long ones


def test_greedy_observations_in_lockstep_are_the_sequential_ones() -> None:
    import gymnasium as gym

    for seed in range(3):
        policy = cartpole_rule_base(seed)
        envs = [gym.make("CartPole-v1") for _ in range(5)]
        lockstep = greedy_observations(policy, envs, episodes=5, seed=7 * seed, max_steps=60)
        sequential = greedy_observations(policy, gym.make("CartPole-v1"), episodes=5, seed=7 * seed, max_steps=60)
        assert lockstep.shape == sequential.shape and lockstep.shape[0] > 5 and np.array_equal(lockstep, sequential)
        assert np.array_equal(rule_usage(policy, envs, 5, 7 * seed, 60), rule_usage(policy, envs[0], 5, 7 * seed, 60))
    with pytest.raises(ValueError, match="one env per episode: 3 episodes, 5 envs"):
        greedy_observations(policy, envs, episodes=3, seed=0, max_steps=60)


def test_a_reduction_with_a_lockstep_validator_is_the_sequential_one() -> None:
    import gymnasium as gym

    outcomes = []
    for lockstep in (True, False):
        policy = cartpole_rule_base(1)
        validator = GreedyValidator(lambda: gym.make("CartPole-v1"), episodes=4, seed=3, success="reward",
                                    reward_tolerance=0.2, relative_tolerance=True, lockstep=lockstep)  # fmt: skip
        strategies = (PathPrototypes(ks=(8, 4)), LeastUsedRemoval(), HALF_GROUP_REMOVAL)
        report = reduce_rule_base(policy, validator, strategies=strategies)
        outcomes.append((rules_of(policy), [(c.description, c.accepted) for c in report.candidates]))
    (lockstep_rules, lockstep_verdicts), (sequential_rules, sequential_verdicts) = outcomes
    assert lockstep_verdicts == sequential_verdicts and same_rules(lockstep_rules, sequential_rules)
    assert any(accepted for _, accepted in lockstep_verdicts) and len(lockstep_rules[1]) < 450


def test_lockstep_makes_one_env_per_episode_once_and_one_predict_per_step() -> None:
    made: list[Any] = []

    def make_env() -> TimeLimit:
        made.append(grid_env())
        return made[-1]

    policy = grid_policy()
    calls: list[int] = []
    predict = policy.predict

    def counting_predict(observation: np.ndarray, deterministic: bool = True) -> Any:
        calls.append(len(observation))
        return predict(observation, deterministic=deterministic)

    policy.predict = counting_predict  # type: ignore[method-assign]
    validator = GreedyValidator(make_env, episodes=3, cache_actions=False)
    assert validator.lockstep
    for _ in range(2):
        assert validator.evaluate(policy).lengths == [6, 6, 6]
    assert len(made) == 3  # made on the first validation, reused after
    assert calls == [3] * 12  # 6 steps a validation, each one batch of the 3 episodes


def test_lockstep_reads_is_success_and_is_refused_a_single_env() -> None:
    validator = GreedyValidator(lambda: TimeLimit(SuccessGridWorld(SIZE), max_episode_steps=30), episodes=2)
    policy = grid_policy()
    assert validator.lockstep and validator(policy) and validator.criterion == "is_success"
    assert validator.last_evaluation.successes == [True, True]
    policy.set_rules(policy.rule_points, th.zeros(policy.n_rules, dtype=th.float64))
    assert not validator(policy) and validator.last_evaluation.successes == [None, None]
    assert validator.last_evaluation.lengths == [30, 30]
    assert "lockstep=True" in repr(validator) and "lockstep=False" in repr(GreedyValidator(grid_env()))
    assert not GreedyValidator(grid_env()).lockstep  # an env instance: one episode after the other
    with pytest.raises(ValueError, match="lockstep=True needs an env factory"):
        GreedyValidator(grid_env(), lockstep=True)
    with pytest.raises(ValueError, match="lockstep must be"):
        GreedyValidator(grid_env, lockstep="yes")  # type: ignore[arg-type]


def test_greedy_validator_reward_tolerance():
    validator = GreedyValidator(grid_env, success="reward", reward_tolerance=2.0, reference_reward=-10.0)
    assert validator.passes(Evaluation([-12.0], [12], [None])) and not validator.passes(Evaluation([-12.5], [12], [None]))
    relative = GreedyValidator(
        grid_env, success="reward", reward_tolerance=0.1, relative_tolerance=True, reference_reward=-10.0
    )
    assert relative.allowed_drop == 1.0 and relative.passes(Evaluation([-11.0], [11], [None]))
    assert not relative.passes(Evaluation([-11.5], [11], [None])) and relative.passes(Evaluation([100.0], [1], [None]))
    both = GreedyValidator(grid_env, success="both", reference_reward=-10.0)
    assert not both.passes(Evaluation([-5.0], [6], [False])) and both.passes(Evaluation([-5.0], [6], [True]))
    with pytest.raises(ValueError, match="success"):
        GreedyValidator(grid_env, success="sometimes")


def test_reduces_a_friq_model_in_place():
    model = FRIQ("FiveRuleBase", GridWorld(SIZE), policy_kwargs=dict(state_cores=[list(range(SIZE))] * 2), seed=0)
    model.policy.set_rules(model.policy.rule_points, th.as_tensor(grid_values(model.policy)))
    report = reduce_rule_base(model, GreedyValidator(grid_env), strategies=(HALF_GROUP_REMOVAL, MIN_Q))
    assert model.policy.n_rules == report.rules_after < 16
    env = grid_env()
    obs, _ = env.reset(seed=0)
    steps, terminated, truncated = 0, False, False
    while not (terminated or truncated):
        obs, _, terminated, truncated, _ = env.step(model.predict(obs, deterministic=True)[0])
        steps += 1
    assert terminated and steps == 6


def test_an_exception_restores_the_last_accepted_rules():
    policy = grid_policy()
    seen: list[tuple[np.ndarray, np.ndarray]] = []

    def validator(p: FiveRuleBase) -> bool:
        seen.append(rules_of(p))
        if len(seen) == 4:
            raise RuntimeError("env crashed")
        return True

    with pytest.raises(RuntimeError, match="env crashed"):
        reduce_rule_base(policy, validator, strategies=(MIN_Q,))
    assert policy.n_rules == 62 and same_rules(rules_of(policy), seen[2])


def test_max_candidates_limits_each_strategy():
    policy = grid_policy()
    report = reduce_rule_base(policy, lambda p: True, strategies=(MIN_Q, MAX_Q), max_candidates=5)
    assert [r.tried for r in report.strategies] == [5, 5] and policy.n_rules == 54
    assert all(r.stopped == "max_candidates" for r in report.strategies)
    assert "stopped: max_candidates" in report.table()


def test_errors():
    policy = grid_policy()
    original = rules_of(policy)
    with pytest.raises(ValueError, match="unreduced rule base fails validation"):
        reduce_rule_base(policy, lambda p: False)
    with pytest.raises(ValueError, match="unknown reduction strategy"):
        reduce_rule_base(policy, lambda p: True, strategies=("fewer_rules",))
    with pytest.raises(ValueError, match="q_tolerance"):
        reduce_rule_base(policy, lambda p: True, strategies=(AntecedentRedundancy(q_tolerance=-1.0),))
    assert same_rules(rules_of(policy), original)
    env = GridWorld(SIZE)
    ts = TakagiSugenoRuleBase(env.observation_space, env.action_space, state_cores=[list(range(SIZE))] * 2)
    with pytest.raises(ValueError, match="cannot be reduced"):
        reduce_rule_base(ts, lambda p: True)
    # Strategies by name.
    report = reduce_rule_base(policy, lambda p: True, strategies=("half_group_removal",))
    assert report.rules_after == 1


def test_min_q_passes_retry_rules_needed_earlier():
    policy = grid_policy()
    values = np.arange(1.0, policy.n_rules + 1)
    policy.set_rules(policy.rule_points, th.as_tensor(values))
    a, b, c = (tuple(policy.rule_points.numpy()[i].tolist()) for i in (10, 0, 63))  # b is tried first, c last

    def predicate(points: np.ndarray, q: np.ndarray) -> bool:
        present = {tuple(row) for row in points.tolist()}
        return c in present and (b in present or a not in present)  # b may go only once a has gone

    for passes, expected in ((1, 2), (2, 1)):
        work = FiveRuleBase(policy.observation_space, policy.action_space, state_cores=[list(range(SIZE))] * 2)
        work.set_rules(policy.rule_points, policy.rule_q)
        reduce_rule_base(work, Recorder(predicate), strategies=(MinQ(passes=passes),))
        assert work.n_rules == expected
        assert (b in {tuple(row) for row in work.rule_points.numpy().tolist()}) == (passes == 1)


def test_rule_usage_counts_the_greedy_path_on_exact_hits():
    # Every observation of the grid world hits a rule: the usage is 1 on each (state, greedy action) of the 6-step path.
    policy = grid_policy()
    usage = rule_usage(policy, grid_env(), episodes=2, seed=0, max_steps=30)
    assert usage.sum() == pytest.approx(12.0)  # 2 episodes x 6 steps
    used = np.flatnonzero(usage)
    assert len(used) == 6 and np.allclose(usage[used], 2.0)
    state, _ = grid_env().reset(seed=0)
    first = int(policy.greedy_indices(state.reshape(1, -1))[0])
    first_rule = np.flatnonzero((policy.rule_points.numpy() == [*state, first]).all(axis=1))[0]
    assert usage[first_rule] == pytest.approx(2.0)


def test_least_used_removal_removes_unused_rules_first_and_keeps_the_return():
    policy = grid_policy()
    usage = rule_usage(policy, grid_env(), episodes=1, seed=0, max_steps=30)
    validator = GreedyValidator(grid_env)
    report = reduce_rule_base(policy, validator, strategies=(LeastUsedRemoval(),))
    first = report.candidates[0]
    assert (first.rules_before, first.rules_after, first.accepted) == (64, 32, True)
    # The first group is 32 of the 58 rules the greedy path never weighs (usage 0): the 6 used rules stay.
    assert report.accepted >= 1 and policy.n_rules < 32
    kept = {tuple(row) for row in policy.rule_points.numpy().tolist()}
    for k in np.flatnonzero(usage):
        assert tuple(grid_policy().rule_points.numpy()[k].tolist()) in kept
    assert validator.evaluate(policy).rewards == validator.reference.rewards
    check_report(report, policy, 64)


def is_full_grid(points: np.ndarray) -> bool:
    cores = [np.unique(column) for column in points.T]
    return len(points) == int(np.prod([len(c) for c in cores])) and len({tuple(p) for p in points.tolist()}) == len(points)


def test_core_removal_takes_whole_inner_cores_least_used_first_and_keeps_a_full_grid():
    usage = rule_usage(grid_policy(), grid_env(), episodes=1, seed=0, max_steps=30)
    points = grid_policy().rule_points.numpy()
    inner = sorted((usage[points[:, d] == c].sum(), d, c) for d in (0, 1) for c in (1.0, 2.0))
    # Every candidate accepted: only the outermost cores (0 and 3) of each state dimension stay, with every action.
    policy = grid_policy()
    validator = Recorder(lambda points, q: True)
    report = reduce_rule_base(policy, validator, strategies=(CoreRemoval(env=grid_env, episodes=1),))
    assert policy.n_rules == 2 * 2 * 4 and report.tried == report.accepted == 4
    assert [c.rules_after for c in report.candidates] == [48, 36, 24, 16]  # 16, then 12, 12, 8 rules per core
    assert all(is_full_grid(seen) for seen, _, _ in validator.calls)
    first = inner[0]
    assert report.candidates[0].description.startswith(f"remove core {first[2]:.6g} of state dimension {first[1]} ")
    np.testing.assert_array_equal(np.unique(policy.rule_points.numpy()[:, :2]), [0.0, 3.0])
    check_report(report, policy, 64)
    # A core whose removal fails stays, and is not tried again.
    policy = grid_policy()
    refuse = Recorder(lambda points, q: 1.0 in points[:, 0])
    report = reduce_rule_base(policy, refuse, strategies=(CoreRemoval(env=grid_env, episodes=1),))
    assert report.tried == 4 and report.accepted == 3 and policy.n_rules == 3 * 2 * 4
    assert sum("core 1 of state dimension 0 " in c.description for c in report.candidates) == 1
    assert is_full_grid(policy.rule_points.numpy())
    check_report(report, policy, 64)


def test_core_removal_keeps_the_outermost_cores_and_every_action_on_a_rule_base_with_holes():
    # The only rules on the outermost core y = 3 lie on the inner core x = 1: removing x = 1 would take y = 3 with it.
    policy = grid_policy()
    points, q = rules_of(policy)
    keep = ~((points[:, 1] == 3) & (points[:, 0] != 1))
    policy.set_rules(th.as_tensor(points[keep]), th.as_tensor(q[keep]))
    report = reduce_rule_base(policy, Recorder(lambda points, q: True), strategies=(CoreRemoval(env=grid_env, episodes=1),))
    left = policy.rule_points.numpy()
    assert np.unique(left[:, 0]).tolist() == [0.0, 1.0, 3.0] and np.unique(left[:, 1]).tolist() == [0.0, 3.0]
    assert not any("core 1 of state dimension 0 " in c.description for c in report.candidates)
    # Action 2 only on x = 2: that core stays, and so does every action core.
    policy = grid_policy()
    points, q = rules_of(policy)
    keep = (points[:, 2] != 2) | (points[:, 0] == 2)
    policy.set_rules(th.as_tensor(points[keep]), th.as_tensor(q[keep]))
    reduce_rule_base(policy, Recorder(lambda points, q: True), strategies=(CoreRemoval(env=grid_env, episodes=1),))
    left = policy.rule_points.numpy()
    assert np.unique(left[:, 2]).tolist() == [0.0, 1.0, 2.0, 3.0] and 2.0 in left[:, 0]


def test_core_removal_takes_a_float32_copy_of_a_core_with_it_and_breaks_ties_by_value():
    policy = grid_policy()
    points, q = rules_of(policy)
    moved = (points[:, 0] == 1) & (points[:, 1] == 2)
    points[moved, 0] = float(np.float32(1.0 + 1e-7))  # 1e-7 off the core 1: the same core
    policy.set_rules(th.as_tensor(points), th.as_tensor(q))
    report = reduce_rule_base(
        policy, Recorder(lambda points, q: True), strategies=(CoreRemoval(env=grid_env, episodes=1),), max_candidates=4
    )
    assert [c.rules_after for c in report.candidates] == [48, 36, 24, 16]  # 16 rules on the first core removed
    assert np.unique(policy.rule_points.numpy()[:, 0]).tolist() == [0.0, 3.0]
    # Equal usage summed in another order (0.1 + 0.2 + 0.3 is not 0.3 + 0.2 + 0.1 in floats): lower dimension first.
    rule_points = grid_policy().rule_points.numpy()
    x, y = rule_points[:, 0], rule_points[:, 1]
    usage = np.zeros(len(rule_points))
    usage[np.nonzero((x == 1) & (y == 0))[0][:3]] = [0.1, 0.2, 0.3]  # core 1 of dimension 0
    usage[np.nonzero((y == 1) & (x == 0))[0][:3]] = [0.3, 0.2, 0.1]  # core 1 of dimension 1
    usage[((x == 2) & (y == 3)) | ((y == 2) & (x == 3))] = 5.0  # the cores 2 are used more
    assert usage[x == 1].sum() > usage[y == 1].sum()  # 0.6000000000000001 against 0.6
    import sb3_friq.reduction as reduction

    original = reduction.rule_usage
    try:
        reduction.rule_usage = lambda policy, *args: usage[: policy.n_rules]
        report = reduce_rule_base(
            grid_policy(), Recorder(lambda points, q: True), strategies=(CoreRemoval(env=grid_env),), max_candidates=1
        )
    finally:
        reduction.rule_usage = original
    assert report.candidates[0].description.startswith("remove core 1 of state dimension 0 ")


def test_core_removal_runs_no_usage_episodes_when_nothing_is_left_to_try(monkeypatch):
    import sb3_friq.reduction as reduction

    calls = []
    original = reduction.rule_usage
    monkeypatch.setattr(reduction, "rule_usage", lambda *args: calls.append(1) or original(*args))
    reduce_rule_base(grid_policy(), Recorder(lambda points, q: True), strategies=(CoreRemoval(env=grid_env, episodes=1),))
    assert len(calls) == 4  # one before each of the four accepted removals, none after the last inner core
    calls.clear()
    report = reduce_rule_base(
        grid_policy(), Recorder(lambda points, q: True), strategies=(CoreRemoval(env=grid_env),), max_candidates=0
    )
    assert calls == [] and report.strategies[0].stopped == "max_candidates"


def test_strategy_settings_are_refused_before_any_rule_changes():
    policy = grid_policy()
    validator = Recorder(lambda points, q: True)
    changes = policy.rule_changes
    with pytest.raises(ValueError, match=r"CoreRemoval needs an env .* CoreRemoval\(env=\.\.\.\)"):
        reduce_rule_base(policy, validator, strategies=(HALF_GROUP_REMOVAL, CoreRemoval()))
    assert validator.calls == [] and policy.n_rules == 64 and policy.rule_changes == changes
    for strategy, message in (
        (CoreRemoval(env=grid_env, seed="a"), "CoreRemoval's seed must be an integer >= 0"),
        (LeastUsedRemoval(env=grid_env, seed=-1), "LeastUsedRemoval's seed must be an integer >= 0"),
        (PathPrototypes(env=grid_env, episodes=0), "PathPrototypes's episodes must be an integer >= 1"),
    ):
        with pytest.raises(ValueError, match=message):
            reduce_rule_base(policy, validator, strategies=(HALF_GROUP_REMOVAL, strategy))
        assert validator.calls == [] and policy.n_rules == 64


def test_an_exception_before_any_accepted_candidate_keeps_rule_changes():
    policy = grid_policy()
    changes = policy.rule_changes

    def validate(points: np.ndarray, q: np.ndarray) -> bool:
        if len(q) < 64:
            raise RuntimeError("validator broke")
        return True

    with pytest.raises(RuntimeError, match="validator broke"):
        reduce_rule_base(policy, Recorder(validate), strategies=(CoreRemoval(env=grid_env, episodes=1),))
    assert policy.n_rules == 64 and policy.rule_changes == changes


def test_reduce_rule_base_names_a_lone_strategy_and_a_validator_that_is_not_callable():
    policy = grid_policy()
    with pytest.raises(ValueError, match=r"strategies is a sequence of strategies, e\.g\. \('min_q',\)"):
        reduce_rule_base(policy, Recorder(lambda points, q: True), strategies="min_q")
    with pytest.raises(ValueError, match="validator must be callable"):
        reduce_rule_base(policy, 3, strategies=("min_q",))
    assert policy.n_rules == 64


def test_every_public_name_of_the_reduction_module_is_exported():
    import sb3_friq.reduction as reduction

    for name in ("PathPrototypes", "PATH_PROTOTYPES", "path_prototypes", "CoreRemoval", "CORE_REMOVAL"):
        assert name in reduction.__all__
    assert all(hasattr(reduction, name) for name in reduction.__all__)


def test_least_used_removal_needs_an_env_without_a_greedy_validator():
    with pytest.raises(ValueError, match="needs an env"):
        reduce_rule_base(grid_policy(), Recorder(lambda points, q: True), strategies=(LeastUsedRemoval(),))
    with pytest.raises(ValueError, match="episodes"):
        reduce_rule_base(grid_policy(), GreedyValidator(grid_env), strategies=(LeastUsedRemoval(episodes=0),))


def greedy_path(policy: FiveRuleBase) -> np.ndarray:
    return greedy_observations(policy, grid_env(), episodes=1, seed=0, max_steps=30)


def test_path_prototypes_on_every_visited_state_are_those_states_with_their_values():
    policy = grid_policy()
    path = greedy_path(policy)
    assert len(path) == 6 and len(np.unique(path, axis=0)) == 6  # (0, 0) ... the state before the goal
    points, q = path_prototypes(policy, path, k=6)
    # One prototype per visited state (k-means with k = the distinct points), each with every action core; on grid
    # points the answer is the rule's own consequent (exact hit), so the values are the optimal ones.
    assert len(q) == 24 and points.shape == (24, 3)
    assert {tuple(p) for p in points[:, :2].tolist()} == {tuple(s) for s in path.tolist()}
    np.testing.assert_array_equal(points[:4, 2], [0.0, 1.0, 2.0, 3.0])
    expected = {tuple(p): v for p, v in zip(policy.rule_points.numpy().tolist(), grid_values(policy))}
    np.testing.assert_allclose(q, [expected[tuple(p)] for p in points.tolist()])
    # Fewer prototypes sit between the visited states and carry the interpolated answers there.
    points, q = path_prototypes(policy, path, k=2)
    assert len(q) == 8
    np.testing.assert_allclose(q, policy.answer_q_values(points[::4, :2]).numpy().reshape(-1))


def test_path_prototypes_move_observations_onto_the_outermost_cores_and_check_k():
    policy = grid_policy()
    points, _ = path_prototypes(policy, np.array([[-5.0, 9.0]]), k=1)
    np.testing.assert_array_equal(points[:, :2], [[0.0, 3.0]] * 4)  # the cores span 0 ... 3
    for k in (0, 3):
        with pytest.raises(ValueError, match="1 <= k <= 2"):
            path_prototypes(policy, np.zeros((2, 2)), k=k)


def test_path_prototypes_search_builds_every_candidate_from_the_rules_it_started_with():
    policy = grid_policy()
    path = greedy_path(policy)
    recorder = Recorder(lambda points, q: len(q) >= 12)
    report = reduce_rule_base(policy, recorder, strategies=(PathPrototypes(env=grid_env, episodes=1),))
    # k = 6 (the visited states; 6 x 4 < 64), halving while it passes (3, then 1 fails), bisection tries 2.
    assert [c.rules_after for c in report.candidates] == [24, 12, 4, 8]
    assert [c.accepted for c in report.candidates] == [True, True, False, False]
    assert policy.n_rules == 12
    # The kept candidate is the one built from the unreduced rules, not from the 24 accepted before it.
    expected_points, expected_q = path_prototypes(grid_policy(), path, k=3)
    assert same_rules(rules_of(policy), (expected_points, expected_q))
    check_report(report, policy, 64)


def test_path_prototypes_keep_the_grid_worlds_greedy_return():
    policy = grid_policy()
    validator = GreedyValidator(grid_env)
    report = reduce_rule_base(policy, validator, strategies=(PathPrototypes(),))
    assert report.accepted >= 1 and policy.n_rules <= 24
    assert validator(policy) and validator.last_evaluation.rewards == [-5.0]


def test_confirmation_steps_back_to_the_latest_accepted_rule_base_that_passes():
    # MIN_Q with a validator that takes everything removes down to one rule; a confirming validator that wants at
    # least 40 rules sends the reduction back to the 40-rule rule base it had accepted on the way.
    policy = grid_policy()
    validator = Recorder(lambda points, q: True)
    confirm = Recorder(lambda points, q: len(q) >= 40)
    report = reduce_rule_base(policy, validator, strategies=(MIN_Q,), confirm=confirm)
    assert policy.n_rules == report.rules_after == 40
    accepted = {len(q): (points, q) for points, q, verdict in validator.calls if verdict}
    assert same_rules(rules_of(policy), accepted[40])  # an accepted candidate, bit for bit
    confirmation = report.confirmation
    assert confirmation.rules_reduced == 1 and confirmation.rules_kept == 40 and confirmation.stepped_back
    # One check of the unreduced rules, then the result and a bisection over the 64 accepted rule bases.
    assert len(confirm.calls) == 1 + confirmation.checks and confirmation.checks <= 1 + 6
    assert len(confirm.calls[0][1]) == 64 and confirm.calls[0][2]
    assert "Confirmation: the 1 rules failed; stepped back to the accepted 40 rules" in str(report)


def test_confirmation_with_a_thinned_history_keeps_an_accepted_passing_rule_base(monkeypatch):
    import sb3_friq.reduction as reduction

    monkeypatch.setattr(reduction, "MAX_HISTORY", 8)
    policy = grid_policy()
    validator = Recorder(lambda points, q: True)
    confirm = Recorder(lambda points, q: len(q) >= 40)
    report = reduce_rule_base(policy, validator, strategies=(MIN_Q,), confirm=confirm)
    accepted = {len(q): (points, q) for points, q, verdict in validator.calls if verdict}
    # (63 acceptances thinned to at most 8 evenly spread rule bases: one every 8 or 16 acceptances, so 40 or 48 rules)
    assert policy.n_rules in (40, 48) and same_rules(rules_of(policy), accepted[policy.n_rules])
    assert report.confirmation.stepped_back and confirm.predicate(*rules_of(policy))
    # Every rule base the bisection checked was one the reduction had accepted, larger ones before smaller ones.
    checked = [len(q) for _, q, _ in confirm.calls[1:]]
    assert checked[0] == 1 and all(size in accepted for size in checked)


def test_a_passing_confirmation_changes_nothing():
    plain = grid_policy()
    plain_report = reduce_rule_base(plain, GreedyValidator(grid_env), strategies=(HALF_GROUP_REMOVAL, MIN_Q))
    confirmed = grid_policy()
    confirm = GreedyValidator(grid_env, seed=7)
    report = reduce_rule_base(confirmed, GreedyValidator(grid_env), strategies=(HALF_GROUP_REMOVAL, MIN_Q), confirm=confirm)
    assert same_rules(rules_of(confirmed), rules_of(plain)) and report.rules_after == plain_report.rules_after
    assert report.confirmation.checks == 1 and not report.confirmation.stepped_back
    assert confirm.reference is not None and confirm.calls == 2  # calibrated on the unreduced rules, then one check
    assert plain_report.confirmation is None and "Confirmation" not in str(plain_report)


def test_confirmation_errors_leave_the_rules_unchanged():
    policy = grid_policy()
    original = rules_of(policy)
    with pytest.raises(ValueError, match="unreduced rule base fails confirmation"):
        reduce_rule_base(policy, lambda p: True, strategies=(MIN_Q,), confirm=lambda p: False)
    with pytest.raises(ValueError, match="confirm must be a validator"):
        reduce_rule_base(policy, lambda p: True, strategies=(MIN_Q,), confirm=3)
    assert same_rules(rules_of(policy), original)


class TenthGridWorld(GridWorld):
    """The grid world on cores 0, 0.1, 0.2, 0.3: float32 observations that equal no core in float64."""

    def __init__(self) -> None:
        super().__init__(SIZE)
        self.observation_space = spaces.Box(0.0, 0.1 * (SIZE - 1), shape=(2,), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        obs, info = super().reset(seed=seed, options=options)
        return (obs * np.float32(0.1)).astype(np.float32), info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = super().step(action)
        return (obs * np.float32(0.1)).astype(np.float32), reward, terminated, truncated, info


def test_greedy_observations_are_the_envs_own_so_they_hit_the_cores_the_learning_loop_hits() -> None:
    env = TimeLimit(TenthGridWorld(), max_episode_steps=30)
    policy = FiveRuleBase(env.observation_space, env.action_space, state_cores=[[0.1 * i for i in range(SIZE)]] * 2)
    policy.set_rules(policy.rule_points, th.as_tensor(grid_values(grid_policy())))
    path = greedy_observations(policy, env, episodes=1, seed=0, max_steps=30)
    assert path.dtype == np.float32 and len(path) == 6  # the optimal path: 6 steps to the goal
    # float32 observations snap to the cores (exact hits), as in learn(): the usage counts visits, in whole numbers.
    usage = rule_usage(policy, env, episodes=1, seed=0, max_steps=30)
    assert usage.sum() == 6.0 and set(np.unique(usage).tolist()) == {0.0, 1.0}
    # Exact hits answer with the rules' own consequents: those of the integer grid at the same cells.
    on_integer_grid = grid_policy().q_values(np.round(path.astype(np.float64) * 10)).numpy()
    np.testing.assert_array_equal(policy.q_values(path).numpy(), on_integer_grid)
