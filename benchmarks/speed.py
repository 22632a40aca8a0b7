"""
Speed of FRIQ inside SB3, all in one run with ``torch.set_num_threads(1)`` (issues 6 and 11):

1. steps/s of ``learn()`` on ``sb3_friq/CartPolePaper-v0`` with the paper's 2268-rule base and on CartPole-v1 with a
   2268-rule grid, beside the SB3 loop floor (DQN, random actions, no training: ``learning_starts`` above the
   budget, epsilon 1) and DQN with its default and RL Zoo settings, as ratios to the floor on the same env;
2. time per ``q_values`` call and ``learn()`` steps/s against the rule count, 10^3 to 10^6 rules (full grids on
   CartPole-v1 with 2 actions, and on the paper cart-pole with 21 action cores), exact and with ``neighbourhood``,
   with the neighbourhood's measured error against exact FIVE;
3. aggregate env steps/s with ``n_envs`` = 1, 8, 32 on the paper cart-pole, as a ``DummyVecEnv`` of gym envs and as
   the NumPy-vectorised ``CartPolePaperVecEnv``;
4. batched ``q_values`` on fresh (never memoised) observations against the learning loop's one-plan-per-observation
   path, per observation (issue 11).

Part 1 also runs ``preset("CartPole-v1", hand_placed=True)`` (continuous observations, no exact hits; the documented
settings until issue 12's twenty-third round) and ``replay=True``. Every rate is CPU time of this process
(``clock``), so that the other work of a shared machine does not land on one contender.

Every figure is a median over interleaved repeats (the machines are shared and noisy: read the ratios).

    python benchmarks/speed.py            # about 15 minutes on 2 cores
    python benchmarks/speed.py --quick    # about 3 minutes
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
import timeit
import warnings
from collections.abc import Callable
from datetime import date
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

import sb3_friq  # noqa: F401  (registers sb3_friq/CartPolePaper-v0)
from sb3_friq import FRIQ, FiveRuleBase
from sb3_friq.envs import CartPolePaperVecEnv
from sb3_friq.paper import PAPER_ACTION_CORES, paper_policy_kwargs
from sb3_friq.presets import preset

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cartpole import DQN_ZOO, machine  # RL Zoo's CartPole-v1 DQN settings and the machine line


def hand_placed_preset() -> dict[str, Any]:
    """The hand-placed CartPole-v1 preset (2450 rules), the documented settings until issue 12's twenty-third round."""
    return preset("CartPole-v1", hand_placed=True)


RESULTS = Path(__file__).resolve().parent / "results"
PRESET = "FRIQ, preset('CartPole-v1') (2450 rules, continuous: no hits)"
PRESET_REPLAY = "FRIQ, preset('CartPole-v1'), replay=True"
PAPER_REPLAY = "FRIQ, paper rule base, two s1 states, replay=True"
PAPER_ID = "sb3_friq/CartPolePaper-v0"
# CartPole-v1 bounds used for grids (the velocities are unbounded in the space): the failure limits and the
# range a random policy visits.
CARTPOLE_LOW, CARTPOLE_HIGH = [-2.4, -3.0, -0.21, -3.5], [2.4, 3.0, 0.21, 3.5]


