"""
The table of benchmarks/gym_reduction.py's runs (issue 12's goal: at most 100 rules that keep the held-out return within
5 %), one row per run, and how many runs meet it.

    python benchmarks/summarize_reduction.py benchmarks/results/issue12/reduction_round20_acrobot_*.jsonl
    python benchmarks/summarize_reduction.py FILES --max-rules 100 --tolerance 0.05

Each row: the env, the seed and perturbation draw of the training run, how it was reduced (validation episodes and
tolerance, strategies), the rules before and after, the held-out return before and after (every held-out episode the
run had; the first 20 too where it had more), the change as a fraction of |before| and whether the run meets the goal.
Runs are ordered by env, perturbation draw and seed.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any


def read_runs(paths: list[str]) -> list[dict[str, Any]]:
    """Every JSON line of ``paths`` (gym_reduction.py's output), in order."""
    runs = []
    for path in paths:
        for line in Path(path).read_text().splitlines():
            if line.strip():
                runs.append(json.loads(line))
    return runs


def change(before: float, after: float) -> float:
    """``after`` against ``before`` as a fraction of ``|before|`` (negative: lower)."""
    return (after - before) / abs(before)


def meets_goal(run: dict[str, Any], max_rules: int, tolerance: float) -> bool:
    """At most ``max_rules`` rules, and the held-out return at most ``tolerance`` of ``|before|`` below the unreduced one."""
    return run["rules_after"] <= max_rules and change(run["held_out_before"], run["held_out_after"]) >= -tolerance


def protocol(run: dict[str, Any]) -> str:
    """How the run was reduced: validation episodes and tolerance (runs before it was an option: 5 %), the strategies."""
    parts = [f"{run.get('validation_episodes', 10)} ep. within {100 * run.get('validation_tolerance', 0.05):g} %"]
    parts += [name for name, used in (("prototypes", run.get("path_prototypes")), ("least used", run.get("least_used")),
                                      ("refit", run.get("refit"))) if used]  # fmt: skip
    if run.get("confirm_episodes"):
        parts.append(f"confirmed on {run['confirm_episodes']} ep.")
    return ", ".join(parts)


def summarize(runs: list[dict[str, Any]], max_rules: int = 100, tolerance: float = 0.05) -> list[str]:
    """The table's lines, then one line per env: the runs that meet the goal."""
    ordered = sorted(runs, key=lambda r: (r["env"], r.get("perturb_seed", 0) if r.get("perturb") else 0, r["seed"]))
    lines = [
        "| env | seed | draw | reduction | rules | held-out before -> after | change | first 20: before -> after | goal |",
        "|---|---:|---:|---|---|---|---:|---|---|",
    ]
    for run in ordered:
        draw = run.get("perturb_seed", 0) if run.get("perturb") else "plain"
        first = f"{run['return_before']:.2f} -> {run['return_after']:.2f}" if run["held_out_episodes"] > 20 else ""
        lines.append(
            f"| {run['env']} | {run['seed']} | {draw} | {protocol(run)} | {run['rules_before']} -> {run['rules_after']} | "
            f"{run['held_out_before']:.2f} -> {run['held_out_after']:.2f} ({run['held_out_episodes']}) | "
            f"{100 * change(run['held_out_before'], run['held_out_after']):+.1f} % | {first} | "
            f"{'met' if meets_goal(run, max_rules, tolerance) else 'missed'} |"
        )
    lines.append("")
    for env in sorted({run["env"] for run in runs}):
        mine = [run for run in runs if run["env"] == env]
        met = sum(meets_goal(run, max_rules, tolerance) for run in mine)
        lines.append(f"{env}: {met} of {len(mine)} runs at most {max_rules} rules within {100 * tolerance:g} %")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("files", nargs="+")
    parser.add_argument("--max-rules", type=int, default=100)
    parser.add_argument("--tolerance", type=float, default=0.05)
    args = parser.parse_args()
    print("\n".join(summarize(read_runs(args.files), args.max_rules, args.tolerance)))


if __name__ == "__main__":
    main()
