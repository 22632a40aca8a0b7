"""The fast paths (memoised weight plans, O(U) exact hits on full grids, NumPy loop) against plain dense FIVE."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_friq import FRIQ, FiveRuleBase, five
from sb3_friq.engine import HitPlan
from sb3_friq.paper import paper_policy_kwargs


class PlainFRIQ(FRIQ):
    """The online update (11) written plainly: dense [U, R] weights from all_action_weights, torch, no memo."""

    def _greedy_indices(self, observation: np.ndarray) -> np.ndarray:
        # The action choice FRIQ makes while learning (epsilon-greedy calls this), from dense weights.
        weights, _ = self.policy.all_action_weights(th.as_tensor(observation))
        return (weights @ self.policy.rule_q).argmax(dim=1).numpy()

    def train(self, gradient_steps: int, batch_size: int) -> None:
        alpha = self.lr_schedule(self._current_progress_remaining)
        if self._positions_written == self._positions_trained:
            return
        obs, actions, next_obs, rewards, terminated = self._new_transitions()
        q = self.policy.rule_q
        for i in range(len(rewards)):
            weights, _ = self.policy.all_action_weights(th.as_tensor(np.stack([obs[i], next_obs[i]])))
            target = rewards[i] + self.gamma * (1.0 - terminated[i]) * float((weights[1] @ q).max())
            td_error = target - float(weights[0, actions[i]] @ q)
            q.add_(weights[0, actions[i]], alpha=alpha * td_error)


def paper_env(quantize):
    return gym.make("sb3_friq/CartPolePaper-v0", initial_state="martin", quantize=quantize)


CASES = {
    # every observation an exact hit: O(U) plans only
    "paper_two_s1": (lambda: paper_env("two_s1"), dict(policy_kwargs=paper_policy_kwargs(), gamma=1.0)),
    # s1 = 0 observations interpolate between the s1 = -1 and +1 rules: hit and dense plans mixed
    "paper_three_s1": (lambda: paper_env("three_s1"), dict(policy_kwargs=paper_policy_kwargs(), gamma=1.0)),
    # continuous observations, never a hit: dense plans, reused from s' to s
    "cartpole": (
        lambda: gym.make("CartPole-v1"),
        dict(policy_kwargs=dict(state_cores=[[-2.4, 0, 2.4], [-2, 2], [-0.2, 0, 0.2], [-2, 2]])),
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_online_learning_equals_the_plain_dense_update(case):
    make_env, kwargs = CASES[case]
    runs = []
    for cls in (FRIQ, PlainFRIQ):
        # PlainFRIQ's train() is the update (11) alone: compare the updates, without the default's averaging at the end
        # and its traces.
        model = cls(
            "FiveRuleBase", make_env(), exploration_fraction=0.5, seed=3, averaging_start=None, trace_decay=0.0, **kwargs
        )
        model.learn(600)
        runs.append(model)
    fast, plain = runs
    assert fast.num_timesteps == plain.num_timesteps
    q_fast, q_plain = fast.policy.rule_q.numpy(), plain.policy.rule_q.numpy()
    assert np.abs(q_plain).max() > 0
    np.testing.assert_allclose(q_fast, q_plain, rtol=1e-10, atol=1e-9 * np.abs(q_plain).max())
    # The same episodes: the greedy choices agreed all along.
    assert [e["r"] for e in fast.ep_info_buffer] == pytest.approx([e["r"] for e in plain.ep_info_buffer])


def test_torch_plans_on_cpu_equal_numpy_plans():
    # device="cuda" runs the plans as torch tensors; here the same tensor code runs on the CPU.
    make_env, kwargs = CASES["paper_three_s1"]
    models = []
    for torch_plans in (False, True):
        model = FRIQ("FiveRuleBase", make_env(), exploration_fraction=0.5, seed=1, **kwargs)
        model.policy.use_torch_plans(torch_plans)
        assert model.policy.plans_use_numpy is not torch_plans
        model.learn(500)
        models.append(model)
    np.testing.assert_allclose(models[0].policy.rule_q.numpy(), models[1].policy.rule_q.numpy(), rtol=1e-12, atol=1e-9)


@pytest.mark.skipif(not th.cuda.is_available(), reason="no GPU")
def test_cuda_equals_cpu():
    make_env, kwargs = CASES["paper_three_s1"]
    models = [FRIQ("FiveRuleBase", make_env(), seed=1, device=d, **kwargs).learn(300) for d in ("cpu", "cuda")]
    np.testing.assert_allclose(models[0].policy.rule_q.numpy(), models[1].policy.rule_q.cpu().numpy(), rtol=1e-9)


def test_grid_hits_cost_one_rule_per_action():
    policy = FiveRuleBase(paper_env("two_s1").observation_space, paper_env("two_s1").action_space, **paper_policy_kwargs())
    policy.rule_q.copy_(th.randn(policy.n_rules, generator=th.Generator().manual_seed(0), dtype=th.float64))
    cores = policy.state_cores
    states = np.array([[cores[0][i % 2], cores[1][i % 3], cores[2][i % 9], cores[3][(i // 2) % 2]] for i in range(30)])
    plans = policy.action_weight_plans(states)
    assert all(isinstance(plan, HitPlan) and plan.start >= 0 for plan in plans)  # no [U, R] weights at all
    dense, hits = policy.all_action_weights(th.as_tensor(states))
    assert bool(hits.all())
    expected = (dense @ policy.rule_q).numpy()
    q = policy.rule_q.numpy()
    assert np.array_equal(np.stack([plan.q_values(q) for plan in plans]), expected)
    assert th.equal(policy.q_values(th.as_tensor(states)), th.as_tensor(expected))


def test_q_values_mixing_hits_and_misses_equal_dense_five():
    space = spaces.Box(-2.0, 2.0, shape=(3,), dtype=np.float64)
    policy = FiveRuleBase(
        space, spaces.Discrete(3), state_cores=[[-1, 0, 1], [-2, 2], [-1.5, 0.5, 1.5]], scaling=[1.0, "ruspini", 2.0, 10.0]
    )
    policy.rule_q.copy_(th.linspace(-3, 4, policy.n_rules, dtype=th.float64))
    rng = np.random.default_rng(0)
    states = rng.uniform(-2, 2, (40, 3))
    states[::3] = [[0.0, 2.0, 0.5]]  # on a grid point
    states[1::5] = [[1.0, -2.0, -1.5 + 1e-12]]  # within the hit tolerance
    dense, hits = policy.all_action_weights(th.as_tensor(states))
    assert 0 < int(hits.any(dim=1).sum()) < len(states)
    np.testing.assert_allclose(policy.q_values(th.as_tensor(states)).numpy(), (dense @ policy.rule_q).numpy(), rtol=1e-13)


def planned_q(model, obs):
    """Q~(s, .) as the learning loop reads it: the memoised plans applied to q_array."""
    return np.stack([plan.q_values(model.policy.q_array) for plan in model.policy.action_weight_plans(obs)])


def test_plans_follow_the_rules_and_the_consequents():
    model = FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=dict(state_cores=3), seed=0)
    model.learn(200)
    obs = model._last_obs
    fresh = model.policy.q_values(th.as_tensor(obs)).numpy()
    np.testing.assert_allclose(planned_q(model, obs), fresh, rtol=1e-12, atol=1e-12)
    model.policy.rule_q.add_(1.0)  # consequents changed in place: plans hold weights only
    np.testing.assert_allclose(planned_q(model, obs), fresh + 1.0, rtol=1e-12)
    # New rule points: the memoised weights must be dropped.
    points = model.policy.rule_points.clone()
    points[:, 0] *= 0.5  # moved inwards: rules must stay within the outermost cores
    model.policy.set_rules(points, model.policy.rule_q)
    moved = model.policy.q_values(th.as_tensor(obs)).numpy()
    assert not np.allclose(moved, fresh + 1.0)
    np.testing.assert_allclose(planned_q(model, obs), moved, rtol=1e-12)


def test_plan_memo_stays_within_its_budget(monkeypatch):
    from sb3_friq import policies

    monkeypatch.setattr(policies, "PLAN_CACHE_BYTES", 200_000)
    policy = FiveRuleBase(spaces.Box(-1.0, 1.0, shape=(2,)), spaces.Discrete(2), state_cores=30)  # 1800 rules
    policy.action_weight_plans(np.random.default_rng(0).uniform(-1, 1, (50, 2)))
    assert 1 <= len(policy._plan_cache) < 50  # the oldest were evicted
    assert policy._plan_cache_bytes <= 200_000
    assert policy._plan_cache_bytes == sum(plan.nbytes for plan in policy._plan_cache.values())


def _neighbourhood_pair(h):
    space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float64)
    kwargs = dict(state_cores=9)
    exact, approximate = (
        FiveRuleBase(space, spaces.Discrete(2), **kwargs),
        FiveRuleBase(space, spaces.Discrete(2), neighbourhood=h, **kwargs),
    )
    q = th.as_tensor(np.random.default_rng(1).uniform(0, 1, exact.n_rules))
    exact.rule_q.copy_(q)
    approximate.rule_q.copy_(q)
    return exact, approximate


def test_neighbourhood_error_is_within_its_bound():
    exact, approximate = _neighbourhood_pair(h=2)
    states = th.as_tensor(np.random.default_rng(2).uniform(-1, 1, (64, 3)))
    error = (approximate.q_values(states) - exact.q_values(states)).abs()
    # Bound of GridIndex.window: W_out <= (R - K) (d / rho)^lambda, rho >= h + 1/2 on Ruspini scaling.
    coordinates = five.vague_coordinates(states, exact.scalings[:-1])
    _, nearest_squared = approximate._grid.nearest(coordinates)
    window = approximate._grid.window_size
    bound = (
        (exact.n_rules - window) * (nearest_squared.sqrt() / 2.5) ** exact.lam * float(exact.rule_q.max() - exact.rule_q.min())
    )
    assert bool((error <= bound.unsqueeze(1) + 1e-15).all())
    assert float(error.max()) > 0  # an approximation indeed
    # On exact hits the window changes nothing.
    on_grid = th.tensor([[0.0, 0.25, -1.0]], dtype=th.float64)
    assert th.equal(approximate.q_values(on_grid), exact.q_values(on_grid))


def test_a_window_covering_the_grid_is_exact():
    exact, approximate = _neighbourhood_pair(h=8)
    states = th.as_tensor(np.random.default_rng(3).uniform(-1, 1, (16, 3)))
    np.testing.assert_allclose(approximate.q_values(states).numpy(), exact.q_values(states).numpy(), rtol=1e-12)


def test_neighbourhood_needs_a_full_grid():
    space = spaces.Box(-1.0, 1.0, shape=(1,))
    rules = {"points": [[-1.0, 0.0], [1.0, 1.0]]}
    with pytest.raises(ValueError, match="neighbourhood needs the full grid"):
        FiveRuleBase(space, spaces.Discrete(2), rules=rules, neighbourhood=1)
    with pytest.raises(ValueError, match="neighbourhood must be None or an integer"):
        FiveRuleBase(space, spaces.Discrete(2), neighbourhood=0)


def test_greedy_choice_for_many_envs_on_grid_hits_equals_q_values_argmax():
    env = paper_env("two_s1")
    model = FRIQ("FiveRuleBase", env, policy_kwargs=paper_policy_kwargs(), seed=0)
    policy = model.policy
    policy.rule_q.copy_(th.randn(policy.n_rules, generator=th.Generator().manual_seed(2), dtype=th.float64))
    policy.rule_q[:21] = 1.0  # ties on the first grid point: the first maximum wins
    cores = policy.state_cores
    on_cores = np.array([[cores[0][i % 2], cores[1][i % 3], cores[2][i % 9], cores[3][(i // 3) % 2]] for i in range(32)])
    on_cores[0] = [c[0] for c in cores]
    expected = policy.q_values(th.as_tensor(on_cores)).argmax(dim=1).numpy()
    np.testing.assert_array_equal(model._greedy_indices(on_cores), expected)
    assert expected[0] == 0
    mixed = on_cores.copy()
    mixed[3, 0] = 0.0  # one observation between the s1 cores: the per-plan path
    np.testing.assert_array_equal(model._greedy_indices(mixed), policy.q_values(th.as_tensor(mixed)).argmax(dim=1).numpy())


def test_factored_plans_equal_dense_weights_with_uneven_action_cores():
    # Action cores 0, 1, 3: squared action distances {0, 1, 4, 9}, so K = 4 weight rows per observation.
    space = spaces.Box(-2.0, 2.0, shape=(2,), dtype=np.float64)
    policy = FiveRuleBase(
        space,
        spaces.Box(0.0, 3.0, shape=(1,)),
        state_cores=[[-1, 0, 2], [-2, 2]],
        action_cores=[0, 1, 3],
        scaling=["ruspini", "ruspini", 1.0],
    )
    policy.rule_q.copy_(th.as_tensor(np.random.default_rng(4).normal(size=policy.n_rules)))
    states = np.random.default_rng(5).uniform(-2, 2, (6, 2))
    plans = policy.action_weight_plans(states)
    assert all(plan.delta_index is not None and plan.weights.shape == (4, 6) for plan in plans)
    dense, hits = policy.all_action_weights(th.as_tensor(states))
    assert not bool(hits.any())
    q = policy.q_array
    for plan, weights in zip(plans, dense.numpy()):
        np.testing.assert_allclose(plan.q_values(q), weights @ q, rtol=1e-13)
        for action in range(3):
            assert plan.q_value(q, action) == pytest.approx(float(weights[action] @ q), rel=1e-13)
            np.testing.assert_allclose(plan.action_weights(action)[1], weights[action], rtol=1e-12, atol=1e-300)
    before = q.copy()
    plans[0].add(q, 2, 0.7)
    np.testing.assert_allclose(q - before, 0.7 * dense.numpy()[0, 2], rtol=1e-12, atol=1e-15)


def test_factored_update_on_a_large_grid_equals_the_dense_update():
    policy = FiveRuleBase(spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float64), spaces.Discrete(2), state_cores=[64, 64])
    policy.rule_q.copy_(th.as_tensor(np.random.default_rng(6).normal(size=policy.n_rules)))
    plan = policy.action_weight_plans(np.array([[0.1234, -0.5678]]))[0]
    assert plan.delta_index is not None and plan.weights.shape[1] == 4096  # the per-column path
    dense = policy.rule_weights(th.tensor([[0.1234, -0.5678]], dtype=th.float64), th.tensor([1]))[0].numpy()
    q = policy.q_array
    before = q.copy()
    plan.add(q, 1, -2.5)
    np.testing.assert_allclose(q - before, -2.5 * dense, rtol=1e-10, atol=1e-15)
    assert plan.q_value(q, 1) == pytest.approx(float(dense @ q), rel=1e-12)


def test_the_memo_never_evicts_a_plan_it_is_about_to_return(monkeypatch):

    policy = FiveRuleBase(spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float64), spaces.Discrete(2), state_cores=30)
    states = np.random.default_rng(7).uniform(-1, 1, (3, 2))
    one_plan = policy.action_weight_plans(states[:1])[0].nbytes
    policy.engine.plan_cache_bytes = int(1.5 * one_plan)  # room for one plan only
    plans = policy.action_weight_plans(states)  # the first was a hit in the memo, then evicted by the new ones
    assert len(plans) == 3 and all(plan is not None for plan in plans)


def test_copies_of_a_model_learn_into_their_own_rule_q():
    import copy

    model = FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=dict(state_cores=3), seed=0)
    model.learn(50)
    twin = copy.deepcopy(model)
    assert np.shares_memory(twin.policy.q_array, twin.policy.rule_q.numpy())
    before = twin.policy.rule_q.clone()
    twin.learn(200)
    assert not th.equal(twin.policy.rule_q, before)  # learning changed the copy's own consequents
