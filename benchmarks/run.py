"""
FRIQ against the strongest SB3 baseline per environment, same protocol, in one run (issue 5).

FRIQ takes its settings from sb3_friq/hyperparams/friq.yml (the file `python -m sb3_friq.zoo train` uses);
the baselines take the RL Zoo's tuned settings, read at run time from the yml files installed with rl_zoo3:
DQN for the discrete-action tasks, SAC for Pendulum-v1 and MountainCarContinuous-v0. Both algorithms get the
env's step budget (the issue's target budget), an evaluation every budget / 10 steps over 20 deterministic
episodes (EvalCallback, on a separately seeded env); the "final" figure is the evaluation at the end of training.
Wall time counts learn() only (time spent evaluating is subtracted). Runs interleave (env, seed, FRIQ then the
baseline) so that both algorithms meet the same machine load.

Writes, under --out: <env>.json per environment (every run, appended per run so that a stopped benchmark keeps what
it finished), run.md (the tables of every <env>.json in the folder, whichever invocation ran it) and <env>.png
(learning curves: mean over seeds, min-max band).

    python benchmarks/run.py                          # 5 envs x 5 seeds x 2 algorithms (see RESULTS.md for the duration)
    python benchmarks/run.py --quick                  # 1 seed, budgets / 10, 5 evaluation episodes: a few minutes
    python benchmarks/run.py --envs CartPole-v1 Acrobot-v1 --seeds 3
    python benchmarks/run.py --report-only            # rebuild run.md and the figures from the json files
    python benchmarks/run.py --envs Pendulum-v1 --algos friq --resume   # add to the json files the runs they lack
    python benchmarks/run.py --envs Acrobot-v1 --algos friq --perturb 1e-6 --perturb-seed 1 --out /tmp/p1   # a perturbed twin
    python benchmarks/run.py --envs Pendulum-v1 --algos friq --set target_update_interval=500 --out /tmp/t500  # a candidate
"""

from __future__ import annotations

import argparse
import atexit
import json
import re
import shutil
import sys
import tempfile
import time
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
import yaml
from stable_baselines3 import DQN, SAC
from stable_baselines3.common.env_util import make_vec_env

import sb3_friq  # noqa: F401  (registers sb3_friq/CartPolePaper-v0)
from sb3_friq import FRIQ
from sb3_friq.zoo import DEFAULT_CONF_FILE, read_hyperparams

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cartpole import TimedEvalCallback, machine  # the same evaluation timing and machine line as cartpole.py

#: Per environment: the issue's reward threshold, the step budget both algorithms get, the baseline.
ENVS: dict[str, dict[str, Any]] = {
    "CartPole-v1": dict(threshold=475.0, budget=50_000, baseline="dqn"),
    "MountainCar-v0": dict(threshold=-110.0, budget=120_000, baseline="dqn"),
    "Acrobot-v1": dict(threshold=-85.0, budget=100_000, baseline="dqn"),
    "Pendulum-v1": dict(threshold=-200.0, budget=50_000, baseline="sac"),
    # No budget in the issue: the RL Zoo's SAC budget for this env.
    "MountainCarContinuous-v0": dict(threshold=90.0, budget=50_000, baseline="sac"),
}
BASELINES = {"dqn": DQN, "sac": SAC}
#: Issue 12's goal per environment (``threshold`` above is the level whose first reach run.md reports):
#: ("mean", x) for a mean final >= x, ("every", x) for every seed's final >= x, ("seeds", x, k) for k seeds >= x.
GOALS: dict[str, tuple] = {
    "CartPole-v1": ("seeds", 475.0, 5),
    "MountainCar-v0": ("every", -110.0),
    "Acrobot-v1": ("mean", -85.0),
    "Pendulum-v1": ("mean", -170.0),
    "MountainCarContinuous-v0": ("mean", 93.0),
}


def zoo_file(algo: str) -> Path:
    """The RL Zoo's hyperparameter file for ``algo``, as installed with rl_zoo3."""
    import rl_zoo3

    return Path(rl_zoo3.__file__).parent / "hyperparams" / f"{algo}.yml"


