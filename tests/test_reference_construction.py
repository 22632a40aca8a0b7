"""
construction="reference" (the authors' FRIRL loop, docs/method.md section 6) against a plainly written loop on a toy
task: every insertion and every consequent after every step equal; the universe scaling; the FRIRL envs by hand.
"""

from __future__ import annotations

import bisect
import itertools
import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces

import sb3_friq  # noqa: F401  (registers the envs)
from sb3_friq import FRIQ
from sb3_friq.construction import RulePlaces
from sb3_friq.envs.cartpole_paper import CartPolePaperEnv
from sb3_friq.envs.frirl import FrirlAcrobotEnv, FrirlMountainCarEnv
from sb3_friq.five import UniverseScaling
from sb3_friq.frirl import run_reference
from sb3_friq.wrappers import ExactRewardInfo

X_PLACES = [i * 0.125 for i in range(9)]
V_PLACES = [-0.1, 0.0, 0.1]
ACTIONS = [-1.0, 0.0, 1.0]
UNIVERSES = [(-1.0, 2.0, 61), (-0.5, 0.5, 41), (-2.0, 2.0, 41)]
SETTINGS = dict(lam=3, alpha=0.4, gamma=0.95, pos=0.3, neg=-1.0, threshold=0.05)


def nearest(value: float, places: list[float]) -> float:
    return min(places, key=lambda p: (abs(p - value), -p))


class ToyCart(gym.Env):
    """A cart on [0, 1] pushed by -1, 0, +1: -20 when it leaves (x <= 0 or x >= 1, the end), else 1 - |x - 0.5|; 30 steps."""

    def __init__(self) -> None:
        self.observation_space = spaces.Box(-1.0, 2.0, shape=(2,), dtype=np.float64)
        self.action_space = spaces.Discrete(3)
        self.state = (0.45, 0.0)
        self.steps = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.state, self.steps = (0.45, 0.0), 0
        return np.array(self.state), {}  # the raw first observation

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        x, v = self.state
        v = 0.8 * v + 0.05 * ACTIONS[int(action)] + 0.01 * math.sin(7 * x)
        x = x + v
        self.state, self.steps = (x, v), self.steps + 1
        done = x <= 0.0 or x >= 1.0
        reward = -20.0 if done else 1.0 - abs(x - 0.5)
        observation = np.array([nearest(x, X_PLACES), nearest(v, V_PLACES)])
        return observation, reward, done, not done and self.steps >= 30, {}


def universe_point(value: float, low: float, high: float, count: int) -> float:
    step = (high - low) / (count - 1)
    return low + min(max(math.floor((value - low) / step + 0.5), 0), count - 1) * step


