"""
Two reductions of the same trained models compared episode by episode (issue 12): the reduced controllers' held-out
returns of benchmarks/gym_reduction.py runs with ``--episode-returns`` (e.g. replayed with ``--rules-from``), paired by
seed and perturbation draw and, within a seed, by held-out reset seed.

    python benchmarks/compare_controllers.py A.jsonl B.jsonl

Per seed: the rules of each, the mean of B's return minus A's over the held-out episodes, with its standard error, as
a fraction of the unreduced return's ``|mean|`` (the same in both: the same training). Over the seeds: the mean of the
per-seed differences and the standard error of that mean (between seeds), and how many seeds B is higher on.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np


def read_runs(path: str) -> dict[tuple[str, int, float, int], dict[str, Any]]:
    """The runs of ``path`` by (env, seed, perturb, perturb_seed); each must hold its episode returns."""
    runs = {}
    for line in Path(path).read_text().splitlines():
        if not line.strip():
            continue
        run = json.loads(line)
        if "held_out_returns_after" not in run:
            raise ValueError(f"{path}: a run without episode returns (run gym_reduction.py with --episode-returns)")
        runs[(run["env"], run["seed"], run.get("perturb", 0.0), run.get("perturb_seed", 0))] = run
    return runs


def compare(first: dict[tuple, dict[str, Any]], second: dict[tuple, dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per training run in both (the same unreduced returns in both, checked), in key order."""
    rows = []
    for key in sorted(set(first) & set(second)):
        a, b = first[key], second[key]
        if a["held_out_returns_before"] != b["held_out_returns_before"]:
            raise ValueError(f"{key}: the unreduced returns differ, so these are not the same trained model")
        scale = abs(float(np.mean(a["held_out_returns_before"])))
        differences = np.asarray(b["held_out_returns_after"]) - np.asarray(a["held_out_returns_after"])
        row = dict(env=key[0], seed=key[1], perturb_seed=key[3] if key[2] else None, rules_a=a["rules_after"],
                   rules_b=b["rules_after"], difference=float(differences.mean()) / scale,
                   standard_error=float(differences.std(ddof=1) / np.sqrt(len(differences))) / scale)  # fmt: skip
        rows.append(row)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("first", help="A: gym_reduction.py runs with --episode-returns")
    parser.add_argument("second", help="B: the same trained models reduced another way")
    args = parser.parse_args()
    rows = compare(read_runs(args.first), read_runs(args.second))
    print("| env | seed | draw | rules A | rules B | B - A | standard error |")
    print("|---|---:|---|---:|---:|---:|---:|")
    for row in rows:
        draw = "plain" if row["perturb_seed"] is None else row["perturb_seed"]
        print(
            f"| {row['env']} | {row['seed']} | {draw} | {row['rules_a']} | {row['rules_b']} | "
            f"{100 * row['difference']:+.1f} % | {100 * row['standard_error']:.1f} % |"
        )
    differences = np.array([row["difference"] for row in rows])
    if len(differences) >= 2:
        error = differences.std(ddof=1) / np.sqrt(len(differences))
        higher = int((differences > 0).sum())
        print(
            f"\nOver {len(rows)} runs: B - A {100 * differences.mean():+.2f} % (standard error {100 * error:.2f} %), "
            f"B higher on {higher}"
        )


if __name__ == "__main__":
    main()
