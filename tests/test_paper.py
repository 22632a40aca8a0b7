"""The paper's cart-pole, its 2268-rule base, its experiment's claims (docs/method.md sections 2, 5, 7), and FQ-learning."""

import math

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.env_checker import check_env

from sb3_friq import FRIQ, TakagiSugenoRuleBase
from sb3_friq.envs import PAPER_CARTPOLE_ID, CartPolePaperEnv, quantize
from sb3_friq.paper import (
    PAPER_ACTION_CORES,
    PAPER_STATE_CORES,
    label_state,
    paper_agent_kwargs,
    paper_policy_kwargs,
    paper_rule_count,
)


def hand_step(state, action):
    """One explicit Euler step of the classic cart-pole written out from docs/method.md section 7, and the paper's reward."""
    x, x_dot, theta, theta_dot = state
    force = 10.0 * action
    total_mass, pole_mass_length = 1.1, 0.05
    temp = (force + pole_mass_length * theta_dot**2 * math.sin(theta)) / total_mass
    theta_acc = (9.8 * math.sin(theta) - math.cos(theta) * temp) / (0.5 * (4 / 3 - 0.1 * math.cos(theta) ** 2 / total_mass))
    x_acc = temp - pole_mass_length * theta_acc * math.cos(theta) / total_mass
    new = (x + 0.02 * x_dot, x_dot + 0.02 * x_acc, theta + 0.02 * theta_dot, theta_dot + 0.02 * theta_acc)
    failed = abs(new[0]) > 4.0 or abs(new[2]) > math.radians(45)
    if failed:
        reward = -10000 - 50 * abs(new[0]) - 100 * abs(new[2])
    else:
        reward = 10 - 1000 * new[2] ** 2 - 5 * abs(new[0]) - 10 * new[3]
    return new, reward, failed


def test_dynamics_and_reward_match_hand_computation():
    env = CartPolePaperEnv(initial_state="martin")
    obs, _ = env.reset()
    assert obs.tolist() == [0.0, 0.0, 0.0, 0.01]
    state = (0.0, 0.0, 0.0, 0.01)
    for action in (1.0, -0.5, 0.25, 0.0, -1.0):  # exact in float32, the action dtype
        state, expected_reward, expected_failed = hand_step(state, action)
        obs, reward, terminated, truncated, _ = env.step(np.array([action], dtype=np.float32))
        np.testing.assert_allclose(obs, state, rtol=1e-12, atol=1e-15)
        assert reward == pytest.approx(expected_reward, rel=1e-12)
        assert terminated == expected_failed and not truncated


def test_failure_reward_and_termination():
    env = CartPolePaperEnv(initial_state=(3.99, 2.0, 0.1, 0.0))
    env.reset()
    _, reward, terminated, _, info = env.step(np.array([0.0]))
    x, theta = env.state[0], env.state[2]
    assert terminated and x > 4.0
    assert reward == pytest.approx(-10000 - 50 * abs(x) - 100 * abs(theta))
    assert info["is_success"] is False


def test_success_after_1000_steps():
    env = CartPolePaperEnv(initial_state=(0.0, 0.0, 0.0, 0.0))  # the upright rest state is an equilibrium
    env.reset()
    for step in range(1, 1001):
        _, _, terminated, truncated, info = env.step(np.array([0.0]))
        assert not terminated
        assert truncated == (step == 1000)
    assert info["is_success"] is True


@pytest.mark.parametrize("mode", [None, "two_s1", "three_s1", "martin"])
def test_check_env_and_registration(mode):
    env = gym.make(PAPER_CARTPOLE_ID, quantize=mode, initial_state="martin")
    check_env(env.unwrapped)
    assert isinstance(env.unwrapped, CartPolePaperEnv) and env.unwrapped.quantize == mode


def test_quantisation():
    deg = math.radians(1)
    state = np.array([0.3, 0.6, 8 * deg, -0.2])
    assert quantize(state, "two_s1").tolist() == pytest.approx([1.0, 1.0, 6 * deg, -1.0])
    assert quantize(state, "three_s1").tolist() == pytest.approx([0.0, 1.0, 6 * deg, -1.0])
    assert quantize(state, "martin").tolist() == pytest.approx([1.0, 1.0, 9 * deg, -1.0])
    far = np.array([-2.2, -3.0, -30 * deg, 0.0])
    assert quantize(far, "two_s1").tolist() == pytest.approx([-1.0, -1.0, -12 * deg, 0.0])
    assert quantize(far, "three_s1").tolist() == pytest.approx([-1.0, -1.0, -12 * deg, 0.0])
    # The quantised theta values are exactly the rule base's cores (float64 observations).
    thetas = {quantize(np.array([0, 0, k * 3 * deg + 1e-6, 0]), "two_s1")[2] for k in range(-4, 5)}
    assert thetas == set(PAPER_STATE_CORES[2])


def test_paper_rule_base():
    model = FRIQ("FiveRuleBase", gym.make(PAPER_CARTPOLE_ID), policy_kwargs=paper_policy_kwargs())
    assert model.policy.n_rules == paper_rule_count() == 2268
    assert np.all(model.policy.rule_q.numpy() == 0.0)
    assert model.policy.lam == 5.0
    table = model.policy.rules_table()
    assert table[0]["labels"] == ("N", "N", "N12", "N", "AN10")
    assert table[1]["labels"] == ("N", "N", "N12", "N", "AN9")
    assert table[-1]["labels"] == ("P", "P", "P12", "P", "AP10") and table[-1]["rule"] == 2268
    assert table[10]["labels"][-1] == "Z" and table[10]["antecedents"][-1] == 0.0


