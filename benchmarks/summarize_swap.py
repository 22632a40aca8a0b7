"""
Summaries of interpolation_swap.py files: per interpolation, each seed's held-out return, their mean, and on how many
seeds it answered higher / lower than "as learnt" (the same learnt rules under the interpolation they learnt with).

    python benchmarks/summarize_swap.py \
        benchmarks/results/issue12/interpolation_swap_round15_acrobot_tuning_seeds100-105_100episodes.jsonl

The files must hold one env and one episode count, each seed once.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("files", type=Path, nargs="+")
    parser.add_argument(
        "--pooled", action="store_true",
        help="each file is one run of the same seeds (e.g. run.py --perturb draws): a seed may come once per file, and a "
        "last line pools every (file, seed) pair",
    )  # fmt: skip
    args = parser.parse_args()
    per_file = [[json.loads(line) for line in path.read_text().splitlines() if line.strip()] for path in args.files]
    rows = sorted((row for file_rows in per_file for row in file_rows), key=lambda row: row["seed"])
    for key in ("env", "episodes"):
        if len({row.get(key) for row in rows}) > 1:
            raise SystemExit(f"the files mix {key}s: {sorted({str(row.get(key)) for row in rows})}")
    seeds = [row["seed"] for row in rows]
    groups = [[row["seed"] for row in file_rows] for file_rows in per_file] if args.pooled else [seeds]
    if any(len(set(group)) < len(group) for group in groups):
        raise SystemExit(f"a seed appears more than once{' in a file' if args.pooled else ' (see --pooled)'}: {sorted(seeds)}")
    learnt = np.array([row["returns"]["as learnt"]["held_out"] for row in rows])
    names = [name for name in rows[0]["returns"] if all(name in row["returns"] for row in rows)]
    if args.pooled:
        print(
            f"{rows[0]['env']}, {len(rows)} (file, seed) pairs from {len(args.files)} files; "
            f"as learnt: mean {learnt.mean():.2f}"
        )
        for name in (name for name in names if name != "as learnt"):
            gain = np.array([row["returns"][name]["held_out"] for row in rows]) - learnt
            print(
                f"| {name} | mean {(learnt + gain).mean():.2f} | "
                f"higher / lower {int((gain > 0).sum())} / {int((gain < 0).sum())} "
                f"| gain median {np.median(gain):.2f}, smallest {gain.min():.2f}, largest {gain.max():.2f} |"
            )
        return
    print(f"{rows[0]['env']}, seeds {', '.join(str(row['seed']) for row in rows)}")
    for name in names:
        values = np.array([row["returns"][name]["held_out"] for row in rows])
        print(
            f"| {name} | {', '.join(f'{v:.2f}' for v in values)} | {values.mean():.2f} | "
            f"{int((values > learnt).sum())} / {int((values < learnt).sum())} |"
        )


if __name__ == "__main__":
    main()
