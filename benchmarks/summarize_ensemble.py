"""
Ensembles over small perturbations (issue 12): several ``benchmarks/run.py`` output folders of the same FRIQ entries
and seeds, each run once as it is and once per ``--perturb`` draw. Per environment, one row per folder (its seeds'
final evaluations, their mean, whether it meets the issue's goal), then the spread that the perturbations alone cause:
per seed, the range of its finals over the folders.

    python benchmarks/run.py --algos friq --envs Acrobot-v1 --out /tmp/plain
    python benchmarks/run.py --algos friq --envs Acrobot-v1 --perturb 1e-6 --perturb-seed 1 --out /tmp/p1
    python benchmarks/summarize_ensemble.py /tmp/plain /tmp/p1
    python benchmarks/summarize_ensemble.py /tmp/cand_plain /tmp/cand_p1 --against /tmp/plain /tmp/p1   # paired

With ``--against``, each seed-run of the folders given first (a candidate) is paired with the run of the same seed and
the same draw (``--perturb``/``--perturb-seed``, or none) among the ``--against`` folders (the baseline), and the
differences are summarised.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from run import GOALS


def goal_met(env_id: str, finals: np.ndarray) -> bool:
    """Whether one folder's finals (one per seed) meet the issue's goal for ``env_id``."""
    kind, threshold, *rest = GOALS[env_id]
    if kind == "mean":
        return bool(finals.mean() >= threshold)
    if kind == "every":
        return bool((finals >= threshold).all())
    return bool((finals >= threshold).sum() >= rest[0])


def label(protocol: dict[str, Any]) -> str:
    if not protocol.get("perturb"):
        return "as it is"
    return f"perturb {protocol['perturb']:g}, draw {protocol['perturb_seed']}"


def draw_of(protocol: dict[str, Any]) -> tuple[float, int]:
    """A folder's draw: ``(perturb, perturb_seed)``, ``(0.0, 0)`` for a run as it is."""
    return (float(protocol["perturb"]), int(protocol["perturb_seed"])) if protocol.get("perturb") else (0.0, 0)


#: The protocol's keys that paired runs must share (the draw is paired on, the FRIQ settings are what differs).
SHARED_PROTOCOL = ("evals", "episodes", "budget_scale")

Finals = dict[tuple[tuple[float, int], int], float]


def read_runs(folders: list[Path], env_id: str) -> list[tuple[Path, dict[str, Any], list[dict[str, Any]]]]:
    """
    ``(folder, protocol, FRIQ's rows)`` of each folder that ran ``env_id``, each file read once. Folders of one draw
    that hold other seeds (one run split over processes: ``--seeds 3 --first-seed 0`` and ``--seeds 2 --first-seed 3``)
    become one entry, named ``first+second``; one seed in two of them is refused.
    """
    runs: list[tuple[Path, dict[str, Any], list[dict[str, Any]]]] = []
    for folder in folders:
        path = folder / f"{env_id}.json"
        if not path.exists():
            continue
        data = json.loads(path.read_text())
        protocol, rows = data.get("protocol", {}), [row for row in data["rows"] if row["algo"] == "friq"]
        same = next((i for i, (_, other, _) in enumerate(runs) if draw_of(other) == draw_of(protocol)), None)
        if same is None:
            runs.append((folder, protocol, rows))
            continue
        earlier, other, earlier_rows = runs[same]
        if {row["seed"] for row in rows} & {row["seed"] for row in earlier_rows}:
            raise SystemExit(f"{folder} and {earlier} hold the same draw {draw_of(protocol)} of {env_id}: pass one of them")
        if any(protocol.get(key) != other.get(key) for key in SHARED_PROTOCOL):
            raise SystemExit(f"{folder} and {earlier} hold one draw of {env_id} under other protocols: no comparison")
        runs[same] = (earlier.with_name(f"{earlier.name}+{folder.name}"), other, earlier_rows + rows)
    return runs


def finals_by_draw(
    runs: list[tuple[Path, dict[str, Any], list[dict[str, Any]]]], env_id: str
) -> tuple[Finals, dict[str, Any]]:
    """
    ``{(draw, seed): final}`` of :func:`read_runs`' runs, and the protocol keys they share (:data:`SHARED_PROTOCOL`).
    Two folders of one draw, a seed twice in a file, and folders of other protocols are refused.
    """
    finals: Finals = {}
    seen: dict[tuple[float, int], Path] = {}
    shared: dict[str, Any] = {}
    for folder, protocol, rows in runs:
        draw = draw_of(protocol)
        if draw in seen:
            raise SystemExit(f"{folder} and {seen[draw]} hold the same draw {draw} of {env_id}: pass one of them")
        seen[draw] = folder
        for key in SHARED_PROTOCOL:
            if key in protocol and shared.setdefault(key, protocol[key]) != protocol[key]:
                raise SystemExit(f"{folder}: {env_id} has {key} {protocol[key]}, other folders {shared[key]}: no comparison")
        seeds = [row["seed"] for row in rows]
        if len(seeds) != len(set(seeds)):
            raise SystemExit(f"{folder}: {env_id} holds a seed more than once")
        finals.update({(draw, row["seed"]): row["final_mean"] for row in rows})
    return finals, shared


def standard_error(values: np.ndarray) -> float:
    return float(values.std(ddof=1) / np.sqrt(len(values))) if len(values) > 1 else float("nan")


