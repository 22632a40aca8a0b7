"""The NumPy-vectorised paper cart-pole equals a DummyVecEnv of the gym env, step for step."""

import numpy as np
import pytest
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_friq import FRIQ
from sb3_friq.envs import CartPolePaperEnv, CartPolePaperVecEnv, quantize, quantize_batch
from sb3_friq.paper import paper_policy_kwargs


@pytest.mark.parametrize("mode", [None, "two_s1", "three_s1", "martin"])
def test_quantize_batch_equals_quantize(mode):
    states = np.random.default_rng(0).normal(scale=[2.0, 1.5, 0.3, 2.0], size=(500, 4))
    states[:5] = [[0.5, 0.5, 0.0, 0.0], [-0.5, -1.5, 0.0523598775598, 1e-9], [0, 0, 0, 0], [1, 2.5, -0.3, -1], [3, 0, 1, 0]]
    np.testing.assert_array_equal(quantize_batch(states, mode), np.stack([quantize(s, mode) for s in states]))


@pytest.mark.parametrize("mode", [None, "three_s1"])
def test_vectorised_env_steps_like_dummy_vec_env(mode):
    n, steps = 4, 1500
    vec = CartPolePaperVecEnv(n, initial_state="martin", quantize=mode)
    dummy = DummyVecEnv([lambda: Monitor(CartPolePaperEnv(initial_state="martin", quantize=mode)) for _ in range(n)])
    np.testing.assert_array_equal(vec.reset(), dummy.reset())
    rng = np.random.default_rng(1)
    episodes = 0
    for _ in range(steps):
        actions = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
        actions[0] = 0.2  # one env gentle enough to balance for a while
        obs_v, rew_v, done_v, info_v = vec.step(actions)
        obs_d, rew_d, done_d, info_d = dummy.step(actions)
        np.testing.assert_allclose(obs_v, obs_d, rtol=0, atol=1e-9)
        np.testing.assert_allclose(rew_v, rew_d, rtol=1e-6)
        np.testing.assert_array_equal(done_v, done_d)
        for a, b in zip(info_v, info_d):
            assert ("episode" in a) == ("episode" in b)
            if "episode" in a:
                episodes += 1
                assert a["episode"]["l"] == b["episode"]["l"]
                assert a["episode"]["r"] == pytest.approx(b["episode"]["r"], rel=1e-9)
                assert a["is_success"] == b["is_success"] and a["TimeLimit.truncated"] == b["TimeLimit.truncated"]
                np.testing.assert_allclose(a["terminal_observation"], b["terminal_observation"], atol=1e-9)
    assert episodes > 10


def test_friq_learns_on_the_vectorised_env_as_on_dummy_vec_env():
    kwargs = dict(policy_kwargs=paper_policy_kwargs(), gamma=1.0, exploration_fraction=0.5, seed=0)
    vec = FRIQ("FiveRuleBase", CartPolePaperVecEnv(8, initial_state="martin", quantize="two_s1"), **kwargs).learn(4000)
    dummy_env = DummyVecEnv([lambda: Monitor(CartPolePaperEnv(initial_state="martin", quantize="two_s1")) for _ in range(8)])
    dummy = FRIQ("FiveRuleBase", dummy_env, **kwargs).learn(4000)
    np.testing.assert_allclose(vec.policy.rule_q.numpy(), dummy.policy.rule_q.numpy(), rtol=1e-9, atol=1e-6)
    assert [e["l"] for e in vec.ep_info_buffer] == [e["l"] for e in dummy.ep_info_buffer]
