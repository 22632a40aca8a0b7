"""
The FRIQ paper's experiment on its cart-pole (docs/method.md section 7), with its 2268-rule base and parameters.

Variant (a): x quantised to two s1 states {-1, 1}; variant (b): three s1 states {-1, 0, 1} with the same 2268
rules, so that every observation with s1 = 0 is answered by interpolation between the s1 = -1 and s1 = +1 rules.
Both with FIVE (FiveRuleBase) and with the paper's baseline, FQ-learning with a 0-order Takagi-Sugeno model
(TakagiSugenoRuleBase). Paper learning parameters: alpha 0.3, gamma 1; exploration either off (the reference
framework's default: deterministic runs) or epsilon 0.001 decaying by 0.99 per episode (several seeds).
Martín's initial state (0, 0, 0, 0.01) by default (``--initial-state framework`` for (1, 0, 0, 0)), the
framework's quantisation.

Per episode: steps survived and cumulative reward (CSV), two figures (steps, reward; all runs on each), and per
run the first episode that reaches 1000 steps and the share of 1000-step episodes after it.

    python benchmarks/paper_cartpole.py                  # 600 episodes, exploration off + 2 seeds with epsilon (~25 min)
    python benchmarks/paper_cartpole.py --initial-state framework --seeds   # exploration off only
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import ConstantSchedule

from sb3_friq import FRIQ
from sb3_friq.envs import PAPER_CARTPOLE_ID
from sb3_friq.paper import PAPER_EPSILON, PAPER_EPSILON_DECAY, PAPER_LEARNING, paper_policy_kwargs

VARIANTS = {"a": "two_s1", "b": "three_s1"}
SUCCESS = 1000


class EpisodeSchedule(BaseCallback):
    """Stops after a number of episodes; optionally decays epsilon per episode as the paper does."""

    def __init__(self, episodes: int, epsilon: float) -> None:
        super().__init__()
        self.episodes, self.epsilon, self.done = episodes, epsilon, 0

    def _on_training_start(self) -> None:
        self.model.exploration_schedule = ConstantSchedule(self.epsilon)  # type: ignore[attr-defined]

    def _on_step(self) -> bool:
        if self.locals["dones"][0]:
            self.done += 1
            # Runs before FRIQ._on_step reads the schedule for the next action.
            self.model.exploration_schedule = ConstantSchedule(self.epsilon * PAPER_EPSILON_DECAY**self.done)  # type: ignore[attr-defined]
        return self.done < self.episodes


def run(policy: str, variant: str, epsilon: float, seed: int, episodes: int, initial_state: str) -> dict[str, Any]:
    env = gym.make(PAPER_CARTPOLE_ID, initial_state=initial_state, quantize=VARIANTS[variant])
    model = FRIQ(policy, env, **PAPER_LEARNING, policy_kwargs=paper_policy_kwargs(), seed=seed)
    start = time.perf_counter()
    model.learn(episodes * SUCCESS, callback=EpisodeSchedule(episodes, epsilon))
    wall = time.perf_counter() - start
    monitor = model.get_env().envs[0]  # type: ignore[union-attr]
    steps = monitor.get_episode_lengths()[:episodes]
    rewards = monitor.get_episode_rewards()[:episodes]
    successes = [i for i, n in enumerate(steps) if n >= SUCCESS]
    first = successes[0] + 1 if successes else None
    after = steps[successes[0] :] if successes else []
    return dict(
        policy="FIVE" if policy == "FiveRuleBase" else "Takagi-Sugeno",
        variant=variant,
        epsilon=epsilon,
        seed=seed,
        steps=steps,
        rewards=rewards,
        first_success=first,
        success_share_after=float(np.mean([n >= SUCCESS for n in after])) if after else 0.0,
        mean_steps_first_20=float(np.mean(steps[:20])),
        total_steps=int(sum(steps)),
        wall=wall,
        rules_touched=int((model.policy.rule_q != 0).sum()),
    )


def plot(results: list[dict[str, Any]], out: Path, suffix: str, initial_state: str) -> None:
    """Two figures (steps, cumulative reward per episode), one panel per variant, a line per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures = (("steps", "steps survived", "paper_steps"), ("rewards", "cumulative reward", "paper_rewards"))
    for key, ylabel, name in figures:
        fig, axes = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
        for ax, variant in zip(axes, "ab"):
            for r in (r for r in results if r["variant"] == variant):
                style = "-" if r["epsilon"] == 0 else ":"
                label = f"{r['policy']}, " + ("exploration off" if r["epsilon"] == 0 else f"epsilon, seed {r['seed']}")
                ax.plot(np.arange(1, len(r[key]) + 1), r[key], style, lw=1.0, label=label)
            ax.set_ylabel(ylabel)
            if key == "rewards":
                ax.set_yscale("symlog", linthresh=1e3)
            ax.set_title(f"({variant}) {'two' if variant == 'a' else 'three'} s1 states")
            ax.legend(fontsize=7, loc="upper left")
        axes[-1].set_xlabel("episode")
        fig.suptitle(f"Paper cart-pole, 2268 rules, {initial_state} initial state: {ylabel} per episode")
        fig.tight_layout()
        fig.savefig(out / f"{name}{suffix}.png", dpi=100)
        plt.close(fig)


