"""n-step returns from the replay buffer (``n_steps``): the samples by hand, tabular n-step Q-learning on exact hits."""

import warnings

import numpy as np
import pytest
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common.buffers import NStepReplayBuffer, ReplayBuffer
from stable_baselines3.common.env_util import make_vec_env

from sb3_friq import FRIQ
from tests.envs import GridWorld, ScriptedEnv, record_replay_batches
from tests.test_traces import MAX_STEPS, SIZE

GAMMA = 0.5


def test_n_step_samples_by_hand():
    # Six steps to a termination, rewards 1, 2, 4, ... (every sum tells which rewards it holds), gamma 1/2: the sample
    # of step t holds r_t + gamma r_{t+1} + gamma^2 r_{t+2}, fewer where the episode ends first, bootstraps from
    # s_{t+m} with gamma^m (m the steps it covers), and is terminal when s_{t+m} is the terminal state.
    observations = np.arange(7, dtype=np.float32).reshape(-1, 1)
    rewards = [1.0, 2.0, 4.0, 8.0, 16.0, 32.0]
    env = ScriptedEnv(observations, rewards, terminal_at=6)
    model = FRIQ(
        "FiveRuleBase", env, replay=True, n_steps=3, gamma=GAMMA, learning_starts=6,
        policy_kwargs=dict(state_cores=[[0.0, 3.0, 6.0]]), seed=0,
    )  # fmt: skip
    model.learn(6)
    assert isinstance(model.replay_buffer, NStepReplayBuffer) and model.replay_buffer.pos == 6
    state = np.random.get_state()
    indices = np.random.randint(0, 6, size=64)  # the draws ReplayBuffer.sample makes first
    np.random.set_state(state)
    obs, _, next_obs, returns, dones, discounts = model._sample_replay(64)
    assert set(indices.tolist()) == set(range(6))
    for j, t in enumerate(indices.tolist()):
        m = min(3, 6 - t)
        assert obs[j, 0] == t and next_obs[j, 0] == t + m
        assert returns[j] == sum(GAMMA**k * rewards[t + k] for k in range(m))
        assert discounts[j] == GAMMA**m
        assert dones[j] == float(t + m == 6)


def grid_model(**kwargs) -> FRIQ:
    return FRIQ(
        "FiveRuleBase", TimeLimit(GridWorld(SIZE), max_episode_steps=MAX_STEPS), replay=True, batch_size=8,
        learning_rate=0.5, gamma=0.9, exploration_initial_eps=0.3, exploration_final_eps=0.3,
        policy_kwargs=dict(state_cores=[list(range(SIZE))] * 2, q_init=0.0), seed=0, **kwargs,
    )  # fmt: skip


@pytest.mark.parametrize("backend", ["numba", "torch"])  # the vectorised exact-hit minibatch, and the general one
def test_exact_hits_reproduce_tabular_n_step_q_learning(backend):
    model = grid_model(n_steps=3)
    model.policy.use_backend(backend)
    batches = record_replay_batches(model)
    model.learn(300)

    def tabular(use_discounts: bool) -> np.ndarray:
        q = np.zeros(SIZE * SIZE * 4)
        for observations, actions, next_observations, rewards, dones, discounts in batches:
            rows = (observations[:, 0] * SIZE + observations[:, 1]).astype(int) * 4
            next_rows = (next_observations[:, 0] * SIZE + next_observations[:, 1]).astype(int) * 4
            rules = rows + actions
            discount = discounts if use_discounts else 0.9
            target = rewards + discount * (1.0 - dones) * q[next_rows[:, None] + np.arange(4)].max(axis=1)
            counts = np.maximum(np.bincount(rules, minlength=len(q)), 1)
            q += np.bincount(rules, weights=0.5 * (target - q[rules]), minlength=len(q)) / counts
        return q

    np.testing.assert_allclose(model.policy.rule_q.numpy(), tabular(True), rtol=0, atol=1e-12)
    # Three-step samples, and shorter ones at episode ends: with gamma in place of gamma^m the table differs.
    all_discounts = np.concatenate([batch[5] for batch in batches])
    assert np.isclose(all_discounts, 0.9**3).mean() > 0.5 and (all_discounts > 0.9**3 + 1e-6).any()
    assert not np.allclose(tabular(False), tabular(True))


