"""
Summaries of interpolation_swap.py files: per interpolation, each seed's held-out return, their mean, and on how many
seeds it answered higher / lower than "as learnt" (the same learnt rules under the interpolation they learnt with).

    cd benchmarks/results/issue12 && python ../../summarize_swap.py interpolation_swap_round15_acrobot_tuning_*.jsonl
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("files", type=Path, nargs="+")
    args = parser.parse_args()
    rows = sorted((json.loads(line) for path in args.files for line in path.read_text().splitlines() if line.strip()),
                  key=lambda row: row["seed"])  # fmt: skip
    names = [name for name in rows[0]["returns"] if all(name in row["returns"] for row in rows)]
    print(f"{rows[0]['env']}, seeds {', '.join(str(row['seed']) for row in rows)}")
    learnt = np.array([row["returns"]["as learnt"]["held_out"] for row in rows])
    for name in names:
        values = np.array([row["returns"][name]["held_out"] for row in rows])
        print(
            f"| {name} | {', '.join(f'{v:.2f}' for v in values)} | {values.mean():.2f} | "
            f"{int((values > learnt).sum())} / {int((values < learnt).sum())} |"
        )


if __name__ == "__main__":
    main()