class DiscreteCores(gym.ActionWrapper):
    """The paper cart-pole with ``Discrete(21)`` actions (the paper's action cores), so that DQN can run on it."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.action_space = gym.spaces.Discrete(len(PAPER_ACTION_CORES))

    def action(self, action: int) -> np.ndarray:
        return np.array([PAPER_ACTION_CORES[int(action)]], dtype=np.float32)


def paper_env(quantize: str | None = "two_s1", discrete: bool = False) -> gym.Env:
    env = gym.make(PAPER_ID, initial_state="martin", quantize=quantize)
    return DiscreteCores(env) if discrete else env


#: The clock of every rate: this process's CPU time (SB3 and FRIQ run on one thread here), so that other work on the
#: shared 2-core machine does not count against whichever contender it happened to run beside.
clock = time.process_time


class StepClock(BaseCallback):
    """Times the steps themselves: from the first step's callback to the last, leaving out learn()'s set-up (CPU time
    of this process, see ``clock``)."""

    def __init__(self) -> None:
        super().__init__()
        self.first: float | None = None
        self.last = 0.0
        self.first_timesteps = 0

    def _on_step(self) -> bool:
        now = clock()
        if self.first is None:
            self.first, self.first_timesteps = now, self.num_timesteps
        self.last = now
        return True

    def rate(self) -> float:
        assert self.first is not None
        return (self.num_timesteps - self.first_timesteps) / (self.last - self.first)


def median_rate(make: Callable[[], BaseAlgorithm], steps: int, repeats: int) -> float:
    """
    Median env steps/s of ``learn(steps)`` over fresh models, timed from the first step to the last (model
    construction, a 200-step warm-up and learn()'s own set-up are not timed). learn() counts the steps of all envs.
    """
    rates = []
    for _ in range(repeats):
        model = make()
        model.learn(200)
        clock = StepClock()
        model.learn(steps, reset_num_timesteps=False, callback=clock)
        rates.append(clock.rate())
    return statistics.median(rates)


def floor(env: Any, train_freq: int = 4) -> Callable[[], BaseAlgorithm]:
    """SB3's off-policy loop alone: DQN that never trains and always acts at random."""
    return lambda: DQN(
        "MlpPolicy", env() if callable(env) else env, learning_starts=10**9, exploration_initial_eps=1.0,
        exploration_final_eps=1.0, train_freq=train_freq, seed=0,
    )  # fmt: skip


def grid_cores(counts: list[int], low: list[float], high: list[float]) -> list[list[float]]:
    return [np.linspace(lo, hi, k).tolist() for lo, hi, k in zip(low, high, counts)]


# ---------------------------------------------------------------------------------------------------- part 1
def part_learn(steps: int, repeats: int) -> list[dict[str, Any]]:
    cartpole_2268 = dict(state_cores=grid_cores([6, 7, 9, 3], CARTPOLE_LOW, CARTPOLE_HIGH))  # 1134 * 2 = 2268 rules
    paper = dict(policy_kwargs=paper_policy_kwargs(), gamma=1.0, learning_rate=0.3)
    floor_4, floor_1, dqn = "floor (DQN random, train_freq 4)", "floor (DQN random, train_freq 1)", "DQN default settings"
    contenders: dict[tuple[str, str], Callable[[], BaseAlgorithm]] = {
        (PAPER_ID, floor_4): floor(lambda: paper_env(discrete=True)),
        (PAPER_ID, floor_1): floor(lambda: paper_env(discrete=True), train_freq=1),
        (PAPER_ID, dqn): lambda: DQN("MlpPolicy", paper_env(discrete=True), seed=0),
        (PAPER_ID, "FRIQ, paper rule base, two s1 states (all exact hits)"): lambda: FRIQ(
            "FiveRuleBase", paper_env(), seed=0, **paper
        ),
        (PAPER_ID, "FRIQ, paper rule base, three s1 states (hits and interpolation)"): lambda: FRIQ(
            "FiveRuleBase", paper_env("three_s1"), seed=0, **paper
        ),
        (PAPER_ID, "FRIQ, paper rule base, two s1 states, train_freq 4"): lambda: FRIQ(
            "FiveRuleBase", paper_env(), seed=0, train_freq=4, **paper
        ),
        ("CartPole-v1", floor_4): floor("CartPole-v1"),
        ("CartPole-v1", floor_1): floor("CartPole-v1", train_freq=1),
        ("CartPole-v1", dqn): lambda: DQN("MlpPolicy", "CartPole-v1", seed=0),
        ("CartPole-v1", "DQN RL Zoo settings"): lambda: DQN("MlpPolicy", "CartPole-v1", seed=0, **DQN_ZOO),
        ("CartPole-v1", "FRIQ, 2268-rule grid"): lambda: FRIQ(
            "FiveRuleBase", "CartPole-v1", seed=0, policy_kwargs=cartpole_2268
        ),
        ("CartPole-v1", PRESET): lambda: FRIQ("FiveRuleBase", "CartPole-v1", seed=0, **hand_placed_preset()),
        ("CartPole-v1", PRESET_REPLAY): lambda: FRIQ(
            "FiveRuleBase", "CartPole-v1", seed=0, replay=True, **hand_placed_preset()
        ),
        (PAPER_ID, PAPER_REPLAY): lambda: FRIQ("FiveRuleBase", paper_env(), seed=0, replay=True, **paper),
    }
    rates: dict[tuple[str, str], list[float]] = {key: [] for key in contenders}
    for _ in range(repeats):  # interleaved: every contender once per round
        for key, make in contenders.items():
            training_dqn = key[1].startswith("DQN") or "replay" in key[1]  # slow: fewer steps
            rates[key].append(median_rate(make, steps // 4 if training_dqn else steps, 1))
    medians = {key: statistics.median(values) for key, values in rates.items()}
    return [
        dict(
            env=env,
            contender=name,
            steps_per_s=rate,
            vs_floor=rate / medians[(env, floor_4)],
            vs_floor_train_freq_1=rate / medians[(env, floor_1)],
            vs_dqn_default=rate / medians[(env, dqn)],
        )
        for (env, name), rate in medians.items()
    ]


# ---------------------------------------------------------------------------------------------------- part 2
CARTPOLE_GRIDS = {1_000: [5, 5, 5, 4], 10_000: [10, 10, 10, 5], 100_000: [25, 20, 10, 10], 1_000_000: [25, 20, 20, 50]}
# Paper cart-pole grids that keep the quantised observations on cores, so that every observation is an exact
# hit: the paper's cores, refined (theta keeps the multiples of 3 degrees, x_dot keeps -1, 0, 1). Cores per state
# dimension; the rule count is their product times the 21 action cores.
PAPER_GRIDS = {
    "the paper's": [2, 3, 9, 2],  # 2268 rules
    "refined": [2, 5, 17, 3],  # 10,710 rules
    "refined ": [2, 7, 57, 6],  # 100,548 rules
    "refined  ": [2, 17, 465, 3],  # 996,030 rules
}


def paper_grid(counts: list[int]) -> dict[str, Any]:
    kwargs = paper_policy_kwargs()
    kwargs["state_cores"] = [
        np.linspace(-1.0, 1.0, counts[0]).tolist(),
        np.linspace(-1.0, 1.0, counts[1]).tolist(),
        np.linspace(-np.radians(12), np.radians(12), counts[2]).tolist(),
        np.linspace(-1.0, 1.0, counts[3]).tolist(),
    ]
    kwargs.pop("labels")
    return kwargs


def q_values_time(policy: FiveRuleBase, obs: np.ndarray, number: int) -> float:
    tensor = th.as_tensor(obs.reshape(1, -1))
    policy.q_values(tensor)
    return min(timeit.repeat(lambda: policy.q_values(tensor), number=number, repeat=3, timer=clock)) / number


def neighbourhood_error(counts: list[int], h: int, lam: float | None, n_states: int = 64) -> dict[str, float]:
    """Largest |Q~_window - Q~| over random states, relative to the q range, for random and for smooth consequents."""
    space = gym.spaces.Box(np.array(CARTPOLE_LOW), np.array(CARTPOLE_HIGH), dtype=np.float64)
    cores = grid_cores(counts, CARTPOLE_LOW, CARTPOLE_HIGH)
    exact = FiveRuleBase(space, gym.spaces.Discrete(2), state_cores=cores, lam=lam)
    window = FiveRuleBase(space, gym.spaces.Discrete(2), state_cores=cores, lam=lam, neighbourhood=h)
    rng = np.random.default_rng(0)
    states = th.as_tensor(rng.uniform(CARTPOLE_LOW, CARTPOLE_HIGH, (n_states, 4)))
    points = exact.rule_points
    consequents = {
        "random": th.as_tensor(rng.uniform(0.0, 1.0, exact.n_rules)),
        "smooth": th.sin(points[:, 0]) + th.cos(3.0 * points[:, 2] / 0.21) * points[:, 3] + 0.3 * points[:, 4] * points[:, 1],
    }
    errors = {}
    for kind, q in consequents.items():
        exact.rule_q.copy_(q)
        window.rule_q.copy_(q)
        error = (window.q_values(states) - exact.q_values(states)).abs().max()
        errors[kind] = float(error / (q.max() - q.min()))
    return errors


def part_rules(quick: bool) -> list[dict[str, Any]]:
    rows = []
    rng = np.random.default_rng(0)
    off_core = rng.uniform(CARTPOLE_LOW, CARTPOLE_HIGH).astype(np.float32)
    for target, counts in CARTPOLE_GRIDS.items():
        cores = grid_cores(counts, CARTPOLE_LOW, CARTPOLE_HIGH)
        for h, lam in [(None, None), (2, None), (2, 8.0)]:
            if h is None and target == 1_000_000 and quick:
                continue
            kwargs = dict(state_cores=cores, neighbourhood=h, lam=lam)

            def make(kwargs: dict[str, Any] = kwargs) -> FRIQ:
                return FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=kwargs, seed=0)

            model = make()
            exact = h is None
            steps = {1_000: 3000, 10_000: 2000, 100_000: 400, 1_000_000: 40}[target] if exact else 1500
            steps = max(20, steps // 4) if quick else steps
            row = dict(
                env="CartPole-v1",
                rules=model.policy.n_rules,
                mode="exact" if exact else f"neighbourhood h={h}, lam={model.policy.lam:g}",
                q_values_us=1e6 * q_values_time(model.policy, off_core, 3 if target == 1_000_000 else 20),
                learn_steps_per_s=median_rate(make, steps, 1),
            )
            if not exact and target >= 100_000:
                row.update({f"error_{k}_q": v for k, v in neighbourhood_error(counts, h, lam).items()})
            rows.append(row)
            print(row, flush=True)
    for what, counts in PAPER_GRIDS.items():
        kwargs = paper_grid(counts)

        def make_paper(kwargs: dict[str, Any] = kwargs) -> FRIQ:
            return FRIQ("FiveRuleBase", paper_env(), policy_kwargs=kwargs, gamma=1.0, seed=0)

        model = make_paper()
        on_core = paper_env().reset(seed=0)[0]
        row = dict(
            env="sb3_friq/CartPolePaper-v0 (two s1 states)",
            rules=model.policy.n_rules,
            mode=f"exact, {what.strip()} grid (observations hit)",
            q_values_us=1e6 * q_values_time(model.policy, on_core, 200),
            learn_steps_per_s=median_rate(make_paper, 1000 if quick else 4000, 1),
        )
        rows.append(row)
        print(row, flush=True)
    return rows


# ---------------------------------------------------------------------------------------------------- part 3
class DiscreteCoresVec(VecEnvWrapper):
    """The vectorised paper cart-pole with ``Discrete(21)`` actions, for DQN's loop floor."""

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv, action_space=gym.spaces.Discrete(len(PAPER_ACTION_CORES)))
        self.cores = np.asarray(PAPER_ACTION_CORES, dtype=np.float32)

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(self.cores[np.asarray(actions, dtype=np.int64)].reshape(-1, 1))

    def reset(self) -> Any:
        return self.venv.reset()

    def step_wait(self) -> Any:
        return self.venv.step_wait()


def part_envs(steps: int, repeats: int) -> list[dict[str, Any]]:
    paper_kwargs = dict(initial_state="martin", quantize="two_s1")
    rows = []
    for vectorised in (False, True):
        for n_envs in (1, 8, 32):

            def make_env(n_envs: int = n_envs, vectorised: bool = vectorised) -> VecEnv:
                if vectorised:
                    return CartPolePaperVecEnv(n_envs, **paper_kwargs)
                return make_vec_env(PAPER_ID, n_envs=n_envs, seed=0, env_kwargs=paper_kwargs)

            def friq(make_env: Callable[[], VecEnv] = make_env) -> FRIQ:
                return FRIQ("FiveRuleBase", make_env(), policy_kwargs=paper_policy_kwargs(), gamma=1.0, seed=0)

            def loop(n_envs: int = n_envs, vectorised: bool = vectorised) -> DQN:
                if vectorised:
                    return floor(DiscreteCoresVec(CartPolePaperVecEnv(n_envs, **paper_kwargs)))()
                return floor(make_vec_env(lambda: paper_env(discrete=True), n_envs=n_envs, seed=0))()

            friq_rates, floor_rates = [], []
            for _ in range(repeats):
                friq_rates.append(median_rate(friq, steps, 1))
                floor_rates.append(median_rate(loop, steps, 1))
            row = dict(
                vec_env="CartPolePaperVecEnv (NumPy)" if vectorised else "DummyVecEnv of gym envs",
                n_envs=n_envs,
                friq_env_steps_per_s=statistics.median(friq_rates),
                floor_env_steps_per_s=statistics.median(floor_rates),
            )
            row["vs_floor"] = row["friq_env_steps_per_s"] / row["floor_env_steps_per_s"]
            rows.append(row)
            print(row, flush=True)
    return rows


# ---------------------------------------------------------------------------------------------------- part 4
def part_batched(repeats: int) -> list[dict[str, Any]]:
    """
    Per observation, on fresh observations (no memo hit): the batched ``q_values`` of 1,000 observations against the
    learning loop's way (one plan per observation, then its conclusions), preset('CartPole-v1') and a 10^5-rule grid.
    """
    rows = []
    rng = np.random.default_rng(0)
    grid_100k = dict(state_cores=grid_cores(CARTPOLE_GRIDS[100_000], CARTPOLE_LOW, CARTPOLE_HIGH))
    for name, kwargs in (
        ("preset('CartPole-v1')", hand_placed_preset()["policy_kwargs"]),
        ("10^5-rule grid", grid_100k),
    ):
        model = FRIQ("FiveRuleBase", "CartPole-v1", seed=0, policy_kwargs=kwargs)
        policy = model.policy
        count = 1000 if policy.n_rules < 10_000 else 100
        batched, online = [], []
        for _ in range(repeats):
            states = rng.uniform(CARTPOLE_LOW, CARTPOLE_HIGH, (count, 4)).astype(np.float32)
            policy.engine.cache.clear()
            started = clock()
            policy.q_values(states)
            batched.append((clock() - started) / count)
            policy.engine.cache.clear()
            started = clock()
            for state in states:
                policy.engine.plan_of(state[None]).q_values(policy.q_array)
            online.append((clock() - started) / count)
        row = dict(
            rule_base=name,
            rules=policy.n_rules,
            batched_q_values_us_per_obs=1e6 * statistics.median(batched),
            online_plan_and_q_us_per_obs=1e6 * statistics.median(online),
        )
        row["batched_vs_online"] = row["online_plan_and_q_us_per_obs"] / row["batched_q_values_us_per_obs"]
        rows.append(row)
        print(row, flush=True)
    return rows


# ---------------------------------------------------------------------------------------------------- report
def table(rows: list[dict[str, Any]], columns: list[str]) -> str:
    def cell(value: Any) -> str:
        if isinstance(value, float):
            return f"{value:.3g}" if abs(value) < 1 else f"{value:,.0f}" if abs(value) >= 100 else f"{value:.2f}"
        return str(value)

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(cell(row.get(c, "")) for c in columns) + " |" for row in rows]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="fewer steps and repeats (a few minutes)")
    parser.add_argument("--repeats", type=int, default=None, help="interleaved repeats of part 1 and 3 (default 3, quick 1)")
    parser.add_argument("--parts", nargs="*", type=int, default=[1, 2, 3, 4], help="which parts to run")
    args = parser.parse_args()
    th.set_num_threads(1)
    warnings.filterwarnings("ignore", category=UserWarning)
    steps, repeats = (4000, 1) if args.quick else (20_000, 3)
    repeats = args.repeats or repeats
    started = time.perf_counter()
    header = (
        f"`python benchmarks/speed.py {' '.join(sys.argv[1:])}` on {date.today().isoformat()}, {machine()}; "
        "rates in CPU time of the benchmark process (the machine is shared)."
    )
    out: dict[str, Any] = {"command": header}
    report = ["# FRIQ speed inside SB3", "", header, ""]
    if 1 in args.parts:
        out["learn"] = part_learn(steps, repeats)
        report += [
            "## 1. learn() steps/s, one env (median of interleaved repeats; ratios to the same env's figures)",
            "",
            table(out["learn"], ["env", "contender", "steps_per_s", "vs_floor", "vs_floor_train_freq_1", "vs_dqn_default"]),
            "",
        ]
    if 2 in args.parts:
        out["rules"] = part_rules(args.quick)
        report += [
            "## 2. Cost against the rule count (one env; q_values for one observation off the cores on CartPole-v1,",
            "on the cores of the paper cart-pole)",
            "",
            table(
                out["rules"], ["env", "rules", "mode", "q_values_us", "learn_steps_per_s", "error_random_q", "error_smooth_q"]
            ),
            "",
            "error_*: largest |Q~ window - Q~ exact| over 64 random states, divided by (max q - min q), with random",
            "uniform consequents and with smooth ones.",
            "",
        ]
    if 3 in args.parts:
        out["envs"] = part_envs(steps * 2, repeats)
        report += [
            "## 3. Aggregate env steps/s on the paper cart-pole (two s1 states, 2268 rules), floor: DQN random, no training",
            "",
            table(out["envs"], ["vec_env", "n_envs", "friq_env_steps_per_s", "floor_env_steps_per_s", "vs_floor"]),
            "",
        ]
    if 4 in args.parts:
        out["batched"] = part_batched(3 if args.quick else 7)
        report += [
            "## 4. Batched q_values against the learning loop's plans, per fresh observation (median of repeats)",
            "",
            table(
                out["batched"],
                ["rule_base", "rules", "batched_q_values_us_per_obs", "online_plan_and_q_us_per_obs", "batched_vs_online"],
            ),
            "",
        ]
    minutes = (time.perf_counter() - started) / 60
    report.append(f"Whole run: {minutes:.1f} minutes.")
    RESULTS.mkdir(exist_ok=True)
    name = "speed_quick" if args.quick else "speed"
    (RESULTS / f"{name}.md").write_text("\n".join(report) + "\n")
    (RESULTS / f"{name}.json").write_text(json.dumps(out, indent=1) + "\n")
    print("\n".join(report))


if __name__ == "__main__":
    main()
