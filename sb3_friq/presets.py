"""
Documented FRIQ settings per environment (like the RL Zoo's hyperparameter files): ``FRIQ("FiveRuleBase", env_id,
**preset(env_id))``. Each entry says why its values were chosen; ``benchmarks/`` measures them.
"""

from __future__ import annotations

import copy
from typing import Any

from stable_baselines3.common.utils import LinearSchedule

PRESETS: dict[str, dict[str, Any]] = {
    # Since issue 12's twenty-third round: the package defaults (5 cores per state dimension placed on a random rollout,
    # 1250 rules; q_init = 1 / (1 - gamma) = 100; alpha decaying from 0.5 to 0; Watkins's Q(0.9) with replacing
    # traces), with the consequents' mean from a tenth of learn() on instead of its last half: evaluations within the
    # window answer from the mean, which smooths the late flips of a nearly flat greedy policy. Scored by the goal of
    # the documented settings (never below 475 after first reaching it) with benchmarks/cartpole_study.py: tuning seeds
    # 300-319, 17 of 20 runs without a drop against 14 for the hand-placed preset below, every final at >= 475; held-out
    # seeds 0-4 and 320-339, 18 of 25 without a drop against 14, 24 finals at >= 475 against 18 (benchmarks/RESULTS.md,
    # "Issue 12, twenty-third round").
    "CartPole-v1": dict(averaging_start=0.1),
}

#: The presets before, kept for the figures measured with them (``preset(env_id, hand_placed=True)``).
HAND_PLACED_PRESETS: dict[str, dict[str, Any]] = {
    # Cores at physically meaningful points, the failure limits x = +-2.4 and theta = +-0.21 rad being the
    # outer ones; 7 cores for the pole (theta, theta_dot), 5 for the cart: 5 * 5 * 7 * 7 * 2 = 2450 rules that
    # read as "if theta is slightly positive and theta_dot is ...". The action antecedent gets a factor of 100
    # so that the two discrete actions never interpolate into each other. q_init = 1 / (1 - gamma) is optimistic
    # (systematic exploration); alpha decays linearly from 0.5 to 0 so that the greedy policy settles.
    # gamma 0.95 keeps the Q-values of "safe" states apart from "doomed" ones. Since issue 12's eleventh round alpha
    # reaches 0 at three quarters of learn() and the consequents are averaged from a quarter on. The documented
    # CartPole-v1 settings from issue 12's eleventh round to its twenty-third.
    "CartPole-v1": dict(
        learning_rate=LinearSchedule(0.5, 0.0, 0.75),
        averaging_start=0.25,
        gamma=0.95,
        policy_kwargs=dict(
            state_cores=[
                [-2.4, -0.8, 0.0, 0.8, 2.4],
                [-2.0, -0.5, 0.0, 0.5, 2.0],
                [-0.21, -0.1, -0.04, 0.0, 0.04, 0.1, 0.21],
                [-2.0, -1.0, -0.3, 0.0, 0.3, 1.0, 2.0],
            ],
            scaling=["ruspini", "ruspini", "ruspini", "ruspini", 100.0],
            q_init=20.0,
        ),
    ),
}


def preset(env_id: str, hand_placed: bool = False) -> dict[str, Any]:
    """
    A fresh copy of the documented FRIQ keyword arguments for ``env_id``.

    :param env_id: a Gymnasium id listed in ``PRESETS``
    :param hand_placed: the earlier preset with hand-placed cores (:data:`HAND_PLACED_PRESETS`: CartPole-v1's 2450
        rules, documented from issue 12's eleventh round to its twenty-third), for the figures measured with it
    :return: keyword arguments for :class:`~sb3_friq.FRIQ`
    """
    presets = HAND_PLACED_PRESETS if hand_placed else PRESETS
    if env_id not in presets:
        raise ValueError(f"no FRIQ preset for {env_id!r}; presets exist for {sorted(presets)}")
    return copy.deepcopy(presets[env_id])
