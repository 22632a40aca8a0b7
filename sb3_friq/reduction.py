"""
Reduction of FIVE rule bases (``docs/method.md`` section 6, "Reduction").

A learned rule base usually holds many rules that the greedy policy does not need. The strategies here propose
changes to the rule base (remove rules, merge similar rules, replace an antecedent by "don't care", cluster the
rules); every proposal is applied with :meth:`~sb3_friq.policies.FiveRuleBase.set_rules`, checked by a
*validator* (for example :class:`GreedyValidator`: greedy episodes that must still succeed within a reward
tolerance) and kept only if the validator accepts it; otherwise the previous rules are restored exactly.

.. code-block:: python

    from sb3_friq.reduction import GreedyValidator, reduce_rule_base, MIN_Q, HALF_GROUP_REMOVAL

    validator = GreedyValidator(lambda: gym.make("sb3_friq/CartPolePaper-v0", quantize="two_s1"))
    report = reduce_rule_base(model, validator, strategies=(HALF_GROUP_REMOVAL, MIN_Q))
    print(report)   # rules before and after, and per strategy what was tried and kept

A validator is any callable ``validate(policy) -> bool`` that receives the
:class:`~sb3_friq.policies.FiveRuleBase` with the candidate rules in place.
"""

from __future__ import annotations

import copy
import math
import numbers
import time
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th

from sb3_friq import five
from sb3_friq.angles import angle_observations, recorded_states
from sb3_friq.policies import NEAREST_RULES_HINT, WINDOW_LOST_WARNING, FiveRuleBase, TakagiSugenoRuleBase, rule_keys

#: A validator: ``True`` when the policy, with the candidate rules in place, still does its job.
Validator = Callable[[FiveRuleBase], bool]

#: Success criteria of :class:`GreedyValidator`.
SUCCESS_CRITERIA = ("auto", "is_success", "reward", "both")


# ---------------------------------------------------------------------------------------------------- validation
@dataclass
class Evaluation:
    """
    Outcome of the greedy episodes of one validation.

    :param rewards: total reward of every episode
    :param lengths: steps of every episode
    :param successes: ``info["is_success"]`` at the end of every episode (``None`` where the env did not say)
    """

    rewards: list[float]
    lengths: list[int]
    successes: list[bool | None]

    @property
    def mean_reward(self) -> float:
        """Mean total reward over the episodes."""
        return float(np.mean(self.rewards)) if self.rewards else math.nan

    @property
    def all_succeeded(self) -> bool:
        """Every episode ended with ``info["is_success"]`` True."""
        return bool(self.successes) and all(success is True for success in self.successes)


class GreedyValidator:
    """
    Runs greedy episodes (``predict(obs, deterministic=True)``) and says whether the agent still succeeds.

    Episode ``i`` of every validation starts with ``env.reset(seed=seed + i)``, so that a validation of the same
    rules always gives the same result (for deterministic environments and the deterministic greedy policy).
    Within one validation the rules do not change, so the greedy action of each observation value is computed
    once and reused (quantised observations repeat).

    With an env factory the episodes run in lockstep (``lockstep``): one env per episode, made once, and one batched
    ``predict`` per step for the observations of every episode still running, instead of one call per observation.
    Each episode still sees only its own env, resets and actions, so the episodes are those of the sequential
    evaluation; only the greedy actions are computed over a batch, which can round a near-tie between two actions'
    values the other way (the two evaluations are compared in ``tests/test_reduction.py``).

    The *reference* is the evaluation of the unreduced rule base: :func:`reduce_rule_base` calls
    :meth:`calibrate` before its first change (a validator called without calibration calibrates on its first
    policy). Success criteria (``success``):

    - ``"is_success"``: every episode must end with ``info["is_success"]`` True (e.g. 1000 steps survived on
      ``sb3_friq/CartPolePaper-v0``); an episode cut at ``max_steps`` without that key fails;
    - ``"reward"``: the mean episode reward must be at least ``reference - allowed``, where ``allowed`` is
      ``reward_tolerance`` (absolute, in reward units) or, with ``relative_tolerance=True``,
      ``reward_tolerance * |reference|``. A higher reward than the reference always passes;
    - ``"both"``: both of the above;
    - ``"auto"`` (default): ``"is_success"`` when every reference episode reported ``is_success``, else ``"reward"``.

    :param env: a Gymnasium env, or a callable that makes one (called once, on first use). It must present
        observations as the policy was trained on them (the same wrappers, e.g. normalisation)
    :param episodes: greedy episodes per validation
    :param seed: seed of the first episode's reset; episode ``i`` uses ``seed + i``
    :param success: ``"auto"``, ``"is_success"``, ``"reward"`` or ``"both"`` (see above)
    :param reward_tolerance: how far (>= 0) the mean reward may fall below the reference
    :param relative_tolerance: ``reward_tolerance`` is a fraction of ``|reference|`` instead of reward units
    :param reference_reward: a fixed reference mean reward; ``None``: measured by :meth:`calibrate`
    :param max_steps: episodes are cut after this many steps (a reduced policy may never reach a terminal state)
    :param cache_actions: memoise the greedy action per observation value within one validation
    :param lockstep: run the episodes side by side with batched greedy actions (``None``: when ``env`` is a factory,
        which the one env per episode needs; ``False``: one episode after the other on one env)
    """

    def __init__(
        self,
        env: gym.Env | Callable[[], gym.Env],
        episodes: int = 1,
        seed: int = 0,
        success: str = "auto",
        reward_tolerance: float = 0.0,
        relative_tolerance: bool = False,
        reference_reward: float | None = None,
        max_steps: int = 100_000,
        cache_actions: bool = True,
        lockstep: bool | None = None,
    ) -> None:
        if not (isinstance(episodes, int) and episodes >= 1):
            raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
        if success not in SUCCESS_CRITERIA:
            raise ValueError(f"success must be one of {SUCCESS_CRITERIA}, got {success!r}")
        if not (math.isfinite(reward_tolerance) and reward_tolerance >= 0):
            raise ValueError(f"reward_tolerance must be finite and >= 0, got {reward_tolerance!r}")
        if reference_reward is not None and not math.isfinite(reference_reward):
            raise ValueError(f"reference_reward must be finite or None, got {reference_reward!r}")
        if not (isinstance(max_steps, int) and max_steps >= 1):
            raise ValueError(f"max_steps must be an integer >= 1, got {max_steps!r}")
        if not (isinstance(env, gym.Env) or callable(env)):
            raise ValueError(f"env must be a gymnasium.Env or a callable that returns one, got {env!r}")
        if lockstep not in (None, True, False):
            raise ValueError(f"lockstep must be True, False or None (when env is a factory), got {lockstep!r}")
        if lockstep and isinstance(env, gym.Env):
            raise ValueError("lockstep=True needs an env factory (one env per episode), got a single gymnasium.Env")
        self.lockstep = (not isinstance(env, gym.Env)) if lockstep is None else bool(lockstep)
        self._episode_envs: list[gym.Env] = []
        self._env_or_factory = env
        self._env: gym.Env | None = env if isinstance(env, gym.Env) else None
        self.episodes = episodes
        self.seed = int(seed)
        self.success = success
        self.reward_tolerance = float(reward_tolerance)
        self.relative_tolerance = bool(relative_tolerance)
        self._fixed_reference = reference_reward is not None
        self.reference_reward: float | None = None if reference_reward is None else float(reference_reward)
        self.reference: Evaluation | None = None
        self.criterion: str | None = None if success == "auto" else success
        self.max_steps = max_steps
        self.cache_actions = bool(cache_actions)
        self.last_evaluation: Evaluation | None = None
        self.calls = 0

    @property
    def env(self) -> gym.Env:
        """The environment of the episodes (made on first use when a factory was given)."""
        if self._env is None:
            self._env = self._make_env()
        return self._env

    def _make_env(self) -> gym.Env:
        env = self._env_or_factory()  # type: ignore[operator]
        if not isinstance(env, gym.Env):
            raise ValueError(f"the env factory must return a gymnasium.Env, got {env!r}")
        return env

    def evaluate(self, policy: Any) -> Evaluation:
        """
        Run the greedy episodes.

        :param policy: anything with ``predict(obs, deterministic=True)``: a :class:`FiveRuleBase` or a FRIQ model
        :return: the episodes' rewards, lengths and ``is_success`` flags
        """
        if self.lockstep:
            return self._evaluate_lockstep(policy)
        env = self.env
        cache: dict[bytes, Any] = {}
        rewards, lengths, successes = [], [], []
        for episode in range(self.episodes):
            obs, _ = env.reset(seed=self.seed + episode)
            total, steps, success = 0.0, 0, None
            while True:
                obs_array = np.asarray(obs)
                key = obs_array.tobytes()
                action = cache.get(key) if self.cache_actions else None
                if action is None:
                    action, _ = policy.predict(obs_array, deterministic=True)
                    if self.cache_actions:
                        cache[key] = action
                obs, reward, terminated, truncated, info = env.step(action)
                total += float(reward)
                steps += 1
                if terminated or truncated or steps >= self.max_steps:
                    flag = info.get("is_success")
                    success = None if flag is None else bool(flag)
                    break
            rewards.append(total)
            lengths.append(steps)
            successes.append(success)
        return Evaluation(rewards, lengths, successes)

    def episode_envs(self, episodes: int) -> list[gym.Env]:
        """
        The first ``episodes`` of the envs the lockstep episodes run in (one per episode, made on first use and kept).

        :param episodes: how many
        """
        while len(self._episode_envs) < episodes:
            self._episode_envs.append(self._make_env())
        return self._episode_envs[:episodes]

    def _evaluate_lockstep(self, policy: Any) -> Evaluation:
        """The episodes of :meth:`evaluate` side by side: one env each, one batched ``predict`` per step."""
        cache: dict[bytes, Any] = {}

        def act(batch: np.ndarray) -> Any:
            if not self.cache_actions:
                return policy.predict(batch, deterministic=True)[0]
            keys = [observation.tobytes() for observation in batch]
            actions = [cache.get(key) for key in keys]
            missing = [j for j, action in enumerate(actions) if action is None]
            if missing:
                computed, _ = policy.predict(batch[missing], deterministic=True)
                for j, action in zip(missing, computed, strict=True):
                    actions[j] = cache[keys[j]] = action
            return actions

        return lockstep_episodes(self.episode_envs(self.episodes), self.seed, self.max_steps, act)

    def calibrate(self, policy: Any) -> Evaluation:
        """
        Measure the reference on the unreduced rule base (the reference reward stays as given if it was fixed in
        the constructor) and settle the ``"auto"`` criterion.

        :param policy: the policy before any change
        :return: its evaluation
        """
        evaluation = self.evaluate(policy)
        self.reference = evaluation
        if not self._fixed_reference:
            self.reference_reward = evaluation.mean_reward
        if self.success == "auto":
            reported = bool(evaluation.successes) and all(s is not None for s in evaluation.successes)
            self.criterion = "is_success" if reported else "reward"
        return evaluation

    @property
    def allowed_drop(self) -> float:
        """How far the mean reward may fall below the reference (reward units)."""
        if self.relative_tolerance:
            return self.reward_tolerance * abs(self.reference_reward or 0.0)
        return self.reward_tolerance

    def passes(self, evaluation: Evaluation) -> bool:
        """
        Whether an evaluation meets the criterion.

        :param evaluation: from :meth:`evaluate`
        """
        criterion = self.criterion or "reward"
        ok = True
        if criterion in ("is_success", "both"):
            ok = ok and evaluation.all_succeeded
        if criterion in ("reward", "both"):
            assert self.reference_reward is not None, "calibrate first"
            ok = ok and evaluation.mean_reward >= self.reference_reward - self.allowed_drop
        return bool(ok)

    def __call__(self, policy: Any) -> bool:
        """
        Validate a policy (calibrating on it first if no reference exists yet).

        :param policy: anything with ``predict(obs, deterministic=True)``
        :return: whether it still succeeds
        """
        if self.criterion is None or (self.reference_reward is None and self.criterion != "is_success"):
            self.calibrate(policy)
        self.calls += 1
        self.last_evaluation = self.evaluate(policy)
        return self.passes(self.last_evaluation)

    def __repr__(self) -> str:
        return (
            f"GreedyValidator(episodes={self.episodes}, seed={self.seed}, success={self.success!r}, "
            f"reward_tolerance={self.reward_tolerance}{' (relative)' if self.relative_tolerance else ''}, "
            f"reference_reward={self.reference_reward}, lockstep={self.lockstep})"
        )


