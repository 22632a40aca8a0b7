"""
Speed of the FRIRL construction runs (issue 13): ``sb3_friq.frirl.run_reference`` on each of the reference's three
tasks (the published settings) against SB3's own off-policy loop on the same env (DQN acting at random, never
training, ``train_freq=1``), both as CPU time of this process, in the same run; the C port's wall times beside.

    python benchmarks/frirl_speed.py
    python benchmarks/frirl_speed.py --profile   # where 20,000 cart-pole steps spend their time (cProfile)
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import sys
import time
import warnings
from datetime import date
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch as th

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cartpole import machine  # the machine line of every benchmark
from speed import floor, median_rate

from sb3_friq.frirl import task_settings

RESULTS = Path(__file__).resolve().parent / "results"
C_PORT_WALL_S = {"cartpole": 0.41, "mountaincar": 0.03, "acrobot": 0.23}


class DiscreteActions(gym.ActionWrapper):
    """The cart-pole's 21 float64 action cores as ``Discrete(21)``, so that DQN's loop can run on the same env."""

    def __init__(self, env: gym.Env, cores: list[float]) -> None:
        super().__init__(env)
        self.cores = cores
        self.action_space = gym.spaces.Discrete(len(cores))

    def action(self, action: int) -> np.ndarray:
        return np.array([self.cores[int(action)]])


def floor_env(task: str) -> gym.Env:
    settings = task_settings(task)
    env = settings["env"]
    if task == "cartpole":
        env = DiscreteActions(env, settings["friq"]["policy_kwargs"]["action_cores"])
    return gym.wrappers.TimeLimit(env, 1000)


def profile() -> None:
    """cProfile of 20,000 cart-pole steps of ``run_reference`` (after a short run that compiles the kernels)."""
    from sb3_friq.frirl import run_reference

    run_reference("cartpole", max_episodes=2)
    profiler = cProfile.Profile()
    profiler.runcall(run_reference, "cartpole", max_steps=20_000)
    stats = pstats.Stats(profiler)
    total = stats.total_tt  # type: ignore[attr-defined]
    print(f"total {total:.2f} s")
    for name in ("deepcopy", "reference_construction_update", "plans", "step_wait", "collect_rollouts"):
        cumulative = sum(v[3] for k, v in stats.stats.items() if k[2] == name)  # type: ignore[attr-defined]
        print(f"{name}: {cumulative:.2f} s cumulative, {cumulative / total:.0%}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--profile", action="store_true", help="profile 20,000 cart-pole steps instead")
    args = parser.parse_args()
    th.set_num_threads(1)
    warnings.filterwarnings("ignore", category=UserWarning)
    if args.profile:
        profile()
        return
    from sb3_friq.frirl import run_reference

    rows = []
    for task in ("cartpole", "mountaincar", "acrobot"):
        start = time.process_time()
        result = run_reference(task)
        cpu = time.process_time() - start
        floor_rate = median_rate(floor(lambda task=task: floor_env(task), train_freq=1), 20_000, 3)
        row = dict(
            task=task, episodes=result["episodes"], steps=result["steps"], rules=result["rules"],
            learn_cpu_s=round(cpu, 2), steps_per_cpu_s=round(result["steps"] / cpu), floor_steps_per_cpu_s=round(floor_rate),
            vs_floor=round(result["steps"] / cpu / floor_rate, 3), c_port_wall_s=C_PORT_WALL_S[task],
        )  # fmt: skip
        rows.append(row)
        print(row, flush=True)
    header = f"`python benchmarks/frirl_speed.py` on {date.today()}, {machine()}."
    lines = ["# FRIRL construction speed (issue 13)", "", header, "", "| " + " | ".join(rows[0]) + " |"]
    lines += ["|" + "---|" * len(rows[0])] + ["| " + " | ".join(str(v) for v in r.values()) + " |" for r in rows]
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "frirl_speed.md").write_text("\n".join(lines) + "\n")
    (RESULTS / "frirl_speed.json").write_text(json.dumps(dict(command=header, rows=rows), indent=1) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
