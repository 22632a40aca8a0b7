"""
The settings tried on CartPole-v1 before the preset was chosen (sb3_friq.presets), one run per (setting, seed).

Each run: FRIQ for 50,000 steps, an evaluation every 5,000 steps (10 deterministic episodes, eval env seeded
1000 + seed), then a final evaluation over 20 deterministic episodes, and 10 more greedy episodes that count how many end
with the cart outside +-2.4 (x_exits). Prints one JSON line per run.

    python benchmarks/cartpole_sweep.py --settings preset --seeds 0 1 2 3 4 5 6 7
    python benchmarks/cartpole_sweep.py --list

"preset" and the "preset+..." settings are the hand-placed preset (``preset("CartPole-v1", hand_placed=True)``, the
documented settings until issue 12's twenty-third round). "defaults" is whatever the package defaults are when it
runs; "old-defaults" pins the alpha, scaling and q_init of the defaults before issue 12 (the cores follow the
package's placement when it runs: since the second round of issue 12 the pole angle's cores lie on data,
sb3_friq.core_placement; the "cand-*" settings likewise).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.utils import LinearSchedule

from sb3_friq import FRIQ
from sb3_friq.presets import preset


def hand_placed_preset() -> dict[str, Any]:
    """The hand-placed CartPole-v1 preset (2450 rules), the documented settings until issue 12's twenty-third round."""
    return preset("CartPole-v1", hand_placed=True)


ACTION_FACTOR = ["ruspini"] * 4 + [100.0]
CORES_5 = [[-2.4, -0.8, 0, 0.8, 2.4], [-2, -0.5, 0, 0.5, 2], [-0.21, -0.07, 0, 0.07, 0.21], [-2, -0.5, 0, 0.5, 2]]
CORES_5577 = [
    [-2.4, -0.8, 0, 0.8, 2.4],
    [-2, -0.5, 0, 0.5, 2],
    [-0.21, -0.1, -0.04, 0, 0.04, 0.1, 0.21],
    [-2, -1, -0.3, 0, 0.3, 1, 2],
]


def decay(start: float) -> LinearSchedule:
    return LinearSchedule(start, 0.0, 1.0)


