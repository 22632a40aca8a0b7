"""The FRIQ update (11) by hand, and FRIQ on exact hits equals tabular Q-learning step for step."""

import math

import numpy as np
import pytest
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common.callbacks import BaseCallback

from sb3_friq import FRIQ
from tests.envs import GridWorld, ScriptedEnv


def test_one_transition_updates_q_as_equation_11():
    # Two rules per state dimension, 2 actions: 2 * 2 * 2 = 8 rules; observations off the cores.
    observations = np.array([[0.25, -0.375], [0.75, 0.125]])  # exact in float32
    env = ScriptedEnv(observations, rewards=[2.5, 0.0])
    cores = [[-1.0, 1.0], [-1.0, 1.0]]
    q0 = np.linspace(-1.0, 1.0, 8)
    points = np.array([[x, y, a] for x in cores[0] for y in cores[1] for a in (0.0, 1.0)])
    model = FRIQ(
        "FiveRuleBase",
        env,
        learning_rate=0.4,
        gamma=0.9,
        exploration_initial_eps=0.0,
        exploration_final_eps=0.0,
        policy_kwargs=dict(state_cores=cores, rules={"points": points, "q": q0}, scaling="ruspini"),
        seed=0,
    )
    lam = 3.0  # default: number of antecedents (2 states + action)

    def coordinates(point):
        # Ruspini scaling: states have cores -1, 1 (v = (x + 1) / 2); action cores 0, 1 (v = a).
        return np.array([(point[0] + 1) / 2, (point[1] + 1) / 2, point[2]])

    def weights(state, action):
        d = np.array([np.linalg.norm(coordinates([*state, action]) - coordinates(p)) for p in points])
        w = d**-lam
        return w / w.sum()

    def q_tilde(q, state, action):
        return weights(state, action) @ q

    s, s_next = observations[0], observations[1]
    # Greedy first action from q0 (first maximum on ties).
    action = int(np.argmax([q_tilde(q0, s, a) for a in (0.0, 1.0)]))
    target = 2.5 + 0.9 * max(q_tilde(q0, s_next, a) for a in (0.0, 1.0))
    expected = q0 + 0.4 * (target - q_tilde(q0, s, float(action))) * weights(s, float(action))

    model.learn(1)
    np.testing.assert_allclose(model.policy.rule_q.numpy(), expected, rtol=1e-12, atol=1e-12)
    assert not np.allclose(expected, q0)


def test_termination_does_not_bootstrap_but_truncation_does():
    observations = np.array([[0.0, 0.0], [1.0, 1.0]])
    cores = [[0.0, 1.0], [0.0, 1.0]]

    def updated_q(env):
        model = FRIQ(
            "FiveRuleBase",
            env,
            learning_rate=1.0,
            gamma=0.5,
            exploration_initial_eps=0.0,
            exploration_final_eps=0.0,
            policy_kwargs=dict(state_cores=cores, q_init=8.0),
        )
        model.learn(1)
        return model.policy.rule_q.numpy()

    # Rule (0, 0, action 0) is hit exactly: q <- r + gamma * max Q~(s') = 1 + 0.5 * 8 on truncation, 1 on termination.
    terminated = updated_q(ScriptedEnv(observations, rewards=[1.0], terminal_at=1))
    truncated = updated_q(TimeLimit(ScriptedEnv(observations, rewards=[1.0]), max_episode_steps=1))
    assert terminated[0] == pytest.approx(1.0)
    assert truncated[0] == pytest.approx(5.0)
    assert np.all(terminated[1:] == 8.0) and np.all(truncated[1:] == 8.0)


class RecordActions(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.actions: list[float] = []

    def _on_step(self) -> bool:
        self.actions.append(float(np.asarray(self.locals["actions"]).reshape(-1)[0]))
        return True


def tabular_q_learning(steps: int, alpha: float, gamma: float, size: int, max_steps: int) -> tuple[np.ndarray, list[int]]:
    """Textbook Q-learning (2) on GridWorld, greedy with first-maximum ties, written independently of FRIQ."""
    env = TimeLimit(GridWorld(size), max_episode_steps=max_steps)
    q = np.zeros((size, size, 4))
    obs, _ = env.reset()
    actions = []
    for _ in range(steps):
        x, y = int(obs[0]), int(obs[1])
        action = int(np.argmax(q[x, y]))
        actions.append(action)
        next_obs, reward, terminated, truncated, _ = env.step(action)
        nx, ny = int(next_obs[0]), int(next_obs[1])
        target = reward + (0.0 if terminated else gamma * q[nx, ny].max())
        q[x, y, action] += alpha * (target - q[x, y, action])
        obs = env.reset()[0] if terminated or truncated else next_obs
    return q, actions


@pytest.mark.parametrize("continuous_action", [False, True])
def test_exact_hits_reproduce_tabular_q_learning(continuous_action):
    size, steps, alpha, gamma = 4, 600, 0.5, 0.9
    cores = [list(range(size)), list(range(size))]
    action_cores = [-1.0, -1 / 3, 1 / 3, 1.0] if continuous_action else None
    model = FRIQ(
        "FiveRuleBase",
        TimeLimit(GridWorld(size, continuous_action), max_episode_steps=20),
        learning_rate=alpha,
        gamma=gamma,
        exploration_initial_eps=0.0,
        exploration_final_eps=0.0,
        policy_kwargs=dict(state_cores=cores, action_cores=action_cores),
        seed=0,
    )
    recorder = RecordActions()
    model.learn(steps, callback=recorder)
    q_table, tabular_actions = tabular_q_learning(steps, alpha, gamma, size, max_steps=20)

    if continuous_action:
        recorded = [int(np.argmin(np.abs(np.array(action_cores) - a))) for a in np.asarray(recorder.actions, dtype=float)]
    else:
        recorded = [int(a) for a in recorder.actions]
    assert recorded == tabular_actions
    # Full-grid order: x slowest, then y, action fastest, exactly the layout of q_table.
    np.testing.assert_allclose(model.policy.rule_q.numpy(), q_table.reshape(-1), rtol=0, atol=1e-12)
    assert model._hit_count == model._stat_count  # every update was an exact hit
    assert len(set(tabular_actions)) > 1 and not math.isclose(float(np.abs(q_table).sum()), 0.0)
