"""FRIQ-learning: Q-learning whose action-value function is a FIVE rule base (Vincze & Kovacs, 2009)."""

from __future__ import annotations

import contextlib
import io
import math
import pathlib
import warnings
from collections.abc import Iterable, Iterator, Mapping, Sequence
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import NStepReplayBuffer, ReplayBuffer
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import (
    LinearSchedule,
    check_for_correct_spaces,
    get_system_info,
)
from stable_baselines3.common.vec_env import VecEnv, unwrap_vec_normalize
from stable_baselines3.common.vec_env.patch_gym import _patch_env

from sb3_friq.angles import angle_space, check_angle_pairs, detect_angle_pairs, doubtful_angle_pairs, recorded_states
from sb3_friq.construction import RulePlaces, construction_updates, reference_construction_update
from sb3_friq.core_placement import loose_bounds
from sb3_friq.hyperparameters import HYPERPARAMETERS, check_hyperparameters
from sb3_friq.loading import check_loaded_model, check_model_data, check_same_rule_base
from sb3_friq.persistence import atomic_save, check_model_file, plain, read_model_file
from sb3_friq.policies import (
    MAX_MAGNITUDE,
    FiveRuleBase,
    TakagiSugenoRuleBase,
    bounded_dimensions,
    check_action_space,
    check_observation_space,
    core_counts,
)
from sb3_friq.rule_base_settings import check_no_zero_width_bounds, default_core_count, make_action_cores

SelfFRIQ = TypeVar("SelfFRIQ", bound="FRIQ")

#: The default alpha: 0.5 decaying linearly to 0 over learn() (a schedule of the remaining progress; it holds no state).
DEFAULT_LEARNING_RATE = LinearSchedule(0.5, 0.0, 1.0)

#: averaging_start="auto" with the default alpha: the consequents after learn() are their mean over its last half
#: (issue 12, ninth round: chosen among 0.5, 0.75 and 0.9 on CartPole-v1's tuning seeds 106-139, benchmarks/RESULTS.md).
DEFAULT_AVERAGING_START = 0.5

#: trace_decay="auto" with the default alpha, online (replay=False) and without incremental construction: Watkins's
#: Q(lambda) with replacing traces of this lambda (issue 12, twenty-third round: chosen among replacing 0.5, 0.8 and 0.9
#: and accumulating 0.8 on CartPole-v1's tuning seeds 106-139, benchmarks/RESULTS.md).
DEFAULT_TRACE_DECAY = 0.9
DEFAULT_TRACE_KIND = "replacing"

#: The default scaling factor of a Discrete action antecedent (the neighbouring action core is 100 units away).
DISCRETE_ACTION_FACTOR = 100.0

#: Transitions whose FIVE weights the online update computes in one batch.
_ONLINE_CHUNK = 512
#: Every this many ``train()`` calls, the consequents are compared with the values the rewards allow (divergence check).
DIVERGENCE_CHECK_EVERY = 1_000
#: A consequent this many times beyond the largest value the rewards seen allow is taken for diverging updates.
DIVERGENCE_FACTOR = 1_000.0


def _flat_list(values: Any) -> list[Any]:
    """The values of an array as a flat list of Python scalars (quick for the small arrays of one step)."""
    if type(values) is np.ndarray and values.ndim == 1:
        return values.tolist()
    return np.asarray(values).ravel().tolist()


def _as_numpy(values: Any) -> np.ndarray | None:
    """A per-rule array (trace or visit counts) as a float64 NumPy array; None stays None."""
    if values is None:
        return None
    if isinstance(values, th.Tensor):
        return values.detach().cpu().numpy().astype(np.float64)
    return np.asarray(values, dtype=np.float64)


def _plain_or_none(value: Any) -> Any:
    """``value`` as plain JSON values (:func:`~sb3_friq.persistence.plain`), or None where it has no plain form."""
    try:
        return plain(value)
    except ValueError:
        return None


def _same_settings(given: Any, stored: Any) -> bool:
    """Whether two settings dicts are equal, NumPy arrays compared by value (``==`` on them would be ambiguous)."""
    if stored is None:
        return given is None
    plain_given = _plain_or_none(given)
    return plain_given is not None and plain_given == _plain_or_none(stored)


def _like(values: Any, q: Any) -> Any:
    """``values`` as an array of ``q``'s type (a NumPy array, or a tensor of q's dtype and device); unchanged if it is."""
    if isinstance(q, np.ndarray):
        return values if isinstance(values, np.ndarray) and values.dtype == q.dtype else _as_numpy(values)
    if isinstance(values, th.Tensor) and values.dtype == q.dtype and values.device == q.device:
        return values
    return th.as_tensor(np.asarray(_as_numpy(values)), dtype=q.dtype, device=q.device)


def _finite_sum(values: Any) -> bool:
    """Whether the sum of an array's values is finite (false for any NaN or inf; rarely for a huge finite sum)."""
    if type(values) is np.ndarray and values.ndim == 2:
        return math.isfinite(sum(map(sum, values.tolist())))
    return math.isfinite(sum(_flat_list(values)))


#: Why ``angle_pairs`` and ``VecNormalize(norm_obs=True)`` are refused together (constructor, ``set_env``, ``load``).
ANGLES_UNDER_VECNORMALIZE = (
    "angle_pairs needs the env's own cosines and sines, and VecNormalize(norm_obs=True) moves them off the unit circle "
    "(their angles would drift with its statistics): use norm_obs=False, or no angle_pairs"
)


