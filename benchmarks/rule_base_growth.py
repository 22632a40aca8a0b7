"""
Construction ensembles (issue 13): the authors' three FRIRL tasks (``sb3_friq.frirl``), each run with small neutral
perturbations (cart-pole: the start x0 in 0.8 .. 1.2, the published 1.0 among them; mountain car and acrobot: alpha in
0.45 .. 0.55, the published 0.5 among them), 17 runs per task and loop, in both loops: ``construction="reference"``
(the FRIRL loop) and ``construction="sb3"`` (SB3's loop), with the reference's settings otherwise. First success and
convergence are reported apart, as quartiles, with the C port's published runs beside them.

    python benchmarks/rule_base_growth.py            # both loops, 3 tasks x 17 runs (about 40 min on 2 cores)
    python benchmarks/rule_base_growth.py --quick    # mountain car only, 5 runs per loop

Cart-pole runs stop after 150,000 env steps (the reference's own perturbed runs reach their first 1000-step episode
within that in 33 of 34 cases); the others after the reference's 1000 episodes.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
import warnings
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cartpole import machine  # the machine line of every benchmark

RESULTS = Path(__file__).resolve().parent / "results"
X0 = [0.8, 0.825, 0.85, 0.875, 0.9, 0.925, 0.95, 0.975, 1.0, 1.025, 1.05, 1.075, 1.1, 1.125, 1.15, 1.175, 1.2]
ALPHA = [round(0.45 + 0.1 * i / 16, 6) for i in range(17)]
CARTPOLE_STEPS = 150_000
# The C port's runs (FRIRL_REFERENCE.md): (converged episodes or None, steps, rules), first 1000-step episode.
C_PORT_CARTPOLE_X0 = {
    0.8: (50, 12544, 149, 49), 0.825: (581, 142456, 561, 359), 0.85: (None, None, 558, 447), 0.875: (None, None, 596, 36),
    0.9: (968, 275364, 560, 103), 0.925: (None, None, 542, 595), 0.95: (167, 50696, 348, 160),
    0.975: (None, None, 603, 370), 1.0: (58, 33002, 182, 22), 1.025: (None, None, 619, 560), 1.05: (82, 28235, 296, 34),
    1.075: (None, None, 580, 312), 1.1: (None, None, 588, 832), 1.125: (752, 177722, 540, 194),
    1.15: (None, None, 573, 253), 1.175: (None, None, 588, 284), 1.2: (None, None, 587, 314),
}  # fmt: skip
C_PORT_ALPHA = {
    "mountaincar": {0.45: (28, 101), 0.48: (41, 109), 0.49: (29, 102), 0.5: (29, 110), 0.51: (24, 113), 0.52: (76, 104),
                    0.55: (46, 121)},
    "acrobot": {0.45: (367, 483), 0.48: (102, 327), 0.49: (159, 419), 0.5: (110, 367), 0.51: (89, 353), 0.52: (None, 461),
                0.55: (184, 426)},
}  # fmt: skip


def one_run(job: tuple[str, str, str, float]) -> dict[str, Any]:
    """One construction run (in a worker process)."""
    th.set_num_threads(1)
    warnings.filterwarnings("ignore", category=UserWarning)
    from sb3_friq.frirl import run_reference

    task, loop, name, value = job
    extra: dict[str, Any] = {"x0": value} if name == "x0" else {"alpha": value}
    result = run_reference(task, construction=loop, max_steps=CARTPOLE_STEPS if task == "cartpole" else None, **extra)
    row = {k: v for k, v in result.items() if k not in ("model", "history")}
    row.update(loop=loop, perturbation=name, value=value)
    print(row, flush=True)
    return row


def quartiles(values: list[float]) -> str:
    if not values:
        return "-"
    q1, q2, q3 = np.percentile(values, [25, 50, 75])
    return f"{q1:.0f} / {q2:.0f} / {q3:.0f}"


def summary(rows: list[dict[str, Any]]) -> list[str]:
    lines = [
        "| task | loop | runs | converged | episodes / steps / rules at convergence (quartiles of the converged) | "
        "first success: runs | first success episode / steps / rules (quartiles) | steps/s (median) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for task in ("cartpole", "mountaincar", "acrobot"):
        for loop in ("reference", "sb3"):
            group = [r for r in rows if r["task"] == task and r["loop"] == loop]
            if not group:
                continue
            done = [r for r in group if r["converged"]]
            first = [r for r in group if r["first_success_episode"] is not None]
            lines.append(
                f"| {task} | {loop} | {len(group)} | {len(done)} | "
                f"{quartiles([r['episodes'] for r in done])}; {quartiles([r['steps'] for r in done])}; "
                f"{quartiles([r['rules'] for r in done])} | {len(first)} | "
                f"{quartiles([r['first_success_episode'] for r in first])}; "
                f"{quartiles([r['first_success_steps'] for r in first])}; "
                f"{quartiles([r['first_success_rules'] for r in first])} | "
                f"{np.median([r['steps_per_s'] for r in group]):.0f} |"
            )
    return lines


def per_run(rows: list[dict[str, Any]]) -> list[str]:
    lines = [
        "| task | perturbation | loop | converged: episodes / steps / rules | first success: episode / steps / rules | "
        "C port |",
        "|---|---|---|---|---|---|",
    ]
    for r in sorted(rows, key=lambda r: (r["task"], r["value"], r["loop"])):
        if r["task"] == "cartpole":
            c = C_PORT_CARTPOLE_X0.get(r["value"])
            c_port = "-" if c is None else (f"{c[0]} / {c[1]} / {c[2]}" if c[0] else f"no ({c[2]})") + f"; first {c[3]}"
        else:
            c = C_PORT_ALPHA[r["task"]].get(r["value"])
            c_port = "-" if c is None else (f"{c[0]} episodes, {c[1]} rules" if c[0] else f"no ({c[1]} rules)")
        converged = f"{r['episodes']} / {r['steps']} / {r['rules']}" if r["converged"] else f"no ({r['rules']} rules)"
        first = (
            f"{r['first_success_episode']} / {r['first_success_steps']} / {r['first_success_rules']}"
            if r["first_success_episode"] is not None
            else "none"
        )
        lines.append(f"| {r['task']} | {r['perturbation']} {r['value']:g} | {r['loop']} | {converged} | {first} | {c_port} |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="mountain car only, 5 runs per loop")
    parser.add_argument("--workers", type=int, default=2, help="processes (one core each)")
    args = parser.parse_args()
    jobs: list[tuple[str, str, str, float]] = []
    for loop in ("reference", "sb3"):
        if args.quick:
            jobs += [("mountaincar", loop, "alpha", a) for a in (0.45, 0.48, 0.5, 0.52, 0.55)]
            continue
        jobs += [("cartpole", loop, "x0", x) for x in X0]
        jobs += [(task, loop, "alpha", a) for task in ("mountaincar", "acrobot") for a in ALPHA]
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        rows = pool.map(one_run, jobs, chunksize=1)
    header = f"`python benchmarks/rule_base_growth.py{' --quick' if args.quick else ''}` on {date.today()}, {machine()}."
    report = ["# Construction ensembles (issue 13)", "", header, "", *summary(rows), "", *per_run(rows), ""]
    RESULTS.mkdir(exist_ok=True)
    name = "rule_base_growth_quick" if args.quick else "rule_base_growth"
    (RESULTS / f"{name}.md").write_text("\n".join(report) + "\n")
    (RESULTS / f"{name}.json").write_text(json.dumps(dict(command=header, runs=rows), indent=1, default=str) + "\n")
    print("\n".join(report))


if __name__ == "__main__":
    main()
