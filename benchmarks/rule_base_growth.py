"""
Rule bases that grow and shrink (issue 4): incremental construction from the 2^m corner rules, then reduction.

1. ``sb3_friq/CartPolePaper-v0`` with the framework's initial state (1, 0, 0, 0) and quantisation (two s1 states),
   greedy learning (epsilon 0, alpha 0.3, gamma 1) as the reference framework: construct until the first
   1000-step episode, with the reference boundaries (Qdiff > +1 or < -200) and with the best boundaries found
   here (the settings tried are listed in the output); then reduce the rule base with ``sb3_friq.reduction``,
   every candidate validated by a greedy 1000-step episode.
2. MountainCar-v0 and Acrobot-v1 with the documented settings of ``sb3_friq/hyperparams/friq.yml``: construction
   from the corners against the full grid over the same cores, same budget, final greedy evaluation over 20 episodes.

    python benchmarks/rule_base_growth.py            # about 10 minutes on 2 cores
    python benchmarks/rule_base_growth.py --quick    # the cart-pole part only
"""

from __future__ import annotations

import argparse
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
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

import sb3_friq  # noqa: F401  (registers sb3_friq/CartPolePaper-v0)
from sb3_friq import FRIQ
from sb3_friq.paper import paper_policy_kwargs
from sb3_friq.reduction import DEFAULT_STRATEGIES as REDUCTION_DEFAULTS
from sb3_friq.reduction import KMEANS, MIN_Q, GreedyValidator, reduce_rule_base
from sb3_friq.zoo import DEFAULT_CONF_FILE, read_hyperparams

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cartpole import machine  # the machine line of every benchmark

RESULTS = Path(__file__).resolve().parent / "results"
GREEDY = dict(exploration_initial_eps=0.0, exploration_final_eps=0.0)
# Construction settings tried on the paper cart-pole: (qdiff_pos_boundary, qdiff_neg_boundary, update_threshold);
# Qdiff above pos or below neg inserts a rule, otherwise rules weighing more than the threshold are updated. The
# first row is the reference framework's; the others are the grid searched here (every row is printed).
CARTPOLE_SETTINGS = [
    (pos, neg, threshold) for pos, neg in ((1.0, -200.0), (5.0, -2000.0)) for threshold in (0.05, 0.01, 0.1, 0.2, 0.3)
]
# MountainCar-v0 and Acrobot-v1: the documented settings of sb3_friq/hyperparams/friq.yml (cores, alpha, gamma,
# optimistic q_init = 0 for -1-per-step rewards, greedy), construction with boundaries scaled to these rewards
# (a Qdiff of -1 per step at most: the reference's -4 for mountain car would never insert) and a minimum division
# of a quarter of the core spacing (places refine between the cores).
HYPERPARAMS = DEFAULT_CONF_FILE
OTHER_ENVS: dict[str, dict[str, Any]] = {
    "MountainCar-v0": dict(qdiff_pos_boundary=0.5, qdiff_neg_boundary=-0.25),
    "Acrobot-v1": dict(qdiff_pos_boundary=0.5, qdiff_neg_boundary=-0.25),
}


class EpisodeLog(BaseCallback):
    """Records (length, reward, rules) per episode and stops at the first episode of ``stop_length`` steps."""

    def __init__(self, stop_length: int | None = None) -> None:
        super().__init__()
        self.stop_length = stop_length
        self.episodes: list[tuple[int, float, int]] = []

    def _on_step(self) -> bool:
        episode = self.locals["infos"][0].get("episode")
        if episode is None:
            return True
        self.episodes.append((int(episode["l"]), float(episode["r"]), self.model.policy.n_rules))
        return self.stop_length is None or episode["l"] < self.stop_length


def paper_env() -> gym.Env:
    return gym.make("sb3_friq/CartPolePaper-v0", initial_state="framework", quantize="two_s1")


def construct_cartpole(pos: float, neg: float, threshold: float, budget: int) -> tuple[FRIQ, dict[str, Any]]:
    kwargs = paper_policy_kwargs()
    kwargs["construct"] = True
    model = FRIQ(
        "FiveRuleBase", paper_env(), learning_rate=0.3, gamma=1.0, policy_kwargs=kwargs, seed=0,
        qdiff_pos_boundary=pos, qdiff_neg_boundary=neg, update_threshold=threshold, **GREEDY,
    )  # fmt: skip
    log = EpisodeLog(stop_length=1000)
    start = time.perf_counter()
    model.learn(budget, callback=log)
    seconds = time.perf_counter() - start
    reached = log.episodes[-1][0] >= 1000 if log.episodes else False
    row = dict(
        qdiff_pos_boundary=pos,
        qdiff_neg_boundary=neg,
        update_threshold=threshold,
        first_1000_step_episode=len(log.episodes) if reached else None,
        steps=model.num_timesteps,
        rules=model.policy.n_rules,
        learn_seconds=seconds,
        steps_per_s=model.num_timesteps / seconds,
    )
    return model, row