def plain_reference_loop(episodes: int) -> tuple[list[tuple[list[float], float]], list[list[float]]]:
    """
    The reference loop, written out: the greedy a' chosen before the update and then executed; every step bootstrapped;
    the newest rule skipped until an insertion attempt finds an existing rule; an inserted rule's q read at the snapped
    point; ties snapped upwards; coordinates snapped to the universes. Returns the insertions and q after every step.
    """
    places = [X_PLACES, V_PLACES, ACTIONS]
    rules = [list(p) for p in itertools.product(*((min(p), max(p)) for p in places))]
    q = [0.0] * len(rules)

    def value(state: np.ndarray, action: int) -> tuple[float, list[float]]:
        point = [universe_point(v, *u) for v, u in zip([*state, ACTIONS[action]], UNIVERSES)]
        distances = [math.dist(point, [universe_point(v, *u) for v, u in zip(rule, UNIVERSES)]) for rule in rules]
        if 0.0 in distances:
            weights = [1.0 if d == 0.0 else 0.0 for d in distances]
            first = weights.index(1.0)
            weights = [1.0 if k == first else 0.0 for k in range(len(rules))]
        else:
            raw = [d ** -SETTINGS["lam"] for d in distances]
            weights = [w / sum(raw) for w in raw]
        return sum(w * qk for w, qk in zip(weights, q)), weights

    def greedy(state: np.ndarray) -> tuple[int, float]:
        values = [value(state, a)[0] for a in range(3)]
        best = values.index(max(values))
        return best, values[best]

    def snap(v: float, dimension: list[float]) -> float:
        if v <= dimension[0] or v >= dimension[-1]:
            return dimension[0] if v <= dimension[0] else dimension[-1]
        right = bisect.bisect_left(dimension, v)
        low, high = dimension[right - 1], dimension[right]
        return low if v - low < high - v else high

    env = ToyCart()
    insertions, history = [], []
    skipped = None
    for _ in range(episodes):
        state, _ = env.reset()
        action, _ = greedy(state)
        while True:
            next_state, reward, terminated, truncated, _ = env.step(action)
            next_action, next_value = greedy(next_state)
            q_sa, weights = value(state, action)
            q_diff = SETTINGS["alpha"] * (reward + SETTINGS["gamma"] * next_value - q_sa)
            inserted = False
            if q_diff > SETTINGS["pos"] or q_diff < SETTINGS["neg"]:
                point = [snap(v, places[n]) for n, v in enumerate(state)] + [ACTIONS[action]]
                if point in rules:
                    skipped = None
                else:
                    new_q = value(np.array(point[:2]), action)[0] + q_diff
                    rules.append(point)
                    q.append(new_q)
                    insertions.append((point, new_q))
                    skipped, inserted = len(rules) - 1, True
            if not inserted:
                for k, w in enumerate(weights):
                    if w > SETTINGS["threshold"] and k != skipped:
                        q[k] = q_sa + q_diff * w
            history.append(list(q))
            state, action = next_state, next_action
            if terminated or truncated:
                break
    return insertions, history


def toy_model(**overrides: Any) -> FRIQ:
    universes = [{"factor": 1.0, "universe": u} for u in UNIVERSES]
    policy_kwargs = dict(state_cores=[X_PLACES, V_PLACES], action_cores=ACTIONS, scaling=universes, lam=3, construct=True)
    arguments = dict(
        learning_rate=SETTINGS["alpha"], gamma=SETTINGS["gamma"], qdiff_pos_boundary=SETTINGS["pos"],
        qdiff_neg_boundary=SETTINGS["neg"], update_threshold=SETTINGS["threshold"], exploration_initial_eps=0.0,
        exploration_final_eps=0.0, construction="reference", policy_kwargs=policy_kwargs, seed=0,
    )  # fmt: skip
    arguments.update(overrides)
    return FRIQ("FiveRuleBase", ExactRewardInfo(ToyCart()), **arguments)


def test_reference_mode_equals_the_plain_loop_insertion_by_insertion_and_step_by_step():
    th.set_num_threads(1)
    episodes = 25
    expected_insertions, expected_history = plain_reference_loop(episodes)
    model = toy_model()
    history: list[np.ndarray] = []
    train = model.train

    def recording_train(gradient_steps: int, batch_size: int) -> None:
        train(gradient_steps, batch_size)
        history.append(model.policy.rule_q.numpy().copy())

    model.train = recording_train  # type: ignore[method-assign]
    steps = len(expected_history)
    model.learn(steps)
    assert len(history) == steps
    assert len(expected_insertions) >= 10  # the toy task does exercise insertion
    points = model.policy.rule_points.numpy()
    assert points[8:].tolist() == [p for p, _ in expected_insertions]
    for t, (got, expected) in enumerate(zip(history, expected_history)):
        assert len(got) == len(expected), f"step {t + 1}: {len(got)} rules, the plain loop has {len(expected)}"
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9, err_msg=f"step {t + 1}")


def test_reference_mode_differs_from_sb3_loop_on_the_same_task():
    # The loops really are different algorithms (else the reference mode would be a no-op).
    _, expected_history = plain_reference_loop(25)
    steps = len(expected_history)
    sb3 = toy_model(construction="sb3")
    sb3.learn(steps)
    assert sb3.policy.n_rules != len(expected_history[-1]) or not np.allclose(sb3.policy.rule_q.numpy(), expected_history[-1])


