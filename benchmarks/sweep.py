"""
FRIQ settings tried per environment (issue 12): each candidate is the env's friq.yml entry with some keys replaced,
one run per (candidate, seed), one JSON line per run.

Each run: FRIQ for the env's budget (benchmarks/run.py's), an evaluation every budget / 10 steps over 10
deterministic episodes (eval env seeded 10,000 + seed, as run.py), then a final evaluation over 20 episodes.
Tuning seeds are 100 and up; benchmarks/run.py reports on seeds 0-4.

    python benchmarks/sweep.py --env MountainCar-v0 --candidates yml trace0.9 --seeds 100 101 102
    python benchmarks/sweep.py --env MountainCar-v0 --list
    python benchmarks/sweep.py --env Acrobot-v1 --candidates yml --set buffer_size=20000 --seeds 100 101 102

``--set KEY=VALUE`` (repeatable) replaces a key of every candidate, the value read as a Python literal; the runs'
candidate names then end in ``+KEY=VALUE``.
"""

from __future__ import annotations

import argparse
import ast
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.utils import LinearSchedule

from sb3_friq import FRIQ
from sb3_friq.wrappers import CosSinToAngle
from sb3_friq.zoo import DEFAULT_CONF_FILE, read_hyperparams

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cartpole import TimedEvalCallback
from run import ENVS


def grid(low: float, high: float, n: int) -> list[float]:
    return np.linspace(low, high, n).tolist()


def pendulum_angle(env: Any) -> Any:
    return CosSinToAngle(env, pairs=[[0, 1]])


def acrobot_grid(n: int) -> list[list[float]]:
    """The acrobot's n^4 grid over the 7^4 entry's ranges (angles, then the two angular velocities)."""
    return [grid(-np.pi, np.pi, n), grid(-np.pi, np.pi, n), grid(-6.0, 6.0, n), grid(-12.0, 12.0, n)]


ACROBOT_GRID9 = acrobot_grid(9)
#: The acrobot entry's 7^4 cores before issue 12's twelfth round (finer velocity cores near 0).
ACROBOT_GRID7 = [
    grid(-np.pi, np.pi, 7),
    grid(-np.pi, np.pi, 7),
    [-6.0, -3.0, -1.0, 0.0, 1.0, 3.0, 6.0],
    [-12.0, -6.0, -2.0, 0.0, 2.0, 6.0, 12.0],
]


