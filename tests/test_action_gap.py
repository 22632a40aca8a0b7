"""Advantage learning (``action_gap``): tabular advantage learning on exact hits in every update mode, by hand off them."""

import numpy as np
import pytest
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_friq import FRIQ
from tests.envs import GridWorld, ScriptedEnv, record_replay_batches
from tests.test_traces import MAX_STEPS, SIZE, RecordAllActions, tabular_watkins_q_lambda

GAP = 0.5


def grid_model(n_envs: int = 1, **kwargs) -> FRIQ:
    env = DummyVecEnv([lambda: TimeLimit(GridWorld(SIZE), max_episode_steps=MAX_STEPS)] * n_envs)
    settings = dict(learning_rate=0.5, gamma=0.9, exploration_initial_eps=0.3, exploration_final_eps=0.3, seed=0)
    return FRIQ(
        "FiveRuleBase", env, policy_kwargs=dict(state_cores=[list(range(SIZE))] * 2, q_init=0.0), **{**settings, **kwargs}
    )


@pytest.mark.parametrize(
    "n_envs, lam, kind, half, backend",
    [
        (1, 0.0, "accumulating", None, "numba"),  # one transition per update: _train_one
        (1, 0.0, "accumulating", None, "torch"),
        (2, 0.0, "accumulating", None, "numba"),  # several per update: the batched online loop
        (1, 0.9, "replacing", None, "numba"),  # Watkins's Q(lambda)
        (2, 0.5, "accumulating", 3.0, "numba"),  # with visit-counted rates
    ],
)
def test_exact_hits_reproduce_tabular_advantage_learning(n_envs, lam, kind, half, backend):
    steps = 400
    model = grid_model(n_envs, action_gap=GAP, trace_decay=lam, trace_kind=kind, alpha_half_visits=half)
    model.policy.use_backend(backend)
    recorder = RecordAllActions()
    model.learn(steps * n_envs, callback=recorder)
    q_table, flags, _, _ = tabular_watkins_q_lambda(
        recorder.actions, 0.5, 0.9, lam, n_envs, replacing=kind == "replacing", half_visits=half, action_gap=GAP
    )
    np.testing.assert_allclose(model.policy.rule_q.numpy(), q_table.reshape(-1), rtol=0, atol=1e-12)
    assert model._hit_count == model._stat_count  # every update was an exact hit
    # The gap acted: exploratory actions were taken, and the same actions without the correction give another table.
    assert sum(flags) > 0
    plain, _, _, _ = tabular_watkins_q_lambda(recorder.actions, 0.5, 0.9, lam, n_envs, kind == "replacing", half)
    assert not np.allclose(plain, q_table)


@pytest.mark.parametrize("backend", ["numba", "torch"])  # the vectorised exact-hit minibatch, and the general one
def test_replay_minibatches_reproduce_tabular_advantage_learning(backend):
    alpha, gamma = 0.5, 0.9
    model = grid_model(replay=True, batch_size=8, action_gap=GAP, learning_rate=alpha, gamma=gamma)
    model.policy.use_backend(backend)
    batches = record_replay_batches(model)
    model.learn(300)
    # Tabular advantage learning over the same minibatches: each sampled (s, a) moves by the mean of its increments.
    q = np.zeros(SIZE * SIZE * 4)
    for observations, actions, next_observations, rewards, dones, _ in batches:
        rows = (observations[:, 0] * SIZE + observations[:, 1]).astype(int) * 4
        next_rows = (next_observations[:, 0] * SIZE + next_observations[:, 1]).astype(int) * 4
        values = q[rows[:, None] + np.arange(4)]
        rules = rows + actions
        target = rewards + gamma * (1.0 - dones) * q[next_rows[:, None] + np.arange(4)].max(axis=1)
        increments = alpha * (target - q[rules] - GAP * (values.max(axis=1) - q[rules]))
        q += np.bincount(rules, weights=increments, minlength=len(q)) / np.maximum(np.bincount(rules, minlength=len(q)), 1)
    assert len(batches) > 250
    np.testing.assert_allclose(model.policy.rule_q.numpy(), q, rtol=0, atol=1e-12)


