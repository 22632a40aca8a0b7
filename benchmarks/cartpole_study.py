"""
Issue 12, nineteenth round: an Optuna study of CartPole-v1's documented settings, scored on several seeds by the goal
itself (every run ends at >= 475 and never drops below 475 after first reaching it).

rl_zoo3's ``-optimize`` scores a trial by one run's last evaluation. On CartPole-v1 most settings reach 500 on one
seed, so that score cannot tell a stable setting from a lucky run. Here every trial trains one run per tuning seed
(``--seeds``), 50,000 steps each, evaluates it every 5,000 steps (10 deterministic episodes, ``FRIQ.predict``, as an
``EvalCallback`` sees it) and at the end (20 episodes), and scores each run by

- the lowest of its evaluations from the first one at >= 475 on, the final return included (so a run scores >= 475
  exactly when it is "without a drop" in the sense of the eleventh round), or
- its final return if no evaluation reached 475.

The trial's value is the mean of these run scores over the seeds; after each seed the running mean is reported, and
Optuna's median pruner stops trials that are clearly behind. The number of runs without a drop and of final returns at
>= 475 are stored with each trial. The space (:func:`sample`) is the documented preset's neighbourhood: alpha, the
fraction of ``learn()`` it takes to reach 0, the averaging start, gamma (with the optimistic ``q_init = 1 / (1 -
gamma)``), epsilon's schedule, the Shepard power, a target rule base, and per state dimension the number of cores and
their spread (``cores_for``).

    python benchmarks/cartpole_study.py --storage sqlite:///study.db --trials 40 --seeds 300 301 302 303 304 305
    python benchmarks/cartpole_study.py --storage sqlite:///study.db --enqueue-preset    # the preset's nearest point
    python benchmarks/cartpole_study.py --storage sqlite:///study.db --top 5             # the best trials
    python benchmarks/cartpole_study.py --storage sqlite:///study.db --show 12           # trial 12's FRIQ arguments
    python benchmarks/cartpole_study.py --storage sqlite:///study.db --rerun 12 7 --seeds 310 311 --out runs.jsonl
    python benchmarks/cartpole_study.py --summarize runs.jsonl --seeds 310 311

``--rerun`` runs the documented preset (``sb3_friq.presets``, as ``preset``) and the given trials on ``--seeds``, one
JSON line per run, appended to ``--out``. ``--variants preset preset+replacing0.9 --seeds 300 301 --out runs.jsonl``
runs named settings (:func:`variants`) without a study, in the same format. ``--export 12 7 --out study_runs.jsonl``
writes the runs those trials scored in the study (on the study's seeds) in the same format. ``--summarize`` tables
such files (the first row of a setting and seed wins) with each setting's seeds higher / lower than the preset's.

Several processes may run the first command on one database at once (each adds its own trials). The episodes: a fresh
10-env ``DummyVecEnv`` seeded ``1000 + seed + 7919 k`` at the ``k``-th evaluation and ``5000 + seed`` at the end, so
every trial sees the same episodes on a seed (not those of ``averaged_evals.py``, which runs one env).
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np
import optuna
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.utils import LinearSchedule

from sb3_friq import FRIQ

THRESHOLD = 475.0
EVAL_FREQ = 5000
#: The outer core of each state dimension: the cart position's failure limit, the preset's velocity bounds, the pole
#: angle's failure limit (0.2095 rad), the preset's angular velocity bound. The velocity bounds are sampled too.
CART_LIMIT, POLE_LIMIT = 2.4, 0.21


def cores_for(count: int, bound: float, spread: float) -> list[float]:
    """
    ``count`` (odd) cores symmetric about 0 from ``-bound`` to ``bound``: ``bound * sign(u) |u| ** spread`` for ``u``
    evenly spaced in [-1, 1]. A spread of 1 spaces them evenly, a larger one packs them towards 0 (the preset's pole
    angle cores, -0.21, -0.1, -0.04, 0, ..., lie near a spread of 1.6; its angular velocity cores near 1.7).
    """
    u = np.linspace(-1.0, 1.0, count)
    return [round(float(v), 6) for v in bound * np.sign(u) * np.abs(u) ** spread]


def sample(trial: optuna.Trial) -> dict[str, Any]:
    """Draw a trial's values (stored in ``trial.params``); :func:`friq_kwargs` turns them into FRIQ arguments."""
    trial.suggest_float("alpha", 0.1, 1.0, log=True)
    trial.suggest_float("learning_rate_fraction", 0.4, 1.0)
    trial.suggest_categorical("averaging_start", ["none", "0.1", "0.25", "0.5"])
    trial.suggest_float("one_minus_gamma", 0.01, 0.1, log=True)
    trial.suggest_float("exploration_initial_eps", 0.0, 1.0)
    trial.suggest_float("exploration_fraction", 0.02, 0.3)
    trial.suggest_float("exploration_final_eps", 0.0, 0.05)
    trial.suggest_float("lam", 3.0, 10.0)
    trial.suggest_categorical("target_update_interval", ["none", "250", "1000"])
    for name, choices in (("x", [3, 5, 7]), ("v", [3, 5, 7]), ("theta", [5, 7, 9, 11]), ("omega", [5, 7, 9, 11])):
        trial.suggest_categorical(f"{name}_cores", choices)
    trial.suggest_float("v_bound", 1.0, 3.0)
    trial.suggest_float("omega_bound", 1.5, 3.5)
    for name in ("x", "v", "theta", "omega"):
        trial.suggest_float(f"{name}_spread", 1.0, 2.5)
    return friq_kwargs(trial.params)