def test_one_step_is_the_plain_replay_buffer():
    model = grid_model()
    model.learn(20)
    assert type(model.replay_buffer) is ReplayBuffer and model.n_steps == 1
    assert (model._sample_replay(16)[5] == 0.9).all()


def test_n_step_models_save_and_load(tmp_path):
    model = grid_model(n_steps=3)
    model.learn(100)
    model.save(tmp_path / "n_steps.zip")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # SB3's "n_steps is ignored" does not apply: its own buffer class came back
        loaded = FRIQ.load(tmp_path / "n_steps.zip", env=model.get_env())
    assert loaded.n_steps == 3 and isinstance(loaded.replay_buffer, NStepReplayBuffer)
    assert loaded.replay_buffer.n_steps == 3 and loaded.replay_buffer.gamma == 0.9
    q = loaded.policy.rule_q.numpy().copy()
    np.testing.assert_array_equal(q, model.policy.rule_q.numpy())
    loaded.learn(50, reset_num_timesteps=False)  # learning goes on from the loaded n-step buffer
    assert loaded.num_timesteps == 150 and not np.array_equal(loaded.policy.rule_q.numpy(), q)


@pytest.mark.parametrize("value", [0, 2.5, "3", True])
def test_bad_n_steps_are_refused(value):
    with pytest.raises(ValueError, match="n_steps must be an integer >= 1"):
        grid_model(n_steps=value)


def test_n_steps_need_replay():
    with pytest.raises(ValueError, match=r"n_steps > 1 \(n-step returns from the replay buffer\) needs replay=True"):
        FRIQ("FiveRuleBase", GridWorld(SIZE), n_steps=3, policy_kwargs=dict(state_cores=[list(range(SIZE))] * 2))


def _walk_cut_returns(
    model: FRIQ, batch_inds: np.ndarray, env_indices: np.ndarray | None = None
) -> list[tuple[float, float, float, float]]:
    """Watkins's cut n-step returns by hand: (return, discount, next observation's first value, done) per draw."""
    buffer = model.replay_buffer
    q = model.policy.q_array
    samples = []
    envs = np.zeros(len(batch_inds), dtype=int) if env_indices is None else env_indices
    for t, e in zip(batch_inds.tolist(), envs.tolist()):
        total, k = 0.0, 0
        while True:
            slot = (t + k) % buffer.buffer_size
            total += model.gamma**k * float(buffer.rewards[slot, e])
            k += 1
            if buffer.dones[slot, e] or k == buffer.n_steps or (slot + 1) % buffer.buffer_size == buffer.pos:
                break
            successor = (slot + 1) % buffer.buffer_size
            values = model.policy.engine.q_values(buffer.observations[successor, e], q)[0]
            chosen = model._buffer_actions_to_indices(buffer.actions[successor, e])[0]
            if values[chosen] < values.max() - 1e-12 * max(1.0, abs(values.max())):
                break  # the next action is not greedy now: bootstrap from s_{slot+1}
        terminal = bool(buffer.dones[slot, e]) and not bool(buffer.timeouts[slot, e])
        samples.append((total, model.gamma**k, float(buffer.next_observations[slot, e, 0]), float(terminal)))
    return samples


