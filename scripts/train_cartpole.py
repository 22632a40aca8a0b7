"""
`make train`: FRIQ on CartPole-v1 with the package's documented CartPole-v1 settings (sb3_friq.presets).

Writes TensorBoard logs under runs/, the model to friq_cartpole.zip, evaluation results under
runs/eval/, and a learning-curve picture to friq_cartpole_curve.png; prints the final evaluation.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_friq import FRIQ
from sb3_friq.presets import preset


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=50_000, help="training steps")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("."), help="where runs/, the model and the picture go")
    args = parser.parse_args()
    th.set_num_threads(1)  # FIVE on small batches gains nothing from threads; SB3 slows down with them

    runs = args.out / "runs"
    monitor_dir = runs / "monitor"
    monitor_dir.mkdir(parents=True, exist_ok=True)
    env = make_vec_env("CartPole-v1", n_envs=1, seed=args.seed, monitor_dir=str(monitor_dir))
    eval_env = make_vec_env("CartPole-v1", n_envs=1, seed=args.seed + 1000)
    eval_callback = EvalCallback(
        eval_env, n_eval_episodes=10, eval_freq=5_000, log_path=str(runs / "eval"), deterministic=True, verbose=0
    )

    model = FRIQ("FiveRuleBase", env, tensorboard_log=str(runs), seed=args.seed, verbose=1, **preset("CartPole-v1"))
    print(f"FRIQ on CartPole-v1: {model.policy.n_rules} rules, training {args.steps} steps")
    monitor = env.envs[0]  # the Monitor wrapper make_vec_env put around the env
    # The random rollout that placed the cores went through the Monitor too: its episodes are no training episodes.
    rollout_episodes = len(monitor.get_episode_lengths())
    start = time.perf_counter()
    model.learn(args.steps, callback=eval_callback, progress_bar=True)
    wall = time.perf_counter() - start
    model_path = args.out / "friq_cartpole.zip"
    model.save(model_path)

    mean, std = evaluate_policy(model, eval_env, n_eval_episodes=20, deterministic=True)
    print(f"trained {args.steps} steps in {wall:.1f} s ({args.steps / wall:.0f} steps/s)")
    print(f"evaluation over 20 deterministic episodes: {mean:.1f} +- {std:.1f}")
    print(f"model: {model_path}; TensorBoard: tensorboard --logdir {runs}")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lengths = np.array(monitor.get_episode_lengths()[rollout_episodes:])
    rewards = np.array(monitor.get_episode_rewards()[rollout_episodes:])
    evaluations = np.load(runs / "eval" / "evaluations.npz")
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot(np.cumsum(lengths), rewards, ".", ms=2, alpha=0.4, label="training episodes (epsilon-greedy)")
    eval_mean = evaluations["results"].mean(axis=1)
    ax.plot(evaluations["timesteps"], eval_mean, "o-", label="evaluation (greedy, 10 episodes)")
    ax.axhline(475, color="grey", ls="--", lw=1, label="solved (475)")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("episode reward")
    ax.set_title(f"FRIQ on CartPole-v1 ({model.policy.n_rules} rules, seed {args.seed})")
    ax.legend(loc="lower right")
    fig.tight_layout()
    picture = args.out / "friq_cartpole_curve.png"
    fig.savefig(picture, dpi=120)
    print(f"learning curve: {picture}")


if __name__ == "__main__":
    main()