def other_env(env_id: str, construct: bool) -> dict[str, Any]:
    entry = read_hyperparams(HYPERPARAMS, env_id)
    kwargs = dict(entry["kwargs"])
    if construct:
        policy_kwargs = dict(kwargs["policy_kwargs"], construct=True)
        spacing = [min(np.diff(c)) / 4 for c in policy_kwargs["state_cores"]] + [1.0]
        kwargs.update(policy_kwargs=policy_kwargs, min_division=spacing, **OTHER_ENVS[env_id])

    def make_env() -> gym.Env:
        env = gym.make(env_id)
        return entry["wrapper_class"](env) if entry["wrapper_class"] is not None else env

    model = FRIQ(entry["policy"], make_vec_env(make_env, n_envs=1, seed=0), seed=0, **kwargs)
    start = time.perf_counter()
    model.learn(int(entry["n_timesteps"]))
    seconds = time.perf_counter() - start
    eval_env = make_env()
    eval_env.reset(seed=10_000)
    mean, std = evaluate_policy(model, eval_env, n_eval_episodes=20, deterministic=True)
    return dict(
        env=env_id,
        rule_base="constructed from the corners" if construct else "full grid",
        steps=int(entry["n_timesteps"]),
        rules=model.policy.n_rules,
        final_eval_mean=float(mean),
        final_eval_std=float(std),
        learn_seconds=seconds,
    )


def table(rows: list[dict[str, Any]]) -> str:
    columns = list(rows[0])
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for row in rows:
        cells = [f"{v:.3g}" if isinstance(v, float) else str(v) for v in row.values()]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="the cart-pole part only: the reference and the best setting")
    args = parser.parse_args()
    th.set_num_threads(1)
    warnings.filterwarnings("ignore", category=UserWarning)
    header = f"`python benchmarks/rule_base_growth.py{' --quick' if args.quick else ''}` on {date.today()}, {machine()}."
    report = ["# Rule bases that grow and shrink", "", header, ""]
    out: dict[str, Any] = {"command": header}

    settings = CARTPOLE_SETTINGS[:1] + CARTPOLE_SETTINGS[-2:-1] if args.quick else CARTPOLE_SETTINGS
    rows, models = [], []
    for pos, neg, threshold in settings:
        model, row = construct_cartpole(pos, neg, threshold, budget=60_000)
        rows.append(row)
        models.append(model)
        print(row, flush=True)
    out["construction"] = rows
    report += ["## Paper cart-pole: construction from the 32 corner rules (stops at the first 1000-step episode)", ""]
    report += [table(rows), ""]

    # Reduce the rule base of the first setting that reached 1000 steps with the fewest episodes.
    reached = [(row["first_1000_step_episode"], i) for i, row in enumerate(rows) if row["first_1000_step_episode"]]
    if reached:
        best = min(reached)[1]
        model = models[best]
        validator = GreedyValidator(paper_env, episodes=1, success="is_success", max_steps=1000)
        reduction = reduce_rule_base(model, validator, strategies=(*REDUCTION_DEFAULTS, KMEANS, MIN_Q))
        out["reduction"] = dict(
            from_setting=rows[best], rules_before=reduction.rules_before, rules_after=reduction.rules_after,
            seconds=reduction.seconds, table=reduction.table(),
        )  # fmt: skip
        print(reduction.table(), flush=True)
        report += [
            f"## Reduction of the rule base built with boundaries (+{rows[best]['qdiff_pos_boundary']:g}, "
            f"{rows[best]['qdiff_neg_boundary']:g}) and update threshold {rows[best]['update_threshold']:g}; every "
            "candidate validated by a greedy episode that must reach 1000 steps",
            "",
            reduction.table(),
            "",
        ]
        final = validator(model.policy)
        report += [f"Greedy episode of the reduced rule base balances 1000 steps: {final}.", ""]

    if not args.quick:
        others = []
        for env_id in OTHER_ENVS:
            for construct in (True, False):
                row = other_env(env_id, construct)
                others.append(row)
                print(row, flush=True)
        out["other_envs"] = others
        report += ["## MountainCar-v0 and Acrobot-v1: construction against the full grid (same cores and budget)", ""]
        report += [table(others), ""]

    RESULTS.mkdir(exist_ok=True)
    name = "rule_base_growth_quick" if args.quick else "rule_base_growth"
    (RESULTS / f"{name}.md").write_text("\n".join(report) + "\n")
    (RESULTS / f"{name}.json").write_text(json.dumps(out, indent=1, default=str) + "\n")
    print("\n".join(report))


if __name__ == "__main__":
    main()