def friq_kwargs(params: dict[str, Any]) -> dict[str, Any]:
    """FRIQ keyword arguments for a trial's values (``trial.params``)."""
    gamma = 1.0 - float(params["one_minus_gamma"])
    bounds = dict(x=CART_LIMIT, v=float(params["v_bound"]), theta=POLE_LIMIT, omega=float(params["omega_bound"]))
    state_cores = [
        cores_for(int(params[f"{name}_cores"]), bounds[name], float(params[f"{name}_spread"]))
        for name in ("x", "v", "theta", "omega")
    ]
    averaging = params["averaging_start"]
    interval = params["target_update_interval"]
    initial_eps = float(params["exploration_initial_eps"])
    return dict(
        learning_rate=LinearSchedule(float(params["alpha"]), 0.0, float(params["learning_rate_fraction"])),
        averaging_start=None if averaging == "none" else float(averaging),
        gamma=gamma,
        exploration_initial_eps=initial_eps,
        exploration_fraction=float(params["exploration_fraction"]),
        exploration_final_eps=min(initial_eps, float(params["exploration_final_eps"])),
        target_update_interval=None if interval == "none" else int(interval),
        policy_kwargs=dict(
            state_cores=state_cores,
            scaling=["ruspini"] * 4 + [100.0],  # the preset's: the two actions never interpolate into each other
            q_init=1.0 / (1.0 - gamma),  # optimistic (the preset's 20 at gamma 0.95)
            lam=float(params["lam"]),
        ),
    )


#: The point of the space nearest the hand-placed preset (``preset("CartPole-v1", hand_placed=True)``, the documented
#: settings when the study ran: alpha 0.5 reaching 0 at 3/4 of learn(), the mean from a quarter on, gamma 0.95, the
#: default epsilon 1 -> 0.01 over 10 %, the default lam 5, 5/5/7/7 cores).
PRESET_POINT: dict[str, Any] = dict(
    alpha=0.5,
    learning_rate_fraction=0.75,
    averaging_start="0.25",
    one_minus_gamma=0.05,
    exploration_initial_eps=1.0,
    exploration_fraction=0.1,
    exploration_final_eps=0.01,
    lam=5.0,
    target_update_interval="none",
    x_cores=5,
    v_cores=5,
    theta_cores=7,
    omega_cores=7,
    v_bound=2.0,
    omega_bound=2.0,
    x_spread=1.58,
    v_spread=2.0,
    theta_spread=1.6,
    omega_spread=1.7,
)


