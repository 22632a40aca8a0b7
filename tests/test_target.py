"""The target rule base (``target_update_interval``) and Double Q-learning's target (``double_q``): tabular Q-learning
with a target table on exact hits, the paper's update bit for bit at interval 1, copies that follow the rule base."""

import numpy as np
import pytest
import torch as th
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_friq import FRIQ
from tests.envs import GridWorld, record_replay_batches
from tests.test_safe_load import rewrite
from tests.test_traces import MAX_STEPS, SIZE, RecordAllActions

ALPHA, GAMMA = 0.5, 0.9


def grid_model(n_envs: int = 1, **kwargs) -> FRIQ:
    env = DummyVecEnv([lambda: TimeLimit(GridWorld(SIZE), max_episode_steps=MAX_STEPS)] * n_envs)
    settings = dict(learning_rate=ALPHA, gamma=GAMMA, exploration_initial_eps=0.3, exploration_final_eps=0.3, seed=0)
    return FRIQ(
        "FiveRuleBase", env, policy_kwargs=dict(state_cores=[list(range(SIZE))] * 2, q_init=0.0), **{**settings, **kwargs}
    )


def bootstrap(q: np.ndarray, target: np.ndarray | None, cell: tuple[int, int], double: bool) -> float:
    """max_b Q(s', b), or the target's max, or (double) the target's value of Q's first-ranked action."""
    if target is None:
        return float(q[cell].max())
    if double:
        return float(target[cell][int(q[cell].argmax())])
    return float(target[cell].max())


def tabular_q_learning_with_target(
    actions: list[list[int]], n_envs: int, interval: int | None, double: bool
) -> tuple[np.ndarray, int]:
    """
    Textbook one-step Q-learning on GridWorld with a target table (DQN's schedule: a copy of the table every ``interval``
    environment steps, counted over all envs, the first before the first update), written independently of FRIQ and
    replaying its actions; each step's envs update in index order. ``interval=None``: no target table.

    :return: the table, and how many copies were taken
    """
    envs = [TimeLimit(GridWorld(SIZE), max_episode_steps=MAX_STEPS) for _ in range(n_envs)]
    q = np.zeros((SIZE, SIZE, 4))
    target, copied_at, copies, steps = None, 0, 0, 0
    states = [env.reset()[0] for env in envs]
    for step_actions in actions:
        steps += n_envs
        if interval is not None and (target is None or steps - copied_at >= interval):
            target, copied_at, copies = q.copy(), steps, copies + 1
        for k, env in enumerate(envs):
            x, y = int(states[k][0]), int(states[k][1])
            a = step_actions[k]
            next_state, reward, terminated, truncated, _ = env.step(a)
            cell = (int(next_state[0]), int(next_state[1]))
            value = 0.0 if terminated else bootstrap(q, target, cell, double)
            q[x, y, a] += ALPHA * (reward + GAMMA * value - q[x, y, a])
            states[k] = env.reset()[0] if terminated or truncated else next_state
    return q, copies


@pytest.mark.parametrize(
    "n_envs, interval, double, backend",
    [
        (1, 25, False, "numba"),  # one transition per update: _train_one
        (1, 25, True, "numba"),
        (1, 25, True, "torch"),
        (2, 25, True, "numba"),  # several per update: the batched online loop
        (2, 7, False, "torch"),  # an interval that is not a multiple of the envs' steps
    ],
)
def test_exact_hits_reproduce_tabular_q_learning_with_a_target_table(n_envs, interval, double, backend):
    steps = 400
    model = grid_model(n_envs, target_update_interval=interval, double_q=double)
    model.policy.use_backend(backend)
    recorder = RecordAllActions()
    model.learn(steps * n_envs, callback=recorder)
    q_table, copies = tabular_q_learning_with_target(recorder.actions, n_envs, interval, double)
    np.testing.assert_allclose(model.policy.rule_q.numpy(), q_table.reshape(-1), rtol=0, atol=1e-12)
    assert model._hit_count == model._stat_count  # every update was an exact hit
    assert copies > 10
    # The target acted: the same actions without it (or with the other target) give another table.
    plain, _ = tabular_q_learning_with_target(recorder.actions, n_envs, None, False)
    other, _ = tabular_q_learning_with_target(recorder.actions, n_envs, interval, not double)
    assert not np.allclose(plain, q_table) and not np.allclose(other, q_table)


