"""
Documented FRIQ settings per environment (like the RL Zoo's hyperparameter files): ``FRIQ("FiveRuleBase", env_id,
**preset(env_id))``. Each entry says why its values were chosen; ``benchmarks/`` measures them.
"""

from __future__ import annotations

import copy
from typing import Any

from stable_baselines3.common.utils import LinearSchedule

PRESETS: dict[str, dict[str, Any]] = {
    # Cores at physically meaningful points, the failure limits x = +-2.4 and theta = +-0.21 rad being the
    # outer ones; 7 cores for the pole (theta, theta_dot), 5 for the cart: 5 * 5 * 7 * 7 * 2 = 2450 rules that
    # read as "if theta is slightly positive and theta_dot is ...". The action antecedent gets a factor of 100
    # so that the two discrete actions never interpolate into each other. q_init = 1 / (1 - gamma) is optimistic
    # (systematic exploration); alpha decays linearly from 0.5 to 0 so that the greedy policy settles.
    # gamma 0.95 keeps the Q-values of "safe" states apart from "doomed" ones. gamma 0.99 with q_init 100 (the package
    # defaults of issue 12) ended at 500 on 6 of 6 of its tuning seeds but not better on fresh seeds 200-204 (4/5 >= 475
    # against 5/5 for these settings): not adopted (benchmarks/RESULTS.md, "Issue 12, second round").
    # Since issue 12's eleventh round alpha reaches 0 at three quarters of learn() (the rule base is fixed for the last
    # 12,500 of 50,000 steps), and the consequents are averaged from a quarter on (averaging_start: predict, save and
    # the rule base learn() returns are the mean): on tuning seeds 300-319, 14 runs of 20 never dropped below 475 after
    # first reaching it (7 before) and 18 ended >= 475 (17); on held-out seeds 0-4 and 320-339, 15 and 19 of 25 (9
    # and 15 before). benchmarks/averaged_evals.py, benchmarks/RESULTS.md ("Issue 12, eleventh round").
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


def preset(env_id: str) -> dict[str, Any]:
    """
    A fresh copy of the documented FRIQ keyword arguments for ``env_id``.

    :param env_id: a Gymnasium id listed in ``PRESETS``
    :return: keyword arguments for :class:`~sb3_friq.FRIQ`
    """
    if env_id not in PRESETS:
        raise ValueError(f"no FRIQ preset for {env_id!r}; presets exist for {sorted(PRESETS)}")
    return copy.deepcopy(PRESETS[env_id])
