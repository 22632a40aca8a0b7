"""
The authors' FRIRL construction runs (``docs/method.md`` section 6): their three tasks with their settings, learnt from
the ``2^m`` corner rules with ``construction="reference"`` until their stop rule::

    from sb3_friq.frirl import run_reference
    result = run_reference("mountaincar")              # the published run
    result = run_reference("cartpole", x0=0.9)         # a perturbed start
    result = run_reference("acrobot", construction="sb3")  # the same task in SB3's loop

The C port's published figures (``REFERENCE_FIGURES``) are what these runs are compared against.
"""

from __future__ import annotations

import math
import time
from typing import Any

import gymnasium as gym
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

from sb3_friq.construction import StopOnRuleBaseConvergence
from sb3_friq.envs import cartpole_paper
from sb3_friq.envs.frirl import FrirlAcrobotEnv, FrirlMountainCarEnv
from sb3_friq.friq import FRIQ
from sb3_friq.wrappers import ExactRewardInfo

TASKS = ("cartpole", "mountaincar", "acrobot")
MAX_EPISODES = 1000
MAX_STEPS = 1000

#: The C port's runs as published (episodes, env steps and rules at convergence; first success likewise).
REFERENCE_FIGURES: dict[str, dict[str, int | None]] = {
    "cartpole": dict(episodes=58, steps=33_002, rules=182, first_success_episode=22, first_success_steps=2_096,
                     first_success_rules=105),
    "mountaincar": dict(episodes=29, steps=15_548, rules=110),
    "acrobot": dict(episodes=110, steps=21_207, rules=367),
}  # fmt: skip


def _places(first: float, spacing: float, count: int) -> list[float]:
    # The same floats as the envs' quantisation (first + i * spacing), so that observations hit the rules exactly.
    return [first + i * spacing for i in range(count)]


def _running_sum_actions() -> list[float]:
    """The reference's cart-pole actions: float64 running sums of 0.1 from -1 (-0.3999999999999999 and so on)."""
    actions = [-1.0]
    for _ in range(20):
        actions.append(actions[-1] + 0.1)
    return actions


def _universe(factor: float, low: float, high: float, points: int) -> dict[str, Any]:
    return {"factor": factor, "universe": (low, high, points)}


def task_settings(task: str, x0: float = 1.0) -> dict[str, Any]:
    """
    The env and the FRIQ arguments of one of the reference's tasks (``docs/method.md`` section 6).

    :param task: ``"cartpole"``, ``"mountaincar"`` or ``"acrobot"``
    :param x0: cart-pole only: the cart's start position (the reference's 1)
    :return: ``env`` (a Gymnasium env), ``good_reward``, ``q_tolerance`` and ``friq`` (FRIQ's keyword arguments)
    """
    if task not in TASKS:
        raise ValueError(f"task must be one of {TASKS}, got {task!r}")
    if task != "cartpole" and x0 != 1.0:
        raise ValueError(f"x0 is the cart-pole's start position; the {task} has a fixed start")
    greedy = dict(exploration_initial_eps=0.0, exploration_final_eps=0.0, learning_starts=0, gamma=1.0)
    if task == "cartpole":
        if not math.isfinite(x0):
            raise ValueError(f"x0 must be finite, got {x0!r}")
        env: gym.Env = cartpole_paper.CartPolePaperEnv(
            initial_state=(float(x0), 0.0, 0.0, 0.0), quantize="two_s1", raw_first_observation=True, action_dtype=float
        )
        theta_places = [k * cartpole_paper.THETA_STEP for k in range(-4, 5)]
        cores = [[-1.0, 1.0], [-1.0, 0.0, 1.0], theta_places, [-1.0, 1.0]]
        theta_factor = 1.0 / (math.radians(12.0) / 4.5)
        scaling = [
            _universe(1.0, -8.0, 8.0, 1001), _universe(1.0, -16.0, 16.0, 1001),
            _universe(theta_factor, -math.pi / 2, math.pi / 2, 1001), _universe(1.0, -8.0, 8.0, 1001),
            _universe(10.0, -4.0, 4.0, 1001),
        ]  # fmt: skip
        policy_kwargs = dict(state_cores=cores, action_cores=_running_sum_actions(), scaling=scaling, lam=5)
        friq = dict(learning_rate=0.3, qdiff_pos_boundary=1.0, qdiff_neg_boundary=-200.0, **greedy)
        return dict(env=env, good_reward=0.0, q_tolerance=250.0, friq=dict(friq, policy_kwargs=policy_kwargs))
    if task == "mountaincar":
        env = FrirlMountainCarEnv()
        cores = [_places(*env.POSITION_PLACES), _places(*env.VELOCITY_PLACES)]
        scaling = [_universe(1.0, -2.0, 2.0, 41), _universe(1.0, -0.1, 0.1, 41), _universe(1.0, -2.0, 2.0, 41)]
        policy_kwargs = dict(state_cores=cores, action_cores=[-1.0, 0.0, 1.0], scaling=scaling, lam=3)
        friq = dict(learning_rate=0.5, qdiff_pos_boundary=1.0, qdiff_neg_boundary=-4.0, **greedy)
        return dict(env=env, good_reward=-5000.0, q_tolerance=500.0, friq=dict(friq, policy_kwargs=policy_kwargs))
    env = FrirlAcrobotEnv()
    angles, velocities = _places(*env.ANGLE_PLACES), _places(*env.VELOCITY_PLACES)
    scaling = [_universe(1.0, -2.0, 2.0, 41)] * 2 + [_universe(1.0, -1.0, 1.0, 41)] * 2 + [_universe(1.0, -2.0, 2.0, 41)]
    policy_kwargs = dict(
        state_cores=[angles, angles, velocities, velocities], action_cores=[-1.0, 0.0, 1.0], scaling=scaling, lam=5
    )
    friq = dict(learning_rate=0.5, qdiff_pos_boundary=1.0, qdiff_neg_boundary=-200.0, **greedy)
    return dict(env=env, good_reward=0.0, q_tolerance=50.0, friq=dict(friq, policy_kwargs=policy_kwargs))


