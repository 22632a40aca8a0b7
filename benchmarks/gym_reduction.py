"""
Readable controllers (issue 12): train FRIQ on a Gymnasium task, then reduce its rule base with sb3_friq.reduction
until it holds at most --max-rules rules, keeping only candidates whose greedy return stays within 5 % of the
unreduced one.

Training: FRIQ with the package defaults (``--settings defaults``) or the env's friq.yml entry (``--settings yml``),
for the env's budget (benchmarks/run.py's). Validation of each candidate: 10 greedy episodes (--validation-episodes)
on reset seeds 20,000 + i, the mean return at most 5 % of ``|reference|`` below the unreduced rule base's
(--validation-tolerance: another fraction; a smaller one leaves a margin for the held-out episodes' own noise).
Strategies: k-means over the rules (halving, then bisection), then half-group removal and removal by smallest |q|
(with --least-used, first the group removal of the rules the greedy validation episodes weigh least). The unreduced
and the reduced rule base are then both evaluated on 20 other greedy episodes (reset seeds 30,000 + i;
--held-out-episodes for more), which the reduction never saw.

    python benchmarks/gym_reduction.py --env CartPole-v1 --settings defaults --seeds 0 1 2
    python benchmarks/gym_reduction.py --env MountainCar-v0 --settings yml --seeds 0 --max-candidates 0
    python benchmarks/gym_reduction.py --env CartPole-v1 --settings defaults --seeds 1 --least-used
    python benchmarks/gym_reduction.py --env Pendulum-v1 --settings yml --seeds 0 --max-candidates 0 --core-removal \
        --least-used --refit --validation-episodes 100 --validation-tolerance 0.01 --held-out-episodes 100
    python benchmarks/gym_reduction.py --env MountainCar-v0 --settings yml --seeds 0 --max-candidates 0 --least-used \
        --validation-episodes 30 --nearest-rules 9

--nearest-rules K: the rule base is built with nearest_rules=K (FiveRuleBase): with the entry's neighbourhood window the
training is the same, and the reduced rule base (no full grid) answers from the K rules nearest each state-action pair
instead of from every rule. --nearest-rules 0 builds it without (friq.yml's MountainCar-v0 has nearest_rules=9 since issue
12's thirteenth round; the earlier reductions of its window entry ran without).

--core-removal: before every other strategy, CoreRemoval: whole inner cores of the state dimensions, least used first,
so that the rules stay a full grid on fewer cores (issue 12, twenty-eighth round). The Pendulum-v1 command above, with
it and a 1 % validation tolerance, is the pendulum's reduction protocol since that round (5 of 5 evaluation seeds within
100 rules and 5 %; 3 of 5 at 2.5 %, 2 of 5 without core removal; benchmarks/RESULTS.md).

--verbose 2: every candidate's outcome on stderr as it is validated (a long reduction stopped by hand keeps its log).

--path-prototypes: before every other strategy, PathPrototypes: k-means centres of the greedy validation episodes'
states, each with one rule per action core carrying the answers there (k halving from the largest below the rule count;
--prototype-ks K ...: each of these k, largest first, the smallest that passes kept).

--perturb X --perturb-seed K: a perturbed twin of the training run (every initial consequent moved by its own uniform draw
from [-X, X], as benchmarks/run.py --perturb). --export-rules DIR: each reduced rule base as CSV (sb3_friq.rule_io),
named <env>_<settings>_seed<s>[_perturb<k>]_reduced.csv.

--sequential-validation: the validator runs its episodes one after the other on one env, as before issue 12's twenty-first
round, instead of side by side with one batched greedy action per step (GreedyValidator's lockstep; the same episodes).

--rules-from DIR: no reduction; after training, the seed's reduced rules from DIR (an --export-rules folder) replace the
rule base, and the held-out episodes are played as after a reduction: the committed controllers replayed, to the digit
where training repeats. Every run reports held_out_change_standard_error: the standard error of the mean held-out
change (after - before, paired by reset seed) as a fraction of |held_out_before|; --episode-returns adds every held-out
episode's return (held_out_returns_before, held_out_returns_after), to pair two runs' controllers episode by episode.

--refit: every candidate's consequents are first refit by least squares to the unreduced rule base's conclusions at the
observations of greedy episodes on reset seeds 25,000 + i (sb3_friq.reduction.ConsequentRefit).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.env_util import make_vec_env

from sb3_friq import FRIQ
from sb3_friq.reduction import (
    HALF_GROUP_REMOVAL,
    MIN_Q,
    ConsequentRefit,
    CoreRemoval,
    GreedyValidator,
    KMeans,
    LeastUsedRemoval,
    PathPrototypes,
    reduce_rule_base,
)
from sb3_friq.rule_io import export_rules, import_rules
from sb3_friq.zoo import DEFAULT_CONF_FILE, read_hyperparams

sys.path.insert(0, str(Path(__file__).resolve().parent))
from run import ENVS, perturb_consequents


def env_maker(env_id: str, env_kwargs: dict[str, Any] | None, wrapper: Any) -> Callable[[], gym.Env]:
    """A function making the entry's env with its wrapper (``None``: none), a new one per call."""

    def make_env() -> gym.Env:
        env = gym.make(env_id, **(env_kwargs or {}))
        return wrapper(env) if wrapper is not None else env

    return make_env