#: Per env: candidate name -> keys replacing the yml entry's ("policy_kwargs" entries replace single policy keys).
CANDIDATES: dict[str, dict[str, dict[str, Any]]] = {
    # MountainCar-v0's candidates change friq.yml's entry: 13 x 13 cores since issue 12's third round, replay with
    # batches of 32 since its fifth (the rows before it ran online: add replay=False to repeat them), gamma 1 since its
    # sixth (the rows before it ran with gamma 0.99: add gamma=0.99 to repeat them). The committed
    # results of the second round (issue12/mountaincar_tuning_seeds.jsonl: yml, trace0.9, lam6, ...) ran on the 9 x 9
    # grid it held then; add policy_kwargs=dict(state_cores=[grid(-1.2, 0.6, 9), grid(-0.07, 0.07, 9)]) to repeat them.
    # Since the twelfth round the entry is "grid25+neighbourhood1+lam2" (25 x 25, neighbourhood=1, lam=2): the rows
    # before it ran on 13 x 13 with lam 3 over every rule (add policy_kwargs=dict(state_cores=[grid(-1.2, 0.6, 13),
    # grid(-0.07, 0.07, 13)], neighbourhood=None, lam=None) to repeat them).
    "MountainCar-v0": {
        "yml": {},
        "trace0.9": dict(trace_decay=0.9),
        # Accumulating traces with alpha 0.5 overshoot here (a trace mass of up to 1 / (1 - gamma lambda) on the rules of
        # the cell the car stays in): replacing traces, or a smaller alpha.
        "replacing0.9": dict(trace_decay=0.9, trace_kind="replacing"),
        "trace0.9+lin0.1": dict(trace_decay=0.9, learning_rate="lin_0.1"),
        # More local interpolation: a larger Shepard power, or only the rules around the observation.
        "lam6": dict(policy_kwargs=dict(lam=6.0)),
        "neighbourhood1": dict(policy_kwargs=dict(neighbourhood=1)),
        # Finer grids over the same bounds: 13 x 13 x 3 = 507 and 17 x 17 x 3 = 867 rules.
        "grid13": dict(policy_kwargs=dict(state_cores=[grid(-1.2, 0.6, 13), grid(-0.07, 0.07, 13)])),
        "grid17": dict(policy_kwargs=dict(state_cores=[grid(-1.2, 0.6, 17), grid(-0.07, 0.07, 17)])),
        "grid11": dict(policy_kwargs=dict(state_cores=[grid(-1.2, 0.6, 11), grid(-0.07, 0.07, 11)])),
        # Issue 12, fourth round: advantage learning (action_gap) on the 13 x 13 entry.
        "gap0.5": dict(action_gap=0.5),
        # Issue 12, fifth round: experience replay on the 13 x 13 entry, and on a finer grid (replay uses each transition
        # about 32 times, so more rules can be fed within the budget).
        "replay32": dict(replay=True, batch_size=32),
        "replay32+lin0.2": dict(replay=True, batch_size=32, learning_rate="lin_0.2"),
        "replay8": dict(replay=True, batch_size=8),
        "grid17+replay32": dict(
            replay=True, batch_size=32, policy_kwargs=dict(state_cores=[grid(-1.2, 0.6, 17), grid(-0.07, 0.07, 17)])
        ),
        "grid13+replacing0.9": dict(
            trace_decay=0.9,
            trace_kind="replacing",
            policy_kwargs=dict(state_cores=[grid(-1.2, 0.6, 13), grid(-0.07, 0.07, 13)]),
        ),
        # The best of 11 trials of `python -m sb3_friq.zoo train --algo friq --env MountainCar-v0 -optimize --n-trials 24
        # -n 60000 --n-evaluations 3 --seed 100` (stopped after trial 10; trial 8: -114.0), FRIQSampler.convert's values.
        "optuna-trial8": dict(
            learning_rate="lin_0.842926228754604",
            gamma=1 - 0.029269656516929806,
            exploration_fraction=0.09163950031528789,
            exploration_initial_eps=0.38684542191779026,
            exploration_final_eps=0.037934705782429926,
            replay=True,
            batch_size=16,
            policy_kwargs=dict(
                state_cores=8,
                q_init=1 / 0.029269656516929806,
                lam=1.7172287059228086 * 3,
                scaling=["ruspini", "ruspini", 100.0],
            ),
        ),
        # Issue 12, sixth round, on the replay entry: -1 per step until the goal makes the task a shortest path, whose
        # return (the evaluated one) is undiscounted; gamma 0.99 values a 100- and a 120-step path from the start at -63.4
        # and -70.1 (a difference of 6.7 instead of 20). Longer horizons, up to none (gamma 1, adopted in friq.yml).
        "gamma0.999": dict(gamma=0.999),
        "gamma1": dict(gamma=1.0),
        # With gamma 1 (sharper differences between paths): a finer grid, smaller batches, two minibatches per step.
        "gamma1+grid17": dict(gamma=1.0, policy_kwargs=dict(state_cores=[grid(-1.2, 0.6, 17), grid(-0.07, 0.07, 17)])),
        "gamma1+replay8": dict(gamma=1.0, batch_size=8),
        "gamma1+steps2": dict(gamma=1.0, gradient_steps=2),
        # Issue 12, seventh round: a target rule base (the bootstrap value from a copy of the consequents taken every N
        # steps, DQN's target network) and Double Q-learning's target on top of it; with two minibatches per step, the
        # run that diverged with gamma 1.
        "target1000": dict(target_update_interval=1000),
        "double1000": dict(target_update_interval=1000, double_q=True),
        "double200": dict(target_update_interval=200, double_q=True),
        "steps2+double1000": dict(gradient_steps=2, target_update_interval=1000, double_q=True),
        "steps2+target200": dict(gradient_steps=2, target_update_interval=200),
        "steps2+target1000": dict(gradient_steps=2, target_update_interval=1000),
        # n-step returns from the replay buffer (SB3's NStepReplayBuffer, as DQN's n_steps): the goal's value travels n
        # steps back per update instead of one.
        "nstep3": dict(n_steps=3),
        "nstep8": dict(n_steps=8),
        # With gamma 1, n-step returns diverged (benchmarks/q_range.py: consequents of 6e8 at 5,000 steps on seed 100);
        # with a target rule base copied every 200 steps, and with gamma 0.99.
        "nstep3+target200": dict(n_steps=3, target_update_interval=200),
        "nstep3+gamma0.99": dict(n_steps=3, gamma=0.99),
        "nstep8+target200": dict(n_steps=8, target_update_interval=200),
        "nstep3+target200+grid17": dict(
            n_steps=3,
            target_update_interval=200,
            policy_kwargs=dict(state_cores=[grid(-1.2, 0.6, 17), grid(-0.07, 0.07, 17)]),
        ),
        # Issue 12, ninth round: the consequents' mean over the last quarter of learn() (Polyak-Ruppert averaging).
        "avg0.75": dict(averaging_start=0.75),
        # Issue 12, twelfth round: a smooth window (neighbourhood=1 with Shepard power 2; see Acrobot-v1) on the 13 x 13
        # grid and on 25 x 25 (adopted: the entry since then).
        "neighbourhood1+lam2": dict(
            policy_kwargs=dict(state_cores=[grid(-1.2, 0.6, 13), grid(-0.07, 0.07, 13)], neighbourhood=1, lam=2.0)
        ),
        "grid25+neighbourhood1+lam2": dict(
            policy_kwargs=dict(state_cores=[grid(-1.2, 0.6, 25), grid(-0.07, 0.07, 25)], neighbourhood=1, lam=2.0)
        ),
        # Not run yet: a grid between the two, and the new CartPole-v1 preset's schedule on the entry.
        "grid19+neighbourhood1+lam2": dict(
            policy_kwargs=dict(state_cores=[grid(-1.2, 0.6, 19), grid(-0.07, 0.07, 19)], neighbourhood=1, lam=2.0)
        ),
        "fraction0.75+avg0.25": dict(learning_rate_fraction=0.75, averaging_start=0.25),
    },
    # Acrobot-v1's entry has neighbourhood=1 since issue 12's fourth round: the earlier committed rows (yml, replacing0.9,
    # grid5, grid9, gap0.5) ran without it; add policy_kwargs=dict(neighbourhood=None) to repeat them. It has replay with
    # batches of 8 since the fifth round (the rows before it ran online: add replay=False to repeat them). Since the
    # twelfth round it has 13 cores per dimension and lam=2 ("grid13+lam2"): every earlier row, and the twelfth round's
    # other candidates, ran on the 7^4 grid with the default lam 5 (add policy_kwargs=dict(state_cores=ACROBOT_GRID7,
    # lam=None) to repeat them; the twelfth round's candidates name their cores and lam).
    "Acrobot-v1": {
        "yml": {},
        "replacing0.9": dict(trace_decay=0.9, trace_kind="replacing"),
        # Issue 12, third round: a coarser and a finer grid over the same ranges (5^4 x 3 = 1875, 9^4 x 3 = 19683 rules).
        "grid5": dict(
            policy_kwargs=dict(
                state_cores=[
                    grid(-np.pi, np.pi, 5),
                    grid(-np.pi, np.pi, 5),
                    [-6.0, -2.0, 0.0, 2.0, 6.0],
                    [-12.0, -4.0, 0.0, 4.0, 12.0],
                ]
            )
        ),
        "grid9": dict(policy_kwargs=dict(state_cores=ACROBOT_GRID9)),
        # Issue 12, fourth round: local interpolation (the rules within one core of the observation, as tile coding's
        # locality; every rule of the 7^4 grid weighs in otherwise), with and without replacing traces; advantage learning.
        "neighbourhood1": dict(policy_kwargs=dict(neighbourhood=1)),
        "neighbourhood1+replacing0.9": dict(trace_decay=0.9, trace_kind="replacing", policy_kwargs=dict(neighbourhood=1)),
        "gap0.5": dict(action_gap=0.5),
        # On the adopted entry (neighbourhood=1): a more local Shepard power (default: 5, the antecedents), a longer horizon.
        "lam8": dict(policy_kwargs=dict(lam=8.0)),
        "gamma0.995": dict(gamma=0.995),
        "grid9+neighbourhood1": dict(policy_kwargs=dict(state_cores=ACROBOT_GRID9, neighbourhood=1)),
        # Issue 12, fifth round: experience replay (minibatches from SB3's buffer, one per step, as DQN) on the adopted
        # entry; each transition is used about batch_size times instead of once.
        "replay8": dict(replay=True, batch_size=8),
        "replay32": dict(replay=True, batch_size=32),
        "replay32+lin0.2": dict(replay=True, batch_size=32, learning_rate="lin_0.2"),
        "replay32+gamma0.995": dict(replay=True, batch_size=32, gamma=0.995),
        "replay8+gamma0.995": dict(replay=True, batch_size=8, gamma=0.995),
        "grid9+neighbourhood1+replay32": dict(
            replay=True,
            batch_size=32,
            policy_kwargs=dict(state_cores=ACROBOT_GRID9, neighbourhood=1),
        ),
        "grid9+neighbourhood1+replay32+gamma0.995": dict(
            replay=True,
            batch_size=32,
            gamma=0.995,
            policy_kwargs=dict(state_cores=ACROBOT_GRID9, neighbourhood=1),
        ),
        "grid9+neighbourhood1+replay8": dict(
            replay=True,
            batch_size=8,
            policy_kwargs=dict(state_cores=ACROBOT_GRID9, neighbourhood=1),
        ),
        # Issue 12, sixth round, on the replay entry: -1 per step until the goal, as the mountain car's (see there). gamma
        # 0.999 was adopted on its tuning seeds and taken back after evaluation seeds 0-4 (benchmarks/RESULTS.md).
        "gamma0.999": dict(gamma=0.999),
        "gamma1": dict(gamma=1.0),
        # Two minibatches of 8 per step (twice the updates per transition), and finer velocities only (7 x 7 x 9 x 9).
        "replay8+steps2": dict(gradient_steps=2),
        # Issue 12, seventh round: a target rule base and Double Q-learning's target (see MountainCar-v0).
        "target1000": dict(target_update_interval=1000),
        "double1000": dict(target_update_interval=1000, double_q=True),
        "double200": dict(target_update_interval=200, double_q=True),
        # n-step returns from the replay buffer (see MountainCar-v0). "nstep8" was adopted: the entry has n_steps: 8
        # since this round, and every earlier row ran with one-step targets (add n_steps=1 to repeat them).
        "nstep3": dict(n_steps=3),
        "nstep8": dict(n_steps=8),
        "nstep16": dict(n_steps=16),
        # Issue 12, eighth round, on the eight-step entry: step sizes, larger minibatches, a longer horizon.
        "nstep8+lin0.3": dict(learning_rate="lin_0.3"),
        "nstep8+lin0.8": dict(learning_rate="lin_0.8"),
        "nstep8+batch32": dict(batch_size=32),
        "nstep8+gamma0.995": dict(gamma=0.995),
        # Issue 12, ninth round: the consequents' mean over the last quarter of learn() (Polyak-Ruppert averaging).
        "avg0.75": dict(averaging_start=0.75),
        # Issue 12, eleventh round: the new CartPole-v1 preset's schedule (see Pendulum-v1).
        "fraction0.75+avg0.25": dict(learning_rate_fraction=0.75, averaging_start=0.25),
        # Issue 12, twelfth round: a smoother Shepard power than the default (5, the antecedents). With lambda 5 a point
        # 0.3 of a core spacing from one core weighs that core (0.7 / 0.3)^5 = 69 times its neighbour's, so the
        # conclusion is nearly a 7^4 table; neighbourhood=1 keeps far rules out at any lambda.
        "lam3": dict(policy_kwargs=dict(state_cores=ACROBOT_GRID7, lam=3.0)),
        "lam2": dict(policy_kwargs=dict(state_cores=ACROBOT_GRID7, lam=2.0)),
        "lam1": dict(policy_kwargs=dict(state_cores=ACROBOT_GRID7, lam=1.0)),
        # The smoother conclusions generalise over more of the grid: a finer grid with them.
        "grid9+lam2": dict(policy_kwargs=dict(state_cores=ACROBOT_GRID9, lam=2.0)),
        "grid9+lam1": dict(policy_kwargs=dict(state_cores=ACROBOT_GRID9, lam=1.0)),
        "grid9+lam1.5": dict(policy_kwargs=dict(state_cores=ACROBOT_GRID9, lam=1.5)),
        "grid11+lam2": dict(policy_kwargs=dict(state_cores=acrobot_grid(11), lam=2.0)),
        "grid13+lam2": dict(policy_kwargs=dict(state_cores=acrobot_grid(13), lam=2.0)),
        # On the adopted 13^4 entry: larger minibatches, longer returns.
        "grid13+lam2+batch32": dict(batch_size=32, policy_kwargs=dict(state_cores=acrobot_grid(13), lam=2.0)),
        "grid13+lam2+nstep16": dict(n_steps=16, policy_kwargs=dict(state_cores=acrobot_grid(13), lam=2.0)),
        "grid13+lam1.5": dict(policy_kwargs=dict(state_cores=acrobot_grid(13), lam=1.5)),
        # Issue 12, thirteenth round, on the 13^4 entry: a finer grid, wider velocity ranges (the env's bounds are 4 pi and
        # 9 pi; the entry's outer cores at 6 and 12 hold every faster swing), two minibatches per step. On 100-102 (entry
        # -89.4): grid15 -99.2, wide -95.5 (issue12/acrobot_round13_grid15_wide_tuning_seeds100-102.jsonl), steps2 -101.8
        # (issue12/acrobot_round13_steps2_tuning_seeds100-102.jsonl); none adopted.
        "grid15+lam2": dict(policy_kwargs=dict(state_cores=acrobot_grid(15), lam=2.0)),
        "grid13+lam2+wide": dict(
            policy_kwargs=dict(
                state_cores=[grid(-np.pi, np.pi, 13), grid(-np.pi, np.pi, 13), grid(-9.0, 9.0, 13), grid(-18.0, 18.0, 13)],
                lam=2.0,
            )
        ),
        "grid13+lam2+steps2": dict(gradient_steps=2, policy_kwargs=dict(state_cores=acrobot_grid(13), lam=2.0)),
        # Issue 12, fourteenth round, on the 13^4 entry: larger step sizes. With lam 2 the window's 3^4 rules share each
        # conclusion, so update (11) moves it by alpha * sum_k w_k^2 of the TD error, a small part of alpha (the eighth
        # round's lin0.3 / lin0.8 ran with lam 5, where the nearest rule holds most of the weight).
        "grid13+lam2+lin0.8": dict(learning_rate="lin_0.8"),
        "grid13+lam2+lin1.0": dict(learning_rate="lin_1.0"),
        # The consequents' mean over the last half of learn() (Polyak-Ruppert averaging; the ninth round's avg0.75 ran
        # on the 7^4 grid with lam 5): the entry's evaluations swing by 10-30 between the last ones.
        "grid13+lam2+avg0.5": dict(averaging_start=0.5),
        # Issue 12, fifteenth round: the entry answers by exact FIVE over every rule (answer_interpolation; learning is
        # unchanged), so every candidate here answers so too unless it says otherwise (add
        # policy_kwargs=dict(answer_interpolation=None) to repeat an earlier row's evaluations). Smoother answers helped,
        # so: learning within the 5^4 window (neighbourhood=2) instead of 3^4.
        "grid13+lam2+window2": dict(policy_kwargs=dict(neighbourhood=2)),
        "velocities9": dict(
            policy_kwargs=dict(
                state_cores=[
                    grid(-np.pi, np.pi, 7),
                    grid(-np.pi, np.pi, 7),
                    [-6.0, -4.0, -2.0, -1.0, 0.0, 1.0, 2.0, 4.0, 6.0],
                    [-12.0, -8.0, -4.0, -2.0, 0.0, 2.0, 4.0, 8.0, 12.0],
                ]
            )
        ),
    },
    "Pendulum-v1": {
        "yml": {},
        "replacing0.9": dict(trace_decay=0.9, trace_kind="replacing"),
        "half100": dict(alpha_half_visits=100.0),
        # The angle instead of its cosine and sine (most of a cos x sin grid is never visited): 13 x 9 x 5 = 585 rules.
        "angle13x9": dict(
            wrapper=pendulum_angle,
            policy_kwargs=dict(state_cores=[grid(-np.pi, np.pi, 13), grid(-8, 8, 9)], scaling=["ruspini"] * 2 + [100.0]),
        ),
        "angle13x9+replacing0.9": dict(
            wrapper=pendulum_angle,
            trace_decay=0.9,
            trace_kind="replacing",
            policy_kwargs=dict(state_cores=[grid(-np.pi, np.pi, 13), grid(-8, 8, 9)], scaling=["ruspini"] * 2 + [100.0]),
        ),
        # Issue 12, third round, on the adopted entry (angle 13 x 9, replacing Q(0.9)): more action cores, a finer grid.
        "actions9": dict(policy_kwargs=dict(action_cores=grid(-2, 2, 9))),
        "angle17x11": dict(policy_kwargs=dict(state_cores=[grid(-np.pi, np.pi, 17), grid(-8, 8, 11)])),
        # Issue 12, fourth round: only the rules within one core of the observation (local interpolation).
        "neighbourhood1": dict(policy_kwargs=dict(neighbourhood=1)),
        # Issue 12, fifth round: experience replay instead of replacing traces (replay needs trace_decay=0).
        "replay32": dict(replay=True, batch_size=32, trace_decay=0.0, n_steps=1),
        "replay8": dict(replay=True, batch_size=8, trace_decay=0.0, n_steps=1),
        "replay32+lin0.2": dict(replay=True, batch_size=32, trace_decay=0.0, learning_rate="lin_0.2", n_steps=1),
        # Issue 12, sixth round: a longer horizon, longer traces, and the same 13 x 9 cores placed more densely around
        # the upright (angle 0, velocity 0), where balancing needs the resolution, and sparser where the pendulum swings.
        "gamma0.99": dict(gamma=0.99),
        "replacing0.95": dict(trace_decay=0.95),
        # Issue 12, seventh round: replay with n-step returns instead of traces, with a target rule base, and Double
        # Q-learning's target on the entry. "replay32+nstep3" was adopted: it is the entry now. Every earlier row (the
        # "yml" rows and the candidates above) ran on the entry with replacing Q(0.9) traces (add trace_decay=0.9,
        # trace_kind="replacing", replay=False, n_steps=1 to repeat them); the fifth round's replay candidates say
        # n_steps=1 themselves.
        "replay32+nstep3": dict(replay=True, batch_size=32, trace_decay=0.0, n_steps=3),
        "replay32+nstep3+target200": dict(replay=True, batch_size=32, trace_decay=0.0, n_steps=3, target_update_interval=200),
        "replay32+nstep8": dict(replay=True, batch_size=32, trace_decay=0.0, n_steps=8),
        "double200": dict(target_update_interval=200, double_q=True),
        # Issue 12, eighth round, on the replay entry with three-step returns: other return lengths, larger and more
        # minibatches, a longer horizon, a larger step size.
        "nstep2": dict(n_steps=2),
        "nstep4": dict(n_steps=4),
        "batch64": dict(batch_size=64),
        "steps2": dict(gradient_steps=2),
        "nstep3+gamma0.99": dict(gamma=0.99),
        "lin0.8": dict(learning_rate="lin_0.8"),
        # Issue 12, ninth round: the consequents' mean over the last quarter of learn() (Polyak-Ruppert averaging).
        "avg0.75": dict(averaging_start=0.75),
        # Issue 12, eleventh round: the new CartPole-v1 preset's schedule, alpha reaching 0 at three quarters of learn()
        # and the mean from a quarter on.
        "fraction0.75+avg0.25": dict(learning_rate_fraction=0.75, averaging_start=0.25),
        # Issue 12, twelfth round: a smoother Shepard power (see Acrobot-v1), over every rule and over a window.
        "lam2": dict(policy_kwargs=dict(lam=2.0)),
        "neighbourhood1+lam2": dict(policy_kwargs=dict(neighbourhood=1, lam=2.0)),
        # Finer grids with the smooth window (the acrobot's gain came from both together).
        "grid19x13+neighbourhood1+lam2": dict(
            policy_kwargs=dict(state_cores=[grid(-np.pi, np.pi, 19), grid(-8, 8, 13)], neighbourhood=1, lam=2.0)
        ),
        # Not run yet:
        "grid25x17+neighbourhood1+lam2": dict(
            policy_kwargs=dict(state_cores=[grid(-np.pi, np.pi, 25), grid(-8, 8, 17)], neighbourhood=1, lam=2.0)
        ),
        "dense-upright": dict(
            policy_kwargs=dict(
                state_cores=[
                    [-np.pi, -2.4, -1.6, -0.9, -0.45, -0.15, 0.0, 0.15, 0.45, 0.9, 1.6, 2.4, np.pi],
                    [-8.0, -4.0, -2.0, -0.8, 0.0, 0.8, 2.0, 4.0, 8.0],
                ]
            )
        ),
    },
    # MountainCarContinuous-v0's entry has neighbourhood=1 since issue 12's fourth round (the earlier rows ran without it),
    # replay with batches of 32 since the fifth (the rows before it ran online).
    "MountainCarContinuous-v0": {
        "yml": {},
        "replacing0.9": dict(trace_decay=0.9, trace_kind="replacing"),
        "actions5": dict(policy_kwargs=dict(action_cores=[-1.0, -0.5, 0.0, 0.5, 1.0])),
        # Issue 12, fourth round: only the rules within one core of the observation (local interpolation).
        "neighbourhood1": dict(policy_kwargs=dict(neighbourhood=1)),
        # Issue 12, fifth round: experience replay on the adopted entry.
        "replay32": dict(replay=True, batch_size=32),
        "replay8": dict(replay=True, batch_size=8),
        # Issue 12, sixth round: the evaluated return is undiscounted (the goal's 100 less the energy spent); with gamma
        # below 1 the goal's reward counts only 0.99^T of it after T steps.
        "gamma0.999": dict(gamma=0.999),
        "gamma1": dict(gamma=1.0),
        # Issue 12, seventh round: Double Q-learning's target on a target rule base (see MountainCar-v0).
        "double1000": dict(target_update_interval=1000, double_q=True),
        "nstep3": dict(n_steps=3),
        # Issue 12, twelfth round: a smoother Shepard power within the window (see Acrobot-v1; the default is 3, the
        # antecedents).
        "lam2": dict(policy_kwargs=dict(lam=2.0)),
    },
    "CartPole-v1": {
        "yml": {},
    },
}