class EpisodeRecorder(BaseCallback):
    """
    Records every episode (steps, reward, success, and the rule count at its end, before the update of its last
    transition) and stops ``learn()`` after ``max_episodes`` episodes.

    :param max_episodes: the most episodes to run
    """

    def __init__(self, max_episodes: int = MAX_EPISODES) -> None:
        super().__init__()
        self.max_episodes = max_episodes
        self.episodes: list[dict[str, Any]] = []

    def _on_step(self) -> bool:
        info = self.locals["infos"][0]
        episode = info.get("episode")
        if episode is None:
            return True
        steps, reward, success = int(episode["l"]), float(episode["r"]), bool(info.get("is_success"))
        self.episodes.append(dict(steps=steps, reward=reward, rules=self.model.policy.n_rules, success=success))
        return len(self.episodes) < self.max_episodes


def run_reference(
    task: str, max_episodes: int = MAX_EPISODES, max_steps: int | None = None, **overrides: Any
) -> dict[str, Any]:
    """
    Learn one of the reference's tasks from the corner rules, greedily, until the reference's stop rule
    (:class:`~sb3_friq.construction.StopOnRuleBaseConvergence`) or ``max_episodes`` episodes.

    :param task: ``"cartpole"`` (the paper env from (x0, 0, 0, 0)), ``"mountaincar"`` or ``"acrobot"`` (the reference's
        own, :mod:`sb3_friq.envs.frirl`)
    :param max_episodes: the most episodes (the reference's 1000)
    :param max_steps: the most env steps (default ``max_episodes * 1000``, which never binds)
    :param overrides: ``alpha`` (the learning rate), ``x0`` (cart-pole start), or any FRIQ argument (e.g.
        ``construction="sb3"`` for SB3's loop, ``policy_kwargs`` entries merged into the task's)
    :return: ``episodes`` and ``steps`` at the stop (``converged`` says whether the stop rule fired), ``rules``,
        ``first_success_episode`` / ``_steps`` / ``_rules`` (the first episode that balanced 1000 steps or reached the
        goal; ``None`` if none did), ``wall_s`` (of ``learn()``), ``steps_per_s``, ``history`` (per episode: steps,
        reward, rules) and ``model``
    """
    overrides = dict(overrides)
    settings = task_settings(task, x0=float(overrides.pop("x0", 1.0)))
    friq_kwargs = dict(settings["friq"], construction="reference", update_style="reference")
    if "alpha" in overrides:
        friq_kwargs["learning_rate"] = overrides.pop("alpha")
    policy_kwargs = dict(friq_kwargs["policy_kwargs"], **overrides.pop("policy_kwargs", {}), construct=True)
    friq_kwargs.update(overrides, policy_kwargs=policy_kwargs)
    model = FRIQ("FiveRuleBase", ExactRewardInfo(settings["env"]), seed=0, **friq_kwargs)
    stop = StopOnRuleBaseConvergence(settings["good_reward"], settings["q_tolerance"])
    recorder = EpisodeRecorder(max_episodes)
    start = time.perf_counter()
    budget = max_episodes * MAX_STEPS if max_steps is None else int(max_steps)
    model.learn(budget, callback=CallbackList([recorder, stop]))
    wall = time.perf_counter() - start
    history = recorder.episodes
    first = next((i for i, e in enumerate(history) if e["success"]), None)
    result: dict[str, Any] = dict(
        task=task,
        converged=stop.converged_at is not None,
        episodes=len(history),
        steps=int(model.num_timesteps),
        rules=model.policy.n_rules,
        first_success_episode=None if first is None else first + 1,
        first_success_steps=None if first is None else sum(e["steps"] for e in history[: first + 1]),
        first_success_rules=None if first is None else history[first]["rules"],
        wall_s=wall,
        steps_per_s=model.num_timesteps / wall if wall > 0 else math.inf,
        history=history,
        model=model,
    )
    return result
