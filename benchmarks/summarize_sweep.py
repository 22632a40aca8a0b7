"""Summarise the JSON lines of ``cartpole_sweep.py`` (or ``sweep.py``) runs: per setting, the seeds at or above a
threshold, the mean final return, and how many seeds end higher or lower than a baseline setting on the same seeds.

Example (issue 12, tenth round)::

    python benchmarks/summarize_sweep.py benchmarks/results/issue12/cartpole_round9_averaging_tuning_seeds106-139.jsonl \
        benchmarks/results/issue12/cartpole_round10_averaging_tuning_seeds106-139.jsonl \
        --seeds 106-139 --baseline defaults+avg0.5 --threshold 475

A setting that appears in several files keeps its first row per seed (files in the order given). A row's setting is its
``setting`` (``cartpole_sweep.py``) or ``candidate`` (``sweep.py``), its return ``final20`` (both) or else ``final``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def parse_seeds(spec: str) -> list[int]:
    """``"106-139"`` or ``"0,1,2"`` (or a mix, ``"0-4,140-159"``) as a list of seeds."""
    seeds: list[int] = []
    for part in spec.split(","):
        low, _, high = part.partition("-")
        seeds.extend(range(int(low), int(high or low) + 1))
    return seeds


def load_finals(paths: list[Path], env: str | None = None) -> dict[str, dict[int, float]]:
    """
    The final return per setting and seed; the first row wins where a setting and seed repeat. ``env``: only the rows
    of that env (``sweep.py``'s rows name it), where a file holds several.
    """
    finals: dict[str, dict[int, float]] = {}
    for path in paths:
        for line in path.read_text().splitlines():
            if not line.strip().startswith("{"):
                continue
            row = json.loads(line)
            if env is not None and row.get("env") != env:
                continue
            value = row.get("final20", row.get("final"))
            setting = row.get("setting", row.get("candidate"))  # sweep.py names a row's setting "candidate"
            if setting is not None and "seed" in row and value is not None:
                finals.setdefault(setting, {}).setdefault(int(row["seed"]), float(value))
    return finals


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("files", type=Path, nargs="+")
    parser.add_argument("--seeds", type=parse_seeds, required=True, help='e.g. "106-139" or "0-4,140-159"')
    parser.add_argument("--baseline", default=None, help="the setting the others are compared with, seed by seed")
    parser.add_argument("--threshold", type=float, default=475.0)
    parser.add_argument("--env", default=None, help="only the rows of this env (sweep.py's rows name theirs)")
    args = parser.parse_args()
    finals = load_finals(args.files, args.env)
    baseline = finals.get(args.baseline, {}) if args.baseline else {}
    print(f"| setting | seeds | >= {args.threshold:g} | mean | higher / lower than {args.baseline} |")
    print("|---|---|---|---|---|")
    for setting, by_seed in finals.items():
        seeds = [seed for seed in args.seeds if seed in by_seed]
        if not seeds:
            continue
        values = [by_seed[seed] for seed in seeds]
        passed = sum(value >= args.threshold for value in values)
        paired = [seed for seed in seeds if seed in baseline]
        higher = sum(by_seed[seed] > baseline[seed] for seed in paired)
        lower = sum(by_seed[seed] < baseline[seed] for seed in paired)
        missing = "" if len(seeds) == len(args.seeds) else f" (of {len(args.seeds)})"
        comparison = f"{higher} / {lower}" if paired and setting != args.baseline else ""
        print(f"| {setting} | {len(seeds)}{missing} | {passed} | {sum(values) / len(values):.1f} | {comparison} |")


if __name__ == "__main__":
    main()