def lockstep_episodes(
    envs: Sequence[gym.Env],
    seed: int,
    max_steps: int,
    act: Callable[[np.ndarray], Any],
    record: list[list[np.ndarray]] | None = None,
) -> Evaluation:
    """
    One episode per env, side by side: env ``i`` is reset with ``seed + i``, and at every step ``act`` gets the
    stacked observations of the episodes still running (in env order) and returns one action for each. An episode
    ends when it terminates, is truncated or reaches ``max_steps`` steps. Each episode sees only its own env, resets
    and actions: they are the episodes one after the other would give, with the actions computed over a batch.

    :param envs: one env per episode
    :param seed: reset seed of the first episode
    :param max_steps: steps per episode at most
    :param act: ``[B, ...]`` observations to ``B`` actions
    :param record: a list that receives, per episode, the observations acted on, in order
    :return: the episodes' rewards, lengths and ``is_success`` flags
    """
    n = len(envs)
    observations = [np.asarray(env.reset(seed=seed + episode)[0]) for episode, env in enumerate(envs)]
    rewards, lengths = [0.0] * n, [0] * n
    successes: list[bool | None] = [None] * n
    if record is not None:
        record.extend([] for _ in range(n))
    running = list(range(n))
    while running:
        batch = np.stack([observations[episode] for episode in running])
        actions = act(batch)
        still_running = []
        for episode, action in zip(running, actions, strict=True):
            if record is not None:
                record[-n + episode].append(observations[episode])
            obs, reward, terminated, truncated, info = envs[episode].step(action)
            observations[episode] = np.asarray(obs)
            rewards[episode] += float(reward)
            lengths[episode] += 1
            if terminated or truncated or lengths[episode] >= max_steps:
                flag = info.get("is_success")
                successes[episode] = None if flag is None else bool(flag)
            else:
                still_running.append(episode)
        running = still_running
    return Evaluation(rewards, lengths, successes)


# ---------------------------------------------------------------------------------------------------- report
@dataclass
class Candidate:
    """
    One candidate change that was tried.

    :param strategy: the strategy that proposed it
    :param description: what the change was
    :param rules_before: rules before the change
    :param rules_after: rules the candidate rule base has
    :param accepted: whether it was kept
    :param note: why it was rejected (``"validation failed"``, ``"repeats a point"``), empty when accepted
    :param refit: whether it was validated (last) with refit consequents (:class:`ConsequentRefit`)
    """

    strategy: str
    description: str
    rules_before: int
    rules_after: int
    accepted: bool
    note: str = ""
    refit: bool = False


@dataclass
class StrategyResult:
    """
    What one strategy did.

    :param name: the strategy's label
    :param rules_before: rules when it started
    :param rules_after: rules when it finished
    :param tried: candidates tried
    :param accepted: candidates kept
    :param seconds: wall time
    :param stopped: ``"max_candidates"`` when it ran out of candidates to try, else empty
    """

    name: str
    rules_before: int
    rules_after: int = 0
    tried: int = 0
    accepted: int = 0
    seconds: float = 0.0
    stopped: str = ""


@dataclass
class Confirmation:
    """
    What the confirmation of :func:`reduce_rule_base` (``confirm``) did after the strategies.

    :param rules_reduced: rules the strategies ended with
    :param rules_kept: rules kept: ``rules_reduced`` if they passed, else those of the accepted rule base stepped back to
    :param checks: calls of the confirming validator after the strategies (the check of the unreduced rules not counted)
    :param stepped_back: whether the strategies' result failed and an earlier accepted rule base was kept
    """

    rules_reduced: int
    rules_kept: int
    checks: int
    stepped_back: bool


@dataclass
class ReductionReport:
    """
    Outcome of :func:`reduce_rule_base`; ``str(report)`` is :meth:`table`.

    :param rules_before: rules of the unreduced rule base
    :param rules_after: rules at the end
    :param strategies: one result per strategy, in the order they ran
    :param candidates: every candidate tried, in order
    :param validations: calls of the validator (the initial check included)
    :param seconds: wall time
    :param confirmation: what the confirming validator did (``confirm``), or ``None`` without one
    """

    rules_before: int
    rules_after: int
    strategies: list[StrategyResult] = field(default_factory=list)
    candidates: list[Candidate] = field(default_factory=list)
    validations: int = 0
    seconds: float = 0.0
    confirmation: Confirmation | None = None

    @property
    def tried(self) -> int:
        """Candidates tried by all strategies."""
        return len(self.candidates)

    @property
    def accepted(self) -> int:
        """Candidates kept by all strategies."""
        return sum(candidate.accepted for candidate in self.candidates)

    def table(self) -> str:
        """A Markdown table: one row per strategy, with a summary line above it."""
        lines = [
            f"Rule-base reduction: {self.rules_before} -> {self.rules_after} rules "
            f"({self.tried} candidates tried, {self.accepted} accepted, {self.validations} validations, {self.seconds:.2f} s)",
            "",
            "| strategy | rules before | tried | accepted | rules after | seconds |",
            "|---|---:|---:|---:|---:|---:|",
        ]
        for result in self.strategies:
            stopped = f" (stopped: {result.stopped})" if result.stopped else ""
            lines.append(
                f"| {result.name}{stopped} | {result.rules_before} | {result.tried} | {result.accepted} | "
                f"{result.rules_after} | {result.seconds:.2f} |"
            )
        confirmation = self.confirmation
        if confirmation is not None:
            outcome = (
                f"failed; stepped back to the accepted {confirmation.rules_kept} rules"
                if confirmation.stepped_back
                else "passed"
            )
            lines += ["", f"Confirmation: the {confirmation.rules_reduced} rules {outcome} ({confirmation.checks} checks)"]
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.table()


# ---------------------------------------------------------------------------------------------------- refit
@dataclass(frozen=True, eq=False)  # eq=False: an array field
class ConsequentRefit:
    """
    Refit the consequents of every candidate rule base, before it is validated, to the conclusions of the unreduced
    rule base (a least-squares distillation of the learnt Q-function into the candidate's antecedents).

    The FIVE conclusion (9) is linear in the consequents: ``Q~(s, A_u) = sum_k w_k(s, A_u) q_k`` with the normalised
    weights (10), which depend on the antecedents only. So the consequents with which a candidate's rules best
    reproduce the unreduced conclusions ``Q0(s, A_u)`` at fit observations ``s`` and every action core ``u`` solve

    ``min_q  sum_{s, u} (sum_k w_k(s, A_u) q_k - Q0(s, A_u))^2 + ridge * mean_k(G_kk) * sum_k (q_k - c_k)^2``

    where ``c`` are the consequents the strategy proposed and ``G = W^T W``: a ridge pull towards them, relative to
    the weights' scale, which keeps the rules that no fit observation weighs at their proposed values and the
    solution unique. Removing a rule then moves its neighbours to take over its share of the conclusions, instead of
    leaving a hole that the validation has to tolerate.

    The fit observations are those given, or the observations of greedy episodes of the *unreduced* rule base
    (:func:`greedy_observations`, in the env of ``env`` or of the validator, a :class:`GreedyValidator`), thinned to
    ``max_observations`` evenly spaced ones. The targets are read once, before the first candidate.

    With ``level_weight`` below 1 the loss weighs the differences between the action cores' conclusions (which decide
    the greedy action) more than their level: per observation, the residuals' deviations from their mean over the
    ``U`` action cores count fully and ``U`` times the squared mean counts ``level_weight`` times.

    :param observations: ``[N, D]`` fit observations; ``None``: from greedy episodes (below)
    :param env: the env of those episodes, or a callable that makes it; ``None``: the validator's
    :param episodes: greedy episodes (``None``: the validator's, else 5)
    :param seed: reset seed of the first episode (``None``: the validator's, else 0); another seed than the
        validator's keeps the fit and the validation on different episodes
    :param max_steps: episodes are cut after this many steps (``None``: the validator's, else 10,000)
    :param max_observations: at most this many fit observations
    :param ridge: weight (> 0) of the pull towards the proposed consequents, relative to the mean diagonal of ``G``
    :param max_rules: candidates with more rules are validated as proposed (the normal equations are ``R x R``)
    :param level_weight: weight (> 0) of each observation's mean residual over the action cores against the
        residuals' differences between actions, which decide the greedy action: 1 is the plain sum of squares above;
        below 1 the fit keeps the action gaps before the level. The default 0.01 was chosen on Pendulum-v1's seed 0
        (issue 12, eighth round: least-used removal went from 585 to 120 rules with it, to 459 with 1)
    :param fallback: when a refit candidate fails validation, validate it once more with the consequents the strategy
        proposed (so a refit never rejects a candidate that passes as proposed; up to two validations per candidate)
    """

    observations: np.ndarray | None = None
    env: Any = None
    episodes: int | None = None
    seed: int | None = None
    max_steps: int | None = None
    max_observations: int = 2_000
    ridge: float = 1e-3
    max_rules: int = 2_000
    fallback: bool = True
    level_weight: float = 0.01

    def __post_init__(self) -> None:
        if not (isinstance(self.level_weight, int | float) and math.isfinite(self.level_weight) and self.level_weight > 0):
            raise ValueError(f"ConsequentRefit's level_weight must be a finite number > 0, got {self.level_weight!r}")
        if not (isinstance(self.ridge, int | float) and math.isfinite(self.ridge) and self.ridge > 0):
            raise ValueError(
                f"ConsequentRefit's ridge must be a finite number > 0 (it keeps the consequents of rules that no fit "
                f"observation weighs), got {self.ridge!r}"
            )
        for name in ("max_observations", "max_rules"):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
                raise ValueError(f"ConsequentRefit's {name} must be an integer >= 1, got {value!r}")

    def targets(self, policy: FiveRuleBase, validator: Any) -> _RefitTargets:
        """
        The fit observations and the unreduced rule base's conclusions at them (call before any change).

        :param policy: the unreduced rule base
        :param validator: the reduction's validator (its env and episodes, unless given here)
        """
        if self.observations is None:
            env, episodes, seed, max_steps = _episode_settings(
                "ConsequentRefit", self.env, self.episodes, self.seed, self.max_steps, validator
            )
            observations = greedy_observations(policy, env, episodes, seed, max_steps)
        else:
            # A float dtype as given (greedy_observations' float32 ones snap and give angles as in learn()).
            observations = np.asarray(self.observations)
            if observations.dtype.kind != "f":
                observations = observations.astype(np.float64)
            if observations.ndim == 1:
                observations = observations.reshape(1, -1)
            if observations.ndim != 2 or observations.shape[1] != policy.n_observation_dims or len(observations) == 0:
                raise ValueError(
                    f"ConsequentRefit's observations must be a non-empty [N, {policy.n_observation_dims}] array, "
                    f"got shape {observations.shape}"
                )
            if not np.all(np.isfinite(observations)):
                raise ValueError("ConsequentRefit's observations must be finite (found NaN or inf)")
        if len(observations) > self.max_observations:
            keep = np.unique(np.linspace(0, len(observations) - 1, self.max_observations).round().astype(np.int64))
            observations = observations[keep]
        conclusions = policy.q_values(observations).detach().cpu().numpy().astype(np.float64)
        return _RefitTargets(observations, conclusions, self)