def read_csv(path: Path) -> list[dict[str, Any]]:
    """The runs of an earlier experiment, from its CSV (for --plot-only)."""
    runs: dict[tuple, dict[str, Any]] = {}
    with open(path, newline="") as file:
        for row in csv.DictReader(file):
            key = (row["policy"], row["variant"], float(row["epsilon"]), int(row["seed"]))
            run_ = runs.setdefault(key, dict(policy=key[0], variant=key[1], epsilon=key[2], seed=key[3], steps=[], rewards=[]))
            run_["steps"].append(int(row["steps"]))
            run_["rewards"].append(float(row["reward"]))
    return list(runs.values())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=600)
    parser.add_argument("--seeds", type=int, nargs="*", default=[0, 1], help="seeds of the runs with epsilon > 0")
    parser.add_argument(
        "--initial-state",
        default="martin",
        choices=["martin", "framework"],
        help="Martin's (0, 0, 0, 0.01), where (a) and (b) differ from the first step, or the framework's (1, 0, 0, 0)",
    )
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results"))
    parser.add_argument("--plot-only", action="store_true", help="redraw the figures from the CSV of an earlier run")
    args = parser.parse_args()
    th.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    suffix = "" if args.initial_state == "martin" else f"_{args.initial_state}"
    if args.plot_only:
        plot(read_csv(args.out / f"paper_cartpole{suffix}.csv"), args.out, suffix, args.initial_state)
        return

    plan = [(policy, variant, 0.0, 0) for policy in ("FiveRuleBase", "TakagiSugenoRuleBase") for variant in "ab"]
    plan += [("FiveRuleBase", variant, PAPER_EPSILON, seed) for seed in args.seeds for variant in "ab"]
    results = []
    for policy, variant, epsilon, seed in plan:
        result = run(policy, variant, epsilon, seed, args.episodes, args.initial_state)
        results.append(result)
        print(
            f"{result['policy']:13s} ({variant}) eps {epsilon:<5} seed {seed}: first 1000-step episode "
            f"{result['first_success']}, 1000-step share after it {result['success_share_after']:.2f}, "
            f"mean steps of episodes 1-20 {result['mean_steps_first_20']:.0f}, {result['total_steps']} steps in "
            f"{result['wall']:.0f} s",
            flush=True,
        )

    with open(args.out / f"paper_cartpole{suffix}.csv", "w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow(["policy", "variant", "epsilon", "seed", "episode", "steps", "reward"])
        for r in results:
            for episode, (steps, reward) in enumerate(zip(r["steps"], r["rewards"]), start=1):
                writer.writerow([r["policy"], r["variant"], r["epsilon"], r["seed"], episode, steps, f"{reward:.3f}"])

    lines = [
        "| model | variant | exploration | seed | first 1000-step episode | share of 1000-step episodes from then on "
        "| mean steps, episodes 1-20 | steps in all | wall s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        exploration = "off" if r["epsilon"] == 0 else f"eps {r['epsilon']} x 0.99/episode"
        lines.append(
            f"| {r['policy']} | ({r['variant']}) {VARIANTS[r['variant']]} | {exploration} | {r['seed']} "
            f"| {r['first_success'] or 'not reached'} | {r['success_share_after']:.2f} | {r['mean_steps_first_20']:.0f} "
            f"| {r['total_steps']} | {r['wall']:.0f} |"
        )
    table = "\n".join(lines)
    print("\n" + table)
    (args.out / f"paper_cartpole{suffix}.md").write_text(table + "\n")

    plot(results, args.out, suffix, args.initial_state)
    print(f"wrote {args.out}/paper_cartpole{suffix}.csv, .md, paper_steps{suffix}.png, paper_rewards{suffix}.png")


if __name__ == "__main__":
    main()