def with_schedule(kwargs: dict[str, Any]) -> dict[str, Any]:
    """``kwargs`` with a ``"lin_<x>"`` learning rate (as the yml writes it) turned into its linear schedule."""
    if isinstance(kwargs.get("learning_rate"), str):
        return dict(kwargs, learning_rate=LinearSchedule(float(kwargs["learning_rate"].split("_")[1]), 0.0, 1.0))
    return kwargs


def settings(env_id: str, candidate: str, conf_file: Path) -> dict[str, Any]:
    entry = read_hyperparams(conf_file, env_id)
    kwargs = dict(entry["kwargs"])
    overrides = dict(CANDIDATES[env_id][candidate])
    policy_kwargs = {**kwargs.get("policy_kwargs", {}), **overrides.pop("policy_kwargs", {})}
    overrides = with_schedule(overrides)
    wrapper = overrides.pop("wrapper", entry["wrapper_class"])
    kwargs.update(overrides)
    if policy_kwargs:
        kwargs["policy_kwargs"] = policy_kwargs
    return dict(entry, kwargs=kwargs, wrapper_class=wrapper)


def build(env_id: str, candidate: str, seed: int, conf_file: Path, **replaced: Any) -> tuple[FRIQ, dict[str, Any]]:
    """
    The candidate's FRIQ on its training env, and make_vec_env's env keys. ``replaced``: keys over the candidate's;
    a replaced ``policy_kwargs`` replaces only the keys it gives.
    """
    entry = settings(env_id, candidate, conf_file)
    make = dict(env_kwargs=entry["env_kwargs"], wrapper_class=entry["wrapper_class"])
    env = make_vec_env(env_id, n_envs=entry["n_envs"], seed=seed, **make)
    kwargs = {**entry["kwargs"], **replaced}
    if "policy_kwargs" in replaced:
        kwargs["policy_kwargs"] = {**entry["kwargs"].get("policy_kwargs", {}), **replaced["policy_kwargs"]}
    return FRIQ(entry["policy"], env, seed=seed, **kwargs), make


