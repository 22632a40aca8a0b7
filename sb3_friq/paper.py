"""The rule base and settings of the FRIQ paper's cart-pole experiment (docs/method.md section 7)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sb3_friq.envs.cartpole_paper import THETA_STEP

#: Rule base of the paper: s1 = x, s2 = x_dot, s3 = theta (-12..12 degrees by 3), s4 = theta_dot, action.
PAPER_STATE_CORES: tuple[tuple[float, ...], ...] = (
    (-1.0, 1.0),
    (-1.0, 0.0, 1.0),
    tuple(k * THETA_STEP for k in range(-4, 5)),
    (-1.0, 1.0),
)
#: 21 action cores -1.0 .. 1.0 in steps of 0.1 (force = 10 N x action).
PAPER_ACTION_CORES: tuple[float, ...] = tuple(round(k / 10, 1) for k in range(-10, 11))
#: Vague environment of the reference: constant factors per dimension; theta: 1 / (12 deg / 4.5) per radian.
PAPER_SCALING: tuple[float, ...] = (1.0, 1.0, 4.5 / math.radians(12.0), 1.0, 10.0)
#: Linguistic labels of the paper's Table I.
PAPER_LABELS: tuple[tuple[str, ...], ...] = (
    ("N", "P"),
    ("N", "Z", "P"),
    ("N12", "N9", "N6", "N3", "Z", "P3", "P6", "P9", "P12"),
    ("N", "P"),
    tuple([f"AN{k}" for k in range(10, 0, -1)] + ["Z"] + [f"AP{k}" for k in range(1, 11)]),
)
#: Learning parameters of the reference framework.
PAPER_LEARNING = dict(learning_rate=0.3, gamma=1.0)
PAPER_EPSILON = 0.001
PAPER_EPSILON_DECAY = 0.99  # per episode


def paper_policy_kwargs(**overrides: Any) -> dict[str, Any]:
    """
    ``policy_kwargs`` of :class:`~sb3_friq.policies.FiveRuleBase` for the paper's 2268-rule base:
    ``2 * 3 * 9 * 2 * 21`` rules, all ``q = 0``, the reference vague environment, the paper's labels.

    :param overrides: entries to change (e.g. ``lam``)
    :return: the keyword arguments
    """
    kwargs: dict[str, Any] = dict(
        state_cores=[list(cores) for cores in PAPER_STATE_CORES],
        action_cores=list(PAPER_ACTION_CORES),
        scaling=list(PAPER_SCALING),
        q_init=0.0,
        labels=[list(labels) for labels in PAPER_LABELS],
    )
    kwargs.update(overrides)
    return kwargs


def paper_agent_kwargs(**policy_overrides: Any) -> dict[str, Any]:
    """
    Keyword arguments of :class:`~sb3_friq.FRIQ` for the paper's agent: alpha 0.3, gamma 1, the 2268-rule base,
    and exploration off (the reference framework's default, which makes runs deterministic).

    :param policy_overrides: entries of ``policy_kwargs`` to change
    :return: the keyword arguments
    """
    return dict(
        **PAPER_LEARNING,
        exploration_initial_eps=0.0,
        exploration_final_eps=0.0,
        policy_kwargs=paper_policy_kwargs(**policy_overrides),
    )


def paper_rule_count() -> int:
    """2268: the size of the paper's full grid."""
    return math.prod(len(cores) for cores in PAPER_STATE_CORES) * len(PAPER_ACTION_CORES)


def label_state(labels: tuple[str, str, str, str]) -> np.ndarray:
    """
    The observation at the cores named by linguistic labels, e.g. ``("Z", "N", "N9", "N")``; ``s1 = Z``
    (x = 0) is not a core of the paper's rule base and is placed midway between N and P.

    :param labels: labels of s1 .. s4
    :return: float64 observation
    """
    values = []
    for n, label in enumerate(labels):
        if n == 0 and label == "Z":
            values.append(0.0)
            continue
        values.append(PAPER_STATE_CORES[n][PAPER_LABELS[n].index(label)])
    return np.array(values, dtype=np.float64)