SETTINGS: dict[str, dict[str, Any]] = {
    "defaults": {},
    "defaults+optimistic": dict(policy_kwargs=dict(q_init=100.0)),
    "data-cores+action100+optimistic": dict(policy_kwargs=dict(scaling=ACTION_FACTOR, q_init=100.0)),
    "cores5+gamma0.99+decay0.3": dict(
        learning_rate=decay(0.3), policy_kwargs=dict(scaling=ACTION_FACTOR, q_init=100.0, state_cores=CORES_5)
    ),
    "cores5+gamma0.95+decay0.3": dict(
        learning_rate=decay(0.3), gamma=0.95, policy_kwargs=dict(scaling=ACTION_FACTOR, q_init=20.0, state_cores=CORES_5)
    ),
    "cores5+gamma0.95+decay0.5": dict(
        learning_rate=decay(0.5), gamma=0.95, policy_kwargs=dict(scaling=ACTION_FACTOR, q_init=20.0, state_cores=CORES_5)
    ),
    "cores5577+gamma0.95+decay0.3": dict(
        learning_rate=decay(0.3), gamma=0.95, policy_kwargs=dict(scaling=ACTION_FACTOR, q_init=20.0, state_cores=CORES_5577)
    ),
    "preset": hand_placed_preset(),  # cores 5577, gamma 0.95, alpha 0.5 -> 0
    # Issue 12: candidate package defaults, each added to the previous one, written out as explicit arguments so that
    # they mean the same before and after the defaults change. Tuned on seeds 100-102 only.
    "old-defaults": dict(learning_rate=0.3, policy_kwargs=dict(scaling="ruspini", q_init=0.0)),
    "cand-action100": dict(learning_rate=0.3, policy_kwargs=dict(scaling={"action": 100.0}, q_init=0.0)),
    "cand-action100+qopt": dict(learning_rate=0.3, policy_kwargs=dict(scaling={"action": 100.0}, q_init=100.0)),
    "cand-action100+qopt+decay0.5": dict(
        learning_rate=decay(0.5), policy_kwargs=dict(scaling={"action": 100.0}, q_init=100.0)
    ),
    "cand-action100+decay0.5": dict(learning_rate=decay(0.5), policy_kwargs=dict(scaling={"action": 100.0}, q_init=0.0)),
    # Issue 12, a first look at Watkins's Q(lambda) with the documented settings (seeds 100-102 only).
    "preset+trace0.5": dict(hand_placed_preset(), trace_decay=0.5),
    "preset+trace0.8": dict(hand_placed_preset(), trace_decay=0.8),
    # Issue 12, second round: Watkins's Q(lambda) in the candidate defaults (tuning seeds 100-102 only).
    "cand-action100+decay0.5+trace0.8": dict(
        learning_rate=decay(0.5), trace_decay=0.8, policy_kwargs=dict(scaling={"action": 100.0}, q_init=0.0)
    ),
    "cand-action100+decay0.5+trace0.9": dict(
        learning_rate=decay(0.5), trace_decay=0.9, policy_kwargs=dict(scaling={"action": 100.0}, q_init=0.0)
    ),
    "cand-action100+decay0.2+trace0.9": dict(
        learning_rate=decay(0.2), trace_decay=0.9, policy_kwargs=dict(scaling={"action": 100.0}, q_init=0.0)
    ),
    "cand-action100+decay0.5+trace0.8+gamma0.95": dict(
        learning_rate=decay(0.5), trace_decay=0.8, gamma=0.95, policy_kwargs=dict(scaling={"action": 100.0}, q_init=0.0)
    ),
    # Issue 12, third round, after the pole angle's cores moved onto data (sb3_friq.core_placement): the candidate
    # defaults with gamma 0.95 and an optimistic q_init = r_max / (1 - gamma), and 7 cores per dimension.
    "cand-action100+decay0.5+gamma0.95+qopt": dict(
        learning_rate=decay(0.5), gamma=0.95, policy_kwargs=dict(scaling={"action": 100.0}, q_init=20.0)
    ),
    "cand-action100+decay0.5+gamma0.95+qopt+cores7": dict(
        learning_rate=decay(0.5), gamma=0.95, policy_kwargs=dict(scaling={"action": 100.0}, q_init=20.0, state_cores=7)
    ),
    "cand-action100+decay0.5+cores7": dict(
        learning_rate=decay(0.5), policy_kwargs=dict(scaling={"action": 100.0}, q_init=0.0, state_cores=7)
    ),
    # Issue 12: per-rule rates alpha / (1 + N_k / h) (alpha_half_visits) instead of, or beside, the global decay.
    "cand-action100+gamma0.95+qopt+half50": dict(
        learning_rate=0.5, gamma=0.95, alpha_half_visits=50.0, policy_kwargs=dict(scaling={"action": 100.0}, q_init=20.0)
    ),
    "cand-action100+decay0.5+gamma0.95+qopt+half50": dict(
        learning_rate=decay(0.5),
        gamma=0.95,
        alpha_half_visits=50.0,
        policy_kwargs=dict(scaling={"action": 100.0}, q_init=20.0),
    ),
    "cand-action100+decay0.5+qopt": dict(
        learning_rate=decay(0.5), policy_kwargs=dict(scaling={"action": 100.0}, q_init=100.0)
    ),
    # Issue 12: the preset's cores with the new defaults' gamma 0.99 and q_init = 1 / (1 - gamma).
    "preset+gamma0.99+qopt": dict(
        hand_placed_preset(),
        gamma=0.99,
        policy_kwargs=dict(hand_placed_preset()["policy_kwargs"], q_init=100.0),
    ),
    # The documented preset written out (gamma 0.95, q_init 20; the same as "preset"), run beside the gamma 0.99 variant
    # on fresh seeds 200-204.
    "preset-gamma0.95": dict(
        hand_placed_preset(),
        gamma=0.95,
        policy_kwargs=dict(hand_placed_preset()["policy_kwargs"], q_init=20.0),
    ),
    # Issue 12, third round: the defaults' seed-2 failures all end with the cart leaving +-2.4 after about 130 steps
    # (x_exits), with the cart position's 5 cores on its bounds (+-4.8, +-2.4, 0). More cores there only (per-dimension
    # counts keep the other dimensions' placement), tried on tuning seeds 106-115.
    "defaults+x7": dict(policy_kwargs=dict(state_cores=[7, 5, 5, 5])),
    "defaults+x9": dict(policy_kwargs=dict(state_cores=[9, 5, 5, 5])),
    # Against late flips: the defaults with replay (batches of 32 from SB3's buffer, as DQN), on tuning seeds 106-111.
    "defaults+replay": dict(replay=True),
    # Issue 12, sixth round: batches of 8 (the acrobot's best, at about half the time of 32), same tuning seeds 106-111.
    "defaults+replay8": dict(replay=True, batch_size=8),
    # Issue 12, fourth round, against late flips: advantage learning (action_gap, Bellemare et al., 2016) widens the gap
    # between the greedy action's value and the others'; tuning seeds 100-105.
    "defaults+gap0.5": dict(action_gap=0.5),
    "defaults+gap0.9": dict(action_gap=0.9),
    "preset+gap0.5": dict(hand_placed_preset(), action_gap=0.5),
    "preset+gap0.9": dict(hand_placed_preset(), action_gap=0.9),
    # Issue 12, fourth round: only the rules within one core of the observation (the acrobot's tuning seeds gained from it).
    "defaults+neighbourhood1": dict(policy_kwargs=dict(neighbourhood=1)),
    # Issue 12, seventh round: against late flips, a target rule base (the bootstrap value from a copy of the consequents
    # taken every N steps) and Double Q-learning's target on it.
    "defaults+target500": dict(target_update_interval=500),
    # The preset's discount without its cores: q_init is derived from it (r_max / (1 - gamma) = 20).
    "defaults+gamma0.95": dict(gamma=0.95),
    "defaults+double500": dict(target_update_interval=500, double_q=True),
    "defaults+double100": dict(target_update_interval=100, double_q=True),
    "defaults+double250": dict(target_update_interval=250, double_q=True),
    "defaults+double2000": dict(target_update_interval=2000, double_q=True),
    "preset+double500": dict(hand_placed_preset(), target_update_interval=500, double_q=True),
    # Replay on the defaults (every rule weighs in) diverges within 1,000 steps on seed 112 (consequents of 2e5 where
    # the values lie within 0 ... 100); with the target rule base it stays within a few hundred.
    "defaults+replay+target500": dict(replay=True, target_update_interval=500),
    "defaults+replay+double500": dict(replay=True, target_update_interval=500, double_q=True),
    # Issue 12, ninth round: Polyak-Ruppert averaging, the consequents' mean over the last 50 / 25 / 10 % of learn().
    "defaults+avg0.5": dict(averaging_start=0.5),
    "defaults+avg0.75": dict(averaging_start=0.75),
    "defaults+avg0.9": dict(averaging_start=0.9),
    # Issue 12, tenth round: the tuning seeds' mean rose as the window grew (0.9 < 0.75 < 0.5), and most failing seeds
    # were good early and worse over the whole last half; windows of the last 75 % and 90 %.
    "defaults+avg0.25": dict(averaging_start=0.25),
    "defaults+avg0.1": dict(averaging_start=0.1),
    # The default alpha's start (0.5) was chosen in the second round on seeds 100-102 alone; with the mean over the last
    # half, a smaller step may settle earlier (seed 111: 500 at 5,000-15,000 steps, then about 200 to the end).
    "defaults+decay0.3+avg0.5": dict(learning_rate=decay(0.3), averaging_start=0.5),
    "defaults+decay0.2+avg0.5": dict(learning_rate=decay(0.2), averaging_start=0.5),
    # Local interpolation with the averaged defaults (the fourth round's "defaults+neighbourhood1" ran before averaging):
    # an update moves only the rules within one core, so balancing near the centre does not drag the edge rules along.
    "defaults+avg0.5+neighbourhood1": dict(averaging_start=0.5, policy_kwargs=dict(neighbourhood=1)),
    # Issue 12, eleventh round: the new preset's schedule on the defaults, alpha reaching 0 at three quarters of learn()
    # and the mean from a quarter on.
    "defaults+fraction0.75+avg0.25": dict(learning_rate_fraction=0.75, averaging_start=0.25),
    # The defaults before averaging_start="auto" (the mean over the last half of learn(), adopted in that round).
    "defaults+no-averaging": dict(averaging_start=None),
    "preset+neighbourhood1": dict(
        hand_placed_preset(),
        policy_kwargs=dict(hand_placed_preset()["policy_kwargs"], neighbourhood=1),
    ),
    # Issue 12, eleventh round, against the preset's drops below 475 after first reaching it: alpha reaching 0 at three
    # quarters of learn() (the rule base is frozen for the last 12,500 steps) instead of at its end.
    "preset+alpha0-at0.75": dict(hand_placed_preset(), learning_rate=LinearSchedule(0.5, 0.0, 0.75)),
    # ... and with the package's mean over the last half or three quarters (averaging_start: predict answers from it).
    "preset+alpha0-at0.75+avg0.5": dict(
        hand_placed_preset(), learning_rate=LinearSchedule(0.5, 0.0, 0.75), averaging_start=0.5
    ),
    "preset+alpha0-at0.75+avg0.25": dict(
        hand_placed_preset(), learning_rate=LinearSchedule(0.5, 0.0, 0.75), averaging_start=0.25
    ),
    # Issue 12, twelfth round: a smooth window (neighbourhood=1 with Shepard power 2 instead of 5), which lifted the
    # acrobot by about 20 on its tuning seeds, and with a finer grid by about 55 (benchmarks/RESULTS.md).
    "defaults+neighbourhood1+lam2": dict(policy_kwargs=dict(neighbourhood=1, lam=2.0)),
    # Not run yet (the one above fell to 3 of 13 seeds at >= 475):
    "defaults+cores7+neighbourhood1+lam2": dict(policy_kwargs=dict(state_cores=7, neighbourhood=1, lam=2.0)),
    # Issue 12, twenty-third round: where the defaults' cart cores should lie. The defaults spread them over the bounds
    # (+-4.8, +-2.4, 0), so no core lies between the centre and the failure limit, and the rules at +-2.4 and +-4.8 are
    # hardly ever updated from q_init. CART_CORES replaces the cart's cores only, after the defaults placed all four
    # dimensions on the same seed's random rollout (the others keep theirs, q_init keeps the derived 100).
    "defaults+cart-same": dict(cart_cores=None),  # keeps the placed cart cores: must repeat "defaults" run for run
    "defaults+cart-limits": dict(cart_cores=[-2.4, -1.2, 0.0, 1.2, 2.4]),
    # Watkins's Q(lambda) with replacing traces on today's defaults (optimistic q_init, the mean over the last half);
    # the second round tried traces only with q_init = 0. A failure (the cart leaving +-2.4 after a slow drift) reaches
    # the rules of the drift's earlier states within one episode instead of over many.
    "defaults+replacing0.5": dict(trace_decay=0.5, trace_kind="replacing"),
    "defaults+replacing0.8": dict(trace_decay=0.8, trace_kind="replacing"),
    # Both lifted the tuning seeds from 20 to 29-30 of 34 at >= 475; a longer trace, and accumulating traces (each
    # visit adds its weight, so a state revisited within the trace counts more than once).
    "defaults+replacing0.9": dict(trace_decay=0.9, trace_kind="replacing"),
    "defaults+accumulating0.8": dict(trace_decay=0.8, trace_kind="accumulating"),
    # The defaults before the twenty-third round made replacing Q(0.9) traces part of them (trace_decay="auto").
    "defaults+no-traces": dict(trace_decay=0.0),
}


