"""
RL Zoo (rl_zoo3) integration: FRIQ registered in rl_zoo3's own tables, then rl_zoo3's own ``train`` and
``enjoy`` run unchanged, so every rl_zoo3 option works.

    python -m sb3_friq.zoo train --algo friq --env CartPole-v1 -f logs/ --eval-freq 5000 --seed 0
    python -m sb3_friq.zoo enjoy --algo friq --env CartPole-v1 -f logs/ --no-render -n 5000
    python -m sb3_friq.zoo train --algo friq --env MountainCar-v0 -optimize --n-trials 20 --n-jobs 1

What the wrapper adds to rl_zoo3's defaults (any of them given on the command line wins):

- ``--algo friq`` without ``--conf-file``: ``sb3_friq/hyperparams/friq.yml``, shipped inside this package
  (:data:`DEFAULT_CONF_FILE`; rl_zoo3 would look for ``hyperparams/friq.yml`` inside its own package, which has
  none);
- ``--algo friq``: ``--device cpu`` (FIVE on these sizes is fastest there) and ``--num-threads 1``;
- ``-optimize`` without ``--storage``: ``sqlite:///<log folder>/<algo>_optuna.db``, and without
  ``--study-name``: ``<algo>_<env>``, so that running the same command again, or in several processes at once,
  adds trials to one study;
- ``enjoy`` without ``-f``: ``logs`` (rl_zoo3's default folder makes it download agents from the Hugging Face
  hub).

Strings in ``policy_kwargs`` are evaluated by rl_zoo3; besides what rl_zoo3 provides they may use
``LinearSchedule``, ``paper_policy_kwargs`` and ``np``. ``learning_rate: lin_0.5`` is rl_zoo3's linear schedule
from 0.5 to 0.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_friq.angles import detect_angle_pairs
from sb3_friq.friq import FRIQ

#: The package's hyperparameter file (rl_zoo3 format, package data: installed with the wheel); the default
#: ``--conf-file`` for ``--algo friq``.
DEFAULT_CONF_FILE = Path(__file__).resolve().parent / "hyperparams" / "friq.yml"
#: Upper bound on the rule count of a sampled full grid (a trial never builds more rules than this). A full-grid step
#: costs in proportion to its rule count (every rule weighs in), so larger grids are left to the window trials.
DEFAULT_MAX_RULES = 20_000
#: The most cores per state dimension a full-grid trial may ask for (friq.yml's Pendulum-v1 had 13 angle cores, now 14).
MAX_FULL_GRID_CORES = 15
#: The same bound for trials with a neighbourhood window, whose steps cost the same whatever the grid's size (the
#: window's 3^N x U rules weigh in): friq.yml's Acrobot-v1 entry has 13^4 x 3 = 85,683 rules (issue 12, twelfth round).
DEFAULT_MAX_WINDOW_RULES = 200_000
#: The most cores per state dimension a window trial may ask for (friq.yml's MountainCar-v0 has 25).
MAX_WINDOW_CORES = 25

_USAGE = "usage: python -m sb3_friq.zoo {train,enjoy} [rl_zoo3 options]   (python -m sb3_friq.zoo train --help)"


class FRIQSampler:
    """
    Optuna sampler of FRIQ hyperparameters for rl_zoo3's ``-optimize`` (registered in
    ``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER["friq"]``; :meth:`convert` in ``HYPERPARAMS_CONVERTER``).

    Sampled: alpha (constant or linearly decaying to 0), gamma, the exploration schedule (fraction, initial and final
    epsilon, the final one at most the initial one, so that epsilon never rises), the number of cores per state
    dimension (one count for every dimension, up to :data:`MAX_FULL_GRID_CORES`, capped so that the grid has at most
    ``max_rules`` rules), the Shepard power lambda (as a multiple of the antecedent count), the initial consequent (0
    or optimistic ``1 / (1 - gamma)``), online updates or replay (with its batch size and n-step returns); for
    Discrete actions the scaling factor of the action antecedent (1 or 100), for 1-D Box actions the number of action
    cores; whether each conclusion comes from every rule or from the ``neighbourhood=1`` window around the
    observation; window trials sample their own cores per dimension (up to :data:`MAX_WINDOW_CORES`, capped at
    ``max_window_rules``) and Shepard power (from 1 to the antecedent count: within a window a small power blends its
    rules smoothly, issue 12's twelfth round), in place of the counts above. Then the target rule base's copy interval
    (none, 250, 500, 1,000 or 2,000 steps), and last, only where the observations hold (cos, sin) pairs (found on a
    short seeded random rollout), whether the rules see their angles (``angle_pairs="auto"``) or not.
    Without an environment id the space-dependent entries are left to the hyperparameter file.

    :param env_id: Gymnasium id of the environment being tuned (its spaces bound the grid), or None
    :param env_kwargs: keyword arguments for ``gym.make`` when reading the spaces
    :param max_rules: largest full grid a trial may build
    :param max_window_rules: largest full grid a trial with a neighbourhood window may build
    :param wrapper_class: the hyperparameter file's ``env_wrapper`` (it may change the observation space)
    """

    def __init__(
        self,
        env_id: str | None = None,
        env_kwargs: dict[str, Any] | None = None,
        max_rules: int = DEFAULT_MAX_RULES,
        wrapper_class: Callable[[gym.Env], gym.Env] | None = None,
        max_window_rules: int = DEFAULT_MAX_WINDOW_RULES,
    ):
        for name, value in (("max_rules", max_rules), ("max_window_rules", max_window_rules)):
            if value < 2:
                raise ValueError(f"{name} must be >= 2, got {value!r}")
        self.max_rules = int(max_rules)
        self.max_window_rules = int(max_window_rules)
        self.n_state_dims: int | None = None
        self.action_space: spaces.Space | None = None
        #: Whether the observations hold (cos, sin) pairs (then a trial may learn on their angles, ``angle_pairs``).
        self.has_angle_pairs = False
        if env_id is not None:
            env = gym.make(env_id, **(env_kwargs or {}))
            if wrapper_class is not None:
                env = wrapper_class(env)
            try:
                if not isinstance(env.observation_space, spaces.Box) or len(env.observation_space.shape) != 1:
                    raise ValueError(f"FRIQ needs a flat Box observation space, {env_id} has {env.observation_space}")
                self.n_state_dims = int(env.observation_space.shape[0])
                self.action_space = env.action_space
                self.has_angle_pairs = bool(detect_angle_pairs(env.observation_space, _random_observations(env)))
            finally:
                env.close()

    def _max_action_cores(self) -> int:
        if isinstance(self.action_space, spaces.Discrete):
            return int(self.action_space.n)
        return 21

    def max_cores(self) -> int:
        """The most cores per state dimension a full-grid trial may ask for (between 2 and 15)."""
        return self._most_cores(MAX_FULL_GRID_CORES, self.max_rules, 7)

    def max_window_cores(self) -> int:
        """The most cores per state dimension a trial with a neighbourhood window may ask for (between 2 and 25)."""
        return self._most_cores(MAX_WINDOW_CORES, self.max_window_rules, 9)

    def _most_cores(self, most: int, max_rules: int, unknown: int) -> int:
        """The largest count up to ``most`` whose full grid has at most ``max_rules`` rules (``unknown`` without an env)."""
        if self.n_state_dims is None:
            return unknown
        cores = most
        while cores > 2 and cores**self.n_state_dims * self._max_action_cores() > max_rules:
            cores -= 1
        return cores

    def __call__(self, trial: Any, n_actions: int = 0, n_envs: int = 1, additional_args: dict | None = None) -> dict[str, Any]:
        """
        Sample one set of FRIQ keyword arguments (rl_zoo3's sampler signature).

        :param trial: an Optuna trial
        :param n_actions: action dimension for Box spaces (rl_zoo3 passes it; unused)
        :param n_envs: number of envs (unused)
        :param additional_args: rl_zoo3's extra arguments (unused)
        :return: keyword arguments for :class:`~sb3_friq.FRIQ`
        """
        trial.suggest_float("alpha", 0.05, 1.0, log=True)
        trial.suggest_categorical("alpha_schedule", ["constant", "linear"])
        trial.suggest_float("one_minus_gamma", 0.0005, 0.2, log=True)
        trial.suggest_float("exploration_fraction", 0.0, 0.5)
        trial.suggest_float("exploration_initial_eps", 0.0, 1.0)
        trial.suggest_float("exploration_final_eps", 0.0, 0.2)
        trial.suggest_categorical("q_init", ["zero", "optimistic"])
        trial.suggest_int("cores", min(3, self.max_cores()), self.max_cores())
        trial.suggest_float("lam_factor", 0.5, 3.0)
        if trial.suggest_categorical("replay", [False, True]):
            trial.suggest_categorical("batch_size", [16, 32, 64, 128])
            trial.suggest_categorical("n_steps", [1, 3, 8])
        if isinstance(self.action_space, spaces.Discrete):
            trial.suggest_categorical("action_factor", [1.0, 100.0])
        elif isinstance(self.action_space, spaces.Box):
            trial.suggest_int("action_cores", 3, 21)
        # Last, so that the draws before it stay those of studies sampled before it existed.
        trial.suggest_categorical("averaging_start", ["none", "0.5", "0.75"])
        # After it, for the same reason: a window trial replaces the cores and lambda sampled above.
        if trial.suggest_categorical("neighbourhood", ["none", "1"]) == "1":
            trial.suggest_int("window_cores", min(3, self.max_window_cores()), self.max_window_cores())
            trial.suggest_float("window_lam", 1.0, float((self.n_state_dims or 4) + 1))
        # Last again: a target rule base copied every N steps (DQN's target network, which rl_zoo3's DQN sampler draws
        # too; friq.yml's Pendulum-v1 and MountainCar-v0 use 500, issue 12's seventeenth round).
        trial.suggest_categorical("target_update_interval", ["none", "250", "500", "1000", "2000"])
        # Last again, and only where the observations hold (cos, sin) pairs (Pendulum-v1 and Acrobot-v1 unwrapped), so
        # that other envs' studies keep their draws: the rules on each pair's angle (FRIQ finds the pairs on its rollout).
        # The core counts above are capped on the observation's dimensions, more than the angles leave: conservative.
        if self.has_angle_pairs:
            trial.suggest_categorical("angle_pairs", ["none", "auto"])
        return self.convert(trial.params)

    def convert(self, params: dict[str, Any], schedule_as_string: bool = False) -> dict[str, Any]:
        """
        Turn sampled parameters (``trial.params``, e.g. of a study's best trial) into FRIQ keyword arguments.

        :param params: the sampled values, by the names :meth:`__call__` gives them
        :param schedule_as_string: a decaying alpha as rl_zoo3's ``"lin_<alpha>"`` (what rl_zoo3's converter
            table needs: ``--trial-id`` puts the converted values through its hyperparameter preprocessing)
            instead of a ``LinearSchedule``
        :return: keyword arguments for :class:`~sb3_friq.FRIQ`
        """
        from stable_baselines3.common.utils import LinearSchedule

        gamma = 1.0 - float(params["one_minus_gamma"])
        alpha = float(params["alpha"])
        policy_kwargs: dict[str, Any] = dict(
            state_cores=int(params["cores"]),
            q_init=0.0 if params["q_init"] == "zero" else 1.0 / (1.0 - gamma),
        )
        if self.n_state_dims is not None:
            policy_kwargs["lam"] = float(params["lam_factor"]) * (self.n_state_dims + 1)
            if "action_factor" in params:
                policy_kwargs["scaling"] = ["ruspini"] * self.n_state_dims + [float(params["action_factor"])]
        if "action_cores" in params and isinstance(self.action_space, spaces.Box):
            low, high = float(self.action_space.low[0]), float(self.action_space.high[0])
            policy_kwargs["action_cores"] = [float(v) for v in np.linspace(low, high, int(params["action_cores"]))]
        kwargs: dict[str, Any] = dict(
            learning_rate=alpha,
            gamma=gamma,
            exploration_fraction=float(params["exploration_fraction"]),
            exploration_final_eps=float(params["exploration_final_eps"]),
            replay=bool(params["replay"]),
            policy_kwargs=policy_kwargs,
        )
        if "exploration_initial_eps" in params:
            # The whole schedule comes from the trial (the yml's exploration_initial_eps: 0 with a sampled final epsilon
            # would make epsilon rise), and it never rises: the final epsilon is at most the initial one.
            initial = float(params["exploration_initial_eps"])
            kwargs["exploration_initial_eps"] = initial
            kwargs["exploration_final_eps"] = min(initial, kwargs["exploration_final_eps"])
        if params["alpha_schedule"] == "linear":
            kwargs["learning_rate"] = f"lin_{alpha!r}" if schedule_as_string else LinearSchedule(alpha, 0.0, 1.0)
        if params["replay"]:
            kwargs["batch_size"] = int(params["batch_size"])
        # Always given (1 for online trials, or trials stored before it was sampled): rl_zoo3 puts the sampled values
        # over the yml entry, whose n_steps (Pendulum-v1: 3) would not fit an online trial.
        kwargs["n_steps"] = int(params.get("n_steps", 1)) if params["replay"] else 1
        # Polyak-Ruppert averaging over the end of learn() (FRIQ's averaging_start); none for trials stored before it.
        averaging = params.get("averaging_start", "none")
        kwargs["averaging_start"] = None if averaging == "none" else float(averaging)
        # Conclusions from the window around the observation (none for trials stored before it was sampled).
        if params.get("neighbourhood", "none") == "1":
            policy_kwargs.update(state_cores=int(params["window_cores"]), lam=float(params["window_lam"]), neighbourhood=1)
        # Always given, as n_steps: the yml entry's interval (Pendulum-v1: 500) would otherwise hold for every trial.
        # None for trials stored before it was sampled (they bootstrapped from the yml's interval of their day).
        interval = params.get("target_update_interval", "none")
        kwargs["target_update_interval"] = None if interval == "none" else int(interval)
        if params.get("angle_pairs", "none") == "auto":  # none for trials stored before it was sampled
            policy_kwargs["angle_pairs"] = "auto"
            if isinstance(policy_kwargs.get("scaling"), list):  # fewer antecedents than observation dimensions
                policy_kwargs["scaling"] = {"action": policy_kwargs["scaling"][-1]}
        return kwargs

    def convert_for_rl_zoo3(self, params: dict[str, Any]) -> dict[str, Any]:
        """
        ``HYPERPARAMS_CONVERTER["friq"]``: :meth:`convert` with a decaying alpha as ``"lin_<alpha>"``.

        :param params: the sampled values
        :return: hyperparameters in rl_zoo3's file format (``policy_kwargs`` as a dict)
        """
        return self.convert(params, schedule_as_string=True)


def _random_observations(env: gym.Env, steps: int = 200) -> np.ndarray:
    """Observations of a short random rollout (seeded), for :func:`~sb3_friq.angles.detect_angle_pairs`."""
    env.action_space.seed(0)
    observations = [env.reset(seed=0)[0]]
    for _ in range(steps):
        observation, _, terminated, truncated, _ = env.step(env.action_space.sample())
        observations.append(env.reset()[0] if terminated or truncated else observation)
    return np.asarray(observations, dtype=np.float64)


def policy_kwargs_namespace() -> dict[str, Any]:
    """Names that ``policy_kwargs`` strings may use outside rl_zoo3 (as :func:`register` provides inside it)."""
    import torch as th
    from stable_baselines3.common.utils import LinearSchedule
    from torch import nn

    from sb3_friq.paper import paper_policy_kwargs

    return dict(
        dict=dict, list=list, nn=nn, th=th, np=np, LinearSchedule=LinearSchedule, paper_policy_kwargs=paper_policy_kwargs
    )


#: Keys of an rl_zoo3 entry that :func:`read_hyperparams` turns into arguments; any other key is refused.
_HANDLED_KEYS = {"n_timesteps", "policy", "n_envs", "env_kwargs", "env_wrapper", "policy_kwargs", "learning_rate"}
_UNHANDLED_KEYS = {"normalize", "frame_stack", "vec_env_wrapper", "callback", "noise_type", "noise_std"}


def _yml_entry(path: str | Path, env_id: str) -> dict[str, Any]:
    """The raw entry of ``env_id`` in an rl_zoo3 yml file, or its ``default:`` entry."""
    import yaml

    with open(path) as file:
        table = yaml.safe_load(file)
    if env_id in table:
        return dict(table[env_id])
    if "default" in table:
        return dict(table["default"])
    raise ValueError(f"no entry for {env_id!r} (and no 'default') in {path}")


def read_hyperparams(path: str | Path, env_id: str) -> dict[str, Any]:
    """
    One environment's entry of an rl_zoo3 hyperparameter file, turned into constructor arguments the way
    rl_zoo3 does it (``policy_kwargs`` strings evaluated, ``lin_<x>`` a linear schedule from x to 0, a
    ``train_freq`` list a tuple, ``env_wrapper`` through rl_zoo3's own ``get_wrapper_class``), for scripts
    that build the model themselves (``benchmarks/run.py``). Falls back to ``default:`` as rl_zoo3 does.

    :param path: the yml file
    :param env_id: the Gymnasium id
    :return: ``dict(n_timesteps=..., n_envs=..., policy=..., env_kwargs=..., wrapper_class=..., kwargs=...)``
        (``wrapper_class`` for ``make_vec_env``, or None)
    """
    from stable_baselines3.common.utils import LinearSchedule

    entry = _yml_entry(path, env_id)
    refused = sorted(set(entry) & _UNHANDLED_KEYS)
    if refused:
        raise ValueError(f"{path}, {env_id}: keys {refused} need rl_zoo3's experiment manager (python -m sb3_friq.zoo)")
    kwargs = {key: value for key, value in entry.items() if key not in _HANDLED_KEYS}
    if isinstance(entry.get("policy_kwargs"), str):
        kwargs["policy_kwargs"] = eval(entry["policy_kwargs"], policy_kwargs_namespace())
    elif "policy_kwargs" in entry:
        kwargs["policy_kwargs"] = entry["policy_kwargs"]
    if "learning_rate" in entry:
        rate = entry["learning_rate"]
        if isinstance(rate, str):
            kind, value = rate.split("_")
            if kind != "lin":
                raise ValueError(f"{path}, {env_id}: unknown schedule {rate!r} (rl_zoo3 knows lin_<value>)")
            kwargs["learning_rate"] = LinearSchedule(float(value), 0.0, 1.0)
        else:
            kwargs["learning_rate"] = float(rate)
    if isinstance(kwargs.get("train_freq"), list):
        kwargs["train_freq"] = tuple(kwargs["train_freq"])
    wrapper_class = None
    if entry.get("env_wrapper") is not None:
        from rl_zoo3.utils import get_wrapper_class

        wrapper_class = get_wrapper_class(entry)
    return dict(
        n_timesteps=int(float(entry["n_timesteps"])),
        wrapper_class=wrapper_class,
        n_envs=int(entry.get("n_envs", 1)),
        policy=entry.get("policy", "MlpPolicy"),
        env_kwargs=dict(entry.get("env_kwargs") or {}),
        kwargs=kwargs,
    )


def register(
    env_id: str | None = None,
    env_kwargs: dict[str, Any] | None = None,
    wrapper_class: Callable[[gym.Env], gym.Env] | None = None,
) -> None:
    """
    Register FRIQ as ``"friq"`` in rl_zoo3: its algorithm tables (``rl_zoo3.ALGOS`` and the copies the train,
    experiment-manager and enjoy modules hold), the hyperparameter sampler and converter tables, and the
    names ``LinearSchedule``, ``paper_policy_kwargs`` and ``np`` for ``policy_kwargs`` strings.

    :param env_id: environment to be tuned, so that the sampler bounds the grid by its spaces (optional)
    :param env_kwargs: keyword arguments of that environment
    :param wrapper_class: the hyperparameter file's ``env_wrapper`` for that environment
    """
    import rl_zoo3
    import rl_zoo3.exp_manager
    import rl_zoo3.hyperparams_opt
    import rl_zoo3.train
    import rl_zoo3.utils
    from stable_baselines3.common.utils import LinearSchedule

    from sb3_friq.paper import paper_policy_kwargs

    modules: list[Any] = [rl_zoo3, rl_zoo3.utils, rl_zoo3.train, rl_zoo3.exp_manager]
    if "rl_zoo3.enjoy" in sys.modules:
        modules.append(sys.modules["rl_zoo3.enjoy"])
    for module in modules:
        module.ALGOS["friq"] = FRIQ
    sampler = FRIQSampler(env_id, env_kwargs, wrapper_class=wrapper_class)
    for module in (rl_zoo3.hyperparams_opt, rl_zoo3.exp_manager):
        module.HYPERPARAMS_SAMPLER["friq"] = sampler
        module.HYPERPARAMS_CONVERTER["friq"] = sampler.convert_for_rl_zoo3
    # rl_zoo3 evaluates policy_kwargs strings in the experiment manager's namespace.
    rl_zoo3.exp_manager.LinearSchedule = LinearSchedule
    rl_zoo3.exp_manager.paper_policy_kwargs = paper_policy_kwargs
    rl_zoo3.exp_manager.np = np


def _scan(argv: Sequence[str]) -> argparse.Namespace:
    """The few rl_zoo3 options whose values the wrapper's defaults depend on (exact spellings only)."""
    parser = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    parser.add_argument("--algo", default="ppo")
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("-conf", "--conf-file", default=None)
    parser.add_argument("-f", "--log-folder", "--folder", dest="folder", default=None)
    parser.add_argument("-optimize", "--optimize-hyperparameters", "--optimize", dest="optimize", action="store_true")
    parser.add_argument("--storage", default=None)
    parser.add_argument("--study-name", default=None)
    parser.add_argument("--env-kwargs", nargs="+", default=None)
    parser.add_argument("-h", "--help", action="store_true")
    return parser.parse_known_args(list(argv))[0]


def with_defaults(command: str, argv: Sequence[str]) -> list[str]:
    """
    The rl_zoo3 command line with the wrapper's defaults put first, so that anything the user gives (in any
    spelling argparse accepts) overrides them.

    :param command: ``"train"`` or ``"enjoy"``
    :param argv: the user's rl_zoo3 arguments
    :return: the arguments to hand to rl_zoo3
    """
    if command not in ("train", "enjoy"):
        raise ValueError(f"command must be 'train' or 'enjoy', got {command!r}")
    seen = _scan(argv)
    defaults: list[str] = []
    if seen.algo == "friq":
        defaults += ["--device", "cpu", "--num-threads", "1"]
    if command == "train":
        if seen.algo == "friq" and seen.conf_file is None:
            defaults += ["--conf-file", str(DEFAULT_CONF_FILE)]
        if seen.optimize and seen.storage is None:
            folder = Path(seen.folder or "logs")
            defaults += ["--storage", f"sqlite:///{folder / (seen.algo + '_optuna.db')}"]
        if seen.optimize and seen.study_name is None:
            defaults += ["--study-name", f"{seen.algo}_{seen.env.replace('/', '-')}"]
    elif seen.folder is None:
        defaults += ["-f", "logs"]
    return defaults + list(argv)


def main(argv: Sequence[str] | None = None) -> None:
    """
    ``python -m sb3_friq.zoo train|enjoy [rl_zoo3 options]``: register FRIQ, then run rl_zoo3's own command.

    :param argv: the arguments after the module name (default ``sys.argv[1:]``)
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] not in ("train", "enjoy"):
        raise SystemExit(_USAGE)
    command, rest = args[0], with_defaults(args[0], args[1:])
    seen = _scan(rest)
    if seen.conf_file is not None and seen.algo == "friq" and not seen.help and not Path(seen.conf_file).exists():
        raise ValueError(f"hyperparameter file {seen.conf_file} not found; pass --conf-file path/to/friq.yml")
    if seen.optimize and seen.storage is not None and seen.storage.startswith("sqlite:///"):
        # SQLite creates the database file, not its folder.
        Path(seen.storage[len("sqlite:///") :]).parent.mkdir(parents=True, exist_ok=True)
    import sb3_friq  # noqa: F401  (registers sb3_friq/CartPolePaper-v0)

    env_kwargs = None
    if seen.env_kwargs:
        from rl_zoo3.utils import StoreDict

        namespace = argparse.Namespace()
        StoreDict(option_strings=["--env-kwargs"], dest="env_kwargs")(argparse.ArgumentParser(), namespace, seen.env_kwargs)
        env_kwargs = namespace.env_kwargs
    # The sampler and converter read the tuned env's spaces (for FRIQ's -optimize and --trial-id); rl_zoo3's own
    # algorithms never build FRIQ's sampler on it (FrozenLake-v1 with --algo ppo has no Box to read).
    tuned_env = seen.env if command == "train" and seen.algo == "friq" and seen.env in gym.envs.registry else None
    if command == "enjoy":
        import rl_zoo3.enjoy  # before register(), so that its ALGOS gets FRIQ too
    wrapper_class = None
    if tuned_env is not None and seen.algo == "friq" and str(seen.conf_file).endswith((".yml", ".yaml")):
        # The file's env_wrapper and env_kwargs may change the spaces the sampler bounds the grid by.
        entry = _yml_entry(seen.conf_file, tuned_env)
        if entry.get("env_wrapper") is not None:
            from rl_zoo3.utils import get_wrapper_class

            wrapper_class = get_wrapper_class(entry)
        env_kwargs = env_kwargs or entry.get("env_kwargs")
    register(tuned_env, env_kwargs, wrapper_class)
    saved_argv = sys.argv
    sys.argv = [f"sb3_friq.zoo {command}", *rest]
    try:
        if command == "train":
            import rl_zoo3.train

            rl_zoo3.train.train()
        else:
            import rl_zoo3.enjoy

            rl_zoo3.enjoy.enjoy()
    finally:
        sys.argv = saved_argv


if __name__ == "__main__":
    main()