@dataclass
class _RefitTargets:
    """What :class:`ConsequentRefit` fits to: ``[N, D]`` observations and the unreduced ``[N, U]`` conclusions."""

    observations: np.ndarray
    conclusions: np.ndarray
    settings: ConsequentRefit
    chunk: int = 256

    def fit(self, policy: FiveRuleBase, proposed: np.ndarray) -> np.ndarray:
        """
        The refit consequents of the rules in ``policy`` (the candidate's antecedents are in place).

        :param proposed: ``[R]`` the candidate's consequents, the ridge's centre
        :return: ``[R]`` float64 consequents
        """
        n_rules = policy.n_rules
        gram = np.zeros((n_rules, n_rules))
        moment = np.zeros(n_rules)
        level = math.sqrt(self.settings.level_weight * policy.n_actions)
        for start in range(0, len(self.observations), self.chunk):
            weights, _ = policy.all_action_weights(self.observations[start : start + self.chunk])  # [B, U, R] (10)
            weights = weights.detach().cpu().numpy()
            targets = self.conclusions[start : start + self.chunk]
            # Per observation, |v|^2 = |v - mean(v)|^2 + U mean(v)^2 for the residuals v over the U action cores: the
            # differences between actions (the greedy choice) and the level, the latter weighed by level_weight.
            mean_weights, mean_targets = weights.mean(axis=1), targets.mean(axis=1)
            design = (weights - mean_weights[:, None, :]).reshape(-1, n_rules)
            gram += design.T @ design + level**2 * (mean_weights.T @ mean_weights)
            moment += design.T @ (targets - mean_targets[:, None]).reshape(-1) + level**2 * (mean_weights.T @ mean_targets)
        pull = self.settings.ridge * max(float(np.mean(np.diag(gram))), np.finfo(np.float64).tiny)
        gram[np.diag_indices(n_rules)] += pull
        solution = np.linalg.solve(gram, moment + pull * proposed)
        return solution if np.all(np.isfinite(solution)) else np.array(proposed, dtype=np.float64)


# ---------------------------------------------------------------------------------------------------- session
class _BudgetExhausted(Exception):
    """A strategy used up its ``max_candidates``."""


def _keys(points: np.ndarray) -> list[tuple[float, ...]]:
    """Hashable rule identities: the points, with "don't care" as inf (rules never repeat a point)."""
    return [tuple(row) for row in rule_keys(points).tolist()]


def _format_point(point: np.ndarray) -> str:
    return "(" + ", ".join("*" if math.isnan(v) else f"{v:.4g}" for v in point.tolist()) + ")"


#: The most accepted rule bases a reduction with ``confirm`` keeps for stepping back (memory: each is a copy).
MAX_HISTORY = 64


class _Session:
    """
    The current accepted rules and the bookkeeping of one :func:`reduce_rule_base` call. The policy holds the
    accepted rules except while a candidate is being validated.
    """

    def __init__(self, policy: FiveRuleBase, validator: Validator, verbose: int, refit: _RefitTargets | None = None) -> None:
        self.policy = policy
        self.refit = refit
        self.validator = validator
        self.verbose = verbose
        self.points = policy.rule_points.detach().cpu().numpy().copy()
        self.q = policy.rule_q.detach().cpu().numpy().copy()
        self.candidates: list[Candidate] = []
        self.validations = 0
        self.strategy = ""
        self.budget: int | None = None
        self.tried = 0
        # With a confirming validator: the accepted rule bases in order, the unreduced first (thinned, _remember).
        self.history: list[tuple[np.ndarray, np.ndarray]] | None = None
        self._accepted, self._stride = 0, 1

    @property
    def n_rules(self) -> int:
        return len(self.q)

    def validate(self) -> bool:
        self.validations += 1
        return bool(self.validator(self.policy))

    def _apply(self, points: np.ndarray, q: np.ndarray) -> None:
        self.policy.set_rules(th.as_tensor(points, dtype=th.float64), th.as_tensor(q, dtype=th.float64))

    def restore(self) -> None:
        """Put the accepted rules back into the policy (exactly: float64 copies)."""
        self._apply(self.points, self.q)

    def _remember(self) -> None:
        """
        Add the accepted rules to the history (with a confirming validator), every ``stride``-th acceptance. Beyond
        ``MAX_HISTORY`` rule bases every second one is dropped and the stride doubles, so the history stays evenly
        spread from the unreduced rules (always the first) to the latest; :func:`_confirm` adds the current rules.
        """
        if self.history is None:
            return
        self._accepted += 1
        if self._accepted % self._stride == 0:
            self.history.append((self.points, self.q))
            if len(self.history) > MAX_HISTORY:
                self.history = self.history[::2]
                self._stride *= 2

    def try_candidate(self, points: np.ndarray, q: np.ndarray, description: str) -> bool:
        """
        Apply a candidate rule base, validate it, keep it if it passes and restore the accepted rules otherwise.

        :raises _BudgetExhausted: when the strategy has tried ``max_candidates`` already
        :return: whether it was kept
        """
        if self.budget is not None and self.tried >= self.budget:
            raise _BudgetExhausted
        self.tried += 1
        points = np.array(points, dtype=np.float64)
        q = np.array(q, dtype=np.float64)
        before = self.n_rules
        note, refit = "", False
        if len(q) == 0:
            accepted, note = False, "no rule left"
        elif len(set(_keys(points))) != len(points):
            accepted, note = False, "repeats a point"
        else:
            self._apply(points, q)
            if self.refit is not None and len(q) <= self.refit.settings.max_rules:
                proposed, q = q, self.refit.fit(self.policy, q)
                self._apply(points, q)
                refit = True
                accepted = self.validate()
                if not accepted and self.refit.settings.fallback:  # the candidate as proposed, as without a refit
                    q, refit = proposed, False
                    self._apply(points, q)
                    accepted = self.validate()
            else:
                accepted = self.validate()
            if accepted:
                self.points, self.q = points, q
                self._remember()
            else:
                self.restore()
                note = "validation failed"
        self.candidates.append(Candidate(self.strategy, description, before, len(q), accepted, note, refit))
        if self.verbose >= 2:
            outcome = "accepted" if accepted else f"rejected ({note})"
            print(f"[{self.strategy}] {description}: {before} -> {len(q)} rules, {outcome}")
        return accepted


@dataclass(frozen=True)
class _Merge:
    """Replace the rules at ``members`` (point keys) by one rule."""

    members: tuple[tuple[float, ...], ...]
    point: np.ndarray
    q: float


def _apply_merges(points: np.ndarray, q: np.ndarray, merges: Sequence[_Merge]) -> tuple[np.ndarray, np.ndarray] | None:
    """
    The rule base with every merge applied; each new rule takes the place of its first member, the other rules
    keep their order. ``None`` when a member is no longer in the rule base.
    """
    index = {key: i for i, key in enumerate(_keys(points))}
    remove = np.zeros(len(points), dtype=bool)
    insert_at: dict[int, _Merge] = {}
    for merge in merges:
        members = [index.get(key) for key in merge.members]
        if any(i is None for i in members):
            return None
        remove[members] = True
        insert_at[min(members)] = merge  # type: ignore[type-var]
    new_points, new_q = [], []
    for i in range(len(points)):
        if i in insert_at:
            new_points.append(insert_at[i].point)
            new_q.append(insert_at[i].q)
        if not remove[i]:
            new_points.append(points[i])
            new_q.append(q[i])
    return np.array(new_points, dtype=np.float64).reshape(-1, points.shape[1]), np.array(new_q, dtype=np.float64)


def _try_merges(session: _Session, merges: list[_Merge], label: str) -> None:
    """
    Try all merges at once; when that fails, split them in halves and try each half (first half first), down to
    single merges. Merges of disjoint rules are independent, so any subset can be applied to the current rules.
    """
    stack = [merges] if merges else []
    while stack:
        batch = stack.pop()
        candidate = _apply_merges(session.points, session.q, batch)
        if candidate is None:
            continue
        if session.try_candidate(*candidate, f"{label}: {len(batch)} merge(s)"):
            continue
        if len(batch) > 1:
            half = len(batch) // 2
            stack.append(batch[half:])
            stack.append(batch[:half])