def cart_exits(model: FRIQ, seed: int, episodes: int = 10) -> int:
    """How many of ``episodes`` greedy episodes (reset seeds 2000 + seed + 100 i) end with the cart outside +-2.4."""
    env = gym.make("CartPole-v1")
    exits = 0
    for episode in range(episodes):
        obs, _ = env.reset(seed=2000 + seed + 100 * episode)
        terminated = truncated = False
        while not (terminated or truncated):
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, _ = env.step(int(action))
        exits += int(terminated and abs(float(obs[0])) > 2.4)
    return exits


def with_cart_cores(kwargs: dict[str, Any], seed: int) -> dict[str, Any]:
    """``kwargs`` with its ``cart_cores`` in place of the cart position's cores that FRIQ places on ``seed``'s rollout."""
    kwargs = dict(kwargs)
    cart_cores = kwargs.pop("cart_cores")
    placed = FRIQ("FiveRuleBase", "CartPole-v1", seed=seed, **kwargs).policy
    state_cores = [list(dim) for dim in placed.state_cores]
    if cart_cores is not None:
        state_cores[0] = list(cart_cores)
    kwargs["policy_kwargs"] = dict(kwargs.get("policy_kwargs", {}), state_cores=state_cores, q_init=placed.q_init)
    return kwargs


