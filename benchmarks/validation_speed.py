"""
How much faster the reduction's validation runs with its episodes in lockstep (issue 12, twenty-first round).

Every candidate of ``sb3_friq.reduction.reduce_rule_base`` costs one :class:`~sb3_friq.reduction.GreedyValidator`
evaluation: greedy episodes of the candidate rule base. Sequentially (``lockstep=False``) that is one ``predict`` call
per step of every episode; in lockstep (the default with an env factory) one batched call per step for the episodes
still running. Per env this script trains the friq.yml entry for run.py's budget, then times ``evaluate`` of the
trained rule base both ways, alternating, ``--repeats`` times each (median), on gym_reduction.py's validation episodes
(reset seeds 20,000 + i, cut at 1,000 steps), and checks that both give the same episodes.

    python benchmarks/validation_speed.py
    python benchmarks/validation_speed.py --envs CartPole-v1 Pendulum-v1 --repeats 5 --out /tmp/speed.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import torch as th
from stable_baselines3.common.env_util import make_vec_env

from sb3_friq import FRIQ
from sb3_friq.reduction import GreedyValidator
from sb3_friq.zoo import DEFAULT_CONF_FILE, read_hyperparams

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cartpole import machine
from gym_reduction import env_maker
from run import ENVS

#: Validation episodes per env: those of issue 12's reduction protocols (the pendulum's 100, the others' 30).
EPISODES = {"CartPole-v1": 30, "MountainCar-v0": 30, "Acrobot-v1": 30, "Pendulum-v1": 100, "MountainCarContinuous-v0": 30}


def measure(env_id: str, seed: int, repeats: int, budget: int | None = None) -> dict[str, Any]:
    entry = read_hyperparams(DEFAULT_CONF_FILE, env_id)
    make_env = env_maker(env_id, entry["env_kwargs"], entry["wrapper_class"])
    env = make_vec_env(env_id, n_envs=entry["n_envs"], seed=seed, env_kwargs=entry["env_kwargs"],
                       wrapper_class=entry["wrapper_class"])  # fmt: skip
    model = FRIQ(entry["policy"], env, seed=seed, **entry["kwargs"])
    model.learn(budget or ENVS[env_id]["budget"])
    episodes = EPISODES[env_id]
    validators = {
        mode: GreedyValidator(make_env, episodes=episodes, seed=20_000, max_steps=1_000, lockstep=mode == "lockstep")
        for mode in ("sequential", "lockstep")
    }
    seconds: dict[str, list[float]] = {mode: [] for mode in validators}
    evaluations = {}
    for _ in range(repeats):  # alternating, so that both meet the same load
        for mode, validator in validators.items():
            start = time.perf_counter()
            evaluations[mode] = validator.evaluate(model.policy)
            seconds[mode].append(time.perf_counter() - start)
    sequential, lockstep = (statistics.median(seconds[mode]) for mode in ("sequential", "lockstep"))
    return dict(
        env=env_id, seed=seed, rules=model.policy.n_rules, episodes=episodes,
        steps=sum(evaluations["lockstep"].lengths), mean_return=evaluations["lockstep"].mean_reward,
        same_episodes=evaluations["lockstep"] == evaluations["sequential"], sequential_s=round(sequential, 3),
        lockstep_s=round(lockstep, 3), speed_up=round(sequential / lockstep, 2),
    )  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="*", default=list(ENVS), choices=list(ENVS))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--budget", type=int, default=None, help="training steps (default: run.py's budget per env)")
    parser.add_argument("--out", default=None, help="also write the rows as JSON lines here")
    args = parser.parse_args()
    th.set_num_threads(1)
    print(f"{machine()}; seed {args.seed}, median of {args.repeats} evaluations per mode\n")
    print("| env | rules | episodes | steps | mean return | same episodes | sequential s | lockstep s | speed-up |")
    print("|---|---:|---:|---:|---:|---|---:|---:|---:|")
    rows = []
    for env_id in args.envs:
        row = measure(env_id, args.seed, args.repeats, args.budget)
        rows.append(row)
        print(f"| {env_id} | {row['rules']} | {row['episodes']} | {row['steps']} | {row['mean_return']:.2f} | "
              f"{'yes' if row['same_episodes'] else 'NO'} | {row['sequential_s']:.3f} | {row['lockstep_s']:.3f} | "
              f"{row['speed_up']:.2f} |", flush=True)  # fmt: skip
    if args.out:
        Path(args.out).write_text("".join(json.dumps(row) + "\n" for row in rows))


if __name__ == "__main__":
    main()
