"""
The package defaults, ``FRIQ("FiveRuleBase", env_id)`` with nothing else, on the classic control tasks besides
CartPole-v1: with the twenty-third round's default traces (``trace_decay="auto"``: replacing Q(0.9) with the default
alpha) and without them (``trace_decay=0``, the defaults before). One JSON line per (env, setting, seed), with
``benchmarks/sweep.py``'s protocol: the env's budget from ``benchmarks/run.py``, an evaluation every budget / 10 steps
over 10 deterministic episodes, then 20 at the end, on an env seeded 10,000 + seed.

    python benchmarks/defaults_elsewhere.py --envs MountainCar-v0 Pendulum-v1 --seeds 100 101 102
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch as th
from run import ENVS
from sweep import run

#: A conf file whose only entry is ``default:``: every env gets the package defaults.
PACKAGE_DEFAULTS = Path(__file__).with_name("package_defaults.yml")

#: The keys each setting replaces in the conf file's (empty) entry.
SETTINGS = {"defaults": {}, "defaults+no-traces": dict(trace_decay=0.0)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    others = ["MountainCar-v0", "Acrobot-v1", "Pendulum-v1", "MountainCarContinuous-v0"]
    parser.add_argument("--envs", nargs="+", default=others, choices=others)
    parser.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS))
    parser.add_argument("--seeds", type=int, nargs="+", default=[100, 101, 102])
    args = parser.parse_args()
    th.set_num_threads(1)
    for env_id in args.envs:
        for seed in args.seeds:
            for setting in args.settings:
                row = run(env_id, "yml", seed, ENVS[env_id]["budget"], PACKAGE_DEFAULTS, **SETTINGS[setting])
                print(json.dumps(dict(row, candidate=setting)), flush=True)


if __name__ == "__main__":
    main()
