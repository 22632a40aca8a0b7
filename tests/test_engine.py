"""
The invariant suite of the FIVE engine (in the style of scipy's RBFInterpolator tests): one abstract suite, one
subclass per path through :class:`sb3_friq.engine.FiveEngine`, each run on every backend, all against a plainly
written FIVE (``docs/method.md`` sections 3-5).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_friq import FRIQ, FiveRuleBase, TakagiSugenoRuleBase, five, kernels
from sb3_friq.engine import FactoredPlan, HitPlan, RowsPlan
from tests.envs import GridWorld

BACKENDS = ["numba", "numpy", "torch"] if kernels.NUMBA_ENABLED else ["numpy", "torch"]


def reference_five(
    policy: FiveRuleBase, states: np.ndarray, nearest: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    FIVE written plainly, one (observation, action core) pair at a time: scaled distances (8) in the vague environment
    (NaN "don't care" adds nothing), exact hits share the weight, else Shepard weights ``d^-lambda`` (9), normalised
    through ``(d_min / d)^lambda`` so that nothing overflows.

    :param nearest: ``k``: over only the ``k`` rules nearest each pair (``nearest_rules``; equal distances to the lower
        rule number), ``None``: over every rule
    :return: ``[B, U]`` conclusions, ``[B, U, R]`` weights, ``[B, U]`` hits
    """
    rules = five.vague_coordinates(policy.rule_points, policy.scalings).numpy()
    q = policy.rule_q.numpy()
    actions = policy.scalings[-1].coordinates(th.tensor(policy.action_cores, dtype=th.float64)).numpy()
    out = np.zeros((len(states), policy.n_actions))
    weights = np.zeros((len(states), policy.n_actions, policy.n_rules))
    hits = np.zeros((len(states), policy.n_actions), dtype=bool)
    for b, state in enumerate(states):
        coordinates = five.vague_coordinates(th.as_tensor(state, dtype=th.float64).reshape(1, -1), policy.scalings[:-1])
        for u, action in enumerate(actions):
            point = np.append(coordinates.numpy()[0], action)
            diff = np.nan_to_num(point - rules, nan=0.0)
            scale = max(np.abs(diff).max(), 1e-300)
            distance = np.sqrt(((diff / scale) ** 2).sum(axis=1)) * scale
            kept = np.arange(policy.n_rules) if nearest is None else np.argsort(distance, kind="stable")[:nearest]
            hit = distance[kept] <= policy.hit_tolerance
            if hit.any():
                w = hit / hit.sum()
            else:
                w = (distance[kept].min() / distance[kept]) ** policy.lam
                w = w / w.sum()
            weights[b, u, kept], hits[b, u] = w, hit.any()
            out[b, u] = weights[b, u] @ q
    return out, weights, hits


