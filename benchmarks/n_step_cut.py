"""
How long replayed n-step returns are with and without Watkins's cut (``FRIQ(watkins_n_step=True)``), on an env's
``friq.yml`` entry (issue 12, twenty-sixth round). The entry learns as it is (uncorrected returns) and, every
``--every`` steps, the same ``--samples`` draws from its buffer are read both ways: uncut (SB3's n-step sum) and cut
before the first later stored action that the rules of that moment would not choose. One JSON line per checkpoint:
the mean steps per return both ways and the share of returns the cut shortens.

    python benchmarks/n_step_cut.py --env Acrobot-v1 --seed 100
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sweep import build

from sb3_friq.zoo import DEFAULT_CONF_FILE


def return_lengths(model: Any, samples: int, rng_seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Steps covered by ``samples`` drawn returns, uncut and cut (the same draws), from their bootstrap discounts."""
    state = np.random.get_state()
    np.random.seed(rng_seed)
    uncut = model.replay_buffer.sample(samples).discounts.numpy().reshape(-1).astype(np.float64)
    np.random.seed(rng_seed)
    cut = model._watkins_n_step_sample(model.replay_buffer, samples, None).discounts.numpy().reshape(-1)
    np.random.set_state(state)  # learning goes on with its own random stream
    steps = lambda discounts: np.rint(np.log(discounts.astype(np.float64)) / np.log(model.gamma))  # noqa: E731
    return steps(uncut), steps(cut)


class CutLengths(BaseCallback):
    def __init__(self, every: int, samples: int) -> None:
        super().__init__()
        self.every, self.samples = every, samples

    def _on_step(self) -> bool:
        if self.num_timesteps % self.every == 0:
            uncut, cut = return_lengths(self.model, self.samples, self.num_timesteps)
            row = dict(
                step=self.num_timesteps, mean_steps_uncut=round(float(uncut.mean()), 3),
                mean_steps_cut=round(float(cut.mean()), 3), shortened=round(float((cut < uncut - 1e-6).mean()), 4),
            )  # fmt: skip
            print(json.dumps(row), flush=True)
        return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="Acrobot-v1")
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--every", type=int, default=10_000)
    parser.add_argument("--samples", type=int, default=4096)
    args = parser.parse_args()
    th.set_num_threads(1)
    model, _ = build(args.env, "yml", args.seed, Path(DEFAULT_CONF_FILE))
    if model.n_steps < 2:
        raise SystemExit(f"{args.env}'s entry has n_steps={model.n_steps}: nothing to cut")
    model.learn(args.steps, callback=CutLengths(args.every, args.samples))


if __name__ == "__main__":
    main()
