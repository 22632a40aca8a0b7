"""
Where exact FIVE over every rule puts its weight on a window entry's grid (issue 12, fifteenth round): for observations of
a random-action rollout of an env's friq.yml entry, the normalised weights (9) of every rule for ``(s, A_u)`` under the
entry's Shepard power, split into the rules of the ``neighbourhood=h`` window around ``s`` with the same action core,
the same action's rules outside it, and the other action cores' rules. The weights depend on the rule points only, so
nothing is trained. It shows what ``answer_interpolation=dict(neighbourhood=None)`` answers from.

    python benchmarks/answer_weights.py --env Acrobot-v1
    python benchmarks/answer_weights.py --env MountainCar-v0 --steps 2000
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch as th

sys.path.insert(0, str(Path(__file__).resolve().parent))
from interpolation_swap import with_interpolation
from sweep import CANDIDATES, DEFAULT_CONF_FILE, build


def window_mask(points: np.ndarray, state_cores: list[list[float]], state: np.ndarray, half_width: int) -> np.ndarray:
    """The rules whose state antecedents lie within ``half_width`` cores of ``state``'s nearest core in every dimension."""
    inside = np.ones(len(points), dtype=bool)
    for n, cores in enumerate(state_cores):
        cores = np.asarray(cores)
        nearest = int(np.abs(cores - state[n]).argmin())
        low, high = cores[max(nearest - half_width, 0)], cores[min(nearest + half_width, len(cores) - 1)]
        inside &= (points[:, n] >= low) & (points[:, n] <= high)
    return inside


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", required=True, choices=list(CANDIDATES))
    parser.add_argument("--steps", type=int, default=400, help="random-action steps (every 20th observation is used)")
    parser.add_argument("--half-width", type=int, default=1, help="the window's h")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    th.set_num_threads(1)
    model, _ = build(args.env, "yml", args.seed, DEFAULT_CONF_FILE)
    every_rule = with_interpolation(model, args.env, neighbourhood=None, nearest_rules=None).policy
    env = model.get_env()
    env.action_space.seed(args.seed)
    observation = env.reset()
    states = []
    for _ in range(args.steps):
        observation, _, _, _ = env.step(np.array([env.action_space.sample()]))
        states.append(observation[0].astype(np.float64))
    points = every_rule.rule_points.numpy()
    shares = []
    for state in states[::20]:
        weights = every_rule.all_action_weights(state[None])[0][0].numpy()  # [U, R]
        inside = window_mask(points, every_rule.state_cores, state, args.half_width)
        for u, action in enumerate(every_rule.action_cores):
            same = points[:, -1] == action
            shares.append([weights[u][inside & same].sum(), weights[u][~inside & same].sum(), weights[u][~same].sum()])
    median = np.median(np.array(shares), axis=0)
    record = dict(
        env=args.env, lam=every_rule.lam, rules=every_rule.n_rules, pairs=len(shares), half_width=args.half_width,
        median_window_same_action=round(float(median[0]), 4), median_outside_window_same_action=round(float(median[1]), 4),
        median_other_actions=round(float(median[2]), 4),
    )  # fmt: skip
    print(json.dumps(record))


if __name__ == "__main__":
    main()