def make_model(algo: str, env_id: str, seed: int, conf_file: Path, perturb: float = 0.0, perturb_seed: int = 0) -> Any:
    """FRIQ from friq.yml, or the baseline from the RL Zoo's file (its step budget is not used).

    :param perturb: FRIQ only: every initial consequent moves by its own uniform draw from ``[-perturb, perturb]``
        (a small perturbation for ensembles of a chaotic run; a shift common to all rules would leave every greedy
        choice as it was)
    :param perturb_seed: seeds those draws (the run's own seed is left alone)
    """
    path = conf_file if algo == "friq" else zoo_file(algo)
    entry = read_hyperparams(path, env_id)
    env = make_vec_env(
        env_id, n_envs=entry["n_envs"], seed=seed, env_kwargs=entry["env_kwargs"], wrapper_class=entry["wrapper_class"]
    )
    cls = FRIQ if algo == "friq" else BASELINES[algo]
    model = cls(entry["policy"], env, seed=seed, **entry["kwargs"])
    if perturb and algo == "friq":
        perturb_consequents(model, perturb, perturb_seed)
    return model, entry


class _ExponentFloats(yaml.SafeLoader):
    """PyYAML's safe loader, which follows YAML 1.1, with ``1e-4`` and ``5e4`` read as numbers (YAML 1.2), not strings."""


