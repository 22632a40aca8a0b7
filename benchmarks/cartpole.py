"""
FRIQ (its documented CartPole-v1 settings, sb3_friq.presets) against SB3 DQN (RL Zoo's tuned CartPole-v1
settings) on CartPole-v1, in one run.

Same protocol for both: 50,000 steps, an evaluation every 5,000 steps (20 deterministic episodes, EvalCallback),
then a final evaluation over 20 deterministic episodes on a separately seeded env. "Reaches 475" means an
evaluation during training with a mean of at least 475. Wall time counts learn() only
(time spent in evaluations is subtracted). Also measures the SB3 collection-loop floor (DQN, random actions,
no training) so that speeds can be read as ratios on a shared, noisy machine.

    python benchmarks/cartpole.py            # 5 seeds (about 15 minutes on 2 cores)
    python benchmarks/cartpole.py --quick    # 2 seeds, 10,000 steps: cartpole_quick.* (the full run's files stay)
    python benchmarks/cartpole.py --friq defaults    # FRIQ("FiveRuleBase", env) with no settings: cartpole_defaults.*
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_friq import FRIQ
from sb3_friq.presets import preset

ENV_ID = "CartPole-v1"
THRESHOLD = 475.0
# rl-baselines3-zoo hyperparams/dqn.yml, CartPole-v1 entry.
DQN_ZOO = dict(
    learning_rate=2.3e-3,
    batch_size=64,
    buffer_size=100_000,
    learning_starts=1000,
    gamma=0.99,
    target_update_interval=10,
    train_freq=256,
    gradient_steps=128,
    exploration_fraction=0.16,
    exploration_final_eps=0.04,
    policy_kwargs=dict(net_arch=[256, 256]),
)


class TimedEvalCallback(EvalCallback):
    """EvalCallback that also adds up the time it spends evaluating, so that it can be left out of learn() time."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.eval_seconds = 0.0

    def _on_step(self) -> bool:
        start = time.perf_counter()
        result = super()._on_step()
        self.eval_seconds += time.perf_counter() - start
        return result


def run(algo: str, seed: int, steps: int, eval_freq: int, log_dir: Path, friq: str = "preset") -> dict[str, Any]:
    env = make_vec_env(ENV_ID, n_envs=1, seed=seed)
    eval_env = make_vec_env(ENV_ID, n_envs=1, seed=10_000 + seed)
    if algo == "FRIQ":
        model = FRIQ("FiveRuleBase", env, seed=seed, **(preset(ENV_ID) if friq == "preset" else {}))
    else:
        model = DQN("MlpPolicy", env, seed=seed, **DQN_ZOO)
    callback = TimedEvalCallback(
        eval_env, n_eval_episodes=20, eval_freq=eval_freq, log_path=str(log_dir / f"{algo}_{seed}"), deterministic=True
    )
    start = time.perf_counter()
    model.learn(steps, callback=callback)
    wall = time.perf_counter() - start - callback.eval_seconds
    final_env = make_vec_env(ENV_ID, n_envs=1, seed=20_000 + seed)
    final_mean, final_std = evaluate_policy(model, final_env, n_eval_episodes=20, deterministic=True)
    curve = np.asarray(callback.evaluations_results).mean(axis=1)
    reached = [int(t) for t, r in zip(callback.evaluations_timesteps, curve) if r >= THRESHOLD]
    return dict(
        algo=algo,
        seed=seed,
        final_mean=float(final_mean),
        final_std=float(final_std),
        timesteps=[int(t) for t in callback.evaluations_timesteps],
        curve=[float(r) for r in curve],
        first_reach=reached[0] if reached else None,
        wall=wall,
        steps_per_s=steps / wall,
    )


def loop_floor(steps: int) -> float:
    """Steps/s of SB3's off-policy collection loop alone: DQN with random actions and no training."""
    model = DQN("MlpPolicy", make_vec_env(ENV_ID, n_envs=1, seed=0), learning_starts=steps + 1, seed=0)
    start = time.perf_counter()
    model.learn(steps)
    return steps / (time.perf_counter() - start)