def greedy_returns(model: FRIQ, make_env: Any, seeds: range) -> list[float]:
    env = make_env()
    returns = []
    for seed in seeds:
        observation, _ = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(observation, deterministic=True)
            observation, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return returns


def paired_standard_error(before: list[float], after: list[float]) -> float | None:
    """
    The standard error of the held-out change (the mean of after - before over the same reset seeds), as a fraction
    of ``|mean(before)|``: how far the goal's 5 % lies from the episodes' own noise. ``None`` below 2 episodes.
    """
    if len(before) < 2:
        return None
    differences = np.asarray(after, dtype=np.float64) - np.asarray(before, dtype=np.float64)
    return float(np.std(differences, ddof=1) / np.sqrt(len(differences)) / abs(np.mean(before)))


def reduce_model(
    model: FRIQ,
    validator: GreedyValidator,
    confirm: GreedyValidator | None,
    max_candidates: int | None,
    validation_episodes: int,
    verbose: int,
    least_used: bool,
    path_prototypes: bool,
    prototype_ks: tuple[int, ...] | None,
    core_removal: bool,
    refit: bool,
) -> tuple[Any, bool]:
    """The reduction of :func:`run`'s options: its report, and False (with the error) where the unreduced rules fail."""
    strategies = (KMeans(seed=0), HALF_GROUP_REMOVAL, MIN_Q)
    if least_used:  # the rules the greedy path over the validation episodes weighs least go first
        strategies = (LeastUsedRemoval(), *strategies)
    if path_prototypes:  # before them: k prototype states of the greedy path times the action cores
        strategies = (PathPrototypes(ks=prototype_ks), *strategies)
    if core_removal:  # first of all: whole inner cores, least used first (the rules stay a full grid)
        strategies = (CoreRemoval(), *strategies)
    # --refit: every candidate's consequents refit to the unreduced conclusions on greedy episodes of other reset
    # seeds (25,000 + i) than the validation's and the held-out ones; ConsequentRefit's defaults otherwise.
    consequent_refit = ConsequentRefit(episodes=validation_episodes, seed=25_000) if refit else None
    try:
        with contextlib.redirect_stdout(sys.stderr):  # --verbose: the reduction's progress on stderr, stdout stays JSON
            report = reduce_rule_base(
                model, validator, strategies=strategies, max_candidates=max_candidates, refit=consequent_refit,
                verbose=verbose, confirm=confirm,
            )  # fmt: skip
    except ValueError as error:  # the unreduced rule base fails its own validation
        return str(error), False
    return report, True


