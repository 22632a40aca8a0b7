"""
The paper's Table I (sample rules of the 2268-rule base: number, s1..s4, a, q) and Table II (every rule whose
update weight exceeds 0.01 for the observation s1 = Z (x = 0), s2 = N, s3 = N9, s4 = N with action AP2),
printed from the code with ``policy.rules_table()`` and ``policy.explain()``.

    python benchmarks/paper_tables.py                 # the initial rule base (all q = 0)
    python benchmarks/paper_tables.py --train 20000   # q after 20,000 steps of variant (b), paper parameters
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
import torch as th

from sb3_friq import FRIQ
from sb3_friq.envs import PAPER_CARTPOLE_ID
from sb3_friq.paper import PAPER_LABELS, label_state, paper_agent_kwargs

TABLE_ONE_RULES = (1, 2, 3, 11, 21, 22, 106, 107, 1134, 1135, 2267, 2268)


def markdown(rows: list[dict], weight: bool = False) -> str:
    header = "| rule | s1 | s2 | s3 | s4 | a | q |" + (" weight |" if weight else "")
    lines = [header, "|" + "---|" * (8 if weight else 7)]
    for row in rows:
        cells = [str(row["rule"]), *row["labels"], f"{row['q']:.4g}"]
        if weight:
            cells.append(f"{row['weight']:.4f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--train", type=int, default=0, help="steps of variant (b) to learn before printing")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    th.set_num_threads(1)

    env = gym.make(PAPER_CARTPOLE_ID, initial_state="framework", quantize="three_s1")
    model = FRIQ("FiveRuleBase", env, seed=args.seed, **paper_agent_kwargs())
    if args.train:
        model.learn(args.train)
    policy = model.policy
    table = policy.rules_table()

    print(f"Table I: sample rules of the {policy.n_rules}-rule base" + (f" after {args.train} steps" if args.train else ""))
    print(markdown([table[k - 1] for k in TABLE_ONE_RULES]))
    print()

    observation = label_state(("Z", "N", "N9", "N"))
    action = 0.2  # AP2
    rows = policy.explain(observation, action, threshold=0.01)
    print(
        f"Table II: rules with update weight > 0.01 for s1 = Z (x = 0), s2 = N, s3 = N9, s4 = N, a = "
        f"{PAPER_LABELS[4][12]} ({len(rows)} rules, weights sum to {sum(r['weight'] for r in rows):.4f} of 1)"
    )
    print(markdown(rows, weight=True))
    q_value = float(policy.q_values(th.as_tensor(observation).unsqueeze(0))[0, 12])
    print(
        f"\nQ~(s, AP2) = {q_value:.6g}; weights from policy.rule_weights sum to "
        f"{float(policy.rule_weights(th.as_tensor(observation).unsqueeze(0), th.tensor([12])).sum()):.6f}"
    )
    assert np.isclose(sum(r["weight"] for r in policy.explain(observation, action, threshold=0.0)), 1.0)


if __name__ == "__main__":
    main()