def machine() -> str:
    cpu = platform.processor() or "unknown CPU"
    try:
        with open("/proc/cpuinfo") as info:
            cpu = next(line.split(":", 1)[1].strip() for line in info if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return f"{cpu}, {os.cpu_count()} cores, torch {th.__version__} with 1 thread, Python {platform.python_version()}"


def result_paths(out: Path, quick: bool, friq: str = "preset") -> dict[str, Path]:
    """
    Where a run writes: ``cartpole.*`` for the full run (the committed results), ``cartpole_quick.*`` for ``--quick``,
    as the other benchmarks' quick modes do; ``cartpole_defaults.*`` (and ``cartpole_defaults_quick.*``) with
    ``--friq defaults``.

    :param out: the results folder
    :param quick: the ``--quick`` mode
    :param friq: FRIQ's settings, ``"preset"`` or ``"defaults"``
    :return: the table, the JSON data, the figure and the evaluation logs' folder
    """
    name = "cartpole" + ("_defaults" if friq == "defaults" else "") + ("_quick" if quick else "")
    return dict(
        table=out / f"{name}.md",
        data=out / f"{name}.json",
        figure=out / f"{name}_curves.png",
        evaluations=out / f"eval{name.removeprefix('cartpole')}",
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=50_000)
    parser.add_argument("--quick", action="store_true", help="2 seeds, 10,000 steps")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results"))
    parser.add_argument(
        "--friq", choices=["preset", "defaults"], default="preset", help="FRIQ's settings: the preset, or none at all"
    )
    args = parser.parse_args()
    if args.quick:
        args.seeds, args.steps = 2, 10_000
    th.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    paths = result_paths(args.out, args.quick, args.friq)
    eval_freq = max(1000, args.steps // 10)

    floor = loop_floor(min(args.steps, 20_000))
    print(f"SB3 loop floor: {floor:.0f} steps/s")
    results = []
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        for algo in ("FRIQ", "DQN"):
            result = run(algo, seed, args.steps, eval_freq, paths["evaluations"], args.friq)
            results.append(result)
            print(
                f"{algo:4s} seed {seed}: final {result['final_mean']:6.1f} +- {result['final_std']:5.1f}, "
                f"first >= {THRESHOLD:.0f} at {result['first_reach']}, {result['wall']:6.1f} s, "
                f"{result['steps_per_s']:6.0f} steps/s, curve {[round(r) for r in result['curve']]}",
                flush=True,
            )

    lines = [
        f"Command: `python {' '.join(sys.argv)}`; {date.today().isoformat()}; {machine()}.",
        f"{args.steps} steps, {args.seeds} seeds; final evaluation: 20 deterministic episodes; "
        f"SB3 loop floor {floor:.0f} steps/s.",
        "",
        "| algorithm | seeds reaching 475 at an evaluation | median first step at 475 | seeds with final >= 475 |"
        " final mean +- std over seeds | wall s (median) | steps/s (median) | speed / DQN | speed / loop floor |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    speed = {a: float(np.median([r["steps_per_s"] for r in results if r["algo"] == a])) for a in ("FRIQ", "DQN")}
    for algo in ("FRIQ", "DQN"):
        rows = [r for r in results if r["algo"] == algo]
        finals = np.array([r["final_mean"] for r in rows])
        reaches = [r["first_reach"] for r in rows if r["first_reach"] is not None]
        lines.append(
            f"| {algo} | {len(reaches)}/{len(rows)} | {int(np.median(reaches)) if reaches else '-'} "
            f"| {int((finals >= THRESHOLD).sum())}/{len(rows)} | {finals.mean():.1f} +- {finals.std():.1f} "
            f"| {np.median([r['wall'] for r in rows]):.1f} | {speed[algo]:.0f} | {speed[algo] / speed['DQN']:.2f} "
            f"| {speed[algo] / floor:.3f} |"
        )
    lines += ["", "Per seed (final mean of 20 episodes):", ""]
    for algo in ("FRIQ", "DQN"):
        lines.append(f"- {algo}: " + ", ".join(f"{r['final_mean']:.1f}" for r in results if r["algo"] == algo))
    table = "\n".join(lines)
    print("\n" + table)
    paths["table"].write_text(table + "\n")
    paths["data"].write_text(json.dumps(dict(floor=floor, results=results), indent=1))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for algo, color in (("FRIQ", "tab:blue"), ("DQN", "tab:orange")):
        rows = [r for r in results if r["algo"] == algo]
        curves = np.array([r["curve"] for r in rows])
        ax.plot(rows[0]["timesteps"], curves.mean(axis=0), color=color, label=f"{algo} (mean of {len(rows)} seeds)")
        ax.fill_between(rows[0]["timesteps"], curves.min(axis=0), curves.max(axis=0), color=color, alpha=0.2)
    ax.axhline(THRESHOLD, color="grey", ls="--", lw=1)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("evaluation reward (20 greedy episodes)")
    title = "preset" if args.friq == "preset" else "no arguments"
    ax.set_title(f"CartPole-v1: FRIQ ({title}) vs DQN (RL Zoo settings), min-max band over seeds")
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(paths["figure"], dpi=110)
    print(f"wrote {paths['table']}, {paths['data']} and {paths['figure']}")


if __name__ == "__main__":
    main()