def _smallest_passing(
    session: _Session, make: Callable[[int], tuple[np.ndarray, np.ndarray]], sizes: Iterable[int], label: str
) -> int | None:
    """
    Try the candidates ``make(size)`` for decreasing sizes, all of them (each passing one replaces the previous),
    and return the smallest size that passed.
    """
    best = None
    for size in sizes:
        points, q = make(size)
        if session.try_candidate(points, q, f"{label} {size}"):
            best = size
    return best


def _halve_then_bisect(
    session: _Session,
    make: Callable[[int], tuple[np.ndarray, np.ndarray]],
    start: int,
    passing: int | None,
    label: str,
    refine: bool,
) -> None:
    """
    Try the candidates ``make(k)`` for ``k = start, start // 2, ...`` while they pass; then, with ``refine``, bisect
    between the first failing ``k`` and the smallest passing one (``passing``: a size known to pass before the search,
    or ``None``), assuming that a larger ``k`` passes when a smaller one does. Every kept candidate is validated.
    """
    best, failed, k = passing, 0, start
    while k >= 1:
        if session.try_candidate(*make(k), f"{label} {k}"):
            best, k = k, k // 2
        else:
            failed = k
            break
    if refine and failed and best is not None:
        _bisect(session, make, lambda size: f"{label} {size}", best, failed)


def _bisect(
    session: _Session,
    make: Callable[[int], tuple[np.ndarray, np.ndarray]],
    label: Callable[[int], str],
    passed: int,
    failed: int,
) -> None:
    """
    Bisect between a failing size ``failed`` and a passing one ``passed`` for the smallest size whose candidate
    ``make(size)`` passes, assuming that a larger size passes when a smaller one does. The session keeps each passing
    candidate (``session.try_candidate``), so the last one kept is the smallest.
    """
    while passed - failed > 1:
        middle = (passed + failed) // 2
        if session.try_candidate(*make(middle), label(middle)):
            passed = middle
        else:
            failed = middle


# ---------------------------------------------------------------------------------------------------- strategies
class ReductionStrategy:
    """
    A reduction strategy: proposes candidate rule bases through ``session.try_candidate``, which validates each
    and keeps it or restores the previous rules.
    """

    @property
    def label(self) -> str:
        """The name shown in reports."""
        raise NotImplementedError

    def run(self, session: _Session) -> None:
        """Propose candidates; the session keeps those that pass."""
        raise NotImplementedError

    def check(self, validator: Any) -> None:
        """
        Refuse settings that cannot run with ``validator``; :func:`reduce_rule_base` calls it for every strategy
        before any change, so that a later strategy's mistake does not surface after earlier ones reduced the rules.
        """


def _remove_in_order(session: _Session, largest_first: bool, passes: int) -> None:
    """
    Try removing every rule once per pass, one at a time, in order of |q| (ties: lower rule number first); a
    further pass only when the previous one removed something.
    """
    if not (isinstance(passes, int) and passes >= 1):
        raise ValueError(f"passes must be an integer >= 1, got {passes!r}")
    for _ in range(passes):
        magnitude = np.abs(session.q)
        order = np.argsort(-magnitude if largest_first else magnitude, kind="stable")
        keys = _keys(session.points)
        removed = 0
        for k in order:
            if session.n_rules <= 1:
                return
            i = _keys(session.points).index(keys[k])
            keep = np.arange(session.n_rules) != i
            description = f"remove rule {_format_point(session.points[i])} q={session.q[i]:.6g}"
            removed += session.try_candidate(session.points[keep], session.q[keep], description)
        if not removed:
            return


@dataclass(frozen=True)
class MinQ(ReductionStrategy):
    """
    MIN_Q: try removing each rule once, one at a time, smallest ``|q|`` first (ties: lower rule number first);
    a removal that fails validation is undone and the next rule is tried. The order is fixed at the start of a
    pass (removing a rule does not change the others' consequents). With ``passes > 1`` the rules left are tried
    again (a rule needed earlier may not be needed once others are gone), as long as a pass removes something.

    :param passes: passes over the rules at most
    """

    passes: int = 1

    @property
    def label(self) -> str:
        return "min_q" if self.passes == 1 else f"min_q(passes={self.passes})"

    def run(self, session: _Session) -> None:
        _remove_in_order(session, largest_first=False, passes=self.passes)


@dataclass(frozen=True)
class MaxQ(ReductionStrategy):
    """
    MAX_Q: as :class:`MinQ`, largest ``|q|`` first.

    :param passes: passes over the rules at most
    """

    passes: int = 1

    @property
    def label(self) -> str:
        return "max_q" if self.passes == 1 else f"max_q(passes={self.passes})"

    def run(self, session: _Session) -> None:
        _remove_in_order(session, largest_first=True, passes=self.passes)


