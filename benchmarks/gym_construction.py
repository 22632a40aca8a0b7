"""
Construction on Gymnasium's MountainCar-v0 (issue 13, item 5) with SB3's loop (``construction="sb3"``): the documented
settings of ``sb3_friq/hyperparams/friq.yml`` (9 x 9 cores, 3 actions, alpha decaying from 0.5, gamma 0.99, optimistic
q_init 0, greedy) as a full grid, against construction from the 8 corner rules on the same cores (no refinement,
boundaries +0.5 / -0.25: the rewards are -1 per step, so Qdiff never goes far below -0.5), greedy and with
epsilon-greedy exploration (1 -> 0.05 over the first 30 %). Seeds 0-2; final evaluation: 20 deterministic episodes on a
separately seeded env.

    python benchmarks/gym_construction.py
"""

from __future__ import annotations

import json
import sys
import time
import warnings
from datetime import date
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cartpole import machine  # the machine line of every benchmark

from sb3_friq import FRIQ
from sb3_friq.zoo import DEFAULT_CONF_FILE, read_hyperparams

RESULTS = Path(__file__).resolve().parent / "results"
ENV_ID = "MountainCar-v0"
SEEDS = (0, 1, 2)
VARIANTS: dict[str, dict[str, Any]] = {
    "full grid": {},
    "construction, greedy": dict(construct=True),
    "construction, epsilon 1 -> 0.05": dict(
        construct=True, exploration_initial_eps=1.0, exploration_final_eps=0.05, exploration_fraction=0.3
    ),
}


def run(variant: str, seed: int) -> dict[str, Any]:
    entry = read_hyperparams(DEFAULT_CONF_FILE, ENV_ID)
    kwargs = dict(entry["kwargs"])
    extra = dict(VARIANTS[variant])
    if extra.pop("construct", False):
        kwargs["policy_kwargs"] = dict(kwargs["policy_kwargs"], construct=True)
        kwargs.update(qdiff_pos_boundary=0.5, qdiff_neg_boundary=-0.25)
    kwargs.update(extra)
    model = FRIQ(entry["policy"], make_vec_env(ENV_ID, n_envs=1, seed=seed), seed=seed, **kwargs)
    start = time.process_time()
    model.learn(int(entry["n_timesteps"]))
    cpu = time.process_time() - start
    eval_env = gym.make(ENV_ID)
    eval_env.reset(seed=10_000 + seed)
    returns, _ = evaluate_policy(model, eval_env, n_eval_episodes=20, deterministic=True, return_episode_rewards=True)
    row = dict(
        variant=variant, seed=seed, rules=model.policy.n_rules, final_eval_mean=float(np.mean(returns)),
        reached_goal=int(sum(r > -200 for r in returns)), learn_cpu_s=round(cpu, 1),
    )  # fmt: skip
    print(row, flush=True)
    return row


def main() -> None:
    th.set_num_threads(1)
    warnings.filterwarnings("ignore", category=UserWarning)
    rows = [run(variant, seed) for variant in VARIANTS for seed in SEEDS]
    header = f"`python benchmarks/gym_construction.py` on {date.today()}, {machine()}."
    lines = ["# Construction on MountainCar-v0 (issue 13)", "", header, ""]
    lines += ["| variant | seed | rules | final eval mean | eval episodes reaching the goal (of 20) | learn CPU s |"]
    lines += ["|---|---|---|---|---|---|"]
    for r in rows:
        cells = [r["variant"], r["seed"], r["rules"], f"{r['final_eval_mean']:.1f}", r["reached_goal"], r["learn_cpu_s"]]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "gym_construction.md").write_text("\n".join(lines) + "\n")
    (RESULTS / "gym_construction.json").write_text(json.dumps(dict(command=header, rows=rows), indent=1) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
