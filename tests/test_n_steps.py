"""n-step returns from the replay buffer (``n_steps``): the samples by hand, tabular n-step Q-learning on exact hits."""

import warnings

import numpy as np
import pytest
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common.buffers import NStepReplayBuffer, ReplayBuffer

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
