"""
Issue 12, twenty-second round: an Optuna study of Acrobot-v1's ``friq.yml`` entry, scored on several tuning seeds.

rl_zoo3's ``-optimize`` samples counted cores over the observation bounds (the acrobot's angular velocities are bounded
by +-4 pi and +-9 pi, far wider than the entry's +-6 and +-12) and scores a trial by one run. Here the space is the
entry's neighbourhood (:func:`sample`): the 13^4 grid's counts and velocity bounds, the Shepard power within the window,
alpha and the fraction of ``learn()`` it takes to reach 0, gamma, the replay batch and the n-step return, a small
constant epsilon, a target rule base and the mean over the last quarter. Every other key is the entry's (the
``CosSinToAngle`` wrapper, ``neighbourhood=1``, answers by exact FIVE over every rule, ``q_init=0``, the action factor).

Each trial trains one run per tuning seed (``--seeds``) for the budget of ``benchmarks/run.py`` (100,000 steps) with
``benchmarks/sweep.py``'s protocol: an evaluation every 10,000 steps over 10 deterministic episodes, then 20 at the end,
on an env seeded ``10,000 + seed``. The trial's value is the mean final return over its seeds; after each seed the
running mean is reported, and Optuna's median pruner stops trials that are clearly behind.

    python benchmarks/acrobot_study.py --storage sqlite:///study.db --enqueue-entry        # the entry's point first
    python benchmarks/acrobot_study.py --storage sqlite:///study.db --trials 40 --seeds 100 101 102
    python benchmarks/acrobot_study.py --storage sqlite:///study.db --top 5
    python benchmarks/acrobot_study.py --storage sqlite:///study.db --show 12
    python benchmarks/acrobot_study.py --storage sqlite:///study.db --write-conf 12 --out trial12.yml

``--write-conf`` writes a copy of ``friq.yml`` whose Acrobot-v1 entry is the trial's, for ``benchmarks/sweep.py
--conf-file`` and ``benchmarks/run.py --conf-file``. Several processes may run the second command on one database at
once.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import torch as th
import yaml

from sb3_friq.zoo import DEFAULT_CONF_FILE

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cartpole_study import load
from run import ENVS
from sweep import run as sweep_run

ENV_ID = "Acrobot-v1"


def sample(trial: optuna.Trial) -> dict[str, Any]:
    """Draw a trial's values (stored in ``trial.params``); :func:`entry_values` turns them into the yml entry's keys."""
    trial.suggest_float("alpha", 0.2, 1.0, log=True)
    trial.suggest_float("learning_rate_fraction", 0.5, 1.0)
    trial.suggest_float("one_minus_gamma", 0.003, 0.03, log=True)
    trial.suggest_categorical("batch_size", [4, 8, 16, 32])
    trial.suggest_categorical("n_steps", [4, 8, 12, 16])
    trial.suggest_float("epsilon", 0.0, 0.05)
    trial.suggest_categorical("target_update_interval", ["none", "250", "1000"])
    trial.suggest_categorical("averaging_start", ["none", "0.75"])
    trial.suggest_categorical("angle_cores", [11, 13, 15])
    trial.suggest_categorical("velocity_cores", [11, 13, 15])
    trial.suggest_float("velocity1_bound", 4.0, 8.0)
    trial.suggest_float("velocity2_bound", 8.0, 16.0)
    trial.suggest_float("lam", 1.5, 3.0)
    return entry_values(trial.params)


def entry_values(params: dict[str, Any]) -> dict[str, Any]:
    """The yml entry's keys that a trial's values replace, as FRIQ keyword arguments."""
    from stable_baselines3.common.utils import LinearSchedule

    angle = np.linspace(-np.pi, np.pi, int(params["angle_cores"])).tolist()
    velocity = int(params["velocity_cores"])
    bounds = float(params["velocity1_bound"]), float(params["velocity2_bound"])
    interval, averaging = params["target_update_interval"], params["averaging_start"]
    return dict(
        learning_rate=LinearSchedule(float(params["alpha"]), 0.0, float(params["learning_rate_fraction"])),
        gamma=1.0 - float(params["one_minus_gamma"]),
        batch_size=int(params["batch_size"]),
        n_steps=int(params["n_steps"]),
        exploration_initial_eps=float(params["epsilon"]),
        exploration_final_eps=float(params["epsilon"]),
        target_update_interval=None if interval == "none" else int(interval),
        averaging_start=None if averaging == "none" else float(averaging),
        policy_kwargs=dict(
            state_cores=[angle, angle, *(np.linspace(-b, b, velocity).tolist() for b in bounds)],
            lam=float(params["lam"]),
        ),
    )


#: The entry the study started from (``friq.yml`` before the twenty-second round: lin_0.5, gamma 0.99, batches of 8,
#: 8-step returns, no exploration, no target rule base, no averaging, 13^4 cores over +-pi, +-6, +-12, lam 2).
ENTRY_POINT: dict[str, Any] = dict(
    alpha=0.5,
    learning_rate_fraction=1.0,
    one_minus_gamma=0.01,
    batch_size=8,
    n_steps=8,
    epsilon=0.0,
    target_update_interval="none",
    averaging_start="none",
    angle_cores=13,
    velocity_cores=13,
    velocity1_bound=6.0,
    velocity2_bound=12.0,
    lam=2.0,
)


def run(values: dict[str, Any], seed: int, conf_file: Path = DEFAULT_CONF_FILE) -> dict[str, Any]:
    """One run of the entry with ``values`` over its keys (``policy_kwargs`` merged), ``benchmarks/sweep.py``'s protocol."""
    return sweep_run(ENV_ID, "yml", seed, ENVS[ENV_ID]["budget"], conf_file, **values)