_ExponentFloats.add_implicit_resolver(
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?([0-9]+(\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"), list("-+0123456789.")
)


def conf_with_settings(conf_file: Path, env_ids: list[str], settings: list[str]) -> Path:
    """
    ``conf_file`` with the ``key=value`` pairs of ``settings`` set in the entries of ``env_ids``, written to a
    temporary file (removed when the process ends): a candidate without a hand-made copy. The runs' protocol records
    the entries as changed.

    :param conf_file: the FRIQ hyperparameter file (rl_zoo3's format)
    :param env_ids: the entries to change
    :param settings: ``key=value`` pairs, each value read as YAML (``500``, ``1e-4``, ``lin_0.3``, ``[-200.0, 0.0]``)
    :return: the path of the changed copy
    """
    conf = yaml.safe_load(conf_file.read_text())
    for setting in settings:
        key, sep, value = setting.partition("=")
        if not sep or not key or not value.strip():
            raise SystemExit(f"--set takes key=value with a value, got {setting!r}")
        for env_id in env_ids:
            if env_id not in conf:
                raise SystemExit(f"--set: {conf_file} has no entry for {env_id}")
            conf[env_id][key] = yaml.load(value, Loader=_ExponentFloats)
    handle, name = tempfile.mkstemp(prefix="friq_set_", suffix=".yml")
    with open(handle, "w") as file:
        yaml.safe_dump(conf, file, sort_keys=False)
    atexit.register(Path(name).unlink, missing_ok=True)
    return Path(name)


def perturb_consequents(model: FRIQ, perturb: float, perturb_seed: int) -> None:
    """Move each of ``model``'s consequents by its own uniform draw from ``[-perturb, perturb]`` (seeded by
    ``perturb_seed``)."""
    if not (np.isfinite(perturb) and perturb >= 0):
        raise SystemExit(f"--perturb must be a finite number >= 0, got {perturb}")
    policy = model.policy
    draws = np.random.default_rng(perturb_seed).uniform(-perturb, perturb, size=policy.n_rules)
    policy.set_rules(policy.rule_points, policy.rule_q.cpu() + th.as_tensor(draws, dtype=policy.rule_q.dtype))


def run(
    algo: str,
    env_id: str,
    seed: int,
    budget: int,
    evals: int,
    episodes: int,
    conf_file: Path,
    perturb: float = 0.0,
    perturb_seed: int = 0,
    trained: list[Any] | None = None,
) -> dict[str, Any]:
    """
    One run of ``algo`` on ``env_id`` under the protocol above; ``trained``, if given, receives the trained model and
    its entry (``benchmarks/episode_returns.py`` evaluates it further).
    """
    model, entry = make_model(algo, env_id, seed, conf_file, perturb, perturb_seed)
    eval_env = make_vec_env(
        env_id, n_envs=1, seed=10_000 + seed, env_kwargs=entry["env_kwargs"], wrapper_class=entry["wrapper_class"]
    )
    eval_freq = max(1, budget // evals // entry["n_envs"])
    # EvalCallback keeps its results only with a log path (its evaluations.npz is not needed here).
    log_path = tempfile.mkdtemp(prefix="friq_bench_")
    callback = TimedEvalCallback(
        eval_env, n_eval_episodes=episodes, eval_freq=eval_freq, log_path=log_path, deterministic=True, verbose=0
    )
    start = time.perf_counter()
    model.learn(budget, callback=callback)
    wall = time.perf_counter() - start - callback.eval_seconds
    curve = np.asarray(callback.evaluations_results, dtype=np.float64)
    shutil.rmtree(log_path, ignore_errors=True)
    if trained is not None:
        trained.extend([model, entry])
    return dict(
        algo=algo,
        env=env_id,
        seed=seed,
        budget=budget,
        timesteps=[int(t) for t in callback.evaluations_timesteps],
        curve=[float(r) for r in curve.mean(axis=1)],
        final_mean=float(curve[-1].mean()),
        final_std=float(curve[-1].std()),
        wall=wall,
        steps_per_s=model.num_timesteps / wall,
        rules=int(model.policy.n_rules) if algo == "friq" else None,
    )


def first_reach(row: dict[str, Any], threshold: float) -> int | None:
    return next((t for t, r in zip(row["timesteps"], row["curve"]) if r >= threshold), None)


def summary(rows: list[dict[str, Any]], threshold: float) -> dict[str, Any]:
    finals = np.array([r["final_mean"] for r in rows])
    reaches = [t for t in (first_reach(r, threshold) for r in rows) if t is not None]
    return dict(
        n=len(rows),
        budget=rows[0]["budget"],
        final_mean=float(finals.mean()),
        final_std=float(finals.std()),
        final_ok=int((finals >= threshold).sum()),
        reached=len(reaches),
        median_reach=float(np.median(reaches)) if reaches else None,
        wall=float(np.median([r["wall"] for r in rows])),
        speed=float(np.median([r["steps_per_s"] for r in rows])),
        rules=rows[0]["rules"],
    )


def report(results: dict[str, list[dict[str, Any]]], header: list[str]) -> str:
    lines = [
        *header,
        "",
        "| env | algorithm | timesteps | seeds | final eval mean +- std over seeds | seeds with final >= threshold |"
        " seeds reaching it at an evaluation | median first step at threshold | wall s (median) | steps/s (median) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    ratios = [
        "",
        "FRIQ / baseline on the seeds both ran (medians over them; step ratio only where both reach the threshold on some"
        " seed):",
        "",
        "| env | baseline | seeds compared | final mean FRIQ - baseline | wall time ratio | steps/s ratio |"
        " first-step-at-threshold ratio |",
        "|---|---|---|---|---|---|---|",
    ]
    for env_id, rows in results.items():
        threshold = ENVS[env_id]["threshold"]
        stats = {}
        for algo in ("friq", ENVS[env_id]["baseline"]):
            algo_rows = [r for r in rows if r["algo"] == algo]
            if not algo_rows:
                continue
            s = stats[algo] = summary(algo_rows, threshold)
            name = f"FRIQ ({s['rules']} rules)" if algo == "friq" else f"{algo.upper()} (RL Zoo)"
            reach = f"{s['median_reach']:.0f}" if s["median_reach"] is not None else "-"
            lines.append(
                f"| {env_id} (>= {threshold:g}) | {name} | {s['budget']} | {s['n']} "
                f"| {s['final_mean']:.1f} +- {s['final_std']:.1f} | {s['final_ok']}/{s['n']} | {s['reached']}/{s['n']} "
                f"| {reach} | {s['wall']:.1f} | {s['speed']:.0f} |"
            )
        if len(stats) == 2:
            baseline = ENVS[env_id]["baseline"]
            common = {r["seed"] for r in rows if r["algo"] == "friq"} & {r["seed"] for r in rows if r["algo"] == baseline}
            if not common:
                continue
            paired = [[r for r in rows if r["algo"] == algo and r["seed"] in common] for algo in ("friq", baseline)]
            f, b = (summary(algo_rows, threshold) for algo_rows in paired)
            reach = f"{f['median_reach'] / b['median_reach']:.2f}" if f["median_reach"] and b["median_reach"] else "-"
            ratios.append(
                f"| {env_id} | {baseline.upper()} | {len(common)} | {f['final_mean'] - b['final_mean']:+.1f} "
                f"| {f['wall'] / b['wall']:.2f} | {f['speed'] / b['speed']:.2f} | {reach} |"
            )
    lines += ratios
    lines += ["", "Final evaluation per seed (mean of the evaluation episodes):", ""]
    for env_id, rows in results.items():
        for algo in ("friq", ENVS[env_id]["baseline"]):
            finals = [f"{r['final_mean']:.1f}" for r in rows if r["algo"] == algo]
            if finals:
                lines.append(f"- {env_id}, {algo.upper()}: " + ", ".join(finals))
    return "\n".join(lines)


def plot(env_id: str, rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for algo, color in (("friq", "tab:blue"), (ENVS[env_id]["baseline"], "tab:orange")):
        algo_rows = [r for r in rows if r["algo"] == algo]
        if not algo_rows:
            continue
        curves = np.array([r["curve"] for r in algo_rows])
        steps = algo_rows[0]["timesteps"]
        ax.plot(steps, curves.mean(axis=0), color=color, label=f"{algo.upper()} (mean of {len(algo_rows)} seeds)")
        ax.fill_between(steps, curves.min(axis=0), curves.max(axis=0), color=color, alpha=0.2)
    ax.axhline(ENVS[env_id]["threshold"], color="grey", ls="--", lw=1)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("evaluation reward (deterministic)")
    ax.set_title(f"{env_id}: FRIQ vs {ENVS[env_id]['baseline'].upper()} (RL Zoo settings), min-max band")
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=list(ENVS), choices=list(ENVS))
    parser.add_argument("--seeds", type=int, default=5, help="number of seeds")
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--algos", nargs="+", default=["friq", "baseline"], choices=["friq", "baseline"])
    parser.add_argument("--evals", type=int, default=10, help="evaluations per run (the last one at the budget)")
    parser.add_argument("--episodes", type=int, default=20, help="episodes per evaluation")
    parser.add_argument("--budget-scale", type=float, default=1.0, help="multiply every env's step budget")
    parser.add_argument("--quick", action="store_true", help="1 seed, budgets / 10, 2 evaluations of 5 episodes")
    parser.add_argument("--conf-file", type=Path, default=DEFAULT_CONF_FILE, help="FRIQ hyperparameters")
    parser.add_argument("--out", type=Path, default=None, help="default benchmarks/results/run (quick: .../run_quick)")
    parser.add_argument("--report-only", action="store_true", help="rebuild run.md and the figures from the json files")
    parser.add_argument(
        "--perturb",
        type=float,
        default=0.0,
        help="FRIQ only: move every initial consequent by a uniform draw from [-x, x] (ensembles over small perturbations)",
    )
    parser.add_argument("--perturb-seed", type=int, default=0, help="seeds the --perturb draws")
    parser.add_argument(
        "--set",
        nargs="+",
        default=[],
        metavar="KEY=VALUE",
        help="FRIQ only: set these keys (values read as YAML) in the conf file's entries of --envs (a candidate)",
    )
    parser.add_argument(
        "--resume", action="store_true", help="keep the runs already in the json files and skip their (algorithm, seed)"
    )
    args = parser.parse_args()
    if args.quick:
        args.seeds, args.budget_scale, args.evals, args.episodes = 1, 0.1, 2, 5
    out = args.out or Path("benchmarks/results") / ("run_quick" if args.quick else "run")
    out.mkdir(parents=True, exist_ok=True)
    th.set_num_threads(1)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    shipped = args.conf_file.resolve() == DEFAULT_CONF_FILE.resolve()
    settings_line = f"FRIQ settings: {'sb3_friq/hyperparams/friq.yml' if shipped else args.conf_file}"
    if args.set and not args.report_only:
        settings_line += f" with {' '.join(args.set)} in {', '.join(args.envs)}"
        args.conf_file = conf_with_settings(args.conf_file, args.envs, args.set)

    started = time.perf_counter()
    if not args.report_only:
        for env_id in args.envs:
            budget = int(ENVS[env_id]["budget"] * args.budget_scale)
            path = out / f"{env_id.replace('/', '-')}.json"
            protocol = dict(evals=args.evals, episodes=args.episodes, budget_scale=args.budget_scale)
            if args.perturb:  # recorded only when used, so that older files stay comparable under --resume
                protocol["perturb"], protocol["perturb_seed"] = args.perturb, args.perturb_seed
            # FRIQ's settings as read (a changed friq.yml must not mix with runs of the old one under --resume).
            protocol["friq_settings"] = repr(yaml.safe_load(args.conf_file.read_text()).get(env_id))
            rows: list[dict[str, Any]] = []
            commands = [dict(command=" ".join(sys.argv), date=date.today().isoformat())]
            if args.resume and path.exists():
                earlier = json.loads(path.read_text())
                # Keys written before a key existed are not compared (a file without a protocol is taken as it is).
                before = earlier.get("protocol", {})
                differs = any(before[key] != protocol[key] for key in before.keys() & protocol.keys())
                perturbed = [(p.get("perturb", 0.0), p.get("perturb_seed", 0)) for p in (before, protocol)]
                if differs or perturbed[0] != perturbed[1]:
                    raise SystemExit(f"{path} was run with {before}, not {protocol}: use another --out")
                rows = earlier["rows"]
                commands = earlier.get("commands", [dict(command=earlier["command"], date=earlier["date"])]) + commands
            done = {(r["algo"], r["seed"]) for r in rows}
            for seed in seeds:
                for algo in args.algos:
                    name = "friq" if algo == "friq" else ENVS[env_id]["baseline"]
                    if (name, seed) in done:
                        continue
                    row = run(
                        name, env_id, seed, budget, args.evals, args.episodes, args.conf_file, args.perturb, args.perturb_seed
                    )
                    rows.append(row)
                    data = dict(
                        command=" ".join(sys.argv), date=date.today().isoformat(), commands=commands, protocol=protocol,
                        rows=rows,
                    )  # fmt: skip
                    path.write_text(json.dumps(data))
                    print(
                        f"{env_id} {name:4s} seed {seed}: final {row['final_mean']:7.1f} +- {row['final_std']:5.1f}, "
                        f"{row['wall']:6.1f} s, {row['steps_per_s']:6.0f} steps/s, curve {[round(r) for r in row['curve']]}",
                        flush=True,
                    )

    results: dict[str, list[dict[str, Any]]] = {}
    commands, protocols = set(), set()
    for env_id in ENVS:
        path = out / f"{env_id.replace('/', '-')}.json"
        if path.exists():  # every env of the folder, also those run by other invocations (--envs A, then --envs B)
            data = json.loads(path.read_text())
            results[env_id] = data["rows"]
            for entry in data.get("commands", [dict(command=data["command"], date=data["date"])]):
                commands.add(f"`python {entry['command']}` ({entry['date']})")
            p = data.get("protocol", dict(evals=args.evals, episodes=args.episodes, budget_scale=args.budget_scale))
            protocols.add(
                f"budget x {p['budget_scale']:g}, {p['evals']} evaluations per run of {p['episodes']} deterministic episodes"
            )
            plot(env_id, data["rows"], out / f"{env_id.replace('/', '-')}.png")
    header = [
        f"Commands: {'; '.join(sorted(commands))}; machine: {machine()}.",
        f"Protocol: each env's step budget for both algorithms ({'; '.join(sorted(protocols))}; EvalCallback); "
        f"final = the evaluation at the end of training. {settings_line} (each json file's protocol records the entry "
        "as run); baselines: rl_zoo3's installed dqn.yml / sac.yml.",
    ]
    if not args.report_only:
        header.append(f"This invocation: {time.perf_counter() - started:.0f} s in all.")
    table = report(results, header)
    (out / "run.md").write_text(table + "\n")
    print("\n" + table)
    print(f"wrote {out / 'run.md'}")


if __name__ == "__main__":
    main()
