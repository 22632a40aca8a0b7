"""
The trials of an ``-optimize`` study (issue 12): ``python -m sb3_friq.zoo train --algo friq --env <id> -optimize``
stores them in an Optuna database. This prints the study's best trials with their settings and writes, per trial, a
copy of the FRIQ hyperparameter file whose entry for the env is the one that trial trained with (the entry with the
trial's values put over it, as rl_zoo3 does), so that ``benchmarks/run.py --conf-file`` can run it on other seeds.

    python -m sb3_friq.zoo train --algo friq --env Pendulum-v1 -optimize --n-trials 100 --seed 100 -f /tmp/study
    python benchmarks/study_trials.py --storage sqlite:////tmp/study/friq_optuna.db --env Pendulum-v1 --top 5 \\
        --write-conf /tmp/study/conf
    python benchmarks/run.py --algos friq --envs Pendulum-v1 --conf-file /tmp/study/conf/trial12.yml --out /tmp/t12

``--enqueue key=value ...`` adds a trial with these sampled values to the study (created if missing, as rl_zoo3
creates it), which the next worker runs first: e.g. the point of the sampler's space nearest to a ``friq.yml`` entry,
so that the study's search starts from it (Optuna's ``enqueue_trial``). Values not given are drawn as usual.

    python benchmarks/study_trials.py --storage sqlite:////tmp/study/friq_optuna.db --env Pendulum-v1 \\
        --enqueue alpha=0.5 alpha_schedule=linear one_minus_gamma=0.02 replay=true batch_size=32 n_steps=3

An rl_zoo3 trial trains one unseeded model on the ``--seed`` env and scores it by its last evaluation: a noisy score
of one run, which is why the best trials are re-run on other seeds before anything is adopted.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import optuna
import yaml

from sb3_friq.zoo import DEFAULT_CONF_FILE, FRIQSampler, _yml_entry, read_hyperparams

#: The sampled values shown in the table (in this order); the rest are in the written files.
SHOWN = (
    "alpha",
    "alpha_schedule",
    "one_minus_gamma",
    "exploration_initial_eps",
    "exploration_final_eps",
    "q_init",
    "cores",
    "lam_factor",
    "replay",
    "batch_size",
    "n_steps",
    "action_factor",
    "action_cores",
    "averaging_start",
    "neighbourhood",
    "window_cores",
    "window_lam",
    "target_update_interval",
)


def enqueue(storage: str, name: str, settings: list[str]) -> dict[str, Any]:
    """
    Add a waiting trial with the sampled values ``settings`` (``key=value``, values read as YAML) to the study.

    :param storage: the study's database URL
    :param name: the study's name (created if missing, to be maximised as rl_zoo3 creates it)
    :param settings: ``key=value`` strings, each key one of :class:`~sb3_friq.zoo.FRIQSampler`'s sampled names
    :return: the enqueued values
    """
    known = set(SHOWN) | {"exploration_fraction"}
    params: dict[str, Any] = {}
    for setting in settings:
        key, _, value = setting.partition("=")
        if key not in known or not value:
            raise SystemExit(f"--enqueue: {setting!r} is not key=value with a key of FRIQSampler ({', '.join(sorted(known))})")
        params[key] = yaml.safe_load(value)
        # The sampler's categorical choices are strings ("none", "500", "0.5"); a number given for one is meant as it.
        if key in ("target_update_interval", "averaging_start", "neighbourhood") and not isinstance(params[key], str):
            params[key] = str(params[key])
    study = optuna.create_study(study_name=name, storage=storage, load_if_exists=True, direction="maximize")
    study.enqueue_trial(params)
    return params


def trial_entry(sampler: FRIQSampler, entry: dict[str, Any], params: dict[str, Any]) -> dict[str, Any]:
    """The env's hyperparameter entry as a trial with ``params`` trained with it (the sampled values over ``entry``)."""
    return {**entry, **sampler.convert_for_rl_zoo3(params)}


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return "" if value is None else str(value)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--storage", required=True, help="the study's database, e.g. sqlite:///logs/friq_optuna.db")
    parser.add_argument("--env", required=True, help="the env the study tuned")
    parser.add_argument("--study-name", default=None, help="default friq_<env> (python -m sb3_friq.zoo's default)")
    parser.add_argument("--conf-file", type=Path, default=DEFAULT_CONF_FILE, help="the file the study ran with")
    parser.add_argument("--top", type=int, default=5, help="how many of the best complete trials to show and write")
    parser.add_argument("--write-conf", type=Path, default=None, help="folder for trial<N>.yml, one per trial shown")
    parser.add_argument("--enqueue", nargs="+", metavar="KEY=VALUE", help="add a trial with these sampled values")
    args = parser.parse_args(argv)
    if args.top < 1:
        raise SystemExit(f"--top must be >= 1, got {args.top}")
    name = args.study_name or f"friq_{args.env.replace('/', '-')}"
    if args.enqueue:
        print(f"enqueued in {name}: {enqueue(args.storage, name, args.enqueue)}")
        return
    try:
        study = optuna.load_study(study_name=name, storage=args.storage)
    except KeyError as error:
        raise SystemExit(f"no study named {name!r} in {args.storage}") from error
    states = [trial.state for trial in study.trials]
    complete = sorted(
        (trial for trial in study.trials if trial.state == optuna.trial.TrialState.COMPLETE), key=lambda trial: -trial.value
    )
    counts = ", ".join(f"{state.name.lower()} {states.count(state)}" for state in optuna.trial.TrialState if state in states)
    print(f"study {name}: {len(study.trials)} trials ({counts})")
    if not complete:
        raise SystemExit("no complete trial")
    entry = _yml_entry(args.conf_file, args.env)
    wrapper_class = read_hyperparams(args.conf_file, args.env)["wrapper_class"]
    sampler = FRIQSampler(args.env, entry.get("env_kwargs"), wrapper_class=wrapper_class)
    best = complete[: args.top]
    print("| trial | value | s | " + " | ".join(SHOWN) + " |")
    print("|---" * (len(SHOWN) + 3) + "|")
    for trial in best:
        seconds = (trial.datetime_complete - trial.datetime_start).total_seconds()
        cells = [_cell(trial.params.get(key)) for key in SHOWN]
        print(f"| {trial.number} | {trial.value:.2f} | {seconds:.0f} | " + " | ".join(cells) + " |")
    if args.write_conf is not None:
        args.write_conf.mkdir(parents=True, exist_ok=True)
        table = yaml.safe_load(args.conf_file.read_text())
        for trial in best:
            table[args.env] = trial_entry(sampler, entry, trial.params)
            path = args.write_conf / f"trial{trial.number}.yml"
            header = (
                f"# {args.conf_file.name}, {args.env} as trial {trial.number} of {name} ran it (value {trial.value:.2f})\n"
            )
            path.write_text(header + yaml.safe_dump(table, sort_keys=False))
            print(f"wrote {path}")


if __name__ == "__main__":
    sys.exit(main())