class FRIQ(OffPolicyAlgorithm):
    """
    Fuzzy Rule Interpolation-based Q-learning (FRIQ-learning), Vincze & Kovacs, CIIS 2009.

    Q-learning (2) with a FIVE rule base as the action-value function: every transition moves each rule's
    consequent by ``alpha * (r + gamma * max_u Q~(s', A_u) - Q~(s, a))`` times its normalised weight (11).

    Defaults derived from the env (issue 12; measured in ``benchmarks/RESULTS.md``, "CartPole-v1 with no arguments"):
    counted cores on a 2,000-step random rollout where the bounds are unbounded or loose
    (:mod:`sb3_friq.core_placement`), 5 per dimension or, where few dimensions leave room, as many as CartPole-v1's
    1,250 rules allow (:meth:`_derived_state_cores`); an optimistic ``q_init = max(r_max, 0) / (1 - gamma)`` from that
    rollout's rewards (:meth:`_optimistic_q_init`); a Discrete action antecedent scaled by 100 so that each action's
    conclusion comes from its own rules; alpha decaying linearly from 0.5 to 0 over ``learn()`` so that the greedy policy
    settles, with the consequents' mean over its last half (``averaging_start``) and replacing Q(0.9) traces
    (``trace_decay``). Explicit ``state_cores``, ``q_init``, ``scaling`` or ``learning_rate`` replace them; with
    explicit cores the env is never stepped before learning and ``q_init`` stays 0.

    Angles instead of cosines and sines (Pendulum-v1, Acrobot-v1): ``policy_kwargs=dict(angle_pairs=[[0, 1]])`` lets
    the rules see one angle per ``[cos, sin]`` pair of the observation, as the ``friq.yml`` entries' ``CosSinToAngle``
    wrapper does, while the model keeps taking the env's observations; ``angle_pairs="auto"`` finds the pairs on the
    random rollout (:func:`~sb3_friq.angles.detect_angle_pairs`: neighbouring dimensions bounded by ``[-1, 1]`` whose
    values all lie on the unit circle) and writes them into ``policy_kwargs`` (``state_cores`` then as counts: ``None``,
    one count, or one per state dimension, each angle counted once; not with VecNormalize-d observations). Named pairs
    with a finite bound beyond ``[-1, 1]`` in the space, or whose rollout lies off the unit circle, warn: an angle keeps
    no radius. Not a default: with the other defaults
    it helped Pendulum-v1 and hurt Acrobot-v1 (issue 12, twenty-sixth round, ``benchmarks/RESULTS.md``).

    :param policy: ``"FiveRuleBase"`` or a policy class
    :param env: the environment (Box observations; Discrete or 1-D Box actions)
    :param learning_rate: alpha of (11), in (0, 1]; a float or a schedule of the remaining progress (default: 0.5
        decaying linearly to 0)
    :param buffer_size: replay buffer size (the online mode only reads the newest transitions from it)
    :param learning_starts: steps of random action cores before learning starts
    :param batch_size: minibatch size, with ``replay=True`` only
    :param gamma: discount factor in [0, 1]
    :param train_freq: update every ``train_freq`` steps (or ``(n, "episode")``)
    :param gradient_steps: with ``replay=True``, minibatch updates per ``train()`` call (-1: one per
        collected transition); with ``replay=False`` each ``train()`` call uses every new transition once, for
        any value except 0, which (as in SB3) disables training
    :param replay: ``False`` (the paper): the update (11) on each new transition, in the order they
        happened (envs in index order within a step). ``True``: minibatches sampled from the replay buffer
    :param n_steps: with ``replay=True``: the target of (11) from ``n`` steps of the buffer, ``r_t + gamma r_{t+1} + ...
        + gamma^{n-1} r_{t+n-1} + gamma^n max_u Q~(s_{t+n}, A_u)`` (fewer steps where the episode ends first), SB3's
        :class:`~stable_baselines3.common.buffers.NStepReplayBuffer` as DQN's ``n_steps`` uses it; uncorrected for
        the actions taken after ``t`` (as in DQN) unless ``watkins_n_step``. 1 (default): the one-step target (11)
    :param watkins_n_step: with ``n_steps > 1``: each n-step return stops before the first later stored action that is
        not greedy under the rules as they are now (``Q~(s_{t+k}, a_{t+k}) < max_u Q~(s_{t+k}, A_u)``), and bootstraps
        from ``max_u Q~(s_{t+k}, A_u)`` there: Watkins's cut of Q(lambda) on replayed returns, so that a return from an
        old transition follows the greedy policy of now, not that of its time. ``False`` (default): uncorrected
    :param trace_decay: lambda of Watkins's Q(lambda) over the rules, in [0, 1]; 0 is the paper's update (11),
        bit for bit. With lambda > 0 every env keeps a trace ``e`` over the rules: per transition
        ``e_k <- gamma * lambda * e_k + w_k(s, a)`` (accumulating; ``e`` is first zeroed if ``a`` was exploratory, i.e.
        ``Q~(s, a) < max_u Q~(s, A_u)`` when it was chosen, warm-up actions included), then every rule moves by
        ``alpha * td_error * e_k``, and ``e`` is zeroed after the last transition of an episode (terminated or
        truncated; a truncated one still bootstraps). On exact hits of a full grid this is tabular Watkins's Q(lambda)
        step for step. The cost stays ``O(R)`` per transition (three passes over the rules); online only
        (``replay=False``), not with incremental construction. ``"auto"`` (default): :data:`DEFAULT_TRACE_DECAY` with
        the default ``learning_rate``, part of its schedule, where traces can run (``replay=False``, no
        ``construct=True``); 0 with any other ``learning_rate``
    :param trace_kind: with ``trace_decay > 0``: ``"accumulating"`` (the update above) or ``"replacing"``,
        ``e_k <- max(gamma * lambda * e_k, w_k(s, a))`` (Singh & Sutton, 1996): a rule's trace never exceeds 1, so a
        state that stays near the same rules for many steps (mountain car) does not multiply the step ``alpha * td_error``.
        ``"auto"`` (default): :data:`DEFAULT_TRACE_KIND` where ``trace_decay="auto"`` turned traces on, else
        ``"accumulating"``
    :param alpha_half_visits: ``None`` (default): every rule learns at ``alpha``. A number ``h > 0``: rule ``k`` learns at
        ``alpha / (1 + N_k / h)``, where ``N_k`` is the sum of its weights (10) over the updates so far (on exact hits,
        its visit count), so that each rule's consequent settles once it has been used ``h`` times or more, wherever it
        is, whatever the step budget (``FRIQ.rule_visits`` holds ``N``, saved with the model). With ``trace_decay``
        as well, each rule's trace step is scaled the same way. Online only, not with incremental construction
    :param action_gap: beta of advantage learning (Baird, 1999; Bellemare et al., 2016), in [0, 1); 0 (default) is the
        paper's update (11), bit for bit. With beta > 0 the target of (11) becomes
        ``r + gamma * max_u Q~(s', A_u) - beta * (max_u Q~(s, A_u) - Q~(s, a))``: the values of the actions the greedy
        policy does not take are pushed down, which widens the gap between the best action and the others, so that a
        small update cannot flip the greedy choice where the learnt values are nearly flat (a late policy flip). The
        greedy policy of the fixed point is still optimal for beta < 1. Every mode except incremental construction
    :param target_update_interval: ``None`` (default): the bootstrap value ``max_u Q~(s', A_u)`` of (11) is read from the
        consequents being learnt, as in the paper. A number ``N``: from a target rule base, a copy of the consequents
        taken every ``N`` environment steps (DQN's target network; Mnih et al., 2015), so that for ``N`` steps the
        updates regress on fixed targets instead of chasing their own changes. With ``N = 1``, one env and one update
        per step this is the paper's update bit for bit. Not with incremental construction (the rule base grows)
    :param double_q: with a target rule base, Double Q-learning's target (van Hasselt et al., 2016): the action that the
        learnt consequents rank first at ``s'``, valued by the target rule base, ``Q~_target(s', A_u*)`` with
        ``u* = argmax_u Q~(s', A_u)``, instead of the target's own maximum, which overestimates where the conclusions
        are noisy
    :param averaging_start: ``None``: ``learn()`` leaves the consequents of its last update. A fraction ``f`` in
        ``[0, 1)``: Polyak-Ruppert iterate averaging (Polyak & Juditsky, 1992): from ``f`` of ``learn()``'s progress on (as
        the learning-rate schedule counts it), the running mean of the consequents after each ``train()`` call is kept,
        and when ``learn()`` returns the rule base takes that mean. The noise of the last updates, which can flip the
        greedy choice where the learnt values of two actions are nearly equal, averages out; the updates themselves are
        unchanged. Within the window, :meth:`predict` and :meth:`save` answer from the mean so far, the rule base
        ``learn()`` would return if it stopped there (so an ``EvalCallback`` evaluates, and its ``best_model`` keeps,
        what a user would get), while the updates go on from the last consequents. The mean restarts when the rules
        change (construction, a reduction or ``set_rules`` during ``learn()``). TensorBoard: ``train/averaged_updates``,
        the updates in the mean so far. ``"auto"`` (default): :data:`DEFAULT_AVERAGING_START` with the default
        ``learning_rate``, part of its schedule; ``None`` with any other ``learning_rate``
    :param learning_rate_fraction: fraction of ``learn()`` over which the learning-rate schedule runs (as
        ``exploration_fraction`` for epsilon), compressed into it; afterwards alpha keeps the schedule's last value,
        so a decaying alpha (``lin_0.5``) reaches 0 there and the rule base stays fixed for the rest of ``learn()``.
        1 (default): the schedule over the whole of ``learn()``, as SB3 runs it. Lets an rl_zoo3 file, which knows
        only ``lin_<alpha>``, say ``LinearSchedule(alpha, 0.0, f)``
    :param consequent_bounds: ``None`` (default): update (11) as the paper writes it. ``(low, high)``: after each
        ``train()`` call every consequent (and the target rule base's copy) is clipped into ``[low, high]``, e.g. the
        range the returns can take (MountainCar-v0: ``(-200, 0)``); ``q_init`` must lie within them, and rules set by
        hand are clipped at the next ``train()`` call. Beyond the paper: the bootstrapped updates of an interpolated
        rule base can diverge (replay at gamma 1), and consequents outside the returns' range only mislead the greedy
        choice
    :param exploration_fraction: fraction of training over which epsilon decays linearly
    :param exploration_initial_eps: initial epsilon of the epsilon-greedy choice among the action cores
    :param exploration_final_eps: final epsilon
    :param core_samples: random steps used to place the cores of unbounded observation dimensions
    :param core_quantiles: lowest and highest quantile of those samples that the outer cores sit on
    :param qdiff_pos_boundary: incremental construction (``policy_kwargs=dict(construct=True)``, docs/method.md section 6):
        ``Qdiff = alpha * td_error`` above this inserts a rule at the observed point (reference +1)
    :param qdiff_neg_boundary: ... or below this (reference -200 for cart-pole, -4 mountain car)
    :param min_division: construction: per antecedent dimension (states, then the action; or one number for all)
        the smallest spacing of new places between neighbouring ones; ``None``: rules only go on the cores
    :param update_threshold: construction: only rules whose normalised weight exceeds this are updated (0.05)
    :param update_style: construction: ``"reference"`` sets ``q_k = Q~(s, a) + Qdiff * w_k`` (the tabular update
        on an exact hit), ``"gradient"`` adds ``Qdiff * w_k`` as (11) does
    :param construction: construction: ``"sb3"`` (default) runs it in SB3's loop (the action chosen after the update,
        terminal steps not bootstrapped); ``"reference"`` runs the authors' FRIRL loop
        (:func:`~sb3_friq.construction.reference_construction_update`): the next greedy action chosen before the update
        and then executed, every step bootstrapped, the newest rule left out of updates until an insertion attempt finds
        an existing rule, an inserted rule's q read at the snapped point. One env, ``train_freq=1``
    :param stats_window_size: episodes averaged in the rollout logs
    :param tensorboard_log: TensorBoard log directory (None: no logging)
    :param policy_kwargs: arguments of the policy (``state_cores``, ``action_cores``, ``scaling``, ``lam``...)
    :param verbose: 0 none, 1 info (including the cores chosen from data), 2 debug
    :param seed: random seed
    :param device: torch device; FIVE on small rule bases is fastest on the CPU
    :param _init_setup_model: build the model at construction (``load()`` passes False)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "FiveRuleBase": FiveRuleBase,
        "TakagiSugenoRuleBase": TakagiSugenoRuleBase,
    }
    policy: FiveRuleBase
    exploration_schedule: Schedule

    def __init__(
        self,
        policy: str | type[FiveRuleBase],
        env: GymEnv | str | None,
        learning_rate: float | Schedule = DEFAULT_LEARNING_RATE,
        buffer_size: int = 100_000,
        learning_starts: int = 0,
        batch_size: int = 32,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        replay: bool = False,
        n_steps: int = 1,
        watkins_n_step: bool = False,
        trace_decay: float | str = "auto",
        trace_kind: str = "auto",
        alpha_half_visits: float | None = None,
        action_gap: float = 0.0,
        target_update_interval: int | None = None,
        double_q: bool = False,
        averaging_start: float | str | None = "auto",
        learning_rate_fraction: float = 1.0,
        consequent_bounds: tuple[float, float] | None = None,
        exploration_fraction: float = 0.1,
        exploration_initial_eps: float = 1.0,
        exploration_final_eps: float = 0.01,
        core_samples: int = 2_000,
        core_quantiles: tuple[float, float] = (0.02, 0.98),
        qdiff_pos_boundary: float = 1.0,
        qdiff_neg_boundary: float = -200.0,
        min_division: float | Sequence[float] | None = None,
        update_threshold: float = 0.05,
        update_style: str = "reference",
        construction: str = "sb3",
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "cpu",
        _init_setup_model: bool = True,
    ) -> None:
        if isinstance(averaging_start, str) and averaging_start == "auto":
            # Part of the default alpha schedule (decaying to 0 over learn()); a chosen alpha averages only when asked.
            averaging_start = DEFAULT_AVERAGING_START if learning_rate is DEFAULT_LEARNING_RATE else None
        # The traces are part of the default alpha schedule too, where Q(lambda) can run (it follows each env's
        # transitions in order, over a fixed set of rules); an explicit trace_decay keeps the accumulating update.
        constructs = isinstance(policy_kwargs, dict) and bool(policy_kwargs.get("construct", False))
        auto_traces = isinstance(trace_decay, str) and trace_decay == "auto"
        default_traces = auto_traces and learning_rate is DEFAULT_LEARNING_RATE and not replay and not constructs
        if auto_traces:
            trace_decay = DEFAULT_TRACE_DECAY if default_traces else 0.0
        if isinstance(trace_kind, str) and trace_kind == "auto":
            trace_kind = DEFAULT_TRACE_KIND if default_traces else "accumulating"
        checked = check_hyperparameters(
            dict(
                learning_rate=learning_rate, buffer_size=buffer_size, learning_starts=learning_starts,
                batch_size=batch_size, gamma=gamma, train_freq=train_freq, gradient_steps=gradient_steps, replay=replay,
                n_steps=n_steps, watkins_n_step=watkins_n_step,
                exploration_fraction=exploration_fraction, exploration_initial_eps=exploration_initial_eps,
                exploration_final_eps=exploration_final_eps, core_samples=core_samples, core_quantiles=core_quantiles,
                qdiff_pos_boundary=qdiff_pos_boundary, qdiff_neg_boundary=qdiff_neg_boundary, min_division=min_division,
                update_threshold=update_threshold, update_style=update_style, stats_window_size=stats_window_size,
                seed=seed, trace_decay=trace_decay, construction=construction, alpha_half_visits=alpha_half_visits,
                trace_kind=trace_kind, action_gap=action_gap, target_update_interval=target_update_interval,
                double_q=double_q, averaging_start=averaging_start, learning_rate_fraction=learning_rate_fraction,
                consequent_bounds=consequent_bounds,
            )
        )  # fmt: skip
        super().__init__(
            policy,
            env,
            checked["learning_rate"],
            buffer_size=checked["buffer_size"],
            learning_starts=checked["learning_starts"],
            batch_size=checked["batch_size"],
            tau=1.0,
            gamma=checked["gamma"],
            train_freq=checked["train_freq"],
            gradient_steps=checked["gradient_steps"],
            n_steps=checked["n_steps"],
            policy_kwargs=policy_kwargs,
            stats_window_size=checked["stats_window_size"],
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=checked["seed"],
            sde_support=False,
            support_multi_env=True,
            # FRIQ checks its spaces itself, with a ValueError that says what is supported (SB3 would assert).
            supported_action_spaces=None,
        )
        if not issubclass(self.policy_class, FiveRuleBase):
            raise ValueError(
                f"FRIQ's policy is a rule base: 'FiveRuleBase', 'TakagiSugenoRuleBase' or a subclass of FiveRuleBase, got "
                f"{self.policy_class.__name__}"
            )
        if not callable(checked["learning_rate"]) and checked["learning_rate"] == 0:
            warnings.warn("learning_rate=0: learn() updates no rule (a frozen rule base)", stacklevel=2)
        self.replay = checked["replay"]
        self.watkins_n_step: bool = checked["watkins_n_step"]
        if self.watkins_n_step and self.n_steps == 1:
            warnings.warn("watkins_n_step=True acts only on n-step returns (n_steps > 1); it is ignored here", stacklevel=2)
        self.trace_decay = float(checked["trace_decay"])
        # Q(lambda): one trace over the rules per env, and per replay-buffer slot and env whether its action explored.
        self._traces: list[Any] | None = None
        self._explored: np.ndarray | None = None
        self.trace_kind: str = checked["trace_kind"]
        self.alpha_half_visits: float | None = checked["alpha_half_visits"]
        self.action_gap: float = checked["action_gap"]
        self.target_update_interval: int | None = checked["target_update_interval"]
        self.double_q: bool = checked["double_q"]
        self.averaging_start: float | None = checked["averaging_start"]
        self.learning_rate_fraction: float = checked["learning_rate_fraction"]
        self.consequent_bounds: tuple[float, float] | None = checked["consequent_bounds"]
        # averaging_start: the sum of the consequents after each train() call of the averaging window, how many calls it
        # holds, and the rule base they belong to (transient: each learn() call starts a new window).
        self._q_average_sum: Any = None
        self._q_average_count = 0
        self._q_average_rules: tuple[int, int] | None = None
        # A save inside the averaging window (a checkpoint during learn()) keeps the window's mean as the rules, and these
        # for learn(..., reset_num_timesteps=False) to go on from: the consequents learning had reached, the window's sum
        # and count. Loaded with the file; _resume_rules holds the rules they go with (transient).
        self._resume_q: np.ndarray | None = None
        self._resume_average_sum: np.ndarray | None = None
        self._resume_average_count = 0
        self._resume_rules: Any = None
        # The target rule base's consequents (target_update_interval), the step they were copied at, and the rule base
        # they were copied from (a replaced or reduced rule base takes a new copy before its next update).
        self._target_q: Any = None
        self._target_copied_at = 0
        self._target_rules: tuple[int, int] | None = None
        # Per rule, the sum of its weights over the updates so far (alpha_half_visits; None until the first update).
        self.rule_visits: Any = None
        # The rule base (its id and rule_changes) that the traces and rule_visits belong to (None: adopt the current one).
        self._rules_seen: tuple[int, int] | None = None
        self.exploration_fraction = checked["exploration_fraction"]
        self.exploration_initial_eps = checked["exploration_initial_eps"]
        self.exploration_final_eps = checked["exploration_final_eps"]
        self.core_samples = checked["core_samples"]
        self.core_quantiles = checked["core_quantiles"]
        self.qdiff_pos_boundary = checked["qdiff_pos_boundary"]
        self.qdiff_neg_boundary = checked["qdiff_neg_boundary"]
        self.min_division = checked["min_division"]
        self.update_threshold = checked["update_threshold"]
        self.update_style = checked["update_style"]
        self.construction = checked["construction"]
        # construction="reference": the greedy action chosen at s' before the last update (executed next), and the point
        # of the newest rule, left out of updates (see reference_construction_update).
        self._reference_next_action: int | None = None
        self._reference_skipped_rule: tuple[float, ...] | None = None
        self._reference_skipped_index = -1  # where that rule was inserted (checked before use)
        self._last_dones = np.zeros(1, dtype=bool)
        self._last_exact_reward: float | None = None
        # Construction: the possible places of new rules (saved with the model, refined while learning).
        self.rule_places: RulePlaces | None = None
        self._episodes_logged = 0
        # "epsilon" of the epsilon-greedy choice among action cores
        self.exploration_rate = 0.0
        # Online mode: replay-buffer positions written and already used for updates. Transitions still pending
        # at a save (warm-up, train_freq > 1) are only in the buffer, so they are learnt after load() only if
        # the replay buffer is loaded too.
        self._positions_written = 0
        self._positions_trained = 0
        self._n_updates = 0
        self._td_abs_sum, self._hit_count, self._stat_count = 0.0, 0, 0
        self._last_plan: tuple[Any, bytes, np.dtype, Any] | None = None  # see _plan_of
        if getattr(self, "observation_space", None) is not None:
            check_observation_space(self.observation_space)
            check_action_space(self.action_space)
        # Derived defaults of a new model (load() brings back the saved policy_kwargs, which hold what was derived).
        self._derive_q_init = False
        self._check_loose_bounds = bool(_init_setup_model)
        if _init_setup_model:
            self.policy_kwargs = dict(self.policy_kwargs)
            # The policy_kwargs as given, before the derived entries join them: load(policy_kwargs=...) accepts them too.
            self._given_policy_kwargs = _plain_or_none(self.policy_kwargs)
            five = not issubclass(self.policy_class, TakagiSugenoRuleBase)  # Takagi-Sugeno has no scaling
            if five and "scaling" not in self.policy_kwargs and isinstance(self.action_space, spaces.Discrete):
                # Discrete actions are categories: a factor of 100 on the action antecedent keeps each action's conclusion
                # to its own rules (docs/method.md section 5.1).
                self.policy_kwargs["scaling"] = {"action": DISCRETE_ACTION_FACTOR}
            self._derive_q_init = "q_init" not in self.policy_kwargs and self.policy_kwargs.get("rules") is None
        if _init_setup_model:
            self._setup_model()

    # ------------------------------------------------------------------ set-up
    def _setup_model(self) -> None:
        # A copy: the cores placed on data and the derived defaults must not leak into a dict the caller reuses.
        self.policy_kwargs = dict(self.policy_kwargs)
        if isinstance(self.policy_kwargs.get("angle_pairs"), np.ndarray):  # as the policy takes them: [[c, s], ...]
            self.policy_kwargs["angle_pairs"] = self.policy_kwargs["angle_pairs"].tolist()
        if self.policy_kwargs.get("angle_pairs") and self._normalized_observations():
            raise ValueError(ANGLES_UNDER_VECNORMALIZE)
        needs_cores = self.env is not None and self._needs_data_cores()
        # q_init is derived from the same rollout, only when FRIQ runs one for the cores: an env given with its cores is
        # never stepped before learning.
        needs_q_init = needs_cores and self._derive_q_init
        if needs_cores:
            if not self._normalized_observations():
                check_no_zero_width_bounds(self.observation_space)  # type: ignore[arg-type]
            data, terminal, rewards = self._random_rollout()
            derived: dict[str, Any] = {}
            if self.policy_kwargs.get("angle_pairs") == "auto":
                pairs = detect_angle_pairs(self.observation_space, data)  # type: ignore[arg-type]
                # Written into policy_kwargs (an empty list where none was found), so that a saved model rebuilds them.
                derived["angle_pairs"] = pairs
                self.policy_kwargs = {**self.policy_kwargs, "angle_pairs": pairs}
                if self.verbose >= 1:
                    print(f"FRIQ: (cos, sin) pairs of the observation seen as angles: {pairs}")
            # The cores are placed on the rules' states (with angle_pairs, the angles).
            angle_pairs = check_angle_pairs(self.policy_kwargs.get("angle_pairs"), data.shape[1])
            for doubt in doubtful_angle_pairs(self.observation_space, angle_pairs, data):  # type: ignore[arg-type]
                warnings.warn(f"angle_pairs {doubt}: the rules see each pair's angle only, not its radius", stacklevel=3)
            dtype = self.observation_space.dtype
            data, terminal = recorded_states(data, angle_pairs, dtype), recorded_states(terminal, angle_pairs, dtype)
            derived["state_cores"] = self._cores_from_data(data, terminal)
            if needs_q_init:
                derived["q_init"] = self._optimistic_q_init(rewards)
            # A new dict: the caller's policy_kwargs (often shared between models) must not change. What was derived is
            # written into it, so that a saved model rebuilds the same rule base without the env.
            self.policy_kwargs = {**self.policy_kwargs, **derived}
        if self.policy_kwargs.get("angle_pairs") == "auto":
            raise ValueError(
                "angle_pairs='auto' finds the pairs on the random rollout FRIQ runs to place the cores, and no rollout ran "
                "here (state_cores given as lists, rules given, or no env): name the pairs, e.g. angle_pairs=[[0, 1]]"
            )
        self._derive_q_init = self._check_loose_bounds = False
        if self.n_steps > 1 and self.replay_buffer_class is NStepReplayBuffer:
            # load(): SB3 set this class up itself from n_steps, and warns that n_steps is ignored when it is given one.
            self.replay_buffer_class = None
        super()._setup_model()
        bounds = self.consequent_bounds
        if bounds is not None and not bounds[0] <= self.policy.q_init <= bounds[1]:
            # Clipped at the first train() call, every rule would jump to a bound: an optimism the user did not ask for.
            raise ValueError(
                f"q_init={self.policy.q_init:g} lies outside consequent_bounds={bounds}: choose bounds that hold it, or a "
                "q_init within them (policy_kwargs=dict(q_init=...); the default q_init is derived from the rewards and gamma)"
            )
        # The divergence check's counters (not saved: load() calls this again, and the check starts over).
        self._train_calls, self._divergence_warned = 0, False
        construction_defaults = (
            self.qdiff_pos_boundary, self.qdiff_neg_boundary, self.min_division, self.update_threshold, self.update_style,
            self.construction,
        )  # fmt: skip
        if not self.policy.construct and construction_defaults != (1.0, -200.0, None, 0.05, "reference", "sb3"):
            warnings.warn(
                "qdiff_pos_boundary, qdiff_neg_boundary, min_division, update_threshold, update_style and construction only "
                "act with "
                "policy_kwargs=dict(construct=True); they are ignored here",
                stacklevel=2,
            )
        if self.trace_kind != "accumulating" and self.trace_decay == 0:
            warnings.warn(f"trace_kind={self.trace_kind!r} acts only with trace_decay > 0; it is ignored here", stacklevel=2)
        if self.policy.construct and self.action_gap > 0:
            raise ValueError(
                "action_gap > 0 (advantage learning) cannot be combined with incremental construction (construct=True): "
                "construction sets its own update; use action_gap=0"
            )
        if self.policy.construct and self.alpha_half_visits is not None:
            raise ValueError(
                "alpha_half_visits cannot be combined with incremental construction (construct=True): construction sets "
                "its own update; use alpha_half_visits=None"
            )
        if self.policy.construct and self.target_update_interval is not None:
            raise ValueError(
                "target_update_interval cannot be combined with incremental construction (construct=True): the rule base "
                "grows between copies; use target_update_interval=None"
            )
        if self.policy.construct and self.trace_decay > 0:
            raise ValueError(
                "trace_decay > 0 (Q(lambda)) cannot be combined with incremental construction (construct=True): an "
                "inserted rule would have no trace; use trace_decay=0"
            )
        if self.policy.construct and self.construction == "reference":
            if (
                self.n_envs != 1
                or self.train_freq.frequency != 1
                or self.train_freq.unit.value != "step"
                or self.learning_starts != 0
            ):
                raise ValueError(
                    "construction='reference' follows one env step by step: it needs one env, train_freq=1 and "
                    f"learning_starts=0, got {self.n_envs} envs, train_freq={self.train_freq} and "
                    f"learning_starts={self.learning_starts}"
                )
            if self.update_style != "reference":
                raise ValueError("construction='reference' sets q_k = Q~(s, a) + Qdiff * w_k: use update_style='reference'")
        if self.policy.construct and self.rule_places is None:  # load() brings back the saved, refined places
            if self.replay:
                raise ValueError("incremental construction (construct=True) is an online method: use replay=False")
            m = self.policy.n_antecedents
            if self.min_division is None:
                divisions = [math.inf] * m
            elif isinstance(self.min_division, int | float | np.integer | np.floating):
                divisions = [float(self.min_division)] * m
            else:
                divisions = [float(v) for v in self.min_division]
            self.rule_places = RulePlaces(self.policy.cores, divisions)
        self.exploration_schedule = LinearSchedule(
            self.exploration_initial_eps, self.exploration_final_eps, self.exploration_fraction
        )

    def _state_space(self) -> spaces.Box:
        """
        The Box the rule base's states lie in: the observation space, with an angle for each of ``angle_pairs`` (none
        yet while ``"auto"`` waits for the rollout).
        """
        assert isinstance(self.observation_space, spaces.Box)
        given = self.policy_kwargs.get("angle_pairs")
        pairs = () if given == "auto" else check_angle_pairs(given, self.observation_space.shape[0])
        return angle_space(self.observation_space, pairs)

    def _needs_data_cores(self) -> bool:
        assert isinstance(self.observation_space, spaces.Box)
        if self.policy_kwargs.get("angle_pairs") == "auto" and self.policy_kwargs.get("rules") is None:
            # The state dimensions are known after the rollout that finds the pairs: counts (one per state dimension) are
            # checked there; cores given as lists are not placed on data, and "auto" then has no rollout to look at.
            state_cores = self.policy_kwargs.get("state_cores")
            counts = isinstance(state_cores, Sequence) and all(isinstance(c, int | np.integer) for c in state_cores)
            return state_cores is None or isinstance(state_cores, int | np.integer) or counts
        counts = core_counts(self.policy_kwargs.get("state_cores"), self._state_space().shape[0])
        if self.policy_kwargs.get("rules") is not None or counts is None:
            return False
        if self._normalized_observations() or not bool(bounded_dimensions(self.observation_space).all()):
            return True
        # Bounded dimensions of a new model need data too: the rollout shows whether the env ends episodes well inside
        # the bounds. (A model saved before that check, with counted cores over bounds, still loads as it was built.)
        return self._check_loose_bounds

    @staticmethod
    def _wrap_env(env: GymEnv, verbose: int = 0, monitor_wrapper: bool = True) -> VecEnv:
        """
        SB3's wrapping, after FRIQ's checks of the env's spaces as given: SB3 would transpose an image space before any
        check saw it, and it asserts on a Box action's bounds (an AssertionError, gone under ``python -O``) before FRIQ's
        ValueError could name the problem. Every route to an env goes through here: the constructor, ``set_env`` and
        ``load(env=...)``.

        :param env: a Gymnasium (or gym) env or a VecEnv
        :param verbose: SB3's verbosity (it says which wrappers it adds)
        :param monitor_wrapper: wrap a single env in a ``Monitor``
        :return: the env as a VecEnv
        """
        if not isinstance(env, VecEnv):
            env = _patch_env(env)  # SB3's own first step (a gym env to Gymnasium; not an env: its ValueError)
        check_observation_space(env.observation_space)
        check_action_space(env.action_space)
        return OffPolicyAlgorithm._wrap_env(env, verbose, monitor_wrapper)

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """
        SB3's ``set_env``, which also refuses a ``VecNormalize(norm_obs=True)`` env under ``angle_pairs`` (as the
        constructor and ``load`` do) before anything changes.

        :param env: the new env, with the model's spaces and number of envs
        :param force_reset: reset the env before the next ``learn()`` (SB3's default)
        """
        env = self._wrap_env(env, self.verbose)
        normalize = unwrap_vec_normalize(env)
        if self.policy.angle_pairs and normalize is not None and bool(getattr(normalize, "norm_obs", False)):
            raise ValueError(ANGLES_UNDER_VECNORMALIZE)
        super().set_env(env, force_reset)

    def _normalized_observations(self) -> bool:
        """Whether FIVE sees VecNormalize-d observations: then cores live in normalised units, not the space's."""
        return self._vec_normalize_env is not None and bool(getattr(self._vec_normalize_env, "norm_obs", False))

    def _random_rollout(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        ``core_samples`` steps of uniformly random actions, then re-seed the env so that learning starts as if fresh.
        The rollout's episodes go through the env's wrappers (Monitor files, VecNormalize statistics) like any other.

        :return: the observations acted on ``[N, D]``, the observations at which episodes terminated (not truncated)
            ``[T, D]``, and the rewards ``[S]`` (all float64; normalised ones under VecNormalize, as learning sees them)
        """
        assert self.env is not None and isinstance(self.observation_space, spaces.Box)
        env: VecEnv = self.env
        rng = np.random.default_rng(self.seed)
        if self.seed is not None:
            env.seed(self.seed)
        samples = [env.reset()]
        terminal: list[np.ndarray] = []
        rewards: list[np.ndarray] = []
        steps = max(1, self.core_samples // env.num_envs)
        for _ in range(steps):
            if isinstance(self.action_space, spaces.Box):
                actions = rng.uniform(self.action_space.low, self.action_space.high, size=(env.num_envs, 1)).astype(
                    self.action_space.dtype
                )
            else:
                actions = rng.integers(self.action_space.n, size=env.num_envs) + int(self.action_space.start)
            obs, reward, dones, infos = env.step(actions)
            samples.append(obs)
            rewards.append(np.asarray(reward, dtype=np.float64).reshape(-1))
            for done, info in zip(dones, infos):
                if done and not info.get("TimeLimit.truncated", False) and info.get("terminal_observation") is not None:
                    terminal.append(np.asarray(info["terminal_observation"], dtype=np.float64).reshape(-1))
        if self.seed is not None:
            env.seed(self.seed)
        data = np.concatenate(samples).astype(np.float64).reshape(-1, self.observation_space.shape[0])
        return data, np.array(terminal).reshape(-1, data.shape[1]), np.concatenate(rewards)

    def _optimistic_q_init(self, rewards: np.ndarray) -> float:
        """
        The default ``q_init``: ``max(r_max, 0) / (1 - gamma)`` with ``r_max`` the largest reward of the random rollout,
        an upper bound of every return if no reward exceeds ``r_max``, so that untried actions look best (systematic
        exploration); 0 (the largest return of an episode that may end at once) when every reward is negative, and
        ``max(r_max, 0)`` for ``gamma = 1``, where no such bound exists.
        """
        r_max = max(float(rewards.max()) if len(rewards) else 0.0, 0.0)
        value = r_max / (1.0 - self.gamma) if self.gamma < 1.0 else r_max
        if not math.isfinite(value) or abs(value) > MAX_MAGNITUDE:
            raise ValueError(f"the optimistic q_init from the random rollout's rewards is {value!r}: pass q_init yourself")
        if self.verbose >= 1:
            print(f"FRIQ: q_init = {value:.4g} (max(r_max, 0) / (1 - gamma), r_max = {r_max:.4g} in the random rollout)")
        return value

    def _derived_state_cores(self) -> Any:
        """
        ``state_cores`` as given, or where none is given the count of :func:`~sb3_friq.rule_base_settings.default_core_count`
        for a full FIVE grid: the rule budget of CartPole-v1's default spread over the env's state dimensions (issue 12,
        twenty-fifth round: MountainCar-v0 gets 20 cores per dimension instead of 5). Construction (its cores are the
        places rules may go) and Takagi-Sugeno rule bases keep
        :data:`~sb3_friq.rule_base_settings.DEFAULT_CORES_PER_DIMENSION`.
        """
        state_cores = self.policy_kwargs.get("state_cores")
        full_grid = not self.policy_kwargs.get("construct", False) and not issubclass(self.policy_class, TakagiSugenoRuleBase)
        if state_cores is not None or not full_grid:
            return state_cores
        n_action_cores = len(make_action_cores(self.action_space, self.policy_kwargs.get("action_cores")))  # type: ignore[arg-type]
        return default_core_count(int(self._state_space().shape[0]), n_action_cores)

    def _cores_from_data(self, data: np.ndarray, terminal: np.ndarray) -> list[list[float]]:
        """
        Counted cores from a random rollout (:meth:`_random_rollout`, as states: the angles of ``angle_pairs``), on
        quantiles of the data for unbounded dimensions
        and for bounded ones whose episodes end well inside the bounds (:func:`~sb3_friq.core_placement.loose_bounds`),
        evenly spread over the bounds for the others. Under VecNormalize every dimension takes quantiles of the
        (normalised) rollout.
        """
        space = self._state_space()
        counts = core_counts(self._derived_state_cores(), space.shape[0])
        assert counts is not None
        low, high = space.low.astype(np.float64), space.high.astype(np.float64)
        bounded = bounded_dimensions(space) & (not self._normalized_observations())
        loose = loose_bounds(data, terminal, low, high) & bounded
        bounded &= ~loose
        cores = []
        for n in range(data.shape[1]):
            if bounded[n]:
                dim_cores = np.linspace(low[n], high[n], counts[n])
            else:
                dim_cores = np.quantile(data[:, n], np.linspace(*self.core_quantiles, counts[n]))
                if not np.all(np.diff(dim_cores) > 0):
                    # Too few distinct values for distinct quantiles: spread over the observed range instead.
                    lo, hi = data[:, n].min(), data[:, n].max()
                    lo, hi = (lo - 1.0, hi + 1.0) if hi - lo < 1e-6 else (lo, hi)
                    dim_cores = np.linspace(lo, hi, counts[n])
            cores.append([float(v) for v in dim_cores])
        if self.verbose >= 1:
            print(f"FRIQ: state cores from {len(data)} random-rollout observations (quantiles {self.core_quantiles}):")
            if loose.any():
                print(f"  dimension(s) {np.nonzero(loose)[0].tolist()}: episodes end well inside the bounds, cores on data")
            for n, dim_cores in enumerate(cores):
                print(f"  dimension {n}: " + ", ".join(f"{v:.4g}" for v in dim_cores))
        return cores

    # ------------------------------------------------------------------ acting
    def _greedy_indices(self, observation: np.ndarray) -> np.ndarray:
        """
        Greedy action-core indices under the learning interpolation (the actions FRIQ learns from), the first maximum on
        ties (``docs/method.md`` section 5), from the engine's memoised plans: the ``s'`` of the last update was just
        planned by ``train()``, so the choice reuses its weights.
        """
        if len(observation) == 1:
            return np.array([int(self._plan_of(observation).q_values(self.policy.q_array).argmax())])
        return self.policy.engine.greedy_indices(observation, self.policy.q_array)

    @property
    def _discrete_start(self) -> int | None:
        """The first action of a Discrete action space (buffer actions minus it are core indices), else ``None``."""
        return int(self.action_space.start) if isinstance(self.action_space, spaces.Discrete) else None

    def _plan_of(self, observation: np.ndarray) -> Any:
        """
        The engine's plan of one observation ``[1, N]``, remembering the last one asked for: with one env the ``s'`` of
        an update is the observation acted on next and the ``s`` of the next update, so it is planned once.
        """
        engine = self.policy.engine
        key = observation.tobytes()
        last = self._last_plan
        if last is not None and last[0] is engine and last[1] == key and last[2] == observation.dtype:
            return last[3]
        plan = engine.plan_of(observation)
        self._last_plan = (engine, key, observation.dtype, plan)
        return plan

    def _epsilon_greedy_indices(self, observation: np.ndarray, epsilon: float) -> np.ndarray:
        """Greedy action-core indices (as the learning loop chooses them), each replaced by a uniformly random core
        with probability epsilon."""
        greedy_indices = self._greedy_indices
        if epsilon <= 0:
            return greedy_indices(observation)
        n = len(observation)
        explore = np.random.rand(n) < epsilon
        if n == 1:  # one env: the same random draws as below, fewer array calls
            if explore[0]:
                return np.random.randint(self.policy.n_actions, size=1)
            return greedy_indices(observation)
        if explore.all():
            # No greedy choice needed (e.g. epsilon = 1): skip the inference.
            return np.random.randint(self.policy.n_actions, size=n)
        greedy = greedy_indices(observation)
        if explore.any():
            greedy = np.where(explore, np.random.randint(self.policy.n_actions, size=n), greedy)
        return greedy

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """
        Epsilon-greedy action among the action cores (greedy when ``deterministic``), the greedy choice under the
        policy's ``answer_interpolation`` where it has one. Within the averaging window of ``averaging_start`` (during
        ``learn()``), from the mean consequents so far.

        :param observation: one observation or a batch
        :param state: unused (no recurrent state)
        :param episode_start: unused
        :param deterministic: greedy if True
        :return: the actions and ``None``
        """
        with self._showing_window_mean():
            if deterministic or self.exploration_rate <= 0:
                return self.policy.predict(observation, state, episode_start, deterministic=True)
            return self._epsilon_greedy_predict(observation)

    def _epsilon_greedy_predict(self, observation: np.ndarray | dict[str, np.ndarray]) -> tuple[np.ndarray, None]:
        """:meth:`predict` with exploration: an epsilon-greedy action core for each observation."""
        # The greedy answers through the deterministic path first, for every observation: what it refuses (a dict, a
        # reset's (obs, info) tuple, a wrong shape, NaN or inf) this refuses too, whatever the coin flips, and the
        # actions have its shapes and dtypes (one observation: a 0-d array for Discrete, [1] for Box).
        greedy, _ = self.policy.predict(observation, deterministic=True)
        greedy = np.asarray(greedy)
        batch = greedy.reshape(-1, *self.action_space.shape)
        explore = np.random.rand(len(batch)) < self.exploration_rate
        if not explore.any():
            return greedy, None
        random = self.policy.action_from_index(np.random.randint(self.policy.n_actions, size=len(batch)))
        random = random.reshape(batch.shape).astype(batch.dtype)
        mask = explore.reshape(-1, *([1] * (batch.ndim - 1)))
        return np.where(mask, random, batch).reshape(greedy.shape), None

    def _traced_sample_indices(self, learning_starts: int, n_envs: int) -> np.ndarray:
        """
        :meth:`_sample_action`'s choice with ``trace_decay > 0``: the same epsilon-greedy choice among action cores, which
        also records, in the replay-buffer slot the transition will take, whether each env's action was exploratory
        (``Q~(s, a) < max_u Q~(s, A_u)``: a random core that ties with the greedy one is greedy, as in Watkins's
        Q(lambda)). Warm-up actions count as exploratory.
        """
        buffer = self.replay_buffer
        assert buffer is not None
        if self._explored is None or self._explored.shape != (buffer.buffer_size, n_envs):
            self._explored = np.ones((buffer.buffer_size, n_envs), dtype=bool)  # unknown: cut the trace
        if self.num_timesteps < learning_starts:
            indices = np.random.randint(self.policy.n_actions, size=n_envs)
            self._explored[buffer.pos] = True
            return indices
        observation = self._last_obs
        assert isinstance(observation, np.ndarray), "self._last_obs was not set"
        q = self.policy.q_array
        if len(observation) == 1:
            values = self._plan_of(observation).q_values(q)
            values = (values.cpu().numpy() if isinstance(values, th.Tensor) else np.asarray(values)).reshape(1, -1)
        else:
            values = self.policy.engine.q_values(observation, q)
        indices = values.argmax(axis=1)  # the first maximum on ties, as _greedy_indices
        if self.exploration_rate > 0:
            explore = np.random.rand(n_envs) < self.exploration_rate
            if explore.any():
                indices = np.where(explore, np.random.randint(self.policy.n_actions, size=n_envs), indices)
        self._explored[buffer.pos] = values[np.arange(n_envs), indices] < values.max(axis=1)
        return indices

    def _sample_action(self, learning_starts: int, action_noise: Any = None, n_envs: int = 1) -> tuple[np.ndarray, np.ndarray]:
        # Warm-up and exploration both pick action *cores* (never arbitrary Box values).
        if self.trace_decay > 0:
            indices = self._traced_sample_indices(learning_starts, n_envs)
        elif self.num_timesteps < learning_starts:
            indices = np.random.randint(self.policy.n_actions, size=n_envs)
        elif self._reference_next_action is not None:
            # construction="reference": the action chosen at this observation before the last update (section 6).
            indices = np.array([self._reference_next_action])
            self._reference_next_action = None
            if self.exploration_rate > 0 and np.random.rand() < self.exploration_rate:
                indices = np.random.randint(self.policy.n_actions, size=1)
        else:
            assert self._last_obs is not None, "self._last_obs was not set"
            indices = self._epsilon_greedy_indices(self._last_obs, self.exploration_rate)  # type: ignore[arg-type]
        action = self.policy.action_from_index(indices)
        if isinstance(self.action_space, spaces.Box):
            # The buffer's [-1, 1] form of the cores, precomputed with scale_action (the same float32 values).
            return action, self.policy.stored_action_cores[np.asarray(indices)].reshape(-1, 1)
        return action, action

    def _store_transition(
        self,
        replay_buffer: ReplayBuffer,
        buffer_action: np.ndarray,
        new_obs: np.ndarray | dict[str, np.ndarray],
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        self._check_transition(new_obs, reward, dones, infos)
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        if self.construction == "reference":  # what its update needs of this step (SB3's off-policy loop keeps neither)
            self._last_dones = np.asarray(dones, dtype=bool).copy()
            # It learns from the float64 reward where sb3_friq.wrappers.ExactRewardInfo passes it on.
            self._last_exact_reward = infos[0].get("exact_reward") if infos else None
        self._positions_written += 1

    def _check_transition(
        self, new_obs: np.ndarray | dict[str, np.ndarray], reward: np.ndarray, dones: np.ndarray, infos: list[dict[str, Any]]
    ) -> None:
        """
        Refuse a step whose reward is not finite (or beyond ``MAX_MAGNITUDE``) or whose observation holds NaN or inf,
        before it enters the replay buffer, so that no update (online or replay, now or later) ever sees it.
        """
        rewards = _flat_list(reward)
        # The common case in a few microseconds, in plain Python (NumPy reductions cost more on arrays this small):
        # NaN <= x is False, and a sum is finite only if every term is (a huge finite sum that overflows falls through
        # to the exact check below).
        if (
            all(-MAX_MAGNITUDE <= v <= MAX_MAGNITUDE for v in rewards)
            and _finite_sum(new_obs)
            and True not in _flat_list(dones)
        ):
            return
        observations = np.asarray(new_obs, dtype=np.float64).reshape(len(rewards), -1)
        for env_index, value in enumerate(rewards):
            if not abs(value) <= MAX_MAGNITUDE:
                kind = "a non-finite reward" if not math.isfinite(value) else f"a reward beyond +-{MAX_MAGNITUDE:g}"
                self._refuse_step(f"env {env_index} returned {kind}, {value!r},")
            candidates = [observations[env_index]]
            terminal = infos[env_index].get("terminal_observation") if dones[env_index] else None
            if terminal is not None:  # the s' the buffer stores for a finished episode
                candidates.append(np.asarray(terminal, dtype=np.float64).reshape(-1))
            for observation in candidates:
                bad = np.nonzero(~np.isfinite(observation))[0].tolist()
                if bad:
                    self._refuse_step(f"env {env_index} returned an observation with NaN or inf in dimension(s) {bad}")

    def _refuse_step(self, problem: str) -> None:
        # The env is past the refused step: the next learn() resets it instead of acting on a stale observation.
        self._last_obs = None  # type: ignore[assignment]
        self._last_original_obs = None  # type: ignore[assignment]
        raise ValueError(
            f"{problem} at timestep {self.num_timesteps}: the step was refused before it reached the replay buffer, so no "
            "rule was updated. Fix the environment (or wrap it, e.g. to clip its rewards); the env is reset at the next "
            "learn(), so learn(..., reset_num_timesteps=False) continues from here."
        )

    def _setup_learn(self, *args: Any, **kwargs: Any) -> tuple[int, Any]:
        result = super()._setup_learn(*args, **kwargs)
        self._reference_next_action = None  # chosen for an observation that may be gone (the env was reset)
        observations = np.asarray(self._last_obs, dtype=np.float64)
        if not np.isfinite(observations).all():
            rows = observations.reshape(len(observations), -1)
            env_index = int(np.nonzero(~np.isfinite(rows).all(axis=1))[0][0])
            bad = np.nonzero(~np.isfinite(rows[env_index]))[0].tolist()
            self._refuse_step(f"env {env_index} returned an observation with NaN or inf in dimension(s) {bad} from reset()")
        return result

    def _on_step(self) -> None:
        self.exploration_rate = self.exploration_schedule(self._current_progress_remaining)
        self.logger.record("rollout/exploration_rate", self.exploration_rate)
        interval = self.target_update_interval
        if interval is not None and (
            self.num_timesteps - self._target_copied_at >= interval or self.num_timesteps < self._target_copied_at
        ):  # (the second: learn() started the step count again)
            self._copy_target(self.policy.q_array)

    # ------------------------------------------------------------------ target rule base
    def _copy_target(self, q: Any) -> None:
        """Copy the consequents ``q`` into the target rule base (``target_update_interval``)."""
        self._target_q = q.copy() if isinstance(q, np.ndarray) else q.clone()
        self._target_copied_at = self.num_timesteps
        self._target_rules = self._rule_base_revision()

    def _target_consequents(self, q: Any) -> Any:
        """
        The consequents the bootstrap value of (11) is read from: ``None`` without a target rule base (read ``q``
        itself), else the target copy, as an array of ``q``'s type. Rules replaced or reduced since the copy (or a copy
        of another size) take a new copy of ``q`` first.
        """
        if self.target_update_interval is None:
            return None
        target = self._target_q
        revision = self._rule_base_revision()
        stale = self._target_rules is not None and self._target_rules != revision
        if target is None or stale or tuple(target.shape) != tuple(q.shape):
            self._copy_target(q)
        else:  # a loaded file holds a NumPy array, and the backend can change between calls
            self._target_q, self._target_rules = _like(target, q), revision
        return self._target_q

    def _next_value(self, next_plan: Any, q: Any, target: Any) -> float:
        """
        The bootstrap value of (11) at ``s'``: ``max_u Q~(s', A_u)`` from ``q``, or from the target consequents
        ``target``; with ``double_q``, the target's value of the action that ``q`` ranks first (Double Q-learning).
        """
        if target is None:
            return float(next_plan.q_values(q).max())
        target_values = next_plan.q_values(target)
        if self.double_q:
            return float(target_values[int(next_plan.q_values(q).argmax())])
        return float(target_values.max())

    # ------------------------------------------------------------------ learning
    def _new_transitions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """
        The transitions written since the last online update, oldest first, envs in index order: observations,
        action-core indices, next observations, rewards and termination flags, as NumPy arrays.
        """
        buffer = self.replay_buffer
        assert buffer is not None
        # Never more than the buffer holds: transitions pending at a save are not in a buffer created by load().
        valid = buffer.buffer_size if buffer.full else buffer.pos
        count = min(self._positions_written - self._positions_trained, valid)
        self._positions_trained = self._positions_written
        first = buffer.pos - count
        # A slice (a view, no copy) unless the new transitions wrap around the end of the buffer.
        positions = slice(first, buffer.pos) if first >= 0 else (first + np.arange(count)) % buffer.buffer_size
        obs, next_obs = buffer.observations[positions], buffer.next_observations[positions]
        rewards = buffer.rewards[positions]
        if self._vec_normalize_env is not None:
            obs = buffer._normalize_obs(obs, self._vec_normalize_env)
            next_obs = buffer._normalize_obs(next_obs, self._vec_normalize_env)
            rewards = buffer._normalize_reward(rewards, self._vec_normalize_env)
        # Truncation by a time limit is not termination: bootstrap through it (``docs/method.md`` section 5).
        terminated = buffer.dones[positions] * (1 - buffer.timeouts[positions])
        flat = buffer.n_envs * count
        return (
            obs.reshape(flat, -1),
            self._buffer_actions_to_indices(buffer.actions[positions].reshape(flat, -1)),
            next_obs.reshape(flat, -1),
            rewards.reshape(flat).astype(np.float64),
            terminated.reshape(flat).astype(np.float64),
        )

    def _buffer_actions_to_indices(self, actions: np.ndarray | th.Tensor) -> np.ndarray:
        """Replay-buffer actions back to action-core indices (Box actions are stored scaled to [-1, 1])."""
        actions_np = actions.cpu().numpy() if isinstance(actions, th.Tensor) else np.asarray(actions)
        return self.policy.action_index_array(actions_np, scaled=isinstance(self.action_space, spaces.Box))

    def train(self, gradient_steps: int, batch_size: int) -> None:
        self.policy.set_training_mode(True)
        alpha = self.lr_schedule(self._learning_progress_remaining())
        if not 0.0 <= alpha <= 1.0:
            raise ValueError(f"the learning-rate schedule gave alpha = {alpha}, outside [0, 1]: no rule was updated")
        self.logger.record("train/learning_rate", alpha)
        if self.replay:
            self._train_replay(gradient_steps, batch_size, alpha)
        else:
            self._train_online(alpha)
        if self.consequent_bounds is not None:
            # In place: the engine and the fast paths read the same array; the target rule base's bootstrap too.
            low, high = self.consequent_bounds
            for q in (self.policy.q_array, self._target_q):
                if isinstance(q, np.ndarray):
                    np.clip(q, low, high, out=q)
                elif q is not None:
                    q.clamp_(low, high)
        if self.averaging_start is not None and 1.0 - self._current_progress_remaining >= self.averaging_start:
            self._accumulate_average()
        self._train_calls += 1
        if self._train_calls % DIVERGENCE_CHECK_EVERY == 0:
            self._warn_if_diverging()

    def _learning_progress_remaining(self) -> float:
        """
        The progress remaining that the learning-rate schedule reads: ``learn()``'s own, or with
        ``learning_rate_fraction`` ``f < 1`` that of the schedule run over the first ``f`` of ``learn()``,
        ``1 - progress / f`` and 0 from then on (so ``lin_0.5`` with ``f = 0.75`` is ``LinearSchedule(0.5, 0.0, 0.75)``).
        """
        remaining = self._current_progress_remaining
        if self.learning_rate_fraction == 1.0:
            return remaining  # the schedule exactly as SB3 calls it
        return max(0.0, 1.0 - (1.0 - remaining) / self.learning_rate_fraction)

    def _accumulate_average(self) -> None:
        """Add the consequents left by this ``train()`` call to the running mean of ``averaging_start``."""
        q = self.policy.q_array
        rules = self._rule_base_revision()
        if self._q_average_rules != rules or self._q_average_sum is None or self._q_average_sum.shape != q.shape:
            # New rules (or the first call of the window): the mean of other rules' consequents does not apply to these.
            self._q_average_sum = q.copy() if isinstance(q, np.ndarray) else q.clone()
            self._q_average_count = 1
            self._q_average_rules = rules
            self.logger.record("train/averaged_updates", 1)
            return
        self._q_average_sum += q
        self._q_average_count += 1
        self.logger.record("train/averaged_updates", self._q_average_count)

    def _window_mean(self) -> Any:
        """The mean of the averaging window so far (``averaging_start``), or ``None`` outside a window of these rules."""
        if not self._q_average_count or self._q_average_rules != self._rule_base_revision():
            return None
        if self._q_average_sum.shape != self.policy.q_array.shape:
            return None
        return self._q_average_sum / self._q_average_count

    @contextlib.contextmanager
    def _showing_window_mean(self) -> Iterator[None]:
        """
        Within the averaging window, the rule base holds the mean so far for the duration of the block: what ``learn()``
        would return if it stopped now. ``predict`` and ``save`` answer from it, so that an ``EvalCallback`` evaluates,
        and its ``best_model`` keeps, the rule base a user would get; the updates keep learning the last consequents.
        """
        mean = self._window_mean()
        if mean is None:
            yield
            return
        q = self.policy.q_array
        last = q.copy() if isinstance(q, np.ndarray) else q.clone()
        q[...] = mean
        try:
            yield
        finally:
            q[...] = last

    def _apply_average(self) -> None:
        """At the end of ``learn()``: the rule base takes the mean of the window's consequents (``averaging_start``)."""
        mean = self._window_mean()
        if mean is not None:
            self.policy.q_array[...] = mean
            if self.verbose >= 1:
                print(f"FRIQ: the consequents are the mean of their last {self._q_average_count} updates (averaging_start)")
        self._drop_window()

    def _resume_window(self, total_timesteps: int, reset_num_timesteps: bool) -> None:
        """
        At the start of ``learn()``: a model loaded from a file saved inside the averaging window (a checkpoint during
        ``learn()``) holds the window's mean as its rules. With ``reset_num_timesteps=False`` and those rules unchanged
        since the load, learning goes on from the consequents it had reached, and the window from its sum and count, as
        the run would have gone on; otherwise (a new run, changed rules) from the rules as they are.
        """
        live, average_sum, count = self._resume_q, self._resume_average_sum, self._resume_average_count
        loaded, self._resume_rules = self._resume_rules, None
        self._resume_q, self._resume_average_sum, self._resume_average_count = None, None, 0
        if live is None or reset_num_timesteps or loaded is None:
            return
        q = self.policy.q_array
        revision, loaded_q = loaded
        if revision != self._rule_base_revision() or not np.array_equal(_as_numpy(q), loaded_q):
            return
        q[...] = _like(live, q)
        # SB3 runs a continued learn() over total_timesteps + num_timesteps steps: its progress starts here.
        progress = self.num_timesteps / (total_timesteps + self.num_timesteps)
        if self.averaging_start is not None and progress >= self.averaging_start and average_sum is not None:
            self._q_average_sum = _like(np.array(average_sum), q)
            self._q_average_count = int(count)
            self._q_average_rules = revision

    def _drop_window(self) -> None:
        """Forget the averaging window (``averaging_start``): its sum, its count and the rule base it belongs to."""
        self._q_average_sum, self._q_average_count, self._q_average_rules = None, 0, None

    def value_bound(self) -> float:
        """
        The largest ``|Q|`` the rewards seen so far allow: ``|q_init|`` plus the largest ``|r|`` in the replay buffer
        times the horizon, ``1 / (1 - gamma)`` (or, for gamma 1, the steps taken so far).
        """
        buffer = self.replay_buffer
        filled = 0 if buffer is None else (buffer.buffer_size if buffer.full else buffer.pos)
        reward_scale = float(np.abs(buffer.rewards[:filled]).max()) if filled else 0.0
        horizon = 1.0 / (1.0 - self.gamma) if self.gamma < 1.0 else float(max(self.num_timesteps, 1))
        return abs(self.policy.q_init) + reward_scale * horizon

    def _warn_if_diverging(self) -> None:
        """Warn once per model when a consequent lies :data:`DIVERGENCE_FACTOR` times beyond :meth:`value_bound`."""
        if self._divergence_warned:
            return
        q = self.policy.q_array
        largest = float(np.abs(q).max()) if isinstance(q, np.ndarray) else float(q.abs().max())
        bound = self.value_bound()
        if largest > DIVERGENCE_FACTOR * bound:
            self._divergence_warned = True
            warnings.warn(
                f"FRIQ's updates are diverging: a consequent reached |q| = {largest:.3g} after {self.num_timesteps} steps, "
                f"more than {DIVERGENCE_FACTOR:g} times the largest value the rewards seen allow ({bound:.3g}); the greedy "
                "policy reads noise. Replay with gamma near 1 is prone to this: a target rule base (target_update_interval), "
                "a smaller gamma, fewer gradient_steps, a smaller learning rate or replay=False",
                stacklevel=2,
            )

    def _train_online(self, alpha: float) -> None:
        """
        The paper's online FRIQ-learning: update (11) on every new transition, one after the other, so that each update
        sees the consequents left by the previous one (tabular Q-learning on exact hits).
        """
        if self._positions_written == self._positions_trained:
            return  # nothing new since the last update
        if self.trace_decay > 0 or self.alpha_half_visits is not None:
            self._train_traces(alpha)
            return
        policy = self.policy
        buffer = self.replay_buffer
        assert buffer is not None
        if (
            self._positions_written - self._positions_trained == 1
            and buffer.n_envs == 1
            and self._vec_normalize_env is None
            and not policy.construct
            and (buffer.full or buffer.pos > 0)
        ):
            self._positions_trained = self._positions_written
            self._train_one(alpha, (buffer.pos - 1) % buffer.buffer_size)
            return
        n_new = self._positions_written - self._positions_trained
        if policy.construct and self.construction == "reference" and n_new == 1 and self._vec_normalize_env is None:
            # The FRIRL loop, one transition per step (one env, train_freq=1): read it straight from the buffer.
            self._positions_trained = self._positions_written
            position = (buffer.pos - 1) % buffer.buffer_size
            action = int(self._buffer_actions_to_indices(buffer.actions[position])[0])
            reward = float(buffer.rewards[position, 0]) if self._last_exact_reward is None else float(self._last_exact_reward)
            td_error_abs, hit = reference_construction_update(
                self, buffer.observations[position, 0], action, buffer.next_observations[position, 0], reward, alpha,
                bool(self._last_dones[0]),
            )  # fmt: skip
            self._count_updates(td_error_abs, int(hit), 1)
            return
        obs, action_indices, next_obs, rewards, terminated = self._new_transitions()
        n = len(rewards)
        if not (np.isfinite(obs).all() and np.isfinite(next_obs).all()):
            # Refused before any update (the error names the dimension), whatever the chunking or construction.
            policy.engine.check_states(np.concatenate([obs, next_obs]))
        q = policy.q_array
        actions = action_indices.tolist()
        reward_list = rewards.tolist()
        bootstrap = (self.gamma * (1.0 - terminated)).tolist()
        if policy.construct and self.construction == "reference":
            # Here with VecNormalize: the normalised reward (the exact one is not normalised).
            td_error_abs, hit = reference_construction_update(
                self, obs[-1], actions[-1], next_obs[-1], reward_list[-1], alpha, bool(self._last_dones[0])
            )
            td_abs_sum, hit_count = td_error_abs, int(hit)
        elif policy.construct:
            td_abs_sum, hit_count = construction_updates(self, obs, actions, next_obs, reward_list, bootstrap, alpha)
        else:
            td_abs_sum, hit_count = 0.0, 0
            gap = self.action_gap
            target = self._target_consequents(q)
            # The weights of (s, A_u) and (s', A_u) do not depend on q: planned (memoised) in one batch, then each update
            # only reads and writes q (on the CPU a NumPy view of rule_q). Chunks bound the memory when many transitions
            # are pending (warm-up).
            for start in range(0, n, _ONLINE_CHUNK):
                stop = min(start + _ONLINE_CHUNK, n)
                size = stop - start
                plans = policy.action_weight_plans(np.concatenate([obs[start:stop], next_obs[start:stop]]))
                for j in range(size):
                    i, plan, action = start + j, plans[j], actions[start + j]
                    next_q = self._next_value(plans[size + j], q, target)
                    td_error = reward_list[i] + bootstrap[i] * next_q - plan.q_value(q, action)  # r + gamma max - Q~(s,a)
                    if gap:
                        td_error -= gap * self._gap_of(plan, q, action)
                    plan.add(q, action, alpha * td_error)  # (11), with the weights (10) of the plan
                    td_abs_sum += abs(td_error)
                    hit_count += bool(plan.hits[action])
        self._count_updates(td_abs_sum, hit_count, n)

    def _count_updates(self, td_abs_sum: float, hit_count: int, transitions: int) -> None:
        """Add online updates to the ``train/`` statistics (one update per transition)."""
        self._td_abs_sum += td_abs_sum
        self._hit_count += hit_count
        self._stat_count += transitions
        self._n_updates += transitions

    def _train_one(self, alpha: float, position: int) -> None:
        """Update (11) on the one transition at ``position`` of the buffer (one env, ``train_freq=1``): the same
        arithmetic as the general loop of :meth:`_train_online`, without its batching."""
        buffer, policy = self.replay_buffer, self.policy
        assert buffer is not None
        obs, next_obs = buffer.observations[position], buffer.next_observations[position]
        # Planning checks an observation before anything uses it (a memoised plan was checked when it was made), so
        # a NaN or inf observation raises here, before the update.
        plan = self._plan_of(obs)
        next_plan = self._plan_of(next_obs)
        start = self._discrete_start
        if start is not None:
            action = int(buffer.actions[position, 0, 0]) - start
        else:  # a stored core maps back through a dict; other values (a buffer from elsewhere) to the nearest core
            action = self.policy.stored_action_index.get(float(buffer.actions[position, 0, 0]), -1)
            if action < 0:
                action = int(self._buffer_actions_to_indices(buffer.actions[position])[0])
        terminated = float(buffer.dones[position, 0]) * (1.0 - float(buffer.timeouts[position, 0]))
        q = policy.q_array
        # r + gamma * max_u Q~(s', A_u) - Q~(s, a); truncation bootstraps (docs/method.md section 5).
        if self.target_update_interval is None:  # the paper's update, one transition per step: no call on the way
            next_q = float(next_plan.q_values(q).max())
        else:
            next_q = self._next_value(next_plan, q, self._target_consequents(q))
        td_error = float(buffer.rewards[position, 0]) + self.gamma * (1.0 - terminated) * next_q
        td_error -= plan.q_value(q, action)
        if self.action_gap:
            td_error -= self.action_gap * self._gap_of(plan, q, action)
        plan.add(q, action, alpha * td_error)  # (11), with the weights (10) of the plan
        self._count_updates(abs(td_error), int(plan.hits[action]), 1)

    @staticmethod
    def _gap_of(plan: Any, q: Any, action: int) -> float:
        """Advantage learning's correction (``action_gap``): ``max_u Q~(s, A_u) - Q~(s, a)`` (>= 0) from ``s``'s plan."""
        values = plan.q_values(q)
        return float(values.max()) - float(values[action])

    def _train_traces(self, alpha: float) -> None:
        """
        Watkins's Q(lambda) over the rules (``trace_decay > 0``, accumulating or replacing traces), and the per-rule
        rates of ``alpha_half_visits`` (with ``trace_decay = 0`` the trace is ``w(s, a)`` alone: update (11) at each
        rule's own rate), on every new transition, oldest first, envs in index order, each env with its own trace (see
        the class docstring). A few ``O(R)`` passes per transition: decay (or cut) the trace, add ``w(s, a)`` to it
        with the plan's own update (or take the maximum), move every rule by ``alpha * td_error * e`` (divided by
        ``1 + N / h``), add ``w(s, a)`` to the visit counts ``N``.
        """
        policy, buffer = self.policy, self.replay_buffer
        assert buffer is not None
        n_envs = buffer.n_envs
        valid = buffer.buffer_size if buffer.full else buffer.pos
        count = min(self._positions_written - self._positions_trained, valid)
        positions = (buffer.pos - count + np.arange(count)) % buffer.buffer_size
        obs, action_indices, next_obs, rewards, terminated = self._new_transitions()
        if not (np.isfinite(obs).all() and np.isfinite(next_obs).all()):
            policy.engine.check_states(np.concatenate([obs, next_obs]))  # raises, naming the dimensions
        if self._explored is None or self._explored.shape != (buffer.buffer_size, n_envs):
            self._explored = np.ones((buffer.buffer_size, n_envs), dtype=bool)
        explored = self._explored[positions].reshape(-1).tolist()
        episode_ends = buffer.dones[positions].reshape(-1).tolist()  # terminated or truncated
        q = policy.q_array
        target = self._target_consequents(q)
        changes = self._rule_base_revision()
        if self._rules_seen is not None and self._rules_seen != changes:
            # The rules were replaced since the last update (set_rules, construction, reduction, set_parameters), even
            # with their number kept: their traces and counts describe other rules.
            self._traces, self.rule_visits = None, None
        self._rules_seen = changes
        if self._traces is None or len(self._traces) != n_envs or tuple(self._traces[0].shape) != tuple(q.shape):
            # New run, new env, or a rule base that changed size (reduction): start from empty traces.
            self._traces = [np.zeros_like(q) if isinstance(q, np.ndarray) else th.zeros_like(q) for _ in range(n_envs)]
        # A loaded file holds NumPy arrays, and the backend can change between calls: the same numbers, q's type.
        self._traces = [_like(trace, q) for trace in self._traces]
        traces = self._traces
        visits = None
        if self.alpha_half_visits is not None:
            if self.rule_visits is None or tuple(self.rule_visits.shape) != tuple(q.shape):
                # New run or a rule base that changed size (reduction): count from zero.
                self.rule_visits = np.zeros_like(q) if isinstance(q, np.ndarray) else th.zeros_like(q)
            self.rule_visits = _like(self.rule_visits, q)
            visits = self.rule_visits
            half = self.alpha_half_visits
        decay = self.gamma * self.trace_decay
        gap = self.action_gap
        replacing = self.trace_kind == "replacing"
        # Replacing traces: w(s, a) is first written densely into a scratch array (allocated once per call, only then).
        scratch: Any = None
        if replacing:
            scratch = np.zeros_like(q) if isinstance(q, np.ndarray) else th.zeros_like(q)
        maximum = np.maximum if isinstance(q, np.ndarray) else th.maximum
        actions = action_indices.tolist()
        reward_list = rewards.tolist()
        bootstrap = (self.gamma * (1.0 - terminated)).tolist()
        n = len(reward_list)
        single = n == 1 and self._vec_normalize_env is None
        td_abs_sum, hit_count = 0.0, 0
        for start in range(0, n, _ONLINE_CHUNK):
            stop = min(start + _ONLINE_CHUNK, n)
            size = stop - start
            if single:  # one env, one new transition: s was planned when the action was chosen (memo)
                plans = [self._plan_of(obs), self._plan_of(next_obs)]
            else:
                plans = policy.action_weight_plans(np.concatenate([obs[start:stop], next_obs[start:stop]]))
            for j in range(size):
                i, plan, action = start + j, plans[j], actions[start + j]
                trace = traces[i % n_envs]
                if explored[i]:
                    trace[:] = 0.0  # Watkins: an exploratory action cuts the trace of the greedy policy
                else:
                    trace *= decay
                if replacing:  # e = max(e, w(s, a)): no rule's trace exceeds 1 however long s stays in its cell
                    scratch[:] = 0.0
                    plan.add(scratch, action, 1.0)
                    maximum(trace, scratch, out=trace)
                else:
                    plan.add(trace, action, 1.0)  # e += w(s, a)
                next_q = self._next_value(plans[size + j], q, target)
                td_error = reward_list[i] + bootstrap[i] * next_q - plan.q_value(q, action)
                if gap:
                    td_error -= gap * self._gap_of(plan, q, action)
                if visits is None:
                    q += (alpha * td_error) * trace
                else:
                    # Rule k's own step, alpha / (1 + N_k / alpha_half_visits), N_k its weight summed over the earlier
                    # updates: on exact hits the tabular rate alpha / (1 + n / h), which settles each rule as it is used.
                    q += (alpha * td_error) * trace / (1.0 + visits / half)
                    plan.add(visits, action, 1.0)  # N += w(s, a)
                if episode_ends[i]:
                    trace[:] = 0.0  # the next transition of this env belongs to a new episode
                td_abs_sum += abs(td_error)
                hit_count += bool(plan.hits[action])
        self._count_updates(td_abs_sum, hit_count, n)

    def _train_replay(self, gradient_steps: int, batch_size: int, alpha: float) -> None:
        """
        ``replay=True``: minibatches sampled from the replay buffer. Every sampled transition's increment (11) is
        computed from the same consequents; a rule's increments are averaged when their weights add up to more than 1,
        so that no rule moves further than one transition moves it.
        """
        policy = self.policy
        q = policy.q_array
        target = self._target_consequents(q)
        for _ in range(gradient_steps):
            observations, action_indices, next_observations, rewards_array, dones, discounts = self._sample_replay(batch_size)
            actions = action_indices.tolist()
            # The sample already turns timeouts into non-terminal dones, as SB3's does; n-step samples (n_steps > 1)
            # bootstrap with gamma to the power of the steps they cover.
            bootstrap = (discounts * (1.0 - dones)).tolist()
            rewards = rewards_array.tolist()
            size = len(actions)
            plans = policy.action_weight_plans(np.concatenate([observations, next_observations]))
            starts = np.fromiter((plan.start for plan in plans), dtype=np.int64, count=len(plans))
            if policy.plans_use_numpy and starts.min() >= 0:
                self._replay_hits(starts, actions, rewards, bootstrap, alpha, target)
                continue
            steps = []
            for j in range(size):
                next_q = self._next_value(plans[size + j], q, target)
                td_error = rewards[j] + bootstrap[j] * next_q - plans[j].q_value(q, actions[j])
                if self.action_gap:
                    td_error -= self.action_gap * self._gap_of(plans[j], q, actions[j])
                steps.append(td_error)
                self._td_abs_sum += abs(td_error)
                self._hit_count += bool(plans[j].hits[actions[j]])
            # Sum of the weighted increments and of the weights, rule by rule, with the plans' own update (11).
            increment = np.zeros_like(q) if policy.plans_use_numpy else th.zeros_like(q)
            weight_mass = np.zeros_like(q) if policy.plans_use_numpy else th.zeros_like(q)
            for j in range(size):
                plans[j].add(increment, actions[j], alpha * steps[j])
                plans[j].add(weight_mass, actions[j], 1.0)
            if policy.plans_use_numpy:
                q += increment / np.maximum(weight_mass, 1.0)
            else:
                q.add_(increment / weight_mass.clamp_min(1.0))
            self._stat_count += size
            self._n_updates += 1

    def _watkins_n_step_sample(self, buffer: NStepReplayBuffer, batch_size: int, env: Any) -> Any:
        """
        ``buffer.sample(batch_size, env)`` (the same draws from the same random stream) with every n-step return cut
        before the first later stored action the rules would not choose now (``watkins_n_step``). Where the action
        stored at slot ``p + 1`` is not greedy, slot ``p`` is marked as a timeout while the sample is read: SB3's
        n-step sum then stops after ``p`` and bootstraps from ``s_{p+1}`` without a terminal flag, exactly Watkins's cut.
        Only the slots the drawn returns may cover are looked at (in every env: the env of each draw is drawn later, by
        SB3), and every mark is undone before this returns, whatever happens.
        """
        upper_bound = buffer.buffer_size if buffer.full else buffer.pos
        batch_inds = np.random.randint(0, upper_bound, size=batch_size)  # BaseBuffer.sample's draw
        # The slots t .. t + n - 2 of each return, whose successors hold the actions taken at steps 1 .. n - 1.
        slots = np.unique((batch_inds[:, None] + np.arange(buffer.n_steps - 1)) % buffer.buffer_size)
        successors = (slots + 1) % buffer.buffer_size
        # The slot after the newest transition holds an older one (or none): SB3 ends every return there itself.
        keep = successors != buffer.pos
        slots, successors = slots[keep], successors[keep]
        saved = buffer.timeouts[slots].copy()
        try:
            for env_index in range(buffer.n_envs):
                # A done slot ends the return anyway, and a mark would turn its termination into a bootstrap.
                live = ~buffer.dones[slots, env_index].astype(bool)
                observations = buffer._normalize_obs(buffer.observations[successors[live], env_index], env)
                greedy = self._stored_actions_are_greedy(observations, buffer.actions[successors[live], env_index])
                buffer.timeouts[slots[live][~greedy], env_index] = True
            return buffer._get_samples(batch_inds, env=env)
        finally:
            buffer.timeouts[slots] = saved

    def _stored_actions_are_greedy(self, observations: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """
        Whether each stored action is greedy under the rules as they are now (the learning interpolation): its value
        within a relative ``1e-12`` of the best, so that ties (untouched rules) count as greedy.
        """
        if len(observations) == 0:
            return np.zeros(0, dtype=bool)
        indices = self._buffer_actions_to_indices(actions)
        values = self.policy.engine.q_values(observations, self.policy.q_array)
        best = values.max(axis=1)
        return values[np.arange(len(indices)), indices] >= best - 1e-12 * np.maximum(1.0, np.abs(best))

    def _sample_replay(self, batch_size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """
        A minibatch as NumPy arrays: observations, action-core indices, next observations, rewards (float64), dones
        without timeouts (float64) and the discounts of the bootstrap values (float64: gamma, or for n-step samples
        gamma to the power of the steps each covers). For SB3's plain ``ReplayBuffer`` the draws and the arithmetic
        are those of ``ReplayBuffer.sample`` (the same transitions from the same random stream) without its torch
        tensors.
        """
        buffer = self.replay_buffer
        assert buffer is not None
        env = self._vec_normalize_env
        if type(buffer) is not ReplayBuffer or buffer.optimize_memory_usage:
            if self.watkins_n_step and isinstance(buffer, NStepReplayBuffer) and buffer.n_steps > 1:
                data = self._watkins_n_step_sample(buffer, batch_size, env)
            else:
                data = buffer.sample(batch_size, env=env)
            discounts = getattr(data, "discounts", None)
            return (
                data.observations.cpu().numpy(),
                self._buffer_actions_to_indices(data.actions),
                data.next_observations.cpu().numpy(),
                data.rewards.reshape(-1).cpu().numpy().astype(np.float64),
                data.dones.reshape(-1).cpu().numpy().astype(np.float64),
                np.full(batch_size, self.gamma)
                if discounts is None
                else discounts.reshape(-1).cpu().numpy().astype(np.float64),
            )
        upper_bound = buffer.buffer_size if buffer.full else buffer.pos
        batch_inds = np.random.randint(0, upper_bound, size=batch_size)
        env_indices = np.random.randint(0, high=buffer.n_envs, size=(len(batch_inds),))
        # One flat index into (position, env) instead of two fancy indices: the same elements.
        rows = batch_inds * buffer.n_envs + env_indices
        n_obs = buffer.observations.shape[-1]
        observations = buffer.observations.reshape(-1, n_obs)[rows]
        next_observations = buffer.next_observations.reshape(-1, n_obs)[rows]
        dones = buffer.dones.reshape(-1)[rows] * (1 - buffer.timeouts.reshape(-1)[rows])
        rewards = buffer.rewards.reshape(-1)[rows]
        actions = buffer.actions.reshape(len(buffer.actions) * buffer.n_envs, -1)[rows]
        if env is not None:
            observations = buffer._normalize_obs(observations, env)
            next_observations = buffer._normalize_obs(next_observations, env)
            rewards = buffer._normalize_reward(rewards.reshape(-1, 1), env)
        return (
            observations,
            self._buffer_actions_to_indices(actions),
            next_observations,
            np.asarray(rewards).reshape(-1).astype(np.float64),
            np.asarray(dones).reshape(-1).astype(np.float64),
            np.full(batch_size, self.gamma),
        )

    def _replay_hits(
        self,
        starts: np.ndarray,
        actions: list[int],
        rewards: list[float],
        bootstrap: list[float],
        alpha: float,
        target: np.ndarray | None = None,
    ) -> None:
        """:meth:`_train_replay`'s minibatch when every observation is an exact grid hit (tabular rows), vectorised:
        each hit rule moves by the mean of its samples' increments (11), as the general path computes it."""
        policy = self.policy
        q = policy.q_array
        size = len(actions)
        n_actions = policy.n_actions
        next_rows = starts[size:, None] + np.arange(n_actions)
        if target is None:
            next_q = q[next_rows].max(axis=1)
        elif self.double_q:  # the target's value of the action q ranks first (Double Q-learning)
            next_q = target[next_rows][np.arange(size), q[next_rows].argmax(axis=1)]
        else:
            next_q = target[next_rows].max(axis=1)
        rules = starts[:size] + np.asarray(actions, dtype=np.int64)
        td_error = np.asarray(rewards) + np.asarray(bootstrap) * next_q - q[rules]
        if self.action_gap:  # advantage learning: minus beta * (max_u Q(s, u) - Q(s, a)) on the rows of s
            td_error -= self.action_gap * (q[starts[:size, None] + np.arange(n_actions)].max(axis=1) - q[rules])
        if len(set(rules.tolist())) == size:  # no rule sampled twice: each moves by its own increment
            q[rules] += alpha * td_error
        elif len(q) <= 1 << 16:
            counts = np.bincount(rules, minlength=len(q))
            q += np.bincount(rules, weights=alpha * td_error, minlength=len(q)) / np.maximum(counts, 1)
        else:
            unique, inverse = np.unique(rules, return_inverse=True)
            q[unique] += np.bincount(inverse, weights=alpha * td_error) / np.bincount(inverse)
        self._td_abs_sum += float(np.abs(td_error).sum())
        self._hit_count += size
        self._stat_count += size
        self._n_updates += 1

    # ------------------------------------------------------------------ logging
    def dump_logs(self) -> None:
        if self._n_updates > 0:
            q = self.policy.rule_q
            self.logger.record("train/n_updates", self._n_updates)
            self.logger.record("train/n_rules", self.policy.n_rules)
            self.logger.record("train/q_mean", float(q.mean()))
            self.logger.record("train/q_abs_max", float(q.abs().max()))
            if self._stat_count:
                self.logger.record("train/td_error", self._td_abs_sum / self._stat_count)
                self.logger.record("train/exact_hit_rate", self._hit_count / self._stat_count)
                self._td_abs_sum, self._hit_count, self._stat_count = 0.0, 0, 0
            if self._traces is not None:  # Q(lambda): the largest trace mass (sum of e_k) over the envs
                self.logger.record("train/trace_norm", max(float(trace.sum()) for trace in self._traces))
            self.logger.record("train/q_histogram", q.detach().cpu(), exclude=("stdout", "log", "json", "csv"))
        # Rule-base size and changes (construction inserts rules, reduction removes them).
        if self._episode_num < self._episodes_logged:  # learn(reset_num_timesteps=True) restarted the episode count
            self._episodes_logged = 0
        episodes = max(1, self._episode_num - self._episodes_logged)
        self.logger.record("rules/count", self.policy.n_rules)
        self.logger.record("rules/inserted_per_episode", self.policy.rules_inserted / episodes)
        self.logger.record("rules/removed_per_episode", self.policy.rules_removed / episodes)
        self.policy.rules_inserted = self.policy.rules_removed = 0
        self._episodes_logged = self._episode_num
        super().dump_logs()

    def learn(
        self: SelfFRIQ,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "FRIQ",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfFRIQ:
        if reset_num_timesteps or self._last_obs is None:
            self._traces = None  # the env is reset: every episode starts with empty traces
        self._drop_window()
        self._resume_window(total_timesteps, reset_num_timesteps)
        try:
            super().learn(
                total_timesteps=total_timesteps,
                callback=callback,
                log_interval=log_interval,
                tb_log_name=tb_log_name,
                reset_num_timesteps=reset_num_timesteps,
                progress_bar=progress_bar,
            )
        except BaseException:
            # A learn() that raises (a refused step, an interrupt) leaves its last update's consequents, and predict
            # answers from them afterwards, not from a window that was never applied.
            self._drop_window()
            raise
        self._apply_average()
        return self

    def save(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        exclude: Iterable[str] | None = None,
        include: Iterable[str] | None = None,
    ) -> None:
        """
        Save the model (SB3 zip archive), atomically: the archive is written to a temporary file and renamed into
        place, so a failed save never leaves a half-written file nor damages an earlier one at ``path``, and leaves no
        temporary file behind. As ``open(path, "wb")`` would, a write-protected file is refused, a symlink keeps
        pointing at the (new) file, and a new file's permissions follow the umask.

        :param path: where to save (``.zip`` is added when there is no suffix)
        :param exclude: attributes not to save, in addition to the default ones
        :param include: attributes to save even if excluded by default
        """
        # The exploration and replay-sampling random stream, so that load() resumes it exactly.
        self._saved_rng_state = np.random.get_state()
        # Traces and visit counts go into the file as NumPy arrays (the torch backend holds tensors, which the safe
        # loader would refuse to unpickle); the next update converts them back to the backend's type.
        per_rule = {"rule_visits": self.rule_visits, "_traces": self._traces, "_target_q": self._target_q}
        target = self._target_q
        target_is_current = (
            target is not None
            and tuple(target.shape) == (self.policy.n_rules,)
            and self._target_rules in (None, self._rule_base_revision())
        )
        # The target copy as well (a copy of replaced rules is taken again at the next update, so it is not saved).
        self._target_q = _as_numpy(target) if target_is_current else None
        if self._per_rule_state_is_current():
            self.rule_visits = _as_numpy(self.rule_visits)
            self._traces = None if self._traces is None else [_as_numpy(trace) for trace in self._traces]
        else:  # they belong to rules replaced since (a reduction): the next update would start afresh anyway
            self.rule_visits, self._traces = None, None
        if self._window_mean() is not None:  # inside the averaging window: what a resumed learn() goes on from
            # Copies: q_array is a view of the rules, which hold the window's mean while the file is written.
            self._resume_q = np.array(_as_numpy(self.policy.q_array))
            self._resume_average_sum = np.array(_as_numpy(self._q_average_sum))
            self._resume_average_count = self._q_average_count
        try:
            with self._showing_window_mean():  # during learn(): the rule base learn() would return now, as predict
                atomic_save(path, lambda file: super(FRIQ, self).save(file, exclude=exclude, include=include))
        finally:
            self.rule_visits, self._traces = per_rule["rule_visits"], per_rule["_traces"]
            self._target_q = per_rule["_target_q"]
            self._resume_q, self._resume_average_sum, self._resume_average_count = None, None, 0

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfFRIQ],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "cpu",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        trusted: bool = False,
        **kwargs: Any,
    ) -> SelfFRIQ:
        """
        Load a FRIQ model, **without running code from the file** unless ``trusted=True``.

        The file is checked first (it exists, is a complete SB3 archive and was saved by FRIQ); its pickled entries
        are read by :class:`~sb3_friq.persistence.SafeUnpickler`, which builds only the plain types FRIQ saves
        (arrays, spaces, SB3's schedules, ...), and its tensors through torch's ``weights_only`` loader. A file that
        would need anything else (a lambda learning rate, a custom class) is refused with an error that names the
        entry: replace the entry with ``custom_objects``, or pass ``trusted=True`` (SB3's cloudpickle loading, which
        can run code) for files you trust. Every entry is then checked (hyperparameters, counters, spaces, the rules
        as :meth:`FiveRuleBase.load_state_dict` checks them, the construction places), so a damaged or crafted file
        gives a ``ValueError`` instead of a broken model.

        Resuming is exact: NumPy's global generator (exploration and replay sampling) is put back where it
        was at ``save()``; SB3's load would re-seed it from the saved seed anyway. With the same env and
        ``force_reset=False``, training N steps, saving, loading and training M more
        (``reset_num_timesteps=False``) gives the same rule base as N + M steps in one go.

        :param path: the model file (or an open binary file)
        :param env: environment to attach (its spaces must match the saved ones)
        :param device: torch device (default CPU, like the constructor)
        :param custom_objects: objects replacing saved ones on load, as in SB3 (not read from the file)
        :param print_system_info: print the saving and the current system's versions
        :param force_reset: reset the env before training
        :param trusted: unpickle the file's entries with cloudpickle as SB3 does: it can run code, so only for files you
            trust; needed for models saved with custom objects
        :param kwargs: attributes to change on the loaded model
        """
        if print_system_info:
            print("== CURRENT SYSTEM INFO ==")
            get_system_info()
        source = check_model_file(io.BytesIO(path.read()) if isinstance(path, io.IOBase) else path)
        name = "the model file" if isinstance(source, io.BytesIO) else repr(str(source))
        # lr_schedule is rebuilt from learning_rate by _setup_model: never read (a lambda there needs no trust).
        data, params, pytorch_variables = read_model_file(
            source, device, custom_objects, trusted, print_system_info, skip={"lr_schedule"}
        )
        overridden = set(custom_objects or {}) | set(kwargs)
        data = check_model_data(cls, data, overridden, name)
        # Settings given here replace the file's: they pass the constructor's checks (gamma=2.0 is refused as it is
        # there), the rules between settings included, together with the file's checked settings they meet (replay=True
        # on a model saved with trace_decay > 0 is refused). So do custom_objects, but for learning_rate: rl_zoo3's
        # enjoy passes learning_rate=0.0 there (a model that answers and never learns), which alpha's check refuses.
        given = {key: value for key, value in kwargs.items() if key in HYPERPARAMETERS}
        custom = {
            key: value
            for key, value in (custom_objects or {}).items()
            if key in HYPERPARAMETERS and key != "learning_rate" and key not in given
        }
        if given or custom:
            kept = {key: value for key, value in data.items() if key in HYPERPARAMETERS and key not in overridden}
            checked = check_hyperparameters({**kept, **custom, **given})
            kwargs.update({key: checked[key] for key in given})
            data.update({key: checked[key] for key in custom})
        if isinstance(data.get("policy_kwargs"), dict):
            data["policy_kwargs"] = {key: value for key, value in data["policy_kwargs"].items() if key != "device"}
        if "policy_kwargs" in kwargs and _same_settings(kwargs["policy_kwargs"], data.get("_given_policy_kwargs")):
            # The dict the model was built from: the stored policy_kwargs (with what was derived) rebuild the same rules.
            del kwargs["policy_kwargs"]
        if "policy_kwargs" in kwargs and not _same_settings(kwargs["policy_kwargs"], data.get("policy_kwargs")):
            raise ValueError(
                "The specified policy kwargs do not equal the stored policy kwargs. Stored kwargs: "
                f"{data.get('policy_kwargs')}, specified kwargs: {kwargs['policy_kwargs']}"
            )
        if env is not None:
            env = cls._wrap_env(env, data.get("verbose", 0))
            check_for_correct_spaces(env, data["observation_space"], data["action_space"])
            if force_reset:
                data["_last_obs"] = None  # the env is reset before training (SB3 issue 597)
            elif data.get("_last_obs") is not None and data.get("n_envs") != env.num_envs:
                raise ValueError(
                    f"{name} was saved with {data.get('n_envs')} env(s) and env has {env.num_envs}: learning cannot go on "
                    "from the saved last observations (force_reset=False). Load with force_reset=True (the env is reset "
                    f"before learning), or with an env of {data.get('n_envs')} env(s)"
                )
            data["n_envs"] = env.num_envs
        if pytorch_variables:
            raise ValueError(f"{name} holds PyTorch variables {sorted(pytorch_variables)}, which a FRIQ model has none of")
        model = cls(policy=data["policy_class"], env=env, device=device, _init_setup_model=False)  # type: ignore[call-arg]
        # Files saved before averaging_start existed learnt without it: so does the loaded model.
        data.setdefault("averaging_start", None)
        data.setdefault("learning_rate_fraction", 1.0)  # files from before it ran the schedule over the whole of learn()
        # ... and files from before trace_decay (or trace_kind) learnt without traces (accumulating ones), not with the
        # "auto" traces the constructor above gave the default alpha.
        data.setdefault("trace_decay", 0.0)
        data.setdefault("trace_kind", "accumulating")
        model.__dict__.update(data)
        model.__dict__.update(kwargs)
        try:
            if model._needs_data_cores():  # never roll out the user's env while loading
                raise ValueError("the saved state_cores are counts that need data")
            model._setup_model()
        except ValueError as error:
            raise ValueError(f"{name}: the saved settings do not build a rule base: {error}") from error
        try:
            model.set_parameters(params, exact_match=True, device=device)
        except ValueError as error:
            raise ValueError(f"{name}: {error}") from error
        check_loaded_model(model, data, overridden, name)
        # Loading wrote the rules (set_parameters): the saved traces and visit counts belong to these rules.
        model._rules_seen = model._target_rules = model._rule_base_revision()  # the target copy too
        if model._resume_q is not None:  # saved inside an averaging window: a continued learn() goes on from it
            model._resume_rules = (model._rule_base_revision(), np.array(_as_numpy(model.policy.q_array)))  # a copy
        # SB3's load re-seeds every generator from the saved seed; put the saved stream back instead.
        rng_state = getattr(model, "_saved_rng_state", None)
        if rng_state is not None:
            np.random.set_state(rng_state)
        return model

    def set_parameters(
        self,
        load_path_or_dict: str | pathlib.Path | io.BufferedIOBase | dict[str, Any],
        exact_match: bool = True,
        device: th.device | str = "auto",
    ) -> None:
        """
        Replace the rule base by one from ``get_parameters()`` or a model file, all or nothing: everything is checked
        first (names, shapes, finiteness, distinct points, the fit to the cores; for a file also that it was saved with
        the same spaces, cores, scaling and labels), so a refused call changes no rule. Reading a file runs no code.

        :param load_path_or_dict: ``{"policy": {"rule_points": [R, m], "rule_q": [R]}}``, or a model file
        :param exact_match: both entries and nothing else; otherwise a missing entry keeps the current one (same size)
        :param device: where a file's tensors are read to
        """
        if isinstance(load_path_or_dict, Mapping):
            params = load_path_or_dict
        else:
            source = check_model_file(
                io.BytesIO(load_path_or_dict.read()) if isinstance(load_path_or_dict, io.IOBase) else load_path_or_dict
            )
            keys = {"observation_space", "action_space", "policy_kwargs"}
            data, params, _ = read_model_file(source, device=device, keys=keys)
            check_same_rule_base(self.policy_kwargs, data, params, self.observation_space, self.action_space)
        unknown = sorted(str(name) for name in params if name != "policy")
        if unknown:
            raise ValueError(f"a FRIQ model's parameters are {{'policy': ...}}; unknown names {unknown}: nothing was changed")
        if "policy" not in params:
            if exact_match:
                raise ValueError("the parameters have no 'policy' entry (the rule base): nothing changed")
            return
        self.policy.load_state_dict(params["policy"], strict=exact_match)

    def _rule_base_revision(self) -> tuple[int, int]:
        """Which rules the policy holds now: the policy object and its count of rule replacements."""
        return id(self.policy), getattr(self.policy, "rule_changes", 0)

    def _per_rule_state_is_current(self) -> bool:
        """Whether the traces and visit counts belong to the rules the policy holds (one entry per rule, not replaced)."""
        if self._rules_seen is not None and self._rules_seen != self._rule_base_revision():
            return False
        arrays = [self.rule_visits] if self.rule_visits is not None else []
        arrays += list(self._traces or [])
        return all(tuple(array.shape) == (self.policy.n_rules,) for array in arrays)

    def _excluded_save_params(self) -> list[str]:
        # The last step's done flags, exact reward and chosen next action belong to the env's current step (load() does
        # not bring the env back): transient.
        transient = ["_last_plan", "_last_dones", "_last_exact_reward", "_reference_next_action", "_rules_seen"]
        transient += ["_train_calls", "_divergence_warned"]  # set again by _setup_model()
        transient += ["_target_rules"]  # an object id: a loaded target copy belongs to the loaded rules
        transient += ["_q_average_sum", "_q_average_count", "_q_average_rules"]  # one learn() call's averaging window
        transient += ["_resume_rules"]  # set by load(): the rules the saved window belongs to
        return [*super()._excluded_save_params(), "exploration_schedule", *transient]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy"], []