class EngineInvariants:
    """Every path must pass these. Subclasses give the rule base, the observations and the plan type they exercise."""

    plan_type: type = RowsPlan
    tolerance = 1e-12

    @pytest.fixture(params=BACKENDS)
    def policy(self, request: pytest.FixtureRequest) -> FiveRuleBase:
        policy = self.make_policy()
        policy.use_backend(request.param)
        assert policy.engine.backend == request.param
        rng = np.random.default_rng(11)
        policy.rule_q.copy_(th.as_tensor(rng.uniform(-5.0, 20.0, policy.n_rules)))
        return policy

    def make_policy(self) -> FiveRuleBase:
        raise NotImplementedError

    def states(self, policy: FiveRuleBase) -> np.ndarray:
        raise NotImplementedError

    def reference(self, policy: FiveRuleBase, states: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return reference_five(policy, states)

    def test_the_path_is_the_one_meant(self, policy):
        plans = policy.action_weight_plans(self.states(policy))
        assert all(isinstance(plan, self.plan_type) for plan in plans), {type(plan).__name__ for plan in plans}

    def test_q_values_equal_plain_five(self, policy):
        states = self.states(policy)
        expected, _, _ = self.reference(policy, states)
        q_range = float(policy.rule_q.max() - policy.rule_q.min())
        np.testing.assert_allclose(policy.q_values(states).numpy(), expected, rtol=0, atol=self.tolerance * q_range)

    def test_weights_and_hits_equal_plain_five(self, policy):
        states = self.states(policy)
        _, weights, hits = self.reference(policy, states)
        got, got_hits = policy.all_action_weights(states)
        np.testing.assert_allclose(got.numpy(), weights, rtol=0, atol=self.tolerance)
        np.testing.assert_allclose(got.numpy().sum(axis=2), 1.0, rtol=1e-12)
        assert np.array_equal(got_hits.numpy(), hits)
        actions = np.arange(len(states)) % policy.n_actions
        rows = policy.rule_weights(states, actions).numpy()
        np.testing.assert_allclose(rows, weights[np.arange(len(states)), actions], rtol=0, atol=self.tolerance)

    def test_batched_q_values_are_the_learning_loops_numbers(self, policy):
        states = self.states(policy)
        planned = np.stack([np.asarray(plan.q_values(policy.q_array)) for plan in policy.action_weight_plans(states)])
        policy.engine.cache.clear()  # rebuilt plans, one observation at a time: the same numbers, bit for bit
        assert np.array_equal(policy.q_values(states).numpy(), planned)
        assert np.array_equal(np.concatenate([policy.q_values(s[None]).numpy() for s in states]), planned)
        # The learning loop's one-observation path (plan_of), in float64 and float32: the same plans as the batch.
        for dtype in (np.float64, np.float32):
            policy.engine.cache.clear()
            plans = policy.action_weight_plans(states.astype(dtype))
            batch = np.stack([np.asarray(plan.q_values(policy.q_array)) for plan in plans])
            policy.engine.cache.clear()
            plans = [policy.engine.plan_of(s.astype(dtype)[None]) for s in states]
            single = np.stack([np.asarray(plan.q_values(policy.q_array)) for plan in plans])
            assert np.array_equal(single, batch)

    def test_equal_consequents_tie_exactly_and_the_first_maximum_wins(self, policy):
        policy.rule_q.fill_(20.0)  # an optimistic q_init: every conclusion must be exactly 20, every choice action 0
        states = self.states(policy)
        values = policy.q_values(states).numpy()
        assert np.all(values == 20.0)
        assert np.all(policy.greedy_indices(states) == 0)
        actions, _ = policy.predict(states.astype(policy.observation_space.dtype), deterministic=True)
        first = policy.action_from_index(np.zeros(len(states), dtype=np.int64))
        assert np.array_equal(np.asarray(actions).reshape(len(states), -1), np.asarray(first).reshape(len(states), -1))

    def test_update_11_equals_the_plain_update(self, policy):
        states = self.states(policy)
        _, weights, _ = self.reference(policy, states)
        plans = policy.action_weight_plans(states)
        for b, plan in enumerate(plans[:4]):
            action = b % policy.n_actions
            before = policy.rule_q.numpy().copy()
            expected_after = before + 0.37 * weights[b, action]
            plan.add(policy.q_array, action, 0.37)
            np.testing.assert_allclose(policy.rule_q.numpy(), expected_after, rtol=0, atol=1e-12 * np.abs(before).max())

    def test_array_likes_are_accepted(self, policy):
        state = self.states(policy)[0]
        expected = policy.q_values(state[None]).numpy()
        for given in (state, state.tolist(), th.as_tensor(state), state[None], state.astype(np.float64)):
            np.testing.assert_array_equal(policy.q_values(given).numpy(), expected)
        np.testing.assert_array_equal(policy.rule_weights(state.tolist(), [0]).numpy(), policy.rule_weights(state, 0).numpy())
        action = policy.action_from_index(np.array([0]))[0]
        rows = policy.explain(th.as_tensor(state), action=action, threshold=0.0)
        again = policy.explain(state.tolist(), action=action, threshold=0.0)
        assert [(r["rule"], r["weight"], r["q"]) for r in rows] == [(r["rule"], r["weight"], r["q"]) for r in again]
        assert abs(sum(row["weight"] for row in rows) - 1.0) < 1e-12

    def test_wrong_observations_are_refused(self, policy):
        state = self.states(policy)[0]
        with pytest.raises(ValueError, match="shape"):
            policy.q_values(np.concatenate([state, state]))
        bad = state.copy()
        bad[0] = np.nan
        with pytest.raises(ValueError, match=r"NaN or inf in dimension\(s\) \[0\]"):
            policy.q_values(bad)


def _grid_policy(**kwargs) -> FiveRuleBase:
    space = spaces.Box(-2.0, 2.0, shape=(3,), dtype=np.float64)
    defaults = dict(state_cores=[[-1, 0, 1], [-2, -0.5, 2], [-1.5, 0.5, 1.5]], scaling=[1.0, "ruspini", 2.0, 10.0])
    return FiveRuleBase(space, spaces.Discrete(3), **{**defaults, **kwargs})


class TestGridHits(EngineInvariants):
    """Observations on the grid points (and within the tolerance): O(U) hit plans."""

    plan_type = HitPlan

    def make_policy(self) -> FiveRuleBase:
        return _grid_policy()

    def states(self, policy: FiveRuleBase) -> np.ndarray:
        rng = np.random.default_rng(1)
        cores = policy.state_cores
        points = np.array([[c[rng.integers(len(c))] for c in cores] for _ in range(12)])
        points[1, 0] += 1e-12  # within the hit tolerance
        return points


class TestFactoredGridMisses(EngineInvariants):
    """A full grid, observations between the cores: factored plans."""

    plan_type = FactoredPlan

    def make_policy(self) -> FiveRuleBase:
        return _grid_policy()

    def states(self, policy: FiveRuleBase) -> np.ndarray:
        return np.random.default_rng(2).uniform(-2.5, 2.5, (12, 3))  # some beyond the outer cores


class TestFactoredUnevenActionCores(EngineInvariants):
    """A 1-D Box action with uneven cores: several distinct action distances, fractional lambda."""

    plan_type = FactoredPlan

    def make_policy(self) -> FiveRuleBase:
        space = spaces.Box(-2.0, 2.0, shape=(2,), dtype=np.float64)
        return FiveRuleBase(
            space, spaces.Box(0.0, 3.0, shape=(1,)), state_cores=[[-1, 0, 2], [-2, 2]], action_cores=[0, 1, 3],
            scaling=["ruspini", "ruspini", 1.0], lam=2.7,
        )  # fmt: skip

    def states(self, policy: FiveRuleBase) -> np.ndarray:
        return np.random.default_rng(3).uniform(-2, 2, (10, 2))


class TestFactoredLargeLambda(EngineInvariants):
    """A Shepard power above the kernels' multiplication range (integer lambda up to 31): exp/log powers."""

    plan_type = FactoredPlan

    def make_policy(self) -> FiveRuleBase:
        return _grid_policy(lam=40.0)

    def states(self, policy: FiveRuleBase) -> np.ndarray:
        return np.random.default_rng(9).uniform(-2.0, 2.0, (8, 3))


class TestNeighbourhoodWindow(EngineInvariants):
    """The online window path, with a window that covers the whole grid (then exact)."""

    def make_policy(self) -> FiveRuleBase:
        return _grid_policy(neighbourhood=3)

    def states(self, policy: FiveRuleBase) -> np.ndarray:
        return np.random.default_rng(4).uniform(-2, 2, (10, 3))

    def test_the_path_is_the_one_meant(self, policy):
        plans = policy.action_weight_plans(self.states(policy))
        assert all(isinstance(plan, RowsPlan) and plan.rules is not None for plan in plans)


class TestDenseSparseRules(EngineInvariants):
    """A sparse rule base with "don't care" antecedents: dense plans, some exact hits."""

    def make_policy(self) -> FiveRuleBase:
        rng = np.random.default_rng(5)
        points = rng.integers(-2, 3, size=(40, 3)).astype(float)
        points[:, 2] = rng.integers(0, 2, size=40)
        points[::7, 1] = np.nan
        points = np.unique(np.where(np.isnan(points), np.inf, points), axis=0)
        points = np.where(np.isinf(points), np.nan, points)
        space = spaces.Box(-3.0, 3.0, shape=(2,), dtype=np.float64)
        return FiveRuleBase(space, spaces.Discrete(2), rules={"points": points.tolist()}, state_cores=[[-2, 2], [-2, 2]])

    def states(self, policy: FiveRuleBase) -> np.ndarray:
        states = np.random.default_rng(6).uniform(-3, 3, (10, 2))
        states[0] = policy.rule_points[0, :2].nan_to_num(0.0).numpy()
        return states


class NearestRulesInvariants(EngineInvariants):
    """``nearest_rules=k``: plans over the union of each action core's k nearest rules, against the plain k-nearest FIVE."""

    def reference(self, policy: FiveRuleBase, states: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return reference_five(policy, states, nearest=policy.nearest_rules)

    def test_the_path_is_the_one_meant(self, policy):
        plans = policy.action_weight_plans(self.states(policy))
        k = policy.nearest_rules
        assert all(isinstance(plan, RowsPlan) and plan.rules is not None for plan in plans)
        assert all(k <= len(plan.rules) <= k * policy.n_actions for plan in plans)
        for plan in plans:  # each action core weighs at most k rules
            assert all(np.count_nonzero(np.asarray(plan.action_weights(u)[1])) <= k for u in range(policy.n_actions))


class TestNearestRulesSparse(NearestRulesInvariants):
    """A sparse rule base with "don't care" antecedents and some exact hits, 5 nearest rules."""

    def make_policy(self) -> FiveRuleBase:
        sparse = TestDenseSparseRules().make_policy()
        return FiveRuleBase(
            sparse.observation_space, sparse.action_space, rules={"points": sparse.rule_points.tolist()},
            state_cores=[[-2, 2], [-2, 2]], nearest_rules=5,
        )  # fmt: skip

    def states(self, policy: FiveRuleBase) -> np.ndarray:
        return TestDenseSparseRules().states(policy)


class TestNearestRulesFullGrid(NearestRulesInvariants):
    """A full grid without a window and a small lambda: the k nearest replace the factored plans."""

    def make_policy(self) -> FiveRuleBase:
        return _grid_policy(nearest_rules=4, lam=2.0)

    def states(self, policy: FiveRuleBase) -> np.ndarray:
        return np.random.default_rng(13).uniform(-2, 2, (10, 3))


class TestNearestRulesAfterTheWindow(NearestRulesInvariants):
    """A window rule base reduced by two rules: the window stops, the 6 nearest rules answer."""

    def make_policy(self) -> FiveRuleBase:
        policy = _grid_policy(neighbourhood=1, nearest_rules=6, lam=2.0)
        assert policy.engine.grid is not None  # the window acts on the full grid
        policy.remove_rules([0, 40])
        return policy

    def states(self, policy: FiveRuleBase) -> np.ndarray:
        return np.random.default_rng(14).uniform(-2, 2, (10, 3))


class TestUniverseScalingGrid(EngineInvariants):
    """A full grid in a vague environment with universe snapping (FRIRL's "fixres"): observations near the cores snap
    onto them (hits), others between them (factored or dense plans)."""

    plan_type = object  # hits and misses both

    def make_policy(self) -> FiveRuleBase:
        universes = [{"factor": f, "universe": (-3.0, 3.0, 61)} for f in (1.0, 2.0, 0.5)] + [
            {"factor": 3.0, "universe": (-1, 3, 5)}
        ]
        return _grid_policy(scaling=universes)

    def states(self, policy: FiveRuleBase) -> np.ndarray:
        states = np.random.default_rng(10).uniform(-2.0, 2.0, (10, 3))
        states[0] = [1.02, -0.49, 0.51]  # within half a universe step (0.05) of a grid point
        return states


class TestUniverseScalingSparse(EngineInvariants):
    """A sparse rule base (construction-like) with universe snapping: dense plans."""

    def make_policy(self) -> FiveRuleBase:
        rng = np.random.default_rng(11)
        points = np.unique(rng.integers(-4, 5, size=(30, 3)) * np.array([0.25, 0.5, 1.0]), axis=0)
        points[:, 2] = np.abs(points[:, 2]) % 2
        points = np.unique(points, axis=0)
        space = spaces.Box(-3.0, 3.0, shape=(2,), dtype=np.float64)
        universes = [{"factor": 1.0, "universe": (-3.0, 3.0, 41)}, {"factor": 4.0, "universe": (-3.0, 3.0, 121)},
                     {"factor": 10.0, "universe": (-2.0, 2.0, 41)}]  # fmt: skip
        return FiveRuleBase(space, spaces.Discrete(2), rules={"points": points.tolist()}, state_cores=[[-1, 1], [-2, 2]],
                            scaling=universes)  # fmt: skip

    def states(self, policy: FiveRuleBase) -> np.ndarray:
        states = np.random.default_rng(12).uniform(-3, 3, (10, 2))
        states[0] = policy.rule_points[0, :2].numpy() + 0.01  # snaps onto a rule: a hit
        return states


class TestRescaledHugeCoordinates(EngineInvariants):
    """Coordinates near 1e200: squared distances would overflow, the rescaled path must not."""

    def make_policy(self) -> FiveRuleBase:
        space = spaces.Box(-1e20, 1e20, shape=(2,), dtype=np.float64)
        cores = [[-1e10, 0.0, 1e10], [-1.0, 1.0]]
        return FiveRuleBase(space, spaces.Discrete(2), state_cores=cores, scaling=[1e190, 1.0, 1.0])

    def states(self, policy: FiveRuleBase) -> np.ndarray:
        return np.random.default_rng(7).uniform(-1, 1, (8, 2)) * np.array([1e10, 1.0])


def test_float32_observations_on_the_cores_are_exact_hits():
    space = spaces.Box(-1, 1, (2,), dtype=np.float32)
    policy = FiveRuleBase(space, spaces.Discrete(2), state_cores=[[-1, 0.2, 1], [-0.7, 0.3]])
    for backend in BACKENDS:
        policy.use_backend(backend)
        obs = np.array([[0.2, 0.3], [1.0, -0.7]], dtype=np.float32)
        plans = policy.action_weight_plans(obs)
        assert all(isinstance(plan, HitPlan) for plan in plans), backend
        # float64 observations are judged at float64 precision: float32(0.2) as float64 is not the core 0.2.
        assert not isinstance(policy.action_weight_plans(obs.astype(np.float64))[0], HitPlan)


class TenthsGrid(GridWorld):
    """GridWorld whose float32 observations are tenths (0.1, 0.2, ...): none is a float64 core exactly."""

    def reset(self, **kwargs):
        obs, info = super().reset(**kwargs)
        return (obs * np.float32(0.1)).astype(np.float32), info

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        return (obs * np.float32(0.1)).astype(np.float32), reward, terminated, truncated, info


def test_float32_observations_on_the_cores_learn_as_tabular_q_learning():
    env = TenthsGrid(size=4)
    env.observation_space = spaces.Box(0.0, 0.3, shape=(2,), dtype=np.float32)
    model = FRIQ("FiveRuleBase", env, policy_kwargs=dict(state_cores=[[0.0, 0.1, 0.2, 0.3]] * 2), seed=0)
    model.learn(300)
    assert model._stat_count > 0 and model._hit_count == model._stat_count  # every update an exact hit


def test_takagi_sugeno_plans_equal_membership_products():
    space = spaces.Box(-5.0, 5.0, (2,), dtype=np.float64)
    policy = TakagiSugenoRuleBase(space, spaces.Discrete(2), state_cores=[[-1.0, 0.0, 2.0], [0.0, 1.0]])
    policy.rule_q.copy_(th.linspace(-1, 3, policy.n_rules, dtype=th.float64))
    states = np.random.default_rng(8).uniform(-2, 3, (6, 2))
    weights, _ = policy.all_action_weights(states)
    for b, (x, y) in enumerate(states):
        mx = [np.interp(x, [-1.0, 0.0, 2.0], one_hot) for one_hot in ([1, 0, 0], [0, 1, 0], [0, 0, 1])]
        my = np.interp(y, [0.0, 1.0], [1, 0]), np.interp(y, [0.0, 1.0], [0, 1])
        for u in range(2):
            expected = np.array([mx[i] * my[j] * (v == u) for i in range(3) for j in range(2) for v in range(2)])
            np.testing.assert_allclose(weights[b, u].numpy(), expected, atol=1e-14)
    np.testing.assert_allclose(policy.q_values(states).numpy(), (weights @ policy.rule_q).numpy(), rtol=1e-13)
    policy.set_rules(policy.rule_points, policy.rule_q * 2)  # new consequents on the same grid are fine
    with pytest.raises(ValueError, match="keeps the full grid"):
        policy.remove_rules([0])


def _plain_replay_update(policy, batch, alpha, gamma):
    """The replay update written plainly with dense weights: every sample's increment (11) from the same q, each rule
    moving by the weighted sum of increments divided by max(1, its weight mass)."""
    q = policy.rule_q.clone()
    actions = policy.action_index_array(batch.actions.numpy(), scaled=False)
    next_weights, _ = policy.all_action_weights(batch.next_observations.numpy())
    weights = policy.rule_weights(batch.observations.numpy(), actions)
    target = batch.rewards.reshape(-1).double() + gamma * (1 - batch.dones.reshape(-1).double()) * (next_weights @ q).amax(1)
    td_error = target - weights @ q
    return q + alpha * (td_error @ weights) / weights.sum(0).clamp_min(1.0)


def test_replay_samples_are_sb3s_samples():
    model = FRIQ("FiveRuleBase", "CartPole-v1", replay=True, learning_starts=50, policy_kwargs=dict(state_cores=3), seed=0)
    model.learn(200)
    state = np.random.get_state()
    ours = model._sample_replay(16)
    np.random.set_state(state)
    theirs = model.replay_buffer.sample(16)
    np.testing.assert_array_equal(ours[0], theirs.observations.numpy())
    np.testing.assert_array_equal(ours[1], model.policy.action_index_array(theirs.actions.numpy()))
    np.testing.assert_array_equal(ours[2], theirs.next_observations.numpy())
    np.testing.assert_array_equal(ours[3], theirs.rewards.reshape(-1).double().numpy())
    np.testing.assert_array_equal(ours[4], theirs.dones.reshape(-1).double().numpy())
    np.testing.assert_array_equal(ours[5], np.full(16, model.gamma))  # one-step samples: gamma


@pytest.mark.parametrize("case", ["grid hits", "continuous", "window", "nearest"])
def test_replay_minibatch_update_equals_the_plain_update(case):
    if case == "grid hits":
        grid = dict(state_cores=[[0, 1, 2, 3]] * 2)
        model = FRIQ("FiveRuleBase", GridWorld(size=4), replay=True, policy_kwargs=grid, seed=0)
    elif case == "window":  # replay with neighbourhood plans, as friq.yml's Acrobot-v1 and MountainCarContinuous-v0
        window = dict(state_cores=5, neighbourhood=1)
        model = FRIQ("FiveRuleBase", "CartPole-v1", replay=True, policy_kwargs=window, seed=0)
    elif case == "nearest":  # replay over the 10 nearest rules of each pair, on a grid without a window
        nearest = dict(state_cores=3, nearest_rules=10, lam=2.0)
        model = FRIQ("FiveRuleBase", "CartPole-v1", replay=True, policy_kwargs=nearest, seed=0)
    else:
        model = FRIQ("FiveRuleBase", "CartPole-v1", replay=True, policy_kwargs=dict(state_cores=3), seed=0)
    model.learn(300)
    rng = np.random.default_rng(0)
    model.policy.rule_q.copy_(th.as_tensor(rng.normal(size=model.policy.n_rules)))
    batch = model.replay_buffer.sample(32)
    batch = batch._replace(rewards=batch.rewards + th.as_tensor(rng.normal(size=(32, 1)), dtype=th.float32))
    if case == "window":  # the window acts: each observation weighs 3^4 x 2 of the 1250 rules
        plans = model.policy.action_weight_plans(batch.observations.numpy())
        assert all(plan.action_weights(0)[0] is not None and len(plan.action_weights(0)[0]) == 162 for plan in plans)
    if case == "nearest":  # each pair weighs its 10 nearest of the 162 rules
        plans = model.policy.action_weight_plans(batch.observations.numpy())
        assert all(np.count_nonzero(plan.dense_weights(a, 162)) == 10 for plan in plans for a in (0, 1))
    expected = _plain_replay_update(model.policy, batch, 0.3, model.gamma)
    arrays = (
        batch.observations.numpy(),
        model.policy.action_index_array(batch.actions.numpy(), scaled=False),
        batch.next_observations.numpy(),
        batch.rewards.reshape(-1).double().numpy(),
        batch.dones.reshape(-1).double().numpy(),
        np.full(32, model.gamma),
    )
    model._sample_replay = lambda size: arrays
    model._train_replay(1, 32, 0.3)
    np.testing.assert_allclose(model.policy.rule_q.numpy(), expected.numpy(), rtol=1e-10, atol=1e-12)