def run(name: str, seed: int, steps: int) -> dict[str, Any]:
    kwargs = dict(SETTINGS[name])
    if "cart_cores" in kwargs:
        kwargs = with_cart_cores(kwargs, seed)
    model = FRIQ("FiveRuleBase", "CartPole-v1", seed=seed, **kwargs)
    eval_env = make_vec_env("CartPole-v1", n_envs=1, seed=1000 + seed)
    callback = EvalCallback(eval_env, n_eval_episodes=10, eval_freq=5000, verbose=0, log_path=tempfile.mkdtemp())
    start = time.perf_counter()
    model.learn(steps, callback=callback)
    wall = time.perf_counter() - start
    final, _ = evaluate_policy(model, eval_env, n_eval_episodes=20)
    curve = [round(float(r)) for r in np.mean(callback.evaluations_results, axis=1)]
    return dict(setting=name, seed=seed, evals=curve, final20=float(final), wall=round(wall), x_exits=cart_exits(model, seed))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--settings", nargs="*", default=list(SETTINGS))
    parser.add_argument("--seeds", type=int, nargs="*", default=[0, 1])
    parser.add_argument("--steps", type=int, default=50_000)
    parser.add_argument("--list", action="store_true")
    args = parser.parse_args()
    if args.list:
        print("\n".join(SETTINGS))
        return
    th.set_num_threads(1)
    for name in args.settings:
        for seed in args.seeds:
            print(json.dumps(run(name, seed, args.steps)), flush=True)


if __name__ == "__main__":
    main()
