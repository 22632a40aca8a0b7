"""
A prototype measured in issue 12's fourteenth round (not a package feature): update (11) normalised by the squared
weights, the normalised LMS step of linear function approximation.

Update (11) moves every rule by ``alpha * td_error * w_k``, so the conclusion at the updated point moves by
``alpha * td_error * sum_k w_k^2``. On an exact hit that is ``alpha * td_error`` (tabular Q-learning); where many rules
share the weight it is much less: on the acrobot's entry (13^4 x 3 rules, Shepard power 2 within the 3^4 x 3 window)
``sum_k w_k^2`` is about 0.02 along random episodes. Here, in replay, each sampled transition's step is divided by
``(sum_k w_k^2)^p`` (``--power``; 1 moves the conclusion by exactly ``alpha * td_error``), and the rest of the
minibatch update is the package's (:meth:`sb3_friq.FRIQ._train_replay`).

Each run is benchmarks/sweep.py's "yml" run of the env with this update, one JSON line per seed (candidate
"yml+nlms<p>"):

    python benchmarks/normalised_update.py --env Acrobot-v1 --seeds 100 101 102
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch as th

sys.path.insert(0, str(Path(__file__).resolve().parent))
import sweep

from sb3_friq import FRIQ


class NormalisedFRIQ(FRIQ):
    """FRIQ whose replay steps are divided by ``(sum_k w_k^2)^power`` of the sampled state-action pair."""

    power: ClassVar[float] = 1.0

    def _train_replay(self, gradient_steps: int, batch_size: int, alpha: float) -> None:
        policy = self.policy
        if not policy.plans_use_numpy:
            raise ValueError("the prototype runs on the NumPy plans only")
        q = policy.q_array
        target = self._target_consequents(q)
        for _ in range(gradient_steps):
            observations, action_indices, next_observations, rewards, dones, discounts = self._sample_replay(batch_size)
            actions = action_indices.tolist()
            bootstrap = discounts * (1.0 - dones)
            size = len(actions)
            plans = policy.action_weight_plans(np.concatenate([observations, next_observations]))
            starts = np.fromiter((plan.start for plan in plans), dtype=np.int64, count=len(plans))
            if starts.min() >= 0:  # every pair an exact grid hit: sum w^2 = 1, the package's update
                self._replay_hits(starts, actions, rewards.tolist(), bootstrap.tolist(), alpha, target)
                continue
            increment, weight_mass = np.zeros_like(q), np.zeros_like(q)
            for j in range(size):
                plan, action = plans[j], actions[j]
                td_error = rewards[j] + bootstrap[j] * self._next_value(plans[size + j], q, target) - plan.q_value(q, action)
                weights = np.asarray(plan.action_weights(action)[1])
                plan.add(increment, action, alpha * (td_error / float((weights * weights).sum()) ** self.power))
                plan.add(weight_mass, action, 1.0)
                self._td_abs_sum += abs(td_error)
                self._hit_count += bool(plan.hits[action])
            q += increment / np.maximum(weight_mass, 1.0)  # as the package's replay: averaged where weights add above 1
            self._stat_count += size
            self._n_updates += 1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", required=True, choices=list(sweep.CANDIDATES))
    parser.add_argument("--seeds", type=int, nargs="*", default=[100, 101, 102])
    parser.add_argument("--power", type=float, default=1.0)
    args = parser.parse_args()
    th.set_num_threads(1)
    NormalisedFRIQ.power = args.power
    sweep.FRIQ = NormalisedFRIQ  # sweep.build constructs the model with this class
    budget = sweep.ENVS[args.env]["budget"]
    for seed in args.seeds:
        record = sweep.run(args.env, "yml", seed, budget, sweep.DEFAULT_CONF_FILE)
        print(json.dumps(dict(record, candidate=f"yml+nlms{args.power:g}")), flush=True)


if __name__ == "__main__":
    main()
