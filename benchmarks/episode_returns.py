"""
Issue 12, twenty-seventh round: how much of a final evaluation's figure is the episodes' own scatter.

``benchmarks/run.py`` scores a run by its last evaluation, 20 deterministic episodes (the RL Zoo's protocol). This
script repeats a run of ``run.py`` (the same model, and the same 20-episode final, which it checks against
``--against``'s json when given), then plays the trained model's greedy policy on ``--episodes`` more episodes, reset
with seeds ``50,000 + i`` on a fresh env, and reports per seed: the 20-episode final, the mean over the many, their
difference, and the episode returns' percentiles. One JSON line per seed goes to ``--out``. ``--perturb X
--perturb-seed K`` repeats ``run.py``'s perturbed twins. ``--long-return R`` also says, for the episodes returning R or
less and for the others, how often they go beyond the outermost cores of each state dimension (``beyond_cores``).

    python benchmarks/episode_returns.py --env Acrobot-v1 --seeds 10 11 12 13 14 --episodes 200 --out returns.jsonl \\
        --against benchmarks/results/issue12/round27_fresh/entries_seeds10-14/Acrobot-v1.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.env_util import make_vec_env

sys.path.insert(0, str(Path(__file__).resolve().parent))
from gym_reduction import greedy_returns as play_greedy  # one greedy episode per reset seed
from run import ENVS, run  # the same runs, protocol and budget as run.py

from sb3_friq.zoo import DEFAULT_CONF_FILE

#: The first reset seed of the extra episodes (run.py's evaluation envs are seeded 10,000 + seed).
FIRST_EPISODE_SEED = 50_000


class _Recorder(gym.Wrapper):
    """Keeps every observation the policy acts on, one list per episode (``states``)."""

    def __init__(self, env: gym.Env, states: list[list[np.ndarray]]) -> None:
        super().__init__(env)
        self.states = states

    def reset(self, **kwargs: Any) -> tuple[Any, dict]:
        obs, info = self.env.reset(**kwargs)
        self.states.append([np.asarray(obs)])
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if not (terminated or truncated):  # the last observation is never acted on
            self.states[-1].append(np.asarray(obs))
        return obs, reward, terminated, truncated, info


def greedy_returns(
    model: Any, entry: dict[str, Any], env_id: str, episodes: int, states: list[list[np.ndarray]] | None = None
) -> np.ndarray:
    """
    The undiscounted return of each of ``episodes`` greedy episodes, episode ``i`` reset with ``50,000 + i``.

    :param states: if given, receives each episode's observations (those the policy acted on), one list per episode
    """

    def make_env() -> Any:
        env = make_vec_env(env_id, n_envs=1, env_kwargs=entry["env_kwargs"], wrapper_class=entry["wrapper_class"]).envs[0]
        return env if states is None else _Recorder(env, states)

    return np.array(play_greedy(model, make_env, range(FIRST_EPISODE_SEED, FIRST_EPISODE_SEED + episodes)))


def beyond_cores(policy: Any, states: list[list[np.ndarray]], returns: np.ndarray, long_return: float) -> dict[str, Any]:
    """
    Where the greedy episodes go beyond the outermost cores (there FIVE cannot tell the values of a dimension apart),
    for the episodes returning ``long_return`` or less and for the others: per state dimension of the rules, the share of
    their steps below the first or above the last core, and the largest ``|state|``.
    """
    low = np.array([cores[0] for cores in policy.state_cores])
    high = np.array([cores[-1] for cores in policy.state_cores])
    summary: dict[str, Any] = {}
    for name, chosen in (("long", returns <= long_return), ("other", returns > long_return)):
        rows = [policy.observation_states(np.array(states[i])) for i in np.flatnonzero(chosen)]
        if not rows:
            summary[name] = dict(episodes=0)
            continue
        visited = np.concatenate(rows)
        outside = (visited < low) | (visited > high)
        summary[name] = dict(
            episodes=len(rows),
            steps=len(visited),
            share_beyond=[round(float(v), 4) for v in outside.mean(axis=0)],
            largest=[round(float(v), 3) for v in np.abs(visited).max(axis=0)],
        )
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", required=True, choices=sorted(ENVS))
    parser.add_argument("--seeds", type=int, nargs="+", required=True)
    parser.add_argument("--episodes", type=int, default=200, help="extra greedy episodes per trained model")
    parser.add_argument("--conf-file", type=Path, default=DEFAULT_CONF_FILE)
    parser.add_argument("--perturb", type=float, default=0.0, help="as run.py's: initial consequents moved by up to this")
    parser.add_argument("--perturb-seed", type=int, default=0, help="as run.py's --perturb-seed")
    parser.add_argument("--against", type=Path, help="a run.py json of the same runs: their finals must repeat")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument(
        "--long-return",
        type=float,
        help="also report, for the episodes returning this or less and for the others, where they go beyond the cores",
    )
    args = parser.parse_args()
    th.set_num_threads(1)
    expected = {}
    if args.against is not None:
        expected = {row["seed"]: row["final_mean"] for row in json.loads(args.against.read_text())["rows"]}
    budget = ENVS[args.env]["budget"]
    for seed in args.seeds:
        trained: list[Any] = []
        row = run("friq", args.env, seed, budget, 10, 20, args.conf_file, args.perturb, args.perturb_seed, trained=trained)
        if seed in expected and row["final_mean"] != expected[seed]:
            raise SystemExit(f"seed {seed}: the final {row['final_mean']} does not repeat {args.against}'s {expected[seed]}")
        states: list[list[np.ndarray]] | None = None if args.long_return is None else []
        returns = greedy_returns(*trained, args.env, args.episodes, states)
        result = dict(
            env=args.env,
            seed=seed,
            perturb=args.perturb,
            perturb_seed=args.perturb_seed,
            final20=row["final_mean"],
            episodes=args.episodes,
            mean=float(returns.mean()),
            std=float(returns.std()),
            standard_error=float(returns.std(ddof=1) / np.sqrt(len(returns))),
            percentiles={str(p): float(np.percentile(returns, p)) for p in (1, 5, 50, 95, 99)},
            returns=returns.tolist(),
        )
        if states is not None:
            where = beyond_cores(trained[0].policy, states, returns, args.long_return)
            result["beyond_cores"] = dict(long_return=args.long_return, **where)
        with args.out.open("a") as file:
            print(json.dumps(result), file=file, flush=True)
        print(
            f"{args.env} seed {seed}: final (20 episodes) {row['final_mean']:.2f}, {args.episodes} more episodes "
            f"{returns.mean():.2f} +- {result['standard_error']:.2f} (1st percentile {result['percentiles']['1']:.1f})"
        )


if __name__ == "__main__":
    main()