@pytest.mark.parametrize("double", [False, True])
@pytest.mark.parametrize("backend", ["numba", "torch"])  # the vectorised exact-hit minibatch, and the general one
def test_replay_minibatches_reproduce_tabular_q_learning_with_a_target_table(double, backend):
    interval = 20
    model = grid_model(replay=True, batch_size=8, target_update_interval=interval, double_q=double)
    model.policy.use_backend(backend)
    batches = record_replay_batches(model)
    model.learn(300)
    assert len(batches) == 300  # one minibatch per step from the first: minibatch i belongs to step i + 1
    q = np.zeros(SIZE * SIZE * 4)
    target, copied_at = None, 0
    for step, (observations, actions, next_observations, rewards, dones, _) in enumerate(batches, start=1):
        if target is None or step - copied_at >= interval:
            target, copied_at = q.copy(), step
        rows = (observations[:, 0] * SIZE + observations[:, 1]).astype(int) * 4
        next_rows = (next_observations[:, 0] * SIZE + next_observations[:, 1]).astype(int) * 4
        next_values = target[next_rows[:, None] + np.arange(4)]
        if double:
            values = next_values[np.arange(len(rows)), q[next_rows[:, None] + np.arange(4)].argmax(axis=1)]
        else:
            values = next_values.max(axis=1)
        rules = rows + actions
        increments = ALPHA * (rewards + GAMMA * (1.0 - dones) * values - q[rules])
        q += np.bincount(rules, weights=increments, minlength=len(q)) / np.maximum(np.bincount(rules, minlength=len(q)), 1)
    np.testing.assert_allclose(model.policy.rule_q.numpy(), q, rtol=0, atol=1e-12)


@pytest.mark.parametrize("replay", [False, True])
def test_an_interval_of_one_is_the_paper_update_bit_for_bit(replay):
    # One env, one update per step: a copy taken before each update is the table that update reads anyway.
    def learnt(**kwargs):
        model = grid_model(replay=replay, **kwargs)
        model.learn(300)
        return model.policy.rule_q.numpy()

    assert np.array_equal(learnt(target_update_interval=1), learnt())
    assert not np.array_equal(learnt(target_update_interval=50), learnt())


def test_interpolated_updates_read_the_target_copy():
    # Off the cores every rule weighs in. A target copied once and never again (an interval longer than the run) leaves
    # the bootstrap value at the initial consequents: every transition's td error is then r + gamma * q_init - Q~(s, a).
    env = TimeLimit(GridWorld(SIZE), max_episode_steps=MAX_STEPS)
    cores = [[0.0, 1.5, 3.0]] * 2
    model = FRIQ(
        "FiveRuleBase", env, learning_rate=0.3, gamma=GAMMA, target_update_interval=10**6, exploration_initial_eps=1.0,
        exploration_final_eps=1.0, policy_kwargs=dict(state_cores=cores, q_init=2.0), seed=1,
    )  # fmt: skip
    model.learn(200)
    np.testing.assert_array_equal(np.asarray(model._target_q), np.full(model.policy.n_rules, 2.0))
    assert model._target_copied_at == 1
    free = FRIQ(
        "FiveRuleBase", env, learning_rate=0.3, gamma=GAMMA, exploration_initial_eps=1.0, exploration_final_eps=1.0,
        policy_kwargs=dict(state_cores=cores, q_init=2.0), seed=1,
    )  # fmt: skip
    free.learn(200)
    # With -1 per step and q_init 2, the fixed target keeps every value near -1 + 0.9 * 2 = 0.8; without it they fall.
    q, q_free = model.policy.rule_q.numpy(), free.policy.rule_q.numpy()
    assert q.min() > -0.5 and q_free.min() < q.min() - 0.5