def objective(trial: optuna.Trial, seeds: list[int]) -> float:
    values = sample(trial)
    runs = []
    for step, seed in enumerate(seeds):
        runs.append(run(values, seed))
        trial.set_user_attr("runs", runs)
        trial.report(float(np.mean([r["final20"] for r in runs])), step)
        if trial.should_prune():
            raise optuna.TrialPruned()
    return float(np.mean([r["final20"] for r in runs]))


def top(study: optuna.Study, k: int) -> list[str]:
    """A Markdown table of the ``k`` best complete trials."""
    done = sorted((t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE), key=lambda t: -t.value)
    lines = ["| trial | mean final | finals | rules | wall s (mean) |", "|---|---|---|---|---|"]
    for t in done[:k]:
        runs = t.user_attrs["runs"]
        finals = ", ".join(f"{r['final20']:.2f}" for r in runs)
        wall = np.mean([r["wall"] for r in runs])
        lines.append(f"| {t.number} | {t.value:.2f} | {finals} | {runs[0]['rules']} | {wall:.0f} |")
    return lines


def yml_entry(values: dict[str, Any], conf_file: Path = DEFAULT_CONF_FILE) -> dict[str, Any]:
    """The yml entry with a trial's values put over it (``policy_kwargs`` as the entry's string, merged)."""
    with open(conf_file) as file:
        entry = dict(yaml.safe_load(file)[ENV_ID])
    values = dict(values)
    schedule = values.pop("learning_rate")
    alpha, fraction = float(schedule.start), float(schedule.end_fraction)
    entry["learning_rate"] = f"lin_{alpha!r}"
    entry.pop("learning_rate_fraction", None)
    if fraction != 1.0:
        entry["learning_rate_fraction"] = fraction
    extra = values.pop("policy_kwargs")
    text = entry["policy_kwargs"].strip()
    entry["policy_kwargs"] = _merge_policy_kwargs(text, extra)
    entry.update({key: value for key, value in values.items() if value is not None})
    for key in ("target_update_interval", "averaging_start"):
        if values.get(key) is None:
            entry.pop(key, None)
    return entry


def _merge_policy_kwargs(text: str, extra: dict[str, Any]) -> str:
    """The entry's ``policy_kwargs`` string with ``extra``'s keys replaced (evaluated as the zoo reads it)."""
    from sb3_friq.zoo import policy_kwargs_namespace

    merged = {**eval(text, policy_kwargs_namespace()), **extra}  # the package's own yml, as sb3_friq.zoo reads it
    return repr(merged).replace("'", '"')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--storage", required=True, help="Optuna storage URL, e.g. sqlite:///study.db")
    parser.add_argument("--study-name", default="friq_acrobot")
    parser.add_argument("--seeds", type=int, nargs="+", default=[100, 101, 102])
    parser.add_argument("--trials", type=int, default=0, help="trials this process runs")
    parser.add_argument("--enqueue-entry", action="store_true", help="enqueue the friq.yml entry's point")
    parser.add_argument("--top", type=int, default=0, help="print the best TOP complete trials")
    parser.add_argument("--show", type=int, help="print this trial's values and the keys they replace")
    parser.add_argument("--write-conf", type=int, metavar="N", help="write friq.yml with trial N's Acrobot-v1 entry to --out")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    if args.write_conf is not None and args.out is None:
        parser.error("--write-conf needs --out")
    study = load(args.storage, args.study_name)
    if args.enqueue_entry:
        study.enqueue_trial(ENTRY_POINT)
    if args.trials:
        th.set_num_threads(1)
        optuna.logging.set_verbosity(optuna.logging.WARNING)

        def report(_: optuna.Study, trial: optuna.trial.FrozenTrial) -> None:
            row = dict(number=trial.number, state=trial.state.name, value=trial.value, params=trial.params)
            print(json.dumps(row), flush=True)

        study.optimize(lambda trial: objective(trial, args.seeds), n_trials=args.trials, callbacks=[report])
    if args.top:
        print("\n".join(top(study, args.top)))
    if args.show is not None:
        trial = study.trials[args.show]
        print(json.dumps(trial.params, indent=1))
        print(entry_values(trial.params))
    if args.write_conf is not None:
        with open(DEFAULT_CONF_FILE) as file:
            conf = yaml.safe_load(file)
        conf[ENV_ID] = yml_entry(entry_values(study.trials[args.write_conf].params))
        args.out.write_text(yaml.safe_dump(conf, sort_keys=False))


if __name__ == "__main__":
    main()