def paired_summary(candidate: Finals, baseline: Finals, without_below: float | None = None) -> str | None:
    """
    The candidate's seed-runs against the baseline's of the same seed and draw, or ``None`` if none pair up: the mean
    difference, its standard error over the pairs and over the seeds' mean differences (the draws of one seed are not
    independent), the counts higher / lower, the worst paired seed-runs, and with ``without_below`` the same without
    the pairs whose baseline run ended below it (a collapse).
    """
    keys = sorted(candidate.keys() & baseline.keys())
    if not keys:
        return None
    ours, theirs = np.array([candidate[k] for k in keys]), np.array([baseline[k] for k in keys])
    diffs = ours - theirs
    seeds = np.array([seed for _, seed in keys])
    per_seed = np.array([diffs[seeds == seed].mean() for seed in np.unique(seeds)])
    unpaired = len(candidate) - len(keys)
    summary = (
        f"against the --against folders, {len(keys)} seed-runs paired by seed and draw"
        f"{f' ({unpaired} of the candidate unpaired, left out)' if unpaired else ''}: mean {ours.mean():.2f} against "
        f"{theirs.mean():.2f}, difference {diffs.mean():+.2f} (standard error {standard_error(diffs):.2f}; over the "
        f"{len(per_seed)} seeds' mean differences {standard_error(per_seed):.2f}), higher in {int((diffs > 0).sum())}, "
        f"lower in {int((diffs < 0).sum())}, equal in {int((diffs == 0).sum())}; worst paired seed-run "
        f"{ours.min():.2f} against {theirs.min():.2f}"
    )
    if without_below is not None:
        kept = theirs >= without_below
        rest = diffs[kept]
        if not kept.any():
            return summary + f"; every --against run of these pairs ended below {without_below:g}"
        summary += (
            f"; without the {int((~kept).sum())} pairs whose --against run ended below {without_below:g}: difference "
            f"{rest.mean():+.2f} (standard error {standard_error(rest):.2f}), higher in {int((rest > 0).sum())}, "
            f"lower in {int((rest < 0).sum())}"
        )
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folders", type=Path, nargs="+", help="benchmarks/run.py --out folders")
    parser.add_argument(
        "--against", type=Path, nargs="+", default=[], help="a baseline's folders: pair each seed-run with its seed and draw"
    )
    parser.add_argument(
        "--without-below", type=float, default=None, help="with --against: also the pairs whose baseline ended >= this"
    )
    args = parser.parse_args()
    for env_id in GOALS:
        runs = read_runs(args.folders, env_id)
        members = [
            (f"{folder.name} ({label(protocol)})", {row["seed"]: row["final_mean"] for row in rows})
            for folder, protocol, rows in runs
        ]
        if not members:
            continue
        seeds = sorted(set.intersection(*(set(finals) for _, finals in members)))
        if not seeds:
            continue
        print(f"\n{env_id}, seeds {', '.join(map(str, seeds))}; goal {GOALS[env_id]}")
        print("| run | " + " | ".join(f"seed {s}" for s in seeds) + " | mean | goal met |")
        print("|---|" + "---|" * (len(seeds) + 2))
        table = np.array([[finals[s] for s in seeds] for _, finals in members])
        for (name, _), finals in zip(members, table):
            cells = " | ".join(f"{v:.2f}" for v in finals)
            print(f"| {name} | {cells} | {finals.mean():.2f} | {'yes' if goal_met(env_id, finals) else 'no'} |")
        if len(members) > 1:  # each seed's mean over the runs (a paired reading against another setting's row)
            cells = " | ".join(f"{v:.2f}" for v in table.mean(axis=0))
            print(f"| mean over the {len(members)} runs | {cells} | {table.mean():.2f} | |")
        means = table.mean(axis=1)
        ranges = table.max(axis=0) - table.min(axis=0)
        threshold = GOALS[env_id][1]
        spreads = [row["final_std"] for _, _, rows in runs for row in rows if row["seed"] in seeds and "final_std" in row]
        print(
            f"{len(members)} runs of each seed: mean of all {table.mean():.2f}; folder means {means.min():.2f} to "
            f"{means.max():.2f}; goal met by {sum(goal_met(env_id, f) for f in table)} of {len(members)}; per-seed "
            f"range of the finals {', '.join(f'{r:.2f}' for r in ranges)} (median {np.median(ranges):.2f}); "
            f"seeds whose finals all agree: {int((ranges == 0).sum())} of {len(seeds)}; seed-runs below {threshold:g}: "
            f"{int((table < threshold).sum())} of {table.size}; worst {table.min():.2f}"
            + (f"; median standard deviation over a seed-run's final episodes {np.median(spreads):.2f}" if spreads else "")
        )
        if args.against:
            candidate, ours = finals_by_draw(runs, env_id)
            baseline, theirs = finals_by_draw(read_runs(args.against, env_id), env_id)
            if any(ours[key] != theirs[key] for key in ours.keys() & theirs.keys()):
                raise SystemExit(f"{env_id}: the --against folders ran another protocol ({theirs}) than the others ({ours})")
            summary = paired_summary(candidate, baseline, args.without_below)
            print(summary or "no seed-run of the --against folders has the same seed and draw")


if __name__ == "__main__":
    main()