def test_watkins_n_step_returns_stop_before_the_first_action_that_is_not_greedy_now():
    # The grid world learnt for a while with epsilon 0.3, so that many stored actions are not greedy now.
    model = grid_model(n_steps=4, watkins_n_step=True)
    model.learn(400)
    buffer = model.replay_buffer
    timeouts = buffer.timeouts.copy()
    state = np.random.get_state()
    batch_inds = np.random.randint(0, buffer.pos, size=256)  # the draws sample() makes first
    np.random.set_state(state)
    obs, _, next_obs, returns, dones, discounts = model._sample_replay(256)
    assert np.array_equal(buffer.timeouts, timeouts)  # every mark undone
    assert np.array_equal(obs, buffer.observations[batch_inds, 0])  # the slots sample() would have drawn
    expected = _walk_cut_returns(model, batch_inds)
    grid_next = next_obs[:, 0]  # GridWorld's first coordinate
    for j, (total, discount, next_first, done) in enumerate(expected):
        assert returns[j] == pytest.approx(total, rel=1e-6) and discounts[j] == pytest.approx(discount, rel=1e-6)
        assert grid_next[j] == next_first and dones[j] == done
    # The same draws uncorrected: no return is longer, some are shorter, some keep all 4 steps.
    np.random.set_state(state)
    plain = model.replay_buffer.sample(256).discounts.numpy().reshape(-1)
    assert (discounts >= plain - 1e-9).all()
    assert (discounts > plain + 1e-9).sum() >= 10 and np.isclose(discounts, model.gamma**4).sum() >= 10


def test_watkins_n_step_over_a_full_buffer_of_two_envs():
    # 2 envs, a buffer of 37 slots that has wrapped around (pos != 0): the draws over the whole buffer, each env's own
    # actions, and no return across pos (the slot after the newest transition holds an older one).
    env = make_vec_env(lambda: TimeLimit(GridWorld(SIZE), max_episode_steps=MAX_STEPS), n_envs=2, seed=1)
    model = FRIQ(
        "FiveRuleBase", env, replay=True, n_steps=4, watkins_n_step=True, buffer_size=37, batch_size=8, learning_rate=0.5,
        gamma=0.9, exploration_initial_eps=0.3, exploration_final_eps=0.3,
        policy_kwargs=dict(state_cores=[list(range(SIZE))] * 2, q_init=0.0), seed=1,
    )  # fmt: skip
    model.learn(301)
    buffer = model.replay_buffer
    assert buffer.full and buffer.pos != 0
    state = np.random.get_state()
    batch_inds = np.random.randint(0, buffer.buffer_size, size=256)
    env_indices = np.random.randint(0, 2, size=256)  # _get_samples's draw, after sample()'s
    np.random.set_state(state)
    _, _, next_obs, returns, dones, discounts = model._sample_replay(256)
    expected = _walk_cut_returns(model, batch_inds, env_indices)
    assert len(set(env_indices.tolist())) == 2
    for j, (total, discount, next_first, done) in enumerate(expected):
        assert returns[j] == pytest.approx(total, rel=1e-6) and discounts[j] == pytest.approx(discount, rel=1e-6)
        assert next_obs[j, 0] == next_first and dones[j] == done


def test_watkins_n_step_is_the_uncorrected_return_where_every_action_is_greedy():
    # Before any update every consequent is q_init: every stored action ties for the maximum, so nothing is cut.
    model = grid_model(n_steps=3, watkins_n_step=True, learning_starts=200)
    model.learn(150)
    checked = []
    greedy = model._stored_actions_are_greedy
    model._stored_actions_are_greedy = lambda *args: checked.append(greedy(*args)) or checked[-1]
    state = np.random.get_state()
    cut = model._sample_replay(64)
    assert checked and all(flags.all() for flags in checked) and sum(len(flags) for flags in checked) > 64
    np.random.set_state(state)
    plain = model.replay_buffer.sample(64)
    assert np.array_equal(cut[3], plain.rewards.numpy().reshape(-1).astype(np.float64))
    assert np.array_equal(cut[5], plain.discounts.numpy().reshape(-1).astype(np.float64))


def test_watkins_n_step_on_one_step_warns():
    with pytest.warns(UserWarning, match="watkins_n_step"):
        grid_model(watkins_n_step=True)