class Evaluations(BaseCallback):
    """Evaluates ``FRIQ.predict`` every ``eval_freq`` steps on 10 episodes of a fresh 10-env VecEnv."""

    def __init__(self, seed: int, eval_freq: int = EVAL_FREQ) -> None:
        super().__init__()
        self.seed, self.eval_freq = seed, eval_freq
        self.curve: list[float] = []

    def _on_step(self) -> bool:
        if self.num_timesteps % self.eval_freq == 0:
            episode_seed = 1000 + self.seed + 7919 * (self.num_timesteps // self.eval_freq)
            self.curve.append(evaluate(self.model, episode_seed, 10))
        return True


def evaluate(model: FRIQ, seed: int, episodes: int) -> float:
    env = make_vec_env("CartPole-v1", n_envs=10, seed=seed)
    try:
        return float(evaluate_policy(model, env, n_eval_episodes=episodes)[0])
    finally:
        env.close()


def run_score(curve: list[float], final: float) -> float:
    """The lowest return from the first one at >= 475 on (the final included), or the final return if none reached it."""
    values = [*curve, final]
    first = next((i for i, value in enumerate(values) if value >= THRESHOLD), None)
    return final if first is None else min(values[first:])


def first_step_at(curve: list[float], final: float, eval_freq: int = EVAL_FREQ) -> int | None:
    """The step of the first evaluation at >= 475 (the final one counting as the last), or ``None`` if none reached it."""
    values = [*curve, final]
    first = next((i for i, value in enumerate(values) if value >= THRESHOLD), None)
    return None if first is None else eval_freq * (min(first, len(curve) - 1) + 1)


def below_from(curve: list[float], final: float, step: int, eval_freq: int = EVAL_FREQ) -> int:
    """
    How many evaluations from ``step`` on (the final one included) are below 475. Unlike :func:`run_score`, which counts
    a drop only after the first evaluation at >= 475, every setting is judged on the same evaluations, so one that
    reaches 475 later is not spared its early dips (issue 12, twenty-fourth round).
    """
    first = max(step // eval_freq - 1, 0)  # the evaluation at `step` (the k-th is at k * eval_freq steps)
    return sum(value < THRESHOLD for value in [*curve[first:], final])


def run(kwargs: dict[str, Any], seed: int, steps: int = 50_000) -> dict[str, Any]:
    """One run of FRIQ with ``kwargs`` on ``seed``: its curve, final return, score and wall time."""
    model = FRIQ("FiveRuleBase", "CartPole-v1", seed=seed, **kwargs)
    callback = Evaluations(seed)
    start = time.perf_counter()
    model.learn(steps, callback=callback)
    wall = time.perf_counter() - start
    final = evaluate(model, 5000 + seed, 20)
    return dict(
        seed=seed,
        evals=[round(v, 1) for v in callback.curve],
        final20=final,
        score=run_score(callback.curve, final),
        wall=round(wall, 1),
    )


def objective(trial: optuna.Trial, seeds: list[int]) -> float:
    kwargs = sample(trial)
    runs = []
    for step, seed in enumerate(seeds):
        result = run(kwargs, seed)
        runs.append(result)
        mean = float(np.mean([r["score"] for r in runs]))
        trial.report(mean, step)
        trial.set_user_attr("runs", runs)
        if trial.should_prune():
            raise optuna.TrialPruned()
    trial.set_user_attr("no_drop", sum(r["score"] >= THRESHOLD for r in runs))
    trial.set_user_attr("final_475", sum(r["final20"] >= THRESHOLD for r in runs))
    return float(np.mean([r["score"] for r in runs]))


def load(storage: str, name: str) -> optuna.Study:
    return optuna.create_study(
        storage=storage,
        study_name=name,
        direction="maximize",
        load_if_exists=True,
        sampler=optuna.samplers.TPESampler(n_startup_trials=10),
        pruner=optuna.pruners.MedianPruner(n_startup_trials=10, n_warmup_steps=1),
    )


def top(study: optuna.Study, k: int) -> list[str]:
    """A Markdown table of the ``k`` best complete trials."""
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    done.sort(key=lambda t: -t.value)
    lines = ["| trial | score | no drop | final >= 475 | final mean | finals |", "|---|---|---|---|---|---|"]
    for t in done[:k]:
        finals = [r["final20"] for r in t.user_attrs["runs"]]
        lines.append(
            f"| {t.number} | {t.value:.1f} | {t.user_attrs['no_drop']}/{len(finals)}"
            f" | {t.user_attrs['final_475']}/{len(finals)}"
            f" | {np.mean(finals):.1f} | {', '.join(f'{v:.1f}' for v in finals)} |"
        )
    return lines


def variants() -> dict[str, dict[str, Any]]:
    """
    Named settings for ``--variants`` besides the study's trials: the preset, and (issue 12, twenty-third round) the
    preset with Watkins's Q(lambda) and replacing traces, which lifted the no-argument defaults, and those defaults.
    """
    from sb3_friq.presets import preset

    documented = preset("CartPole-v1", hand_placed=True)  # the nineteenth round's "preset" rows
    named = {"preset": documented}
    for decay in (0.5, 0.9):
        named[f"preset+replacing{decay}"] = dict(documented, trace_decay=decay, trace_kind="replacing")
    # The package defaults (replacing Q(0.9) traces since that round), as they are and with the preset's schedule:
    # alpha reaching 0 at three quarters of learn(), so that the last quarter cannot flip the greedy policy.
    named["defaults"] = {}
    named["defaults+fraction0.75"] = dict(learning_rate_fraction=0.75)
    # ... and with the mean of the consequents from earlier on (evaluations within the window answer from the mean, so a
    # longer window smooths what they see).
    named["defaults+avg0.25"] = dict(averaging_start=0.25)
    named["defaults+avg0.1"] = dict(averaging_start=0.1)
    # (Twenty-fourth round) the window from earlier still: the drops of avg0.1 came at 10,000-20,000 steps.
    named["defaults+avg0.05"] = dict(averaging_start=0.05)
    named["defaults+avg0.0"] = dict(averaging_start=0.0)
    # (Twenty-fifth round) the preset with per-rule steps that shrink with use, alpha / (1 + N_k / h), N_k the rule's
    # summed weight (alpha_half_visits): the often-visited rules of a good policy settle while rare ones keep learning.
    for half in (200, 1000):
        named[f"defaults+avg0.1+half{half}"] = dict(averaging_start=0.1, alpha_half_visits=float(half))
    # (Twenty-seventh round) the preset without epsilon's last 1 %, or without epsilon at all: a failure that a random
    # action causes moves the rules of the steps before it, where the evaluations answer from the mean.
    named["defaults+avg0.1+epsfinal0"] = dict(averaging_start=0.1, exploration_final_eps=0.0)
    named["defaults+avg0.1+eps0"] = dict(averaging_start=0.1, exploration_initial_eps=0.0, exploration_final_eps=0.0)
    return named


def run_variants(names: list[str], seeds: list[int], out: str) -> None:
    """The named :func:`variants` on ``seeds``, appended to ``out`` as :func:`rerun` writes them."""
    named = variants()
    unknown = sorted(set(names) - set(named))
    if unknown:
        raise ValueError(f"unknown variants {unknown}; known: {sorted(named)}")
    with open(out, "a") as file:
        for seed in seeds:
            for name in names:
                print(json.dumps(dict(setting=name, **run(named[name], seed))), file=file, flush=True)


def rerun(study: optuna.Study, numbers: list[int], seeds: list[int], out: str) -> None:
    """The preset and the trials ``numbers`` on ``seeds``, appended to ``out`` as JSON lines."""
    from sb3_friq.presets import preset

    settings = {"preset": preset("CartPole-v1", hand_placed=True)}
    settings.update({f"trial{number}": friq_kwargs(study.trials[number].params) for number in numbers})
    with open(out, "a") as file:
        for seed in seeds:
            for name, kwargs in settings.items():
                print(json.dumps(dict(setting=name, **run(kwargs, seed))), file=file, flush=True)


def export(study: optuna.Study, numbers: list[int], out: str) -> None:
    """The runs the trials ``numbers`` scored in the study, appended to ``out`` as :func:`rerun` writes them."""
    with open(out, "a") as file:
        for number in numbers:
            for row in study.trials[number].user_attrs.get("runs", []):
                print(json.dumps(dict(setting=f"trial{number}", **row)), file=file)


def read_runs(paths: list[str]) -> dict[str, dict[int, dict[str, Any]]]:
    """The JSON-lines runs in ``paths`` by setting and seed; the first row of a setting and seed wins."""
    runs: dict[str, dict[int, dict[str, Any]]] = {}
    for path in paths:
        with open(path) as file:
            for line in file:
                if line.strip().startswith("{"):
                    row = json.loads(line)
                    runs.setdefault(row["setting"], {}).setdefault(int(row["seed"]), row)
    return runs


def summarize(paths: list[str], seeds: list[int], stable_from: int = 15_000) -> list[str]:
    """
    A Markdown table of :func:`rerun`'s runs on ``seeds``, each setting paired seed by seed with ``preset``; with, for
    every setting over the same evaluations, the median first step at 475 and the runs (and evaluations) below 475 from
    ``stable_from`` on (:func:`below_from`).
    """
    runs = read_runs(paths)
    base = runs.get("preset", {})
    lines = [
        "| setting | seeds | no drop | final >= 475 | final mean | mean score | seeds higher / lower than the preset"
        f" | median first step at 475 | runs never below 475 from {stable_from:,}"
        f" | evaluations below 475 from {stable_from:,} |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, by_seed in runs.items():
        chosen = [by_seed[seed] for seed in seeds if seed in by_seed]
        if not chosen:
            continue
        pairs = [(row["final20"], base[row["seed"]]["final20"]) for row in chosen if row["seed"] in base]
        paired = "" if name == "preset" else f"{sum(a > b for a, b in pairs)} / {sum(a < b for a, b in pairs)}"
        firsts = [first_step_at(row["evals"], row["final20"]) for row in chosen]
        reached = [step for step in firsts if step is not None]
        median_first = f"{np.median(reached):,.0f}" if reached else "never"
        if len(reached) < len(firsts):
            median_first += f" ({len(firsts) - len(reached)} never)"
        below = [below_from(row["evals"], row["final20"], stable_from) for row in chosen]
        lines.append(
            f"| {name} | {len(chosen)} | {sum(row['score'] >= THRESHOLD for row in chosen)}"
            f" | {sum(row['final20'] >= THRESHOLD for row in chosen)} | {np.mean([row['final20'] for row in chosen]):.1f}"
            f" | {np.mean([row['score'] for row in chosen]):.1f} | {paired} | {median_first}"
            f" | {sum(count == 0 for count in below)} | {sum(below)} |"
        )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--storage", help="Optuna storage URL, e.g. sqlite:///study.db")
    parser.add_argument("--study-name", default="friq_cartpole")
    parser.add_argument("--seeds", type=int, nargs="+", default=[300, 301, 302, 303, 304, 305])
    parser.add_argument("--trials", type=int, default=0, help="trials this process runs")
    parser.add_argument("--enqueue-preset", action="store_true", help="enqueue the preset's nearest point")
    parser.add_argument("--top", type=int, default=0, help="print the best TOP complete trials")
    parser.add_argument("--show", type=int, help="print this trial's values and FRIQ arguments")
    parser.add_argument("--rerun", type=int, nargs="+", metavar="N", help="run the preset and these trials on --seeds")
    parser.add_argument("--export", type=int, nargs="+", metavar="N", help="write these trials' study runs to --out")
    parser.add_argument("--out", help="the JSON-lines file --rerun and --export append to")
    parser.add_argument("--summarize", nargs="+", metavar="FILE", help="table these --rerun files on --seeds")
    parser.add_argument(
        "--stable-from", type=int, default=15_000, help="--summarize: count evaluations below 475 from this step on"
    )
    parser.add_argument("--variants", nargs="+", metavar="NAME", help="run these named settings on --seeds into --out")
    args = parser.parse_args()
    if args.summarize:
        print("\n".join(summarize(args.summarize, args.seeds, args.stable_from)))
        return
    if args.variants:
        if not args.out:
            parser.error("--variants needs --out")
        th.set_num_threads(1)
        run_variants(args.variants, args.seeds, args.out)
        return
    if not args.storage:
        parser.error("--storage is needed (except with --summarize)")
    if (args.rerun or args.export) and not args.out:
        parser.error("--rerun and --export need --out")
    study = load(args.storage, args.study_name)
    if args.enqueue_preset:
        study.enqueue_trial(PRESET_POINT)
    if args.trials:
        th.set_num_threads(1)
        optuna.logging.set_verbosity(optuna.logging.WARNING)

        def report(_: optuna.Study, trial: optuna.trial.FrozenTrial) -> None:
            print(
                json.dumps(dict(number=trial.number, state=trial.state.name, value=trial.value, params=trial.params)),
                flush=True,
            )

        study.optimize(lambda trial: objective(trial, args.seeds), n_trials=args.trials, callbacks=[report])
    if args.export:
        export(study, args.export, args.out)
    if args.rerun:
        th.set_num_threads(1)
        rerun(study, args.rerun, args.seeds, args.out)
    if args.top:
        print("\n".join(top(study, args.top)))
    if args.show is not None:
        trial = study.trials[args.show]
        print(json.dumps(trial.params, indent=1))
        print(friq_kwargs(trial.params))


if __name__ == "__main__":
    main()