def test_replaced_rules_take_a_new_copy():
    model = grid_model(target_update_interval=10**6)
    model.learn(100)
    first = np.asarray(model._target_q).copy()
    assert not np.array_equal(first, model.policy.rule_q.numpy())  # learnt past the one copy
    params = model.get_parameters()
    params["policy"]["rule_q"] = params["policy"]["rule_q"] + 5.0
    model.set_parameters(params)
    replaced = model.policy.rule_q.numpy().copy()
    model.learn(1, reset_num_timesteps=False)
    np.testing.assert_array_equal(np.asarray(model._target_q), replaced)


def test_save_and_load_resume_with_the_same_target(tmp_path):
    model = grid_model(target_update_interval=30, double_q=True)
    model.learn(200)  # copies at steps 1, 31, ..., 181: the next one at 211
    model.save(tmp_path / "target.zip")

    def resumed(replace_target: bool) -> np.ndarray:
        env = DummyVecEnv([lambda: TimeLimit(GridWorld(SIZE), max_episode_steps=MAX_STEPS)])
        loaded = FRIQ.load(tmp_path / "target.zip", env=env)
        np.testing.assert_array_equal(np.asarray(loaded._target_q), np.asarray(model._target_q))
        assert loaded._target_copied_at == 181 and loaded.double_q
        if replace_target:  # what a load that copied the loaded consequents instead would read
            loaded._target_q = loaded.policy.rule_q.numpy().copy()
        loaded.learn(100, reset_num_timesteps=False)
        return loaded.policy.rule_q.numpy()

    assert np.array_equal(resumed(False), resumed(False))
    assert not np.array_equal(resumed(False), resumed(True))  # steps 201-210 read the saved target


def test_torch_backend_target_is_saved_as_numpy(tmp_path):
    model = grid_model(target_update_interval=30)
    model.policy.use_backend("torch")
    model.learn(100)
    assert isinstance(model._target_q, th.Tensor)
    model.save(tmp_path / "target.zip")
    assert isinstance(model._target_q, th.Tensor)  # save leaves the model's own array as it was
    loaded = FRIQ.load(tmp_path / "target.zip")
    assert isinstance(loaded._target_q, np.ndarray)
    np.testing.assert_array_equal(loaded._target_q, model._target_q.numpy())


@pytest.mark.parametrize("kind", ["nan", "short", "text"])
def test_bad_target_copies_are_refused(tmp_path, kind):
    model = grid_model(target_update_interval=30)
    model.learn(50)
    model.save(tmp_path / "target.zip")
    values = np.asarray(model._target_q).tolist()
    bad = {"nan": [*values[:-1], float("nan")], "short": values[:-1], "text": "many"}[kind]
    with pytest.raises(ValueError, match="target rule base"):
        FRIQ.load(rewrite(tmp_path / "target.zip", tmp_path / "bad.zip", data=dict(_target_q=bad)), trusted=True)


@pytest.mark.parametrize("value", [0, -5, 2.5, "100", True])
def test_bad_target_intervals_are_refused(value):
    with pytest.raises(ValueError, match="target_update_interval must be None or an integer"):
        grid_model(target_update_interval=value)


def test_double_q_needs_a_target_and_a_bool():
    with pytest.raises(ValueError, match="double_q=True reads the bootstrap value from the target rule base"):
        grid_model(double_q=True)
    with pytest.raises(ValueError, match="double_q must be True or False"):
        grid_model(target_update_interval=10, double_q=1)


def test_a_target_is_refused_with_construction():
    with pytest.raises(ValueError, match="target_update_interval cannot be combined with incremental construction"):
        FRIQ(
            "FiveRuleBase", GridWorld(SIZE), target_update_interval=10,
            policy_kwargs=dict(state_cores=[list(range(SIZE))] * 2, construct=True),
        )  # fmt: skip