def test_interpolated_transitions_by_hand():
    # Off the cores (every rule weighs in): target (11) minus beta * (max_u Q~(s, u) - Q~(s, a)). The first action is
    # greedy (SB3 starts epsilon at 0); the second is drawn with epsilon 1, and the seed makes it the non-greedy one.
    observations = np.array([[0.25, -0.375], [0.75, 0.125], [-0.5, 0.625]])
    cores = [[-1.0, 1.0], [-1.0, 1.0]]
    points = np.array([[x, y, a] for x in cores[0] for y in cores[1] for a in (0.0, 1.0)])
    q0 = np.linspace(-1.0, 1.0, 8)
    rule_base = dict(state_cores=cores, rules={"points": points, "q": q0}, scaling="ruspini")

    def learnt(action_gap):
        model = FRIQ(
            "FiveRuleBase", ScriptedEnv(observations, rewards=[2.5, -1.0]), learning_rate=0.4, gamma=0.9,
            action_gap=action_gap, exploration_initial_eps=1.0, exploration_final_eps=1.0, policy_kwargs=rule_base, seed=1,
        )  # fmt: skip
        recorder = RecordAllActions()
        model.learn(2, callback=recorder)
        return model.policy.rule_q.numpy(), [actions[0] for actions in recorder.actions]

    def weights(state, action):
        coordinates = np.array([*(np.asarray(state) + 1) / 2, action])
        distances = np.linalg.norm((points + np.array([1, 1, 0])) / np.array([2, 2, 1]) - coordinates, axis=1)
        w = distances**-3.0  # lambda = the number of antecedents
        return w / w.sum()

    def by_hand(action_gap, actions):
        q, gaps = q0.copy(), []
        for t, (reward, action) in enumerate(zip([2.5, -1.0], actions, strict=True)):
            s, s_next = observations[t], observations[t + 1]
            values = [weights(s, a) @ q for a in (0.0, 1.0)]
            td_error = reward + 0.9 * max(weights(s_next, a) @ q for a in (0.0, 1.0)) - values[action]
            gaps.append(max(values) - values[action])
            q = q + 0.4 * (td_error - action_gap * gaps[-1]) * weights(s, float(action))
        return q, gaps

    q_gap, actions = learnt(GAP)
    q_plain, plain_actions = learnt(0.0)
    expected, gaps = by_hand(GAP, actions)
    assert plain_actions == actions and gaps[0] == 0.0 and gaps[1] > 0.05  # the second action is not the greedy one
    np.testing.assert_allclose(q_plain, by_hand(0.0, actions)[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(q_gap, expected, rtol=1e-12, atol=1e-12)
    assert not np.allclose(q_gap, q_plain)


def test_a_zero_gap_is_the_paper_update_bit_for_bit():
    a = grid_model(action_gap=0.0)
    a.learn(300)
    b = grid_model()
    b.learn(300)
    assert np.array_equal(a.policy.rule_q.numpy(), b.policy.rule_q.numpy())
    c = grid_model(action_gap=GAP)
    c.learn(300)
    assert not np.array_equal(a.policy.rule_q.numpy(), c.policy.rule_q.numpy())


@pytest.mark.parametrize("value", [1.0, -0.1, float("nan"), "0.5", None])
def test_bad_action_gaps_are_refused(value):
    with pytest.raises(ValueError, match=r"action_gap must be in \[0, 1\)"):
        grid_model(action_gap=value)


def test_action_gap_is_refused_with_construction():
    with pytest.raises(ValueError, match=r"action_gap > 0 .* construction"):
        FRIQ("FiveRuleBase", GridWorld(3), action_gap=0.5, policy_kwargs=dict(state_cores=3, construct=True))


def test_action_gap_is_saved_and_loaded(tmp_path):
    model = grid_model(action_gap=GAP)
    model.learn(50)
    model.save(tmp_path / "gap.zip")
    assert FRIQ.load(tmp_path / "gap.zip").action_gap == GAP
    assert FRIQ.load(tmp_path / "gap.zip", action_gap=0.2).action_gap == 0.2