@pytest.mark.parametrize(
    "overrides, problem",
    [(dict(train_freq=2), "train_freq=1"), (dict(learning_starts=5), "learning_starts=0"),
     (dict(update_style="gradient"), "update_style='reference'")],
)  # fmt: skip
def test_reference_mode_refuses_settings_it_cannot_follow(overrides, problem):
    with pytest.raises(ValueError, match=problem):
        toy_model(**overrides)


def test_construction_must_be_a_known_loop():
    with pytest.raises(ValueError, match="construction must be 'sb3'"):
        toy_model(construction="frirl")


def test_universe_scaling_snaps_to_the_nearest_point_halfway_up_and_clips():
    scaling = UniverseScaling(factor=10.0, low=-4.0, high=4.0, points=33)  # step 0.25 (exact in binary)
    x = th.tensor([0.125, -0.125, 0.124, 0.376, 5.0, -9.0], dtype=th.float64)
    assert scaling.snap(x).tolist() == [0.25, 0.0, 0.0, 0.5, 4.0, -4.0]  # halfway goes up; beyond the ends: the ends
    assert th.equal(scaling.coordinates(x), scaling.snap(x) * 10.0)
    # The grid points are low + i * step: 1001 points on [-4, 4] have 0.1 at 12.5 steps, which snaps to 0.104.
    fine = UniverseScaling(factor=1.0, low=-4.0, high=4.0, points=1001)
    assert fine.snap(th.tensor([0.1, 0.2], dtype=th.float64)).tolist() == [-4.0 + 513 * 0.008, -4.0 + 525 * 0.008]


def test_universe_scaling_turns_near_points_into_exact_hits():
    model = toy_model()
    # x universe step 0.05, v step 0.025: (0.01, 0.104) snaps to (0, 0.1), the corner rule's point.
    plan_a, plan_b = model.policy.action_weight_plans(np.array([[0.0, 0.1], [0.01, 0.104]]))
    assert bool(plan_a.hits[2]) and bool(plan_b.hits[2])  # the corner rule (0, 0.1, +1) is hit by both


@pytest.mark.parametrize(
    "spec, problem",
    [({"factor": 1.0, "universe": (1.0, 0.0, 11)}, "low < high"), ({"universe": (0.0, 1.0, 1)}, ">= 2"),
     ({"factor": -1.0, "universe": (0.0, 1.0, 11)}, "> 0"), ({"factor": 1.0, "universe": (0.0, 1.0)}, "low, high"),
     ({"factor": 1.0, "universe": (0.0, 1.0, 11), "grid": 3}, "keys")],
)  # fmt: skip
def test_bad_universe_scaling_is_refused(spec, problem):
    with pytest.raises(ValueError, match=problem):
        FRIQ("FiveRuleBase", ToyCart(), policy_kwargs=dict(state_cores=[X_PLACES, V_PLACES], scaling=[spec] * 3))


def test_rule_places_snap_halfway_to_the_upper_place():
    places = RulePlaces([[-1.0, 1.0], [0.0, 2.0]], [math.inf, math.inf])
    assert places.snap([0.0, 0.9]).tolist() == [1.0, 0.0]
    assert places.snap([-0.001, 1.0]).tolist() == [-1.0, 2.0]


def test_mountain_car_steps_by_hand():
    env = FrirlMountainCarEnv()
    observation, _ = env.reset()
    assert observation.tolist() == [-0.5, 0.0]  # raw first observation
    observation, reward, terminated, truncated, info = env.step(2)  # force +1
    velocity = 0.999 * (0.0 + 0.001 - 0.0025 * math.cos(-1.5))
    assert info["state"].tolist() == [-0.5 + velocity, velocity]
    assert observation.tolist() == [-1.5 + 5 * 0.205, -0.07 + 3 * 0.028]  # nearest places -0.475 and 0.014
    assert (reward, terminated, truncated) == (-10.0, False, False)
    env.state = np.array([0.44, 0.02])
    _, reward, terminated, _, info = env.step(1)
    assert terminated and reward == 1000.0 and info["is_success"]
    env.state = np.array([-1.49, -0.05])
    _, _, terminated, _, info = env.step(0)
    assert info["state"].tolist() == [-1.5, 0.0] and not terminated  # the left wall stops the car


