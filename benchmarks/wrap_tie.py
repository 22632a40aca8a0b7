"""
A prototype measured in issue 12's ninth round (not a package feature): periodic angle antecedents by tying the rules
at the two ends of an angle's cores.

The angle entries of friq.yml (Pendulum-v1, Acrobot-v1, through sb3_friq.wrappers.CosSinToAngle) have cores from -pi to
pi: the rules on -pi and on pi stand for the same physical state, but learn separately, so the learnt values jump where
the angle wraps. Here every group of such rules (same antecedents once pi is read as -pi) shares one consequent: after
each train() call each member moves by the sum of the group's increments, the update of a shared parameter. On exact
hits this is tabular Q-learning on the circle. Interpolation itself is unchanged (no rule across the wrap weighs in).

Each run is benchmarks/sweep.py's "yml" run of the env with the tie, one JSON line per seed (candidate "tied"):

    python benchmarks/wrap_tie.py --env Pendulum-v1 --seeds 100 101 102 103 104 105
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

#: The state dimensions that are angles in [-pi, pi] per env's friq.yml entry.
PERIODIC_DIMENSIONS = {"Pendulum-v1": [0], "Acrobot-v1": [0, 1]}


class TiedFRIQ(FRIQ):
    """FRIQ whose rules at the two ends of each periodic dimension's cores share their consequent."""

    periodic_dimensions: ClassVar[list[int]] = []

    def _tie_groups(self) -> None:
        points = self.policy.rule_points.numpy().copy()
        for dimension in self.periodic_dimensions:
            cores = self.policy.state_cores[dimension]
            points[np.isclose(points[:, dimension], max(cores)), dimension] = min(cores)
        _, group = np.unique(points, axis=0, return_inverse=True)
        group = group.reshape(-1)
        tied = np.bincount(group)[group] > 1
        self._tied_rules = np.flatnonzero(tied)
        _, self._tied_group = np.unique(group[self._tied_rules], return_inverse=True)

    def train(self, gradient_steps: int, batch_size: int) -> None:
        if not hasattr(self, "_tied_rules"):
            self._tie_groups()
        q = self.policy.q_array
        before = q[self._tied_rules].copy()
        super().train(gradient_steps, batch_size)
        increments = np.bincount(self._tied_group, weights=q[self._tied_rules] - before)
        q[self._tied_rules] = before + increments[self._tied_group]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", required=True, choices=list(PERIODIC_DIMENSIONS))
    parser.add_argument("--seeds", type=int, nargs="*", default=[100, 101, 102])
    args = parser.parse_args()
    th.set_num_threads(1)
    TiedFRIQ.periodic_dimensions = PERIODIC_DIMENSIONS[args.env]
    sweep.FRIQ = TiedFRIQ  # sweep.build constructs the model with this class
    budget = sweep.ENVS[args.env]["budget"]
    for seed in args.seeds:
        record = sweep.run(args.env, "yml", seed, budget, sweep.DEFAULT_CONF_FILE)
        print(json.dumps(dict(record, candidate="tied")), flush=True)


if __name__ == "__main__":
    main()