def run(env_id: str, candidate: str, seed: int, budget: int, conf_file: Path, **replaced: Any) -> dict[str, Any]:
    """One run of the candidate (``replaced`` as :func:`build`'s), evaluated as the module's docstring says."""
    model, make = build(env_id, candidate, seed, conf_file, **replaced)
    eval_env = make_vec_env(env_id, n_envs=1, seed=10_000 + seed, **make)
    callback = TimedEvalCallback(
        eval_env, n_eval_episodes=10, eval_freq=max(1, budget // 10 // model.n_envs), log_path=tempfile.mkdtemp(),
        deterministic=True, verbose=0,
    )  # fmt: skip
    start = time.perf_counter()
    model.learn(budget, callback=callback)
    wall = time.perf_counter() - start - callback.eval_seconds
    final, _ = evaluate_policy(model, eval_env, n_eval_episodes=20)
    curve = [round(float(r), 1) for r in np.mean(callback.evaluations_results, axis=1)]
    return dict(env=env_id, candidate=candidate, seed=seed, evals=curve, final20=round(float(final), 2),
                rules=int(model.policy.n_rules), wall=round(wall, 1))  # fmt: skip


def parse_set(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` of ``--set``: the value as a Python literal (a number, a string in quotes, a list, ...)."""
    key, sep, value = text.partition("=")
    if not sep or not key.isidentifier():
        raise argparse.ArgumentTypeError(f"--set wants KEY=VALUE, got {text!r}")
    try:
        return key, ast.literal_eval(value)
    except (ValueError, SyntaxError) as error:
        raise argparse.ArgumentTypeError(f"--set {key}: {value!r} is not a Python literal") from error


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", required=True, choices=list(CANDIDATES))
    parser.add_argument("--candidates", nargs="*", default=None)
    parser.add_argument("--seeds", type=int, nargs="*", default=[100, 101, 102])
    parser.add_argument("--budget", type=int, default=None, help="default: benchmarks/run.py's budget for the env")
    parser.add_argument("--conf-file", type=Path, default=DEFAULT_CONF_FILE)
    parser.add_argument("--list", action="store_true")
    parser.add_argument("--set", type=parse_set, action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    keys = [key for key, _ in args.set]
    if len(set(keys)) != len(keys):
        parser.error(f"--set gives a key more than once: {keys}")
    replaced = with_schedule(dict(args.set))
    if args.list:
        print("\n".join(CANDIDATES[args.env]))
        return
    th.set_num_threads(1)
    budget = args.budget or ENVS[args.env]["budget"]
    for candidate in args.candidates or list(CANDIDATES[args.env]):
        for seed in args.seeds:
            row = run(args.env, candidate, seed, budget, args.conf_file, **replaced)
            name = "+".join([candidate] + [f"{key}={value!r}" for key, value in args.set])
            print(json.dumps(dict(row, candidate=name)), flush=True)


if __name__ == "__main__":
    main()