def test_acrobot_first_step_by_hand():
    env = FrirlAcrobotEnv()
    env.reset()
    _, reward, terminated, _, info = env.step(2)  # torque +1 from rest, hanging down
    # At rest hanging down: d1 = 0.25 + 1 + 0.25 + 1 + 2 = 4.5, d2 = 0.25 + 0.5 + 1 = 1.75, phi1 = phi2 = 0.
    acceleration2 = 1.0 / (0.25 + 1.0 - 1.75**2 / 4.5)
    acceleration1 = -1.75 * acceleration2 / 4.5
    # Four Euler sub-steps of 0.05 s, velocity first: theta = 0.05^2 (1 + 2 + 3 + 4) * acceleration.
    expected = [0.025 * acceleration1, 0.025 * acceleration2, 0.2 * acceleration1, 0.2 * acceleration2]
    np.testing.assert_allclose(info["state"], expected, rtol=0, atol=1e-12)
    assert (reward, terminated) == (-10.0, False)
    env.state = np.zeros(4)
    env.step(1)  # no torque: the arm stays at rest
    np.testing.assert_allclose(env.state, 0.0, atol=1e-12)
    env.state = np.array([math.pi - 0.01, math.pi - 0.01, 0.0, 0.0])  # up: -cos(theta1) - cos(theta2) > 1
    _, reward, terminated, _, info = env.step(1)
    assert terminated and reward == 1000.0 and info["is_success"]


def test_frirl_envs_are_registered_and_pass_check_env():
    from stable_baselines3.common.env_checker import check_env

    for env_id in ("sb3_friq/FRIRLMountainCar-v0", "sb3_friq/FRIRLAcrobot-v0"):
        check_env(gym.make(env_id).unwrapped)


def test_paper_cartpole_raw_first_observation_and_float64_actions():
    env = CartPolePaperEnv(initial_state=(0.8, 0.0, 0.0, 0.0), quantize="two_s1", raw_first_observation=True,
                           action_dtype=np.float64)  # fmt: skip
    observation, _ = env.reset()
    assert observation.tolist() == [0.8, 0.0, 0.0, 0.0]
    assert env.action_space.dtype == np.float64
    observation, *_ = env.step(np.array([-0.3999999999999999]))
    assert observation[0] == 1.0  # later observations are quantised
    assert CartPolePaperEnv(quantize="two_s1").reset()[0].tolist() == [1.0, 0.0, 0.0, 0.0]


@pytest.mark.slow
def test_run_reference_mountain_car_reports_its_run():
    result = run_reference("mountaincar", max_episodes=60)
    assert result["converged"] and result["episodes"] <= 60
    history = result["history"]
    assert result["steps"] == sum(e["steps"] for e in history) == result["model"].num_timesteps
    first = result["first_success_episode"]
    assert history[first - 1]["success"] and not any(e["success"] for e in history[: first - 1])
    assert result["rules"] == result["model"].policy.n_rules > 8
    # The stop rule: the last two episodes alike, reward above -5000.
    assert (history[-1]["steps"], history[-1]["reward"]) == (history[-2]["steps"], history[-2]["reward"])
    assert history[-1]["reward"] > -5000


def test_run_reference_checks_its_arguments():
    with pytest.raises(ValueError, match="task must be one of"):
        run_reference("pendulum")
    with pytest.raises(ValueError, match="x0 is the cart-pole's start"):
        run_reference("acrobot", x0=0.5)


def test_reference_mode_survives_save_and_load(tmp_path):
    model = toy_model()
    model.learn(60)
    model.save(tmp_path / "toy")
    loaded = FRIQ.load(tmp_path / "toy", env=ExactRewardInfo(ToyCart()))
    assert loaded.construction == "reference"
    assert loaded._reference_skipped_rule == model._reference_skipped_rule
    assert loaded._reference_next_action is None  # transient: chosen for the old env's observation
    np.testing.assert_array_equal(loaded.policy.rule_q.numpy(), model.policy.rule_q.numpy())