@dataclass(frozen=True)
class HalfGroupRemoval(ReductionStrategy):
    """
    HALF_GROUP_REMOVAL: remove the ``g`` smallest-``|q|`` rules at once, starting with ``g`` = half of the rules.
    After a success ``g`` becomes ``min(g, rules left // 2)``; after a failure ``g`` is halved; it stops when
    ``g`` reaches 0. At most about ``log2(R)`` failures, so it is cheap; :class:`MinQ` afterwards picks up single
    rules it could not remove.
    """

    @property
    def label(self) -> str:
        return "half_group_removal"

    def run(self, session: _Session) -> None:
        group = session.n_rules // 2
        while group >= 1 and session.n_rules > 1:
            order = np.argsort(np.abs(session.q), kind="stable")
            keep = np.ones(session.n_rules, dtype=bool)
            keep[order[:group]] = False
            description = f"remove the {group} smallest-|q| rules (|q| <= {abs(session.q[order[group - 1]]):.6g})"
            if session.try_candidate(session.points[keep], session.q[keep], description):
                group = min(group, session.n_rules // 2)
            else:
                group //= 2


def greedy_observations(
    policy: FiveRuleBase, env: gym.Env | Sequence[gym.Env], episodes: int, seed: int, max_steps: int
) -> np.ndarray:
    """
    The observations the greedy policy acts on in ``episodes`` episodes (episode ``i`` reset with ``seed + i``, cut
    at ``max_steps``), in order: episode 0's, then episode 1's, ...

    :param env: one env for the episodes one after the other, or one env per episode for the episodes side by side
        (:func:`lockstep_episodes`, one batched greedy action per step; the same observations)
    :return: ``[T, D]`` observations in the observation space's float dtype (float64 for other dtypes): the env's own
        values, so that the conclusions at them, their snapping to the cores (section 4) and their angles included, are
        those the learning loop computes
    """
    space_dtype = np.dtype(policy.observation_space.dtype)
    dtype = space_dtype if space_dtype.kind == "f" else np.dtype(np.float64)

    def act(batch: np.ndarray) -> np.ndarray:
        return policy.action_from_index(policy.greedy_indices(batch.reshape(len(batch), -1)))

    if not isinstance(env, gym.Env):
        if len(env) != episodes:
            raise ValueError(f"greedy_observations needs one env per episode: {episodes} episodes, {len(env)} envs")
        record: list[list[np.ndarray]] = []
        lockstep_episodes(env, seed, max_steps, act, record)
        observations = [np.asarray(obs, dtype=dtype).reshape(-1) for episode in record for obs in episode]
        return np.array(observations, dtype=dtype).reshape(-1, policy.n_observation_dims)
    observations = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        for _ in range(max_steps):
            observations.append(np.asarray(obs, dtype=dtype).reshape(-1))
            action = act(np.asarray(obs).reshape(1, -1))[0]
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
    return np.array(observations, dtype=dtype).reshape(-1, policy.n_observation_dims)


def rule_usage(policy: FiveRuleBase, env: gym.Env | Sequence[gym.Env], episodes: int, seed: int, max_steps: int) -> np.ndarray:
    """
    How much the greedy policy leans on each rule: its weight (10) in the conclusion of the greedy ``(s, A_a)``, summed
    over the observations of ``episodes`` greedy episodes (:func:`greedy_observations`). On exact hits this counts the
    visits of each (state, greedy action) rule; a rule the greedy path never weighs gets 0. With the policy's
    ``answer_interpolation`` both the greedy actions and the weights are the answers'
    (:meth:`~sb3_friq.policies.FiveRuleBase.answer_rule_weights`): what a removal changes is the answers.

    :return: ``[R]`` non-negative usage per rule
    """
    usage = np.zeros(policy.n_rules)
    states = greedy_observations(policy, env, episodes, seed, max_steps)
    for start in range(0, len(states), 1024):  # [B, R] weights per chunk, not for the whole path at once
        chunk = states[start : start + 1024]
        weights = policy.answer_rule_weights(chunk, policy.greedy_indices(chunk))
        usage += weights.detach().cpu().numpy().sum(axis=0)
    return usage


def _check_episode_settings(
    owner: str, env: Any, episodes: int | None, seed: int | None, max_steps: int | None, validator: Any
) -> None:
    """The checks of :func:`_episode_settings` that need no env made (run before any change to the rules too)."""
    if env is None and not isinstance(validator, GreedyValidator):
        raise ValueError(
            f"{owner} needs an env for its greedy episodes: pass {owner}(env=...) or validate with a GreedyValidator"
        )
    if seed is not None and not (isinstance(seed, numbers.Integral) and not isinstance(seed, bool) and seed >= 0):
        raise ValueError(f"{owner}'s seed must be an integer >= 0 (the first episode's reset seed), got {seed!r}")
    for name, value in (("episodes", episodes), ("max_steps", max_steps)):
        if value is not None and not (isinstance(value, int) and value >= 1):
            raise ValueError(f"{owner}'s {name} must be an integer >= 1, got {value!r}")


def _episode_settings(
    owner: str, env: Any, episodes: int | None, seed: int | None, max_steps: int | None, validator: Any
) -> tuple[gym.Env | list[gym.Env], int, int, int]:
    """
    The env, episodes, first reset seed and step limit of greedy episodes that ``owner`` runs itself: those given,
    else the validator's (a :class:`GreedyValidator`), else 5 episodes from seed 0 cut at 10,000 steps. The
    validator's env is its lockstep envs, one per episode, when it runs in lockstep.

    :param env: a Gymnasium env, a callable that makes one, or ``None`` for the validator's
    """
    _check_episode_settings(owner, env, episodes, seed, max_steps, validator)
    if env is None:
        made: gym.Env | list[gym.Env] | None = None  # the validator's, once the episodes are known
    else:
        made = env if isinstance(env, gym.Env) else env()
        if not isinstance(made, gym.Env):
            raise ValueError(f"{owner}'s env factory must return a gymnasium.Env, got {made!r}")
    from_validator = isinstance(validator, GreedyValidator)
    episodes = episodes if episodes is not None else (validator.episodes if from_validator else 5)
    seed = seed if seed is not None else (validator.seed if from_validator else 0)
    max_steps = max_steps if max_steps is not None else (validator.max_steps if from_validator else 10_000)
    for name, value in (("episodes", episodes), ("max_steps", max_steps)):
        if not (isinstance(value, int) and value >= 1):
            raise ValueError(f"{owner}'s {name} must be an integer >= 1, got {value!r}")
    if made is None:
        made = validator.episode_envs(episodes) if validator.lockstep else validator.env
    return made, episodes, int(seed), max_steps


@dataclass(frozen=True)
class _GreedyEpisodes(ReductionStrategy):
    """
    A strategy that runs greedy episodes of its own (rule usage, paths): ``env``, ``episodes``, ``seed`` and
    ``max_steps`` as :func:`_episode_settings` reads them, checked before any change (:meth:`check`).
    """

    env: Any = None
    episodes: int | None = None
    seed: int | None = None
    max_steps: int | None = None

    def check(self, validator: Any) -> None:
        _check_episode_settings(type(self).__name__, self.env, self.episodes, self.seed, self.max_steps, validator)

    def _episode_settings(self, validator: Any) -> tuple[gym.Env | list[gym.Env], int, int, int]:
        return _episode_settings(type(self).__name__, self.env, self.episodes, self.seed, self.max_steps, validator)


@dataclass(frozen=True)
class LeastUsedRemoval(_GreedyEpisodes):
    """
    LEAST_USED_REMOVAL: as :class:`HalfGroupRemoval`, but the groups are the rules the greedy policy weighs least
    (:func:`rule_usage` over greedy episodes, ties: smaller ``|q|`` first, then lower rule number), recomputed after
    each accepted removal. Where ``|q|`` says little about a rule's use (an optimistic ``q_init`` leaves every
    unvisited rule at the largest ``|q|``), this removes the rules that never shape the greedy path first, in about
    ``log2(R)`` validations per halving.

    :param env: the environment of the usage episodes, or a callable that makes it; ``None``: the validator's own
        (a :class:`GreedyValidator`, with its episodes, seed and ``max_steps`` unless given here)
    :param episodes: usage episodes (``None``: the validator's, else 5)
    :param seed: reset seed of the first usage episode (``None``: the validator's, else 0)
    :param max_steps: usage episodes are cut after this many steps (``None``: the validator's, else 10,000)
    """

    @property
    def label(self) -> str:
        return "least_used_removal"

    def run(self, session: _Session) -> None:
        env, episodes, seed, max_steps = self._episode_settings(session.validator)
        group = session.n_rules // 2
        usage = None
        while group >= 1 and session.n_rules > 1:
            if usage is None:  # the accepted rules are in the policy here
                usage = rule_usage(session.policy, env, episodes, seed, max_steps)
            order = np.lexsort((np.arange(session.n_rules), np.abs(session.q), usage))
            keep = np.ones(session.n_rules, dtype=bool)
            keep[order[:group]] = False
            description = f"remove the {group} least-used rules (usage <= {usage[order[group - 1]]:.6g})"
            if session.try_candidate(session.points[keep], session.q[keep], description):
                group, usage = min(group, session.n_rules // 2), None
            else:
                group //= 2


@dataclass(frozen=True)
class CoreRemoval(_GreedyEpisodes):
    """
    CORE_REMOVAL: whole cores of the state dimensions go. Each candidate drops every rule whose antecedent in one
    state dimension lies on one inner core of that dimension, so a full grid stays a full grid on fewer cores: the
    reduced controller is still a table over a coarser partition of each dimension (issue 12, twenty-eighth round).
    The inner cores are tried in order of how little the greedy path uses their rules (:func:`rule_usage` summed over
    each core's rules, to 12 significant digits; ties: lower dimension, then lower core), the usage recomputed after
    each accepted removal. Each inner core is one candidate at most: a core whose removal was rejected is not tried
    again. The outermost cores of each dimension stay (the range the rules cover), as do "don't care" antecedents and
    the action cores: on a rule base that is not a full grid, a core whose rules are the only ones reaching another
    dimension's outermost core, or the last ones of an action core, is not tried. The cores are the distinct values of
    the rules' antecedents, values within a relative 1e-6 of each other taken as one (a float32 copy of a core).

    The rules keep the rule base's declared cores for its scaling functions. A neighbourhood window acts only on the
    full grid of those cores, so after the first removal every conclusion comes from every rule, as after any other
    strategy (``nearest_rules`` keeps answers local; :func:`reduce_rule_base` warns).

    :param env: the environment of the usage episodes, or a callable that makes it; ``None``: the validator's own
        (a :class:`GreedyValidator`, with its episodes, seed and ``max_steps`` unless given here)
    :param episodes: usage episodes (``None``: the validator's, else 5)
    :param seed: reset seed of the first usage episode (``None``: the validator's, else 0)
    :param max_steps: usage episodes are cut after this many steps (``None``: the validator's, else 10,000)
    """

    @property
    def label(self) -> str:
        return "core_removal"

    def run(self, session: _Session) -> None:
        env, episodes, seed, max_steps = self._episode_settings(session.validator)
        n_state = session.policy.n_state_dims
        skipped: set[tuple[int, float]] = set()  # rejected, or taking an outermost core or an action's last rule
        while session.n_rules > 1:
            cores = []
            for dim in range(n_state):
                for members in _core_groups(session.points[:, dim])[1:-1]:
                    if not any((dim, value) in skipped for value in members.tolist()):
                        cores.append((dim, members))
            if not cores:
                return  # before the usage episodes: nothing left to try
            if session.budget is not None and session.tried >= session.budget:
                raise _BudgetExhausted
            usage = rule_usage(session.policy, env, episodes, seed, max_steps)  # the accepted rules are in the policy
            inner = []
            for dim, members in cores:
                on_core = np.isin(session.points[:, dim], members)
                # Ties by value, not by the order of summation (0.1 + 0.2 + 0.3 against 0.3 + 0.2 + 0.1).
                used = float(f"{usage[on_core].sum():.12g}")
                inner.append((used, dim, float(members[0]) + 0.0, members, on_core))  # + 0.0: -0 prints as 0
            accepted = False
            for used, dim, core, members, on_core in sorted(inner, key=lambda item: item[:3]):
                if not _keeps_extent(session.points, on_core, n_state):
                    skipped.update((dim, value) for value in members.tolist())  # removals only shrink what is left
                    continue
                keep = ~on_core
                description = f"remove core {core:.6g} of state dimension {dim} ({int(on_core.sum())} rules, usage {used:.6g})"
                if session.try_candidate(session.points[keep], session.q[keep], description):
                    accepted = True
                    break
                skipped.update((dim, value) for value in members.tolist())
            if not accepted:
                return


def _core_groups(column: np.ndarray) -> list[np.ndarray]:
    """
    The cores of one state dimension among the rules' antecedents, in increasing order: each the distinct values
    within a relative 1e-6 of the group's first (a float32 copy of a core is that core), "don't care" (NaN) left out.
    """
    values = np.unique(column[~np.isnan(column)])
    groups: list[list[float]] = []
    for value in values.tolist():
        if groups and abs(value - groups[-1][0]) <= 1e-6 * max(abs(groups[-1][0]), abs(value)):
            groups[-1].append(value)
        else:
            groups.append([value])
    return [np.array(group) for group in groups]


def _keeps_extent(points: np.ndarray, removed: np.ndarray, n_state: int) -> bool:
    """
    Whether the rules left after removing ``removed`` still reach every state dimension's outermost cores and hold
    every action core (always so on a full grid; a rule base with holes can hang an outermost core or an action on
    one inner core's rules).
    """
    kept = points[~removed]
    if len(kept) == 0:
        return False
    for dim in range(n_state):
        before, after = points[:, dim], kept[:, dim]
        before, after = before[~np.isnan(before)], after[~np.isnan(after)]
        if len(before) and (len(after) == 0 or after.min() != before.min() or after.max() != before.max()):
            return False
    actions = points[:, n_state:]
    return len(np.unique(actions[~removed], axis=0)) == len(np.unique(actions, axis=0))


@dataclass(frozen=True)
class AntecedentRedundancy(ReductionStrategy):
    """
    ANTECEDENT_REDUNDANCY: for each state dimension ``n`` in turn, rules equal in every other antecedent (the
    action included; "don't care" equals "don't care") whose consequents agree within ``q_tolerance``
    (``max q - min q <= q_tolerance``) are replaced by one rule with NaN ("don't care": distance 0) in dimension
    ``n`` and ``q`` = their mean, in the place of the group's first rule. All groups of a dimension are tried at
    once; on failure, halves of them, down to single groups. Later dimensions see the don't-care rules of
    earlier ones, so a rule can end with several don't-care antecedents.

    :param q_tolerance: largest spread of the consequents in a group (absolute, >= 0)
    :param dims: the state dimensions to try, in order (default: all)
    """

    q_tolerance: float = 0.0
    dims: tuple[int, ...] | None = None

    @property
    def label(self) -> str:
        return f"antecedent_redundancy(q_tolerance={self.q_tolerance:g})"

    def run(self, session: _Session) -> None:
        if not (math.isfinite(self.q_tolerance) and self.q_tolerance >= 0):
            raise ValueError(f"q_tolerance must be finite and >= 0, got {self.q_tolerance!r}")
        n_state = session.policy.n_state_dims
        dims = range(n_state) if self.dims is None else self.dims
        for n in dims:
            if not 0 <= n < n_state:
                raise ValueError(f"dims must be state dimensions in [0, {n_state}), got {n}")
            points, q = session.points, session.q
            others = np.delete(rule_keys(points), n, axis=1)
            _, inverse = np.unique(others, axis=0, return_inverse=True)
            inverse = inverse.reshape(-1)
            keys = _keys(points)
            merges = []
            for group in range(int(inverse.max()) + 1 if len(inverse) else 0):
                members = np.nonzero(inverse == group)[0]
                if len(members) < 2 or float(np.ptp(q[members])) > self.q_tolerance:
                    continue
                point = points[members[0]].copy()
                point[n] = np.nan
                merges.append((int(members[0]), _Merge(tuple(keys[i] for i in members), point, float(np.mean(q[members])))))
            merges.sort(key=lambda item: item[0])
            _try_merges(session, [merge for _, merge in merges], f"don't care in dimension {n}")


#: How :class:`SimilarRules` merges a group.
KEEP_OPTIONS = ("first", "min_q", "max_q", "mean")


@dataclass(frozen=True)
class SimilarRules(ReductionStrategy):
    """
    Elimination of duplicated and similar rules: rules within ``distance`` of each other in the vague
    environment (over the antecedents they define; only rules with the same "don't care" dimensions, and with
    ``same_action`` only rules of the same action, are compared) are merged into one. Groups are formed in rule
    order: the first unassigned rule takes every unassigned rule within ``distance`` of it. ``keep``:

    - ``"first"``: the group's first rule (point and q) stays;
    - ``"min_q"`` / ``"max_q"``: the rule with the smallest / largest q stays;
    - ``"mean"`` ("merge mean"): one rule at the mean point (original units; the action snapped to the nearest
      action core when ``same_action`` is off) with the mean q.

    All merges are tried at once; on failure, halves of them, down to single merges.

    :param distance: largest vague-environment distance to the group's first rule (>= 0)
    :param keep: one of ``KEEP_OPTIONS``
    :param same_action: merge only rules of the same action
    :param q_tolerance: if set, merge only groups whose consequents agree within it (``max q - min q``)
    """

    distance: float = 0.5
    keep: str = "mean"
    same_action: bool = True
    q_tolerance: float | None = None

    @property
    def label(self) -> str:
        return f"similar_rules(distance={self.distance:g}, keep={self.keep})"

    def run(self, session: _Session) -> None:
        if self.keep not in KEEP_OPTIONS:
            raise ValueError(f"keep must be one of {KEEP_OPTIONS}, got {self.keep!r}")
        if not (math.isfinite(self.distance) and self.distance >= 0):
            raise ValueError(f"distance must be finite and >= 0, got {self.distance!r}")
        policy, points, q = session.policy, session.points, session.q
        with th.no_grad():
            coordinates = five.vague_coordinates(th.as_tensor(points), policy.scalings).numpy()
        pattern = np.isnan(points)
        keys = _keys(points)
        action_cores = np.asarray(policy.action_cores, dtype=np.float64)
        assigned = np.zeros(len(points), dtype=bool)
        merges = []
        for i in range(len(points)):
            if assigned[i]:
                continue
            assigned[i] = True
            open_rules = ~assigned & (pattern == pattern[i]).all(axis=1)
            if self.same_action:
                open_rules &= points[:, -1] == points[i, -1]
            if not open_rules.any():
                continue
            diff = np.nan_to_num(coordinates - coordinates[i], nan=0.0)
            close = open_rules & ((diff * diff).sum(axis=1) <= self.distance * self.distance)
            members = np.concatenate([[i], np.nonzero(close)[0]])
            if len(members) < 2:
                continue
            if self.q_tolerance is not None and float(np.ptp(q[members])) > self.q_tolerance:
                continue
            assigned[members] = True
            if self.keep == "mean":
                point = points[members].mean(axis=0)
                point[-1] = action_cores[np.abs(action_cores - point[-1]).argmin()]
                value = float(q[members].mean())
            else:
                chosen = {"first": i, "min_q": members[q[members].argmin()], "max_q": members[q[members].argmax()]}[self.keep]
                point, value = points[chosen].copy(), float(q[chosen])
            merges.append(_Merge(tuple(keys[j] for j in members), point, value))
        _try_merges(session, merges, f"merge similar rules ({self.keep})")


#: Largest ``[points, clusters]`` block of squared distances k-means holds at once (32 MiB of float64): 42,310 rules
#: into 21,155 clusters would need 7.2 GB for each whole matrix.
KMEANS_BLOCK_ELEMENTS = 2**22


def _nearest_centres(data: np.ndarray, squared_norms: np.ndarray, centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each point's nearest centre (the first of equal ones) and its squared distance, in blocks of points."""
    n, k = len(data), len(centres)
    labels, own = np.empty(n, dtype=np.int64), np.empty(n)
    centre_norms = (centres * centres).sum(axis=1)[None, :]
    rows = max(1, KMEANS_BLOCK_ELEMENTS // k)
    for start in range(0, n, rows):
        stop = min(start + rows, n)
        distances = squared_norms[start:stop, None] - 2.0 * data[start:stop] @ centres.T + centre_norms
        labels[start:stop] = distances.argmin(axis=1)
        own[start:stop] = distances[np.arange(stop - start), labels[start:stop]]
    return labels, own


def _kmeans(data: np.ndarray, k: int, rng: np.random.Generator, max_iter: int) -> np.ndarray:
    """
    Lloyd's k-means with k-means++ seeding, in ``O(C + k)`` memory beside one block of distances
    (:data:`KMEANS_BLOCK_ELEMENTS`).

    :param data: ``[C, d]`` points
    :param k: clusters, ``1 <= k <= C``
    :return: ``[C]`` cluster labels in ``0..k-1``, every cluster non-empty
    """
    n = len(data)
    centres = np.empty((k, data.shape[1]))
    first = int(rng.integers(n))
    centres[0] = data[first]
    nearest = ((data - centres[0]) ** 2).sum(axis=1)
    chosen = {first}
    for c in range(1, k):
        total = float(nearest.sum())
        if total > 0:
            pick = int(rng.choice(n, p=nearest / total))
        else:  # every point sits on a centre already: any point not chosen yet
            pick = int(rng.choice([i for i in range(n) if i not in chosen]))
        chosen.add(pick)
        centres[c] = data[pick]
        nearest = np.minimum(nearest, ((data - centres[c]) ** 2).sum(axis=1))
    labels = np.full(n, -1)
    squared_norms = (data * data).sum(axis=1)
    for _ in range(max_iter):
        new_labels, own = _nearest_centres(data, squared_norms, centres)
        # An empty cluster takes the point farthest from its centre.
        counts = np.bincount(new_labels, minlength=k)
        for c in np.nonzero(counts == 0)[0]:
            donors = counts[new_labels] > 1
            far = int(np.argmax(np.where(donors, own, -np.inf)))
            counts[new_labels[far]] -= 1
            new_labels[far] = c
            counts[c] = 1
            own[far] = 0.0  # it sits on its new cluster's centre-to-be
        if np.array_equal(new_labels, labels):
            break
        labels = new_labels
        # Each centre the mean of its points: their sum in point order (as a mean over the rows would add them), then
        # divided by the count (every cluster has a point).
        sums = np.zeros_like(centres)
        np.add.at(sums, labels, data)
        centres = sums / counts[:, None]
    return labels


def _from_vague(policy: FiveRuleBase, n: int, targets: np.ndarray, low: float, high: float) -> np.ndarray:
    """
    Original-unit values whose vague coordinate in dimension ``n`` is ``targets`` (the scalings increase
    monotonically; bisection between ``low`` and ``high``, whose coordinates bracket the targets).
    """
    scaling = policy.scalings[n]
    if isinstance(scaling, five.ConstantScaling):
        return targets / scaling.factor
    lo = th.full((len(targets),), float(low), dtype=th.float64)
    hi = th.full((len(targets),), float(high), dtype=th.float64)
    target = th.as_tensor(targets, dtype=th.float64)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        below = scaling.coordinates(mid) < target
        new_lo, new_hi = th.where(below, mid, lo), th.where(below, hi, mid)
        if th.equal(new_lo, lo) and th.equal(new_hi, hi):
            break
        lo, hi = new_lo, new_hi
    return (0.5 * (lo + hi)).numpy()


@dataclass(frozen=True)
class KMeans(ReductionStrategy):
    """
    KMEANS: Lloyd's k-means (k-means++ seeding, ``np.random.default_rng(seed)``) over the rule points in vague
    coordinates (every antecedent, the action included). Rules with a "don't care" antecedent are not
    clustered; they stay as they are. Each cluster becomes one rule at its centroid, mapped back to original
    units (the action snapped to the nearest action core) with the mean q of its members; centroids that land
    on the same point are merged (q: the members' mean). Candidates are built from the rules as they were when
    the strategy started, for decreasing ``k``; each passing one replaces the previous, so the smallest passing
    ``k`` stays.

    ``ks=None`` (default): ``k`` = C/2, C/4, ... (C = rules clustered) while they pass, then bisection between
    the last failing and the smallest passing ``k`` when ``refine`` (which assumes that a larger ``k`` passes
    when a smaller one does; every kept candidate is validated regardless). Explicit ``ks`` are all tried,
    largest first.

    :param ks: cluster counts to try, or ``None`` for the search above
    :param seed: seed of the k-means++ seeding (the same ``k`` always gives the same clusters)
    :param max_iter: Lloyd iterations at most
    :param refine: bisect after the halving search
    """

    ks: tuple[int, ...] | None = None
    seed: int = 0
    max_iter: int = 100
    refine: bool = True

    @property
    def label(self) -> str:
        return f"kmeans(seed={self.seed})"

    def run(self, session: _Session) -> None:
        policy = session.policy
        base_points, base_q = session.points.copy(), session.q.copy()
        free = ~np.isnan(base_points).any(axis=1)
        fixed_points, fixed_q = base_points[~free], base_q[~free]
        points, q = base_points[free], base_q[free]
        count = len(points)
        if count < 2:
            return
        with th.no_grad():
            coordinates = five.vague_coordinates(th.as_tensor(points), policy.scalings).numpy()
            action_coordinates = policy.scalings[-1].coordinates(th.tensor(policy.action_cores, dtype=th.float64)).numpy()
        action_cores = np.asarray(policy.action_cores, dtype=np.float64)
        low, high = points.min(axis=0), points.max(axis=0)
        memo: dict[int, tuple[np.ndarray, np.ndarray]] = {}

        def candidate(k: int) -> tuple[np.ndarray, np.ndarray]:
            if k in memo:
                return memo[k]
            labels = _kmeans(coordinates, k, np.random.default_rng(self.seed), self.max_iter)
            sizes = np.bincount(labels, minlength=k).astype(np.float64)
            centres = np.stack(
                [np.bincount(labels, weights=coordinates[:, d], minlength=k) for d in range(coordinates.shape[1])], 1
            )
            centres /= sizes[:, None]
            centroid = np.empty((k, points.shape[1]))
            for d in range(points.shape[1] - 1):
                centroid[:, d] = _from_vague(policy, d, centres[:, d], low[d], high[d])
                # A cluster whose members share a value keeps it exactly.
                lo = np.full(k, np.inf)
                hi = np.full(k, -np.inf)
                np.minimum.at(lo, labels, points[:, d])
                np.maximum.at(hi, labels, points[:, d])
                centroid[lo == hi, d] = lo[lo == hi]
            centroid[:, -1] = action_cores[np.abs(action_coordinates[None, :] - centres[:, -1:]).argmin(axis=1)]
            q_sum = np.bincount(labels, weights=q, minlength=k)
            # Centroids on the same point: one rule, the mean q of all their members.
            unique, inverse = np.unique(centroid, axis=0, return_inverse=True)
            inverse = inverse.reshape(-1)
            merged_q = np.bincount(inverse, weights=q_sum, minlength=len(unique)) / np.bincount(
                inverse, weights=sizes, minlength=len(unique)
            )
            first = np.full(len(unique), k)
            np.minimum.at(first, inverse, np.arange(k))
            order = np.argsort(first)
            result = (np.concatenate([fixed_points, unique[order]]), np.concatenate([fixed_q, merged_q[order]]))
            memo[k] = result
            return result

        if self.ks is not None:
            sizes = sorted({int(k) for k in self.ks if 1 <= int(k) < count}, reverse=True)
            _smallest_passing(session, candidate, sizes, "k-means, k =")
            return
        # The current rules (k = count) pass: bisection may go back above a first failing count // 2.
        _halve_then_bisect(session, candidate, count // 2, count, "k-means, k =", self.refine)


def path_prototypes(
    policy: FiveRuleBase, observations: np.ndarray, k: int, seed: int = 0, max_iter: int = 100
) -> tuple[np.ndarray, np.ndarray]:
    """
    A rule base of ``k`` prototype states times every action core: k-means (k-means++ seeding with
    ``np.random.default_rng(seed)``) over ``observations`` in the vague coordinates of the state antecedents, where
    FIVE measures its distances (3); each centre, mapped back to original units, carries one rule per action core
    whose consequent is the rule base's greedy answer value there (:meth:`~sb3_friq.policies.FiveRuleBase.answer_q_values`,
    conclusion (9)). Observations beyond a dimension's outermost cores are first moved onto them, where the rules must
    lie. Centres that land on the same point count once.

    :param policy: the rule base whose answers the prototypes carry (left unchanged)
    :param observations: ``[N, D]`` observations, e.g. :func:`greedy_observations` (with ``angle_pairs``: the env's,
        turned into the rules' angles here)
    :param k: prototypes, ``1 <= k <= N``
    :param seed: seed of the k-means++ seeding
    :param max_iter: Lloyd iterations at most
    :return: ``[P * U, m]`` rule points and ``[P * U]`` consequents (``P <= k`` distinct centres; for each centre the
        action cores in order)
    """
    # The env's observations as the rules' states (with angle_pairs, the angles as the engine computes them).
    observations = np.asarray(observations, dtype=np.float64).reshape(-1, policy.n_observation_dims)
    observations = recorded_states(observations, policy.angle_pairs, policy.observation_space.dtype)
    if not (isinstance(k, int | np.integer) and 1 <= int(k) <= len(observations)):
        raise ValueError(f"path_prototypes needs 1 <= k <= {len(observations)} (the observations), got {k!r}")
    low = np.array([cores[0] for cores in policy.state_cores], dtype=np.float64)
    high = np.array([cores[-1] for cores in policy.state_cores], dtype=np.float64)
    states = np.clip(observations, low, high)
    state_scalings = policy.scalings[: policy.n_state_dims]
    with th.no_grad():
        coordinates = five.vague_coordinates(th.as_tensor(states), state_scalings).numpy()
    labels = _kmeans(coordinates, int(k), np.random.default_rng(seed), max_iter)
    counts = np.bincount(labels, minlength=int(k)).astype(np.float64)
    sums = np.zeros((int(k), coordinates.shape[1]))
    np.add.at(sums, labels, coordinates)
    centres = sums / counts[:, None]
    prototypes = np.empty_like(centres)
    for d in range(policy.n_state_dims):
        prototypes[:, d] = _from_vague(policy, d, centres[:, d], low[d], high[d])
        # A cluster whose members share a value keeps it exactly (the bisection back from the vague coordinate
        # would leave it a rounding off, and an observed state is then no exact hit).
        lowest, highest = np.full(int(k), np.inf), np.full(int(k), -np.inf)
        np.minimum.at(lowest, labels, states[:, d])
        np.maximum.at(highest, labels, states[:, d])
        shared = lowest == highest
        prototypes[shared, d] = lowest[shared]
    prototypes = np.clip(prototypes, low, high)
    _, first = np.unique(prototypes, axis=0, return_index=True)
    prototypes = prototypes[np.sort(first)]
    # The answers take observations: for angle_pairs each prototype's angles as a cosine and a sine.
    asked = angle_observations(prototypes, policy.angle_pairs)
    values = policy.answer_q_values(asked).detach().cpu().numpy().astype(np.float64)  # [P, U] (9)
    n_actions = policy.n_actions
    points = np.concatenate(
        [
            np.repeat(prototypes, n_actions, axis=0),
            np.tile(np.asarray(policy.action_cores, dtype=np.float64), len(prototypes))[:, None],
        ],
        axis=1,
    )
    return points, values.reshape(-1)


@dataclass(frozen=True)
class PathPrototypes(_GreedyEpisodes):
    """
    PATH_PROTOTYPES: a new rule base on the states the greedy policy visits (:func:`path_prototypes`): ``k`` k-means
    centres of the observations of greedy episodes of the rules as they are when the strategy starts, each with one
    rule per action core carrying the greedy answer values there. Where a large grid spends most of its rules on
    states no episode reaches (and removing them one group at a time takes thousands of validations), this proposes
    small rule bases directly, ``k x U`` rules each. With :class:`ConsequentRefit` the consequents are then fit to the
    unreduced answers between the prototypes too.

    ``ks=None`` (default): ``k`` from the largest with ``k x U`` below the current rule count (at most the
    observations), halving while the candidates pass, then bisection between the last failing and the smallest
    passing ``k`` when ``refine``. Explicit ``ks`` are all tried, largest first.

    :param env: the env of the episodes, or a callable that makes it; ``None``: the validator's own (a
        :class:`GreedyValidator`, with its episodes, seed and ``max_steps`` unless given here)
    :param episodes: greedy episodes (``None``: the validator's, else 5)
    :param seed: reset seed of the first episode (``None``: the validator's, else 0)
    :param max_steps: episodes are cut after this many steps (``None``: the validator's, else 10,000)
    :param ks: prototype counts to try, or ``None`` for the search above
    :param kmeans_seed: seed of the k-means++ seeding (the same ``k`` always gives the same prototypes)
    :param max_iter: Lloyd iterations at most
    :param refine: bisect after the halving search
    """

    ks: tuple[int, ...] | None = None
    kmeans_seed: int = 0
    max_iter: int = 100
    refine: bool = True

    @property
    def label(self) -> str:
        return f"path_prototypes(seed={self.kmeans_seed})"

    def run(self, session: _Session) -> None:
        env, episodes, seed, max_steps = self._episode_settings(session.validator)
        policy = session.policy
        # The path of the rules as they are now (the accepted ones are in the policy here), and their answers on it:
        # every candidate is built from these, not from the previous candidate.
        observations = greedy_observations(policy, env, episodes, seed, max_steps)
        reference = copy.deepcopy(policy)
        distinct = len(np.unique(observations, axis=0))
        largest = min(distinct, (session.n_rules - 1) // policy.n_actions)
        if largest < 1:
            return
        memo: dict[int, tuple[np.ndarray, np.ndarray]] = {}

        def candidate(k: int) -> tuple[np.ndarray, np.ndarray]:
            if k not in memo:
                memo[k] = path_prototypes(reference, observations, k, self.kmeans_seed, self.max_iter)
            return memo[k]

        if self.ks is not None:
            sizes = sorted({int(k) for k in self.ks if 1 <= int(k) <= largest}, reverse=True)
            _smallest_passing(session, candidate, sizes, "prototypes, k =")
            return
        _halve_then_bisect(session, candidate, largest, None, "prototypes, k =", self.refine)


@dataclass(frozen=True)
class BuildUp(ReductionStrategy):
    """
    BUILD_UP: a new rule base from the rules with the largest and smallest q, then the next largest and next
    smallest, and so on (rules keep their relative order). Sizes 2, 4, 8, ... are tried until one passes, then
    bisection between the last failing and the passing size (assuming more rules pass when fewer do); the
    smallest passing rule base smaller than the current one stays.

    :param refine: bisect after the doubling search
    """

    refine: bool = True

    @property
    def label(self) -> str:
        return "build_up"

    def run(self, session: _Session) -> None:
        count = session.n_rules
        if count <= 2:
            return
        base_points, base_q = session.points.copy(), session.q.copy()
        # Ties: the lower rule number first, at both ends.
        ascending, descending = np.argsort(base_q, kind="stable"), np.argsort(-base_q, kind="stable")
        priority: list[int] = []
        seen: set[int] = set()
        for high, low in zip(descending.tolist(), ascending.tolist()):
            for i in (high, low):
                if i not in seen:
                    seen.add(i)
                    priority.append(i)

        def candidate(size: int) -> tuple[np.ndarray, np.ndarray]:
            chosen = np.sort(np.asarray(priority[:size]))
            return base_points[chosen], base_q[chosen]

        failed, passed = 0, None
        size = 2
        while size < count:
            if session.try_candidate(*candidate(size), f"build up from {size} max/min-q rules"):
                passed = size
                break
            failed, size = size, size * 2
        if passed is None or not self.refine:
            return
        _bisect(session, candidate, lambda size: f"build up from {size} max/min-q rules", passed, failed)


MIN_Q = MinQ()
MAX_Q = MaxQ()
HALF_GROUP_REMOVAL = HalfGroupRemoval()
LEAST_USED_REMOVAL = LeastUsedRemoval()
CORE_REMOVAL = CoreRemoval()
ANTECEDENT_REDUNDANCY = AntecedentRedundancy()
#: Rules that an observation cannot tell apart (within the exact-hit tolerance): merged, mean q.
DUPLICATES = SimilarRules(distance=five.HIT_TOLERANCE, keep="mean")
SIMILAR_RULES = SimilarRules()
KMEANS = KMeans()
BUILD_UP = BuildUp()
PATH_PROTOTYPES = PathPrototypes()

#: Strategies by name, for ``strategies=("half_group_removal", "min_q")``.
STRATEGIES: dict[str, ReductionStrategy] = {
    "min_q": MIN_Q,
    "max_q": MAX_Q,
    "half_group_removal": HALF_GROUP_REMOVAL,
    "least_used_removal": LEAST_USED_REMOVAL,
    "core_removal": CORE_REMOVAL,
    "antecedent_redundancy": ANTECEDENT_REDUNDANCY,
    "duplicates": DUPLICATES,
    "similar_rules": SIMILAR_RULES,
    "kmeans": KMEANS,
    "build_up": BUILD_UP,
    "path_prototypes": PATH_PROTOTYPES,
}
#: What :func:`reduce_rule_base` runs by default: cheap merges and group searches first (a few dozen validations),
#: then single removals (one validation per rule left).
DEFAULT_STRATEGIES: tuple[ReductionStrategy, ...] = (ANTECEDENT_REDUNDANCY, DUPLICATES, HALF_GROUP_REMOVAL, BUILD_UP, MIN_Q)


def _resolve(strategy: ReductionStrategy | str) -> ReductionStrategy:
    if isinstance(strategy, ReductionStrategy):
        return strategy
    if isinstance(strategy, str) and strategy.lower() in STRATEGIES:
        return STRATEGIES[strategy.lower()]
    raise ValueError(f"unknown reduction strategy {strategy!r}: use a ReductionStrategy or one of {sorted(STRATEGIES)}")


def rule_base_of(policy: Any) -> FiveRuleBase:
    """
    The :class:`FiveRuleBase` of a policy or of a FRIQ model (``model.policy``).

    :param policy: a ``FiveRuleBase`` or a model holding one
    """
    rule_base = getattr(policy, "policy", policy)
    if not isinstance(rule_base, FiveRuleBase):
        raise ValueError(f"reduction needs a FiveRuleBase policy or a FRIQ model holding one, got {type(policy).__name__}")
    if isinstance(rule_base, TakagiSugenoRuleBase):
        raise ValueError("TakagiSugenoRuleBase keeps the full grid of rules: it cannot be reduced")
    return rule_base


def reduce_rule_base(
    policy: Any,
    validator: Validator,
    strategies: Sequence[ReductionStrategy | str] = DEFAULT_STRATEGIES,
    max_candidates: int | None = None,
    verbose: int = 0,
    refit: ConsequentRefit | bool | None = None,
    confirm: Validator | None = None,
) -> ReductionReport:
    """
    Reduce a rule base: run the strategies in order, each proposing candidate rule bases that are kept only when
    ``validator`` accepts them. The policy always ends with rules that passed validation: the unreduced ones or
    an accepted candidate; on an exception (in a strategy or the validator, or an interrupt) the last accepted
    rules are put back before it propagates.

    Hundreds of candidates judged on the same validation episodes can pass them by chance: the last accepted ones
    fit those episodes, and other episodes may show a larger loss. ``confirm``, a second validator on other episodes
    (e.g. a :class:`GreedyValidator` with another ``seed``), checks the result once the strategies are done. If the
    result fails, the reduction steps back through the rule bases it accepted, bisecting the sequence from the
    unreduced rules (which must pass ``confirm``) to the result, and keeps the latest one it finds that passes.
    That takes about log2(accepted) checks.

    :param policy: a :class:`~sb3_friq.policies.FiveRuleBase` or a FRIQ model (its ``policy`` is reduced in place)
    :param validator: ``validate(rule_base) -> bool``, e.g. a :class:`GreedyValidator`; if it has a
        ``calibrate(rule_base)`` method, that is called first, on the unreduced rule base
    :param strategies: :class:`ReductionStrategy` instances (``MIN_Q``, ``KMeans(seed=1)``, ...) or names from
        ``STRATEGIES``
    :param max_candidates: most candidates each strategy may try (``None``: no limit)
    :param verbose: 1: a line per strategy; 2: a line per candidate too
    :param refit: refit every candidate's consequents to the unreduced conclusions before validating it
        (:class:`ConsequentRefit`; ``True``: ``ConsequentRefit()`` with its defaults; ``None``/``False``: validate the
        candidates as the strategies propose them)
    :param confirm: a validator on other episodes than ``validator``'s that the result must pass as well (see
        above; its ``calibrate`` is called on the unreduced rule base too); ``None``: none. The report's
        ``confirmation`` says what it did
    :raises ValueError: when the unreduced rule base fails validation or confirmation (there is nothing to keep it
        within)
    :return: the report
    """
    rule_base = rule_base_of(policy)
    if isinstance(strategies, str | ReductionStrategy):
        raise ValueError(f"strategies is a sequence of strategies, e.g. ({strategies!r},), got {strategies!r}")
    if not callable(validator):
        raise ValueError(f"validator must be callable on the rule base (e.g. a GreedyValidator), got {validator!r}")
    resolved = [_resolve(strategy) for strategy in strategies]
    if max_candidates is not None and not (isinstance(max_candidates, int) and max_candidates >= 0):
        raise ValueError(f"max_candidates must be None or an integer >= 0, got {max_candidates!r}")
    if refit is True:
        refit = ConsequentRefit()
    if not (refit is None or refit is False or isinstance(refit, ConsequentRefit)):
        raise ValueError(f"refit must be a ConsequentRefit, True, False or None, got {refit!r}")
    if confirm is not None and not callable(confirm):
        raise ValueError(f"confirm must be a validator (callable on the rule base) or None, got {confirm!r}")
    for strategy in resolved:  # every strategy's settings before any change (a later one's would surface too late)
        strategy.check(validator)
    start = time.perf_counter()
    window = rule_base.neighbourhood is not None and rule_base.engine.grid is not None
    initial = (rule_base.rule_points.clone(), rule_base.rule_q.clone(), getattr(rule_base, "rule_changes", 0))
    with warnings.catch_warnings():
        # Each candidate that is not the full grid would warn that the neighbourhood window stops acting: once, below.
        warnings.filterwarnings("ignore", message=WINDOW_LOST_WARNING, category=UserWarning)
        try:
            report = _reduce(rule_base, validator, resolved, max_candidates, verbose, refit or None, confirm)
        finally:
            if th.equal(rule_base.rule_points, initial[0]) and th.equal(rule_base.rule_q, initial[1]):
                # Every candidate was rejected, or an exception came before any was accepted: the rules are the ones
                # it started with, and so is what belongs to them (FRIQ's traces, visit counts, target copy and
                # averaging window follow rule_changes).
                rule_base.rule_changes = initial[2]
    if window and rule_base.engine.grid is None and rule_base.nearest_rules is None:
        # With nearest_rules the reduced rules answer from their k nearest, as the rule base was built to.
        warnings.warn(
            f"{WINDOW_LOST_WARNING}: the reduced {report.rules_after} rules are not one, so every conclusion now comes from "
            f"every rule (exact FIVE){rule_base._low_lambda_note()}; the validator judged them that way "
            f"({NEAREST_RULES_HINT})",
            stacklevel=2,
        )
    report.seconds = time.perf_counter() - start
    return report


def _reduce(
    rule_base: FiveRuleBase,
    validator: Validator,
    resolved: list[ReductionStrategy],
    max_candidates: int | None,
    verbose: int,
    refit: ConsequentRefit | None,
    confirm: Validator | None = None,
) -> ReductionReport:
    """:func:`reduce_rule_base`'s loop over the strategies (arguments checked); restores the accepted rules on errors."""
    targets = refit.targets(rule_base, validator) if refit is not None else None  # read from the unreduced rules
    session = _Session(rule_base, validator, verbose, targets)
    report = ReductionReport(rules_before=session.n_rules, rules_after=session.n_rules)
    try:
        calibrate = getattr(validator, "calibrate", None)
        if callable(calibrate):
            calibrate(rule_base)
        if not session.validate():
            raise ValueError(
                "the unreduced rule base fails validation, so no reduction can keep it within it "
                "(check the validator: episodes, seeds, success criterion)"
            )
        if confirm is not None:
            calibrate = getattr(confirm, "calibrate", None)
            if callable(calibrate):
                calibrate(rule_base)
            if not confirm(rule_base):
                raise ValueError(
                    "the unreduced rule base fails confirmation (confirm), so no reduction can keep it within it "
                    "(check the confirming validator: episodes, seeds, success criterion)"
                )
            session.history = [(session.points, session.q)]
        for strategy in resolved:
            result = StrategyResult(strategy.label, rules_before=session.n_rules)
            session.strategy, session.budget, session.tried = strategy.label, max_candidates, 0
            first = len(session.candidates)
            strategy_start = time.perf_counter()
            try:
                strategy.run(session)
            except _BudgetExhausted:
                result.stopped = "max_candidates"
            result.seconds = time.perf_counter() - strategy_start
            result.tried = len(session.candidates) - first
            result.accepted = sum(c.accepted for c in session.candidates[first:])
            result.rules_after = session.n_rules
            report.strategies.append(result)
            if verbose >= 1:
                print(
                    f"[reduction] {result.name}: {result.rules_before} -> {result.rules_after} rules, "
                    f"{result.accepted}/{result.tried} candidates accepted ({result.seconds:.2f} s)"
                )
        if confirm is not None:
            report.confirmation = _confirm(session, confirm)
            if verbose >= 1:
                print(f"[reduction] {report.table().splitlines()[-1]}")
    except BaseException:
        session.restore()
        raise
    report.rules_after = session.n_rules
    report.candidates = session.candidates
    report.validations = session.validations
    return report


def _confirm(session: _Session, confirm: Validator) -> Confirmation:
    """
    Check the strategies' result with ``confirm``; if it fails, bisect the accepted rule bases (``session.history``,
    the unreduced first, which passed) for a passing one as late as possible, and make it the accepted rules.
    """
    history = list(session.history or [])
    if not history or history[-1][1] is not session.q:
        history.append((session.points, session.q))  # the strategies' result, last
    reduced, checks = session.n_rules, 0

    def passes(index: int) -> bool:
        nonlocal checks
        checks += 1
        session._apply(*history[index])
        return bool(confirm(session.policy))

    last = len(history) - 1
    if last == 0 or passes(last):
        session.restore()
        return Confirmation(rules_reduced=reduced, rules_kept=reduced, checks=checks, stepped_back=False)
    passing, failing = 0, last  # the unreduced rules passed before the strategies ran
    while failing - passing > 1:
        middle = (passing + failing) // 2
        if passes(middle):
            passing = middle
        else:
            failing = middle
    session.points, session.q = history[passing]
    session.restore()
    return Confirmation(rules_reduced=reduced, rules_kept=session.n_rules, checks=checks, stepped_back=True)


__all__ = [
    "ANTECEDENT_REDUNDANCY",
    "BUILD_UP",
    "CORE_REMOVAL",
    "DEFAULT_STRATEGIES",
    "DUPLICATES",
    "HALF_GROUP_REMOVAL",
    "KEEP_OPTIONS",
    "KMEANS",
    "LEAST_USED_REMOVAL",
    "MAX_Q",
    "MIN_Q",
    "PATH_PROTOTYPES",
    "SIMILAR_RULES",
    "STRATEGIES",
    "AntecedentRedundancy",
    "BuildUp",
    "Candidate",
    "Confirmation",
    "ConsequentRefit",
    "CoreRemoval",
    "Evaluation",
    "GreedyValidator",
    "HalfGroupRemoval",
    "KMeans",
    "LeastUsedRemoval",
    "MaxQ",
    "MinQ",
    "PathPrototypes",
    "ReductionReport",
    "ReductionStrategy",
    "SimilarRules",
    "StrategyResult",
    "Validator",
    "greedy_observations",
    "lockstep_episodes",
    "path_prototypes",
    "reduce_rule_base",
    "rule_base_of",
    "rule_usage",
]
