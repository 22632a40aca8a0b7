"""
Issue 12, eleventh round: would evaluations of the *mean* consequents stay at 475 on CartPole-v1 where the online rule
base's evaluations drop?

One FRIQ run per (setting, seed) of ``cartpole_sweep.py``'s settings, 50,000 steps. The learning is the setting's own
(nothing here changes an update). Alongside it, running means of the consequents are kept, each from its own fraction
``f`` of the run on (``--starts``; the mean of every step's consequents since then, the Polyak-Ruppert mean that
``FRIQ(averaging_start=f)`` gives at the end of ``learn()``). Every 5,000 steps the online rule base and every mean that
has started are evaluated on the same 10 deterministic episodes (a fresh env seeded ``1000 + seed + 7919 k`` at the
``k``-th evaluation), and after the run on the same 20 (seed ``5000 + seed``). A mean that has not started yet is the
online rule base. One JSON line per run:

- ``evals``: curve name (``online``, ``mean0.25``, ...; ``predict`` for a setting with its own ``averaging_start``:
  ``FRIQ.predict``, which answers from the package's mean within its window) -> the evaluations, ``final20``: name ->
  the final return (a setting with its own averaging has none for ``online``: ``learn()`` replaced those consequents);
- ``no_drop``: name -> whether, after the first evaluation >= 475, every later one and the final return are >= 475.

    python benchmarks/averaged_evals.py --settings preset --seeds 300 301 302 --starts 0.1 0.25 0.5
    python benchmarks/averaged_evals.py --summarize runs.jsonl --seeds 300 301 302 --baseline preset:online
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np
import torch as th
from cartpole_study import read_runs
from cartpole_sweep import SETTINGS
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_friq import FRIQ

THRESHOLD = 475.0


def evaluate_with(model: FRIQ, consequents: np.ndarray | None, seed: int, episodes: int) -> float:
    """
    The mean return of ``episodes`` greedy episodes of the policy with ``consequents`` in its rule base (restored
    afterwards), or with its own (the last update's: the policy, not ``FRIQ.predict``, which answers from the package's
    own mean within an ``averaging_start`` window).
    """
    q = model.policy.q_array
    saved = np.array(q, copy=True)
    if consequents is not None:
        q[...] = consequents
    try:
        env = make_vec_env("CartPole-v1", n_envs=1, seed=seed)
        mean, _ = evaluate_policy(model.policy, env, n_eval_episodes=episodes)
    finally:
        q[...] = saved
    return float(mean)


class AveragedEvaluations(BaseCallback):
    """Keeps the running means from ``starts`` and evaluates them with the online rule base every ``eval_freq`` steps."""

    def __init__(self, starts: list[float], total: int, seed: int, eval_freq: int = 5000) -> None:
        super().__init__()
        self.starts, self.total, self.seed, self.eval_freq = starts, total, seed, eval_freq
        self.sums: dict[float, np.ndarray] = {}
        self.counts = dict.fromkeys(starts, 0)
        self.curves: dict[str, list[float]] = {"online": [], **{f"mean{f:g}": [] for f in starts}}
        self.averaging = False  # set in _on_training_start: the setting's own averaging_start adds a "predict" curve

    def means(self) -> dict[str, np.ndarray | None]:
        return {f"mean{f:g}": (self.sums[f] / self.counts[f] if self.counts[f] else None) for f in self.starts}

    def _on_training_start(self) -> None:
        self.averaging = self.model.averaging_start is not None
        if self.averaging:
            self.curves["predict"] = []

    def _on_step(self) -> bool:
        q = np.asarray(self.model.policy.q_array, dtype=np.float64)
        for f in self.starts:
            if self.num_timesteps >= f * self.total:
                if self.counts[f] == 0:
                    self.sums[f] = q.copy()
                else:
                    self.sums[f] += q
                self.counts[f] += 1
        if self.num_timesteps % self.eval_freq == 0:
            episode_seed = 1000 + self.seed + 7919 * (self.num_timesteps // self.eval_freq)
            self.curves["online"].append(evaluate_with(self.model, None, episode_seed, 10))
            for name, mean in self.means().items():
                self.curves[name].append(evaluate_with(self.model, mean, episode_seed, 10))
            if self.averaging:  # FRIQ.predict: the package's own mean within its window, as an EvalCallback sees it
                env = make_vec_env("CartPole-v1", n_envs=1, seed=episode_seed)
                self.curves["predict"].append(float(evaluate_policy(self.model, env, n_eval_episodes=10)[0]))
        return True


def no_drop(curve: list[float], final: float) -> bool:
    """After the first evaluation at >= 475, every later evaluation and the final return stay at >= 475."""
    values = [*curve, final]
    first = next((i for i, value in enumerate(values) if value >= THRESHOLD), None)
    return first is not None and all(value >= THRESHOLD for value in values[first:])


def run(name: str, seed: int, steps: int, starts: list[float]) -> dict[str, Any]:
    model = FRIQ("FiveRuleBase", "CartPole-v1", seed=seed, **dict(SETTINGS[name]))
    callback = AveragedEvaluations(starts, steps, seed)
    start = time.perf_counter()
    model.learn(steps, callback=callback)
    wall = time.perf_counter() - start
    # With the setting's own averaging, learn() has replaced the last update's consequents by its mean: the rule base
    # it returns is the "predict" curve's, and the online rule base has no final return.
    returned = evaluate_with(model, None, 5000 + seed, 20)
    finals: dict[str, float | None] = {"online": None, "predict": returned} if callback.averaging else {"online": returned}
    for curve, mean in callback.means().items():
        finals[curve] = evaluate_with(model, mean, 5000 + seed, 20)
    return dict(
        setting=name,
        seed=seed,
        evals={curve: [round(v, 1) for v in values] for curve, values in callback.curves.items()},
        final20=finals,
        no_drop={curve: no_drop(callback.curves[curve], final) for curve, final in finals.items() if final is not None},
        wall=round(wall),
    )


def summarize(paths: list[str], seeds: list[int], baseline: str) -> list[str]:
    """
    A Markdown table of the runs in ``paths`` (JSON lines of this script) on ``seeds``: per setting and curve, the
    runs without a drop, the final returns at >= 475 and their mean, and the seeds where ``baseline``
    (``"setting:curve"``) ends higher or lower. The first row of a setting and seed wins.
    """
    runs = read_runs(paths)
    base_setting, _, base_curve = baseline.partition(":")
    base = {seed: row["final20"][base_curve] for seed, row in runs.get(base_setting, {}).items()}
    lines = [
        f"| setting | curve | seeds | no drop | final >= {THRESHOLD:g} | final mean | seeds higher / lower than {baseline} |",
        "|---|---|---|---|---|---|---|",
    ]
    for setting, by_seed in runs.items():
        chosen = [seed for seed in seeds if seed in by_seed]
        if not chosen:
            continue
        for curve in by_seed[chosen[0]]["final20"]:
            finals = [by_seed[seed]["final20"][curve] for seed in chosen]
            if any(final is None for final in finals):
                continue
            drops = sum(by_seed[seed]["no_drop"][curve] for seed in chosen)
            passed = sum(final >= THRESHOLD for final in finals)
            paired = [(final, base[seed]) for seed, final in zip(chosen, finals) if seed in base]
            comparison = (
                ""
                if (setting, curve) == (base_setting, base_curve) or not paired
                else (f"{sum(a > b for a, b in paired)} / {sum(a < b for a, b in paired)}")
            )
            mean = sum(finals) / len(finals)
            lines.append(f"| {setting} | {curve} | {len(chosen)} | {drops} | {passed} | {mean:.1f} | {comparison} |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--settings", nargs="+", default=["preset"])
    parser.add_argument("--seeds", type=int, nargs="+", required=True)
    parser.add_argument("--summarize", nargs="+", metavar="FILE", help="print the table of these runs on --seeds instead")
    parser.add_argument("--baseline", default="preset:online", help="setting:curve that --summarize compares with")
    parser.add_argument("--starts", type=float, nargs="+", default=[0.1, 0.25, 0.5])
    parser.add_argument("--steps", type=int, default=50_000)
    args = parser.parse_args()
    if args.summarize:
        print("\n".join(summarize(args.summarize, args.seeds, args.baseline)))
        return
    th.set_num_threads(1)
    for name in args.settings:
        for seed in args.seeds:
            print(json.dumps(run(name, seed, args.steps, args.starts)), flush=True)


if __name__ == "__main__":
    main()