def tabular_run(episodes: int, alpha: float, gamma: float) -> list[tuple[int, float]]:
    """Discrete Q-learning over the 108 x 21 grid of variant (a), greedy with first-maximum ties."""
    env = CartPolePaperEnv(initial_state="martin", quantize="two_s1")
    index = [{v: i for i, v in enumerate(cores)} for cores in PAPER_STATE_CORES]
    q = np.zeros((2, 3, 9, 2, 21))

    def cell(obs):
        return tuple(index[n][float(v)] for n, v in enumerate(obs))

    results = []
    for _ in range(episodes):
        obs, _ = env.reset()
        total, steps, done = 0.0, 0, False
        while not done:
            s = cell(obs)
            a = int(np.argmax(q[s]))
            obs, reward, terminated, truncated, _ = env.step(np.array([PAPER_ACTION_CORES[a]], dtype=np.float32))
            target = reward + (0.0 if terminated else gamma * q[cell(obs)].max())
            q[s][a] += alpha * (target - q[s][a])
            total, steps, done = total + reward, steps + 1, terminated or truncated
        results.append((steps, total))
    return results


@pytest.mark.slow
def test_variant_a_without_exploration_is_discrete_q_learning():
    episodes = 12
    expected = tabular_run(episodes, alpha=0.3, gamma=1.0)
    env = gym.make(PAPER_CARTPOLE_ID, initial_state="martin", quantize="two_s1")
    model = FRIQ("FiveRuleBase", env, seed=0, **paper_agent_kwargs())
    model.learn(sum(steps for steps, _ in expected))
    monitor = model.get_env().envs[0]
    lengths, rewards = monitor.get_episode_lengths(), monitor.get_episode_rewards()
    assert lengths[:episodes] == [steps for steps, _ in expected]
    np.testing.assert_allclose(rewards[:episodes], [total for _, total in expected], rtol=1e-9)
    assert model._hit_count == model._stat_count  # every update was an exact hit


def test_variant_b_interpolates_between_s1_rules():
    env = gym.make(PAPER_CARTPOLE_ID, initial_state="martin", quantize="three_s1")
    model = FRIQ("FiveRuleBase", env, seed=0, **paper_agent_kwargs())
    first_obs = th.as_tensor(label_state(("Z", "Z", "Z", "P")))  # x = 0: s1 = 0, between the rules' N and P
    weights = model.policy.rule_weights(first_obs.unsqueeze(0), th.tensor([0]))[0]  # greedy first action: AN10
    model.learn(1)
    reward = float(model.replay_buffer.rewards[0, 0])
    # All q were 0, so target = r and Q~(s, a) = 0: q_k = alpha * r * w_k (11).
    np.testing.assert_allclose(model.policy.rule_q.numpy(), 0.3 * reward * weights.numpy(), rtol=1e-12, atol=1e-12)
    s1 = model.policy.rule_points[:, 0]
    on_n, on_p = float(weights[s1 == -1.0].sum()), float(weights[s1 == 1.0].sum())
    assert on_n > 0.1 and on_p > 0.1 and on_n == pytest.approx(on_p)  # x = 0 lies midway
    nearest = weights.topk(2).indices
    assert set(s1[nearest].tolist()) == {-1.0, 1.0}


def test_takagi_sugeno_weights_are_membership_products():
    policy = TakagiSugenoRuleBase(spaces.Box(-5, 5, (2,)), spaces.Discrete(2), state_cores=[[-1.0, 0.0, 2.0], [0.0, 1.0]])
    q = th.arange(policy.n_rules, dtype=th.float64)
    policy.rule_q.copy_(q)
    weights, hits = policy.all_action_weights(th.tensor([[1.0, 0.25], [-3.0, 1.0]]))
    # x = 1 is halfway between cores 0 and 2; y = 0.25: memberships 0.75 and 0.25. Rule order: x, y, action.
    expected = th.zeros(policy.n_rules, dtype=th.float64)
    for (xi, mx), (yi, my) in [((1, 0.5), (0, 0.75)), ((1, 0.5), (1, 0.25)), ((2, 0.5), (0, 0.75)), ((2, 0.5), (1, 0.25))]:
        expected[(xi * 2 + yi) * 2 + 0] = mx * my
    assert th.allclose(weights[0, 0], expected)
    # x = -3 lies beyond the outer core -1: membership stays 1 there (clamp); y = 1 is a core.
    assert weights[1, 1].argmax().item() == (0 * 2 + 1) * 2 + 1 and weights[1, 1].max().item() == 1.0
    assert hits.tolist() == [[False, False], [True, True]]
    assert policy.q_values(th.tensor([[-3.0, 1.0]])).tolist() == [[q[2].item(), q[3].item()]]
    with pytest.raises(ValueError, match="full grid"):
        TakagiSugenoRuleBase(spaces.Box(-5, 5, (1,)), spaces.Discrete(2), rules={"points": [[0.0, 0.0], [1.0, 1.0]]})


def test_takagi_sugeno_learns_through_friq():
    env = gym.make(PAPER_CARTPOLE_ID, initial_state="martin", quantize="three_s1")
    model = FRIQ("TakagiSugenoRuleBase", env, gamma=1.0, policy_kwargs=paper_policy_kwargs(), seed=0)
    assert isinstance(model.policy, TakagiSugenoRuleBase)
    model.learn(300)
    q = model.policy.rule_q
    assert th.isfinite(q).all() and (q != 0).sum() > 10
