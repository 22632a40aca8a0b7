"""
Reduction of constructed rule bases (issue 13): runs of ``sb3_friq.frirl.run_reference`` (the FRIRL loop) on the
reference's tasks; each converged rule base is reduced with ``sb3_friq.reduction``'s default strategies, every candidate
validated by a greedy episode from the task's start that must still succeed (1000 steps balanced, or the goal reached)
with a return at most 5 % below the unreduced one. A converged rule base whose own greedy episode does not succeed
(the FRIRL loop executes actions chosen before each update) is reported as such and not reduced.

    python benchmarks/frirl_reduction.py
"""

from __future__ import annotations

import json
import sys
import warnings
from datetime import date
from pathlib import Path
from typing import Any

import torch as th

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cartpole import machine  # the machine line of every benchmark

from sb3_friq.frirl import run_reference, task_settings
from sb3_friq.reduction import GreedyValidator, reduce_rule_base
from sb3_friq.wrappers import ExactRewardInfo

RESULTS = Path(__file__).resolve().parent / "results"
RUNS: list[tuple[str, dict[str, float]]] = [
    ("cartpole", dict(x0=0.825)), ("cartpole", dict(x0=1.0)), ("mountaincar", dict(alpha=0.45)),
    ("mountaincar", dict(alpha=0.5)), ("mountaincar", dict(alpha=0.55)), ("acrobot", dict(alpha=0.45)),
    ("acrobot", dict(alpha=0.5)), ("acrobot", dict(alpha=0.55)),
]  # fmt: skip


def reduce_run(task: str, perturbation: dict[str, float]) -> dict[str, Any]:
    result = run_reference(task, max_steps=150_000 if task == "cartpole" else None, **perturbation)
    row: dict[str, Any] = dict(task=task, **perturbation, converged=result["converged"], episodes=result["episodes"])
    row["rules_before"] = result["rules"]
    if not result["converged"]:
        return row
    x0 = perturbation.get("x0", 1.0)
    validator = GreedyValidator(
        lambda: ExactRewardInfo(task_settings(task, x0=x0)["env"]), episodes=1, success="both", reward_tolerance=0.05,
        relative_tolerance=True, max_steps=1000,
    )  # fmt: skip
    if not validator(result["model"].policy):
        # The FRIRL loop executes actions chosen before each update, so the final rule base's own greedy episode can
        # differ from the converged ones: then there is nothing to reduce within.
        row.update(still_solving=False, rules_after="(greedy episode of the unreduced rule base fails)")
        return row
    report = reduce_rule_base(result["model"], validator)
    row.update(
        rules_after=report.rules_after, reference_return=validator.reference_reward, seconds=round(report.seconds, 2),
        still_solving=bool(validator(result["model"].policy)),
    )  # fmt: skip
    return row


def main() -> None:
    th.set_num_threads(1)
    warnings.filterwarnings("ignore", category=UserWarning)
    rows = []
    for task, perturbation in RUNS:
        row = reduce_run(task, perturbation)
        rows.append(row)
        print(row, flush=True)
    header = f"`python benchmarks/frirl_reduction.py` on {date.today()}, {machine()}."
    columns = ["task", "x0", "alpha", "converged", "episodes", "rules_before", "rules_after", "reference_return",
               "still_solving", "seconds"]  # fmt: skip
    lines = ["# Reduction of FRIRL rule bases (issue 13)", "", header, "", "| " + " | ".join(columns) + " |"]
    lines += ["|" + "---|" * len(columns)] + ["| " + " | ".join(str(r.get(c, "")) for c in columns) + " |" for r in rows]
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "frirl_reduction.md").write_text("\n".join(lines) + "\n")
    (RESULTS / "frirl_reduction.json").write_text(json.dumps(dict(command=header, rows=rows), indent=1, default=str) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
