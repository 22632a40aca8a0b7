"""
Consequent-refit settings for reduction (issue 12, eighth round): the group stage of benchmarks/gym_reduction.py's
reduction (least-used removal, k-means, half-group removal; no single removals, which take most of the time) of one
trained rule base, without a refit and with ConsequentRefit settings, each from the same trained model.

Training as gym_reduction.py (the env's friq.yml entry for benchmarks/run.py's budget); validation on 30 greedy episodes
(reset seeds 20,000 + i, mean return within 5 %); the refit on 30 greedy episodes of reset seeds 25,000 + i; held-out
20 greedy episodes (reset seeds 30,000 + i). A setting is ``none`` or ``ridge:level_weight:fallback`` (fallback ``fb``
or ``no``):

    python benchmarks/refit_settings.py --env Pendulum-v1 --seed 0 --settings none 1e-3:1:no 1e-3:0.01:fb
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.env_util import make_vec_env

from sb3_friq import FRIQ
from sb3_friq.reduction import HALF_GROUP_REMOVAL, ConsequentRefit, GreedyValidator, KMeans, LeastUsedRemoval, reduce_rule_base
from sb3_friq.zoo import DEFAULT_CONF_FILE, read_hyperparams

sys.path.insert(0, str(Path(__file__).resolve().parent))
from gym_reduction import greedy_returns
from run import ENVS


def refit_of(setting: str) -> ConsequentRefit | None:
    if setting == "none":
        return None
    ridge, level_weight, fallback = setting.split(":")
    return ConsequentRefit(
        episodes=30, seed=25_000, ridge=float(ridge), level_weight=float(level_weight), fallback=fallback == "fb"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", required=True, choices=list(ENVS))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--settings", nargs="+", default=["none", "1e-3:1:no", "1e-3:0.01:fb"])
    args = parser.parse_args()
    th.set_num_threads(1)
    entry = read_hyperparams(DEFAULT_CONF_FILE, args.env)
    wrapper = entry["wrapper_class"]

    def make_env() -> gym.Env:
        env = gym.make(args.env, **(entry["env_kwargs"] or {}))
        return wrapper(env) if wrapper is not None else env

    env = make_vec_env(args.env, n_envs=entry["n_envs"], seed=args.seed, env_kwargs=entry["env_kwargs"], wrapper_class=wrapper)
    trained = FRIQ(entry["policy"], env, seed=args.seed, **entry["kwargs"])
    trained.learn(ENVS[args.env]["budget"])
    path = Path(tempfile.mkdtemp()) / "trained.zip"
    trained.save(path)
    for setting in args.settings:
        model = FRIQ.load(path)
        before = float(np.mean(greedy_returns(model, make_env, range(30_000, 30_020))))
        validator = GreedyValidator(make_env, episodes=30, seed=20_000, success="reward", reward_tolerance=0.05,
                                    relative_tolerance=True, max_steps=1_000)  # fmt: skip
        start = time.perf_counter()
        strategies = (LeastUsedRemoval(), KMeans(seed=0), HALF_GROUP_REMOVAL)
        report = reduce_rule_base(model, validator, strategies=strategies, refit=refit_of(setting))
        seconds = time.perf_counter() - start
        after = float(np.mean(greedy_returns(model, make_env, range(30_000, 30_020))))
        stages = [f"{s.name}: {s.rules_before} -> {s.rules_after} ({s.accepted}/{s.tried})" for s in report.strategies]
        row = dict(env=args.env, seed=args.seed, setting=setting, rules=model.policy.n_rules, return_before=before,
                   return_after=after, seconds=round(seconds, 1), stages=stages)  # fmt: skip
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
