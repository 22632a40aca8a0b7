"""
Time of one ``nearest_rules`` plan off the grid (issue 12): the acrobot entry of friq.yml (13^4 x 3 = 85,683 rules)
with ``nearest_rules=81`` and one rule removed, so that no window acts and each plan picks the 81 nearest of every
rule. Prints the milliseconds per observation over random states, after one plan that compiles the kernels.

    python benchmarks/nearest_plan_speed.py                 # run it on two commits to compare them
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import torch as th

from sb3_friq import FRIQ

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cartpole import machine
from sweep import DEFAULT_CONF_FILE, build


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--states", type=int, default=200)
    parser.add_argument("--nearest-rules", type=int, default=81)
    args = parser.parse_args()
    th.set_num_threads(1)
    entry, _ = build("Acrobot-v1", "yml", 0, DEFAULT_CONF_FILE)
    policy_kwargs = dict(entry.policy_kwargs, nearest_rules=args.nearest_rules)
    model = FRIQ("FiveRuleBase", entry.get_env(), policy_kwargs=policy_kwargs, replay=True, seed=0)
    policy = model.policy
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        policy.remove_rules([5])  # no full grid any more: every plan from the k nearest of every rule
    rng = np.random.default_rng(0)
    states = rng.uniform([-3, -3, -5, -10], [3, 3, 5, 10], size=(args.states + 1, 4)).astype(np.float32)
    policy.action_weight_plans(states[:1])  # compiles the kernels
    start = time.perf_counter()
    for state in states[1:]:  # one at a time, as a greedy episode asks (no two states equal: no memoised plan)
        policy.action_weight_plans(state[None])
    per_state = (time.perf_counter() - start) / args.states
    rules = f"{policy.n_rules} rules, nearest_rules={args.nearest_rules}"
    print(f"{rules}: {per_state * 1e3:.1f} ms per observation ({machine()})")


if __name__ == "__main__":
    main()