def run(
    env_id: str,
    settings: str,
    seed: int,
    max_rules: int,
    budget: int | None = None,
    max_candidates: int | None = 60,
    least_used: bool = False,
    validation_episodes: int = 10,
    refit: bool = False,
    held_out_episodes: int = 20,
    nearest_rules: int | None = None,
    verbose: int = 0,
    validation_tolerance: float = 0.05,
    path_prototypes: bool = False,
    prototype_ks: tuple[int, ...] | None = None,
    export_dir: str | None = None,
    perturb: float = 0.0,
    perturb_seed: int = 0,
    sequential_validation: bool = False,
    confirm_episodes: int = 0,
    core_removal: bool = False,
    rules_from: str | None = None,
    episode_returns: bool = False,
) -> dict[str, Any]:
    if settings == "defaults":
        entry: dict[str, Any] = dict(policy="FiveRuleBase", kwargs={}, env_kwargs=None, wrapper_class=None, n_envs=1)
    else:
        entry = read_hyperparams(DEFAULT_CONF_FILE, env_id)
    wrapper = entry["wrapper_class"]
    if nearest_rules is not None:  # 0: without nearest_rules (as friq.yml's MountainCar-v0 before the thirteenth round)
        kwargs = dict(entry["kwargs"])
        kwargs["policy_kwargs"] = {**kwargs.get("policy_kwargs", {}), "nearest_rules": nearest_rules or None}
        entry = dict(entry, kwargs=kwargs)

    make_env = env_maker(env_id, entry["env_kwargs"], wrapper)
    env = make_vec_env(env_id, n_envs=entry["n_envs"], seed=seed, env_kwargs=entry["env_kwargs"], wrapper_class=wrapper)
    model = FRIQ(entry["policy"], env, seed=seed, **entry["kwargs"])
    if perturb:  # a perturbed twin of the run (benchmarks/run.py --perturb): ensembles of a chaotic training
        perturb_consequents(model, perturb, perturb_seed)
    start = time.perf_counter()
    model.learn(budget or ENVS[env_id]["budget"])
    train_s = time.perf_counter() - start
    rules_before = model.policy.n_rules
    held_out = range(30_000, 30_000 + held_out_episodes)
    before = greedy_returns(model, make_env, held_out)

    def greedy_validator(episodes: int, seed: int) -> GreedyValidator:
        """Greedy episodes of reset seeds ``seed + i`` whose mean return stays within the tolerance."""
        return GreedyValidator(make_env, episodes=episodes, seed=seed, success="reward",
                               reward_tolerance=validation_tolerance, relative_tolerance=True, max_steps=1_000,
                               lockstep=not sequential_validation)  # fmt: skip

    validator = greedy_validator(validation_episodes, 20_000)
    # --confirm-episodes: the result must also pass greedy episodes of other reset seeds (40,000 + i) than the
    # validation's, the refit's and the held-out ones, within the same tolerance, or the reduction steps back.
    confirm = greedy_validator(confirm_episodes, 40_000) if confirm_episodes else None
    start = time.perf_counter()
    draw = f"_perturb{perturb_seed}" if perturb else ""  # a perturbed twin keeps the plain run's file
    file_name = f"{env_id}_{settings}_seed{seed}{draw}_reduced.csv"
    if rules_from is not None:  # --rules-from: the committed reduced rules instead of a reduction
        import_rules(model.policy, Path(rules_from) / file_name)
        report, reduced_ok, confirm = f"rules from {Path(rules_from) / file_name}", True, None
    else:
        report, reduced_ok = reduce_model(
            model, validator, confirm, max_candidates, validation_episodes, verbose, least_used=least_used,
            path_prototypes=path_prototypes, prototype_ks=prototype_ks, core_removal=core_removal, refit=refit,
        )  # fmt: skip
    reduce_s = time.perf_counter() - start
    after = greedy_returns(model, make_env, held_out)
    if export_dir is not None:  # the reduced controller, readable: one row per rule (sb3_friq.rule_io)
        Path(export_dir).mkdir(parents=True, exist_ok=True)
        export_rules(model.policy, Path(export_dir) / file_name)
    # --episode-returns: each held-out episode's return, unreduced and reduced, to pair two runs' controllers by episode.
    returns = dict(held_out_returns_before=before, held_out_returns_after=after) if episode_returns else {}
    return dict(
        env=env_id, settings=settings, seed=seed, rules_before=rules_before, rules_after=model.policy.n_rules,
        return_before=float(np.mean(before[:20])), return_after=float(np.mean(after[:20])), reduced=reduced_ok,
        held_out_episodes=held_out_episodes, held_out_before=float(np.mean(before)), held_out_after=float(np.mean(after)),
        held_out_change_standard_error=paired_standard_error(before, after),
        within_max_rules=model.policy.n_rules <= max_rules, train_s=round(train_s, 1), reduce_s=round(reduce_s, 1),
        report=str(report).splitlines()[:12],
        confirmation=None if confirm is None or not reduced_ok else dataclasses.asdict(report.confirmation), **returns,
    )  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", required=True, choices=list(ENVS))
    parser.add_argument("--settings", choices=["defaults", "yml"], default="yml")
    parser.add_argument("--seeds", type=int, nargs="*", default=[0])
    parser.add_argument("--max-rules", type=int, default=100)
    parser.add_argument("--budget", type=int, default=None, help="default: benchmarks/run.py's budget for the env")
    parser.add_argument("--max-candidates", type=int, default=60, help="candidates per strategy at most (0: no limit)")
    parser.add_argument("--least-used", action="store_true", help="least-used group removal first (LeastUsedRemoval)")
    parser.add_argument(
        "--core-removal", action="store_true", help="before every other strategy, whole inner cores (CoreRemoval)"
    )
    parser.add_argument("--validation-episodes", type=int, default=10, help="greedy episodes per validation")
    parser.add_argument(
        "--path-prototypes", action="store_true", help="first a new rule base on the greedy path's states (PathPrototypes)"
    )
    parser.add_argument(
        "--prototype-ks",
        type=int,
        nargs="*",
        default=None,
        help="with --path-prototypes: these k, all tried (default: the search)",
    )
    parser.add_argument("--refit", action="store_true", help="refit each candidate's consequents (ConsequentRefit)")
    parser.add_argument("--held-out-episodes", type=int, default=20, help="held-out greedy episodes (return_*: the first 20)")
    parser.add_argument("--nearest-rules", type=int, default=None, help="nearest_rules=K over the entry's (0: none)")
    parser.add_argument(
        "--validation-tolerance",
        type=float,
        default=0.05,
        help="a candidate passes within this fraction of |reference| below the unreduced return (default 0.05, the goal's)",
    )
    parser.add_argument("--perturb", type=float, default=0.0, help="move every initial consequent as run.py --perturb")
    parser.add_argument("--perturb-seed", type=int, default=0, help="seeds the --perturb draws")
    parser.add_argument(
        "--sequential-validation", action="store_true", help="validation episodes one after the other (no lockstep)"
    )
    parser.add_argument(
        "--confirm-episodes",
        type=int,
        default=0,
        help="the result must also pass this many other greedy episodes (reset seeds 40,000 + i), else step back (0: no)",
    )
    parser.add_argument("--export-rules", default=None, help="a folder: write each reduced rule base there as CSV")
    parser.add_argument(
        "--episode-returns", action="store_true", help="also every held-out episode's return, before and after"
    )
    parser.add_argument(
        "--rules-from",
        default=None,
        help="a folder of --export-rules files: train, then play the seed's reduced rules there instead of reducing",
    )
    parser.add_argument(
        "--verbose", type=int, default=0, help="1: each strategy's outcome, 2: each candidate's, on stderr as they come"
    )
    args = parser.parse_args()
    th.set_num_threads(1)
    for seed in args.seeds:
        options = dict(least_used=args.least_used, validation_episodes=args.validation_episodes, refit=args.refit,
                       held_out_episodes=args.held_out_episodes, nearest_rules=args.nearest_rules,
                       validation_tolerance=args.validation_tolerance, path_prototypes=args.path_prototypes,
                       prototype_ks=tuple(args.prototype_ks) if args.prototype_ks else None, perturb=args.perturb,
                       perturb_seed=args.perturb_seed, sequential_validation=args.sequential_validation,
                       confirm_episodes=args.confirm_episodes, core_removal=args.core_removal)  # fmt: skip
        result = run(
            args.env, args.settings, seed, args.max_rules, args.budget, args.max_candidates or None, **options,
            verbose=args.verbose, export_dir=args.export_rules, rules_from=args.rules_from,
            episode_returns=args.episode_returns,
        )  # fmt: skip
        print(json.dumps(dict(result, **options)), flush=True)


if __name__ == "__main__":
    main()
