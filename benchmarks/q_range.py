"""
The range of a rule base's consequents while FRIQ learns (issue 12, sixth round): one line every --every steps with the
smallest, largest and mean consequent and the mean length of the last 20 training episodes, for one benchmarks/sweep.py
candidate on one seed. With rewards of -1 per step every true action value is negative; a consequent far above 0, or
growing without bound, shows the updates drifting or diverging.

    python benchmarks/q_range.py --env MountainCar-v0 --candidate gamma1+steps2 --seed 100
    python benchmarks/q_range.py --env MountainCar-v0 --candidate yml --gamma 0.99 --seed 100
    python benchmarks/q_range.py --env MountainCar-v0 --candidate steps2+target200 --every 1000 --steps 5000
    python benchmarks/q_range.py --env CartPole-v1 --cartpole-setting defaults+replay --seed 112 --every 250 --steps 1000
    python benchmarks/q_range.py --env MountainCar-v0 --seed 4 --perturb 1e-6 --perturb-seed 2   # a run.py --perturb twin

--steps stops the run early (the schedules still follow the env's budget); --cartpole-setting takes CartPole-v1's
model from benchmarks/cartpole_sweep.py's settings (the package defaults and their variants) instead of sweep.py's.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_friq.zoo import DEFAULT_CONF_FILE

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cartpole_sweep import SETTINGS as CARTPOLE_SETTINGS
from run import ENVS, perturb_consequents
from sweep import CANDIDATES, build

from sb3_friq import FRIQ


class ConsequentRange(BaseCallback):
    """Prints one JSON line every ``every`` steps: the consequents' range and the recent episode lengths."""

    def __init__(self, every: int, label: dict, stop: int | None = None):
        super().__init__()
        self.every = every
        self.label = label
        self.stop = stop

    def _on_step(self) -> bool:
        if self.num_timesteps % self.every == 0:
            q = np.asarray(self.model.policy.q_array, dtype=np.float64)
            lengths = [episode["l"] for episode in list(self.model.ep_info_buffer)[-20:]]
            row = dict(self.label, step=self.num_timesteps, q_min=float(q.min()), q_max=float(q.max()),
                       q_mean=float(q.mean()), episode_length=float(np.mean(lengths)) if lengths else None)  # fmt: skip
            print(json.dumps(row), flush=True)
        return self.stop is None or self.num_timesteps < self.stop


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", required=True, choices=list(CANDIDATES))
    parser.add_argument("--candidate", default="yml")
    parser.add_argument("--gamma", type=float, default=None, help="replace the candidate's gamma")
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("--every", type=int, default=10_000)
    parser.add_argument("--steps", type=int, default=None, help="stop after this many steps (default: the budget)")
    parser.add_argument("--cartpole-setting", choices=list(CARTPOLE_SETTINGS), default=None)
    parser.add_argument("--perturb", type=float, default=0.0, help="as benchmarks/run.py --perturb")
    parser.add_argument("--perturb-seed", type=int, default=0, help="seeds the --perturb draws")
    args = parser.parse_args()
    th.set_num_threads(1)
    replaced = {} if args.gamma is None else dict(gamma=args.gamma)
    if args.cartpole_setting is not None:
        if args.env != "CartPole-v1":
            parser.error("--cartpole-setting needs --env CartPole-v1")
        settings = {**CARTPOLE_SETTINGS[args.cartpole_setting], **replaced}
        model = FRIQ("FiveRuleBase", "CartPole-v1", seed=args.seed, **settings)
        candidate = args.cartpole_setting
    else:
        model, _ = build(args.env, args.candidate, args.seed, DEFAULT_CONF_FILE, **replaced)
        candidate = args.candidate
    label = dict(env=args.env, candidate=candidate, gamma=model.gamma, seed=args.seed)
    if args.perturb:
        perturb_consequents(model, args.perturb, args.perturb_seed)
        label.update(perturb=args.perturb, perturb_seed=args.perturb_seed)
    model.learn(ENVS[args.env]["budget"], callback=ConsequentRange(args.every, label, args.steps))


if __name__ == "__main__":
    main()
