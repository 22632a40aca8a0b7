"""
How far update (11) moves a conclusion (issue 12, fourteenth round): each rule moves by ``alpha * td_error * w_k``, so
the conclusion at the updated state-action pair moves by ``alpha * td_error * sum_k w_k^2`` (1 on an exact hit, the
tabular step). Prints the median and the 10th and 90th percentiles of ``sum_k w_k^2`` over the state-action pairs of
random-action steps, for each env's friq.yml entry before learning (the weights do not depend on the consequents).

    python benchmarks/weight_spread.py --envs Acrobot-v1 MountainCar-v0 Pendulum-v1 MountainCarContinuous-v0
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch as th

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cartpole import machine
from sweep import CANDIDATES, DEFAULT_CONF_FILE, build


def squared_weight_sums(env_id: str, steps: int, every: int, seed: int) -> np.ndarray:
    """``sum_k w_k^2`` of ``(s, a)`` at every ``every``-th step of ``steps`` random-action steps of the entry's env."""
    model, _ = build(env_id, "yml", seed, DEFAULT_CONF_FILE)
    policy, env = model.policy, model.get_env()
    assert env is not None
    rng = np.random.default_rng(seed)
    observation = env.reset()
    sums = []
    for step in range(steps):
        action_index = np.array([rng.integers(policy.n_actions)])
        if step % every == 0:
            weights = policy.rule_weights(observation, th.as_tensor(action_index)).numpy().ravel()
            sums.append(float(weights @ weights))
        observation, *_ = env.step(policy.action_from_index(action_index))
    return np.array(sums)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=["Acrobot-v1"], choices=list(CANDIDATES))
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--every", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    th.set_num_threads(1)
    print(f"sum_k w_k^2 of (s, a) over {args.steps // args.every} random-action steps, seed {args.seed} ({machine()})")
    for env_id in args.envs:
        sums = squared_weight_sums(env_id, args.steps, args.every, args.seed)
        p10, median, p90 = np.percentile(sums, [10, 50, 90])
        print(f"{env_id}: median {median:.3f}, 10th percentile {p10:.3f}, 90th {p90:.3f}")


if __name__ == "__main__":
    main()
