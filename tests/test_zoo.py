"""RL Zoo integration: rl_zoo3's own train/enjoy with FRIQ registered, the hyperparameter file, the sampler."""

from __future__ import annotations

import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import optuna
import pytest

import sb3_friq
from sb3_friq import FRIQ
from sb3_friq.presets import preset
from sb3_friq.zoo import DEFAULT_CONF_FILE, FRIQSampler, main, read_hyperparams, register, with_defaults

ENV_IDS = [
    "CartPole-v1",
    "MountainCar-v0",
    "Acrobot-v1",
    "Pendulum-v1",
    "MountainCarContinuous-v0",
    "sb3_friq/CartPolePaper-v0",
]


def train_args(folder: Path, *extra: str) -> list[str]:
    return [
        "train",
        "--algo",
        "friq",
        "--env",
        "CartPole-v1",
        "-n",
        "300",
        "--seed",
        "0",
        "-f",
        str(folder),
        "--eval-freq",
        "100",
        "--eval-episodes",
        "2",
        "--verbose",
        "0",
        *extra,
    ]


def test_train_writes_evaluations_and_a_model_that_enjoy_loads(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    main(train_args(tmp_path, "-tb", str(tmp_path / "tb")))
    run_dir = tmp_path / "friq" / "CartPole-v1_1"
    evaluations = np.load(run_dir / "evaluations.npz")
    assert list(evaluations["timesteps"]) == [100, 200, 300]
    assert evaluations["results"].shape == (3, 2)
    model = FRIQ.load(run_dir / "CartPole-v1.zip")
    # The settings came from sb3_friq/hyperparams/friq.yml (the wrapper's default --conf-file).
    assert model.num_timesteps == 300
    assert model.averaging_start == 0.1 and model.trace_decay == 0.9 and model.trace_kind == "replacing"
    assert model.gamma == 0.99 and model.policy.n_rules == 1250 and model.policy.q_init == pytest.approx(100.0)
    assert (run_dir / "CartPole-v1" / "config.yml").exists()
    assert any((tmp_path / "tb" / "CartPole-v1").glob("FRIQ_1/events.out.tfevents.*"))
    capsys.readouterr()

    main(["enjoy", "--algo", "friq", "--env", "CartPole-v1", "-f", str(tmp_path), "--no-render", "-n", "600"])
    output = capsys.readouterr().out
    assert f"Loading {run_dir / 'CartPole-v1.zip'}" in output
    assert "Episode Reward" in output


@pytest.mark.slow
def test_optimize_adds_trials_to_one_sqlite_study(tmp_path: Path) -> None:
    command = [
        "train",
        "--algo",
        "friq",
        "--env",
        "MountainCar-v0",
        "-n",
        "400",
        "-optimize",
        "--n-trials",
        "1",
        "--n-evaluations",
        "1",
        "--eval-episodes",
        "1",
        "--no-optim-plots",
        "-f",
        str(tmp_path),
        "--verbose",
        "0",
    ]
    main([*command, "--seed", "0"])
    main([*command, "--seed", "1"])  # a second worker: same storage and study by default
    study = optuna.load_study(study_name="friq_MountainCar-v0", storage=f"sqlite:///{tmp_path / 'friq_optuna.db'}")
    assert len(study.trials) == 2
    assert all(trial.state == optuna.trial.TrialState.COMPLETE for trial in study.trials)
    assert all(-200.0 <= trial.value <= 0.0 for trial in study.trials)

    # --trial-id trains with a stored trial's settings (rl_zoo3 ignores --trial-id 0, so take trial 1).
    storage = f"sqlite:///{tmp_path / 'friq_optuna.db'}"
    main(
        [
            *train_args(tmp_path, "--storage", storage, "--study-name", "friq_MountainCar-v0", "--trial-id", "1"),
            "--env",
            "MountainCar-v0",
        ]
    )
    # (each -optimize run made a log folder too: this run is the third)
    model = FRIQ.load(tmp_path / "friq" / "MountainCar-v0_3" / "MountainCar-v0.zip")
    params = study.trials[1].params
    assert model.gamma == pytest.approx(1 - params["one_minus_gamma"])
    assert model.exploration_initial_eps == pytest.approx(params["exploration_initial_eps"])
    final_eps = min(params["exploration_final_eps"], params["exploration_initial_eps"])
    assert model.exploration_final_eps == pytest.approx(final_eps)
    window = params["neighbourhood"] == "1"  # a window trial has its own cores
    assert model.policy.n_rules == params["window_cores" if window else "cores"] ** 2 * 3
    assert model.policy.neighbourhood == (1 if window else None)
    alpha = model.lr_schedule(0.5)
    assert alpha == pytest.approx(params["alpha"] * (0.5 if params["alpha_schedule"] == "linear" else 1.0))


def test_defaults_are_put_first_so_the_user_wins() -> None:
    args = with_defaults("train", ["--algo", "friq", "--env", "Acrobot-v1", "-optimize", "-f", "somewhere"])
    assert args[: args.index("--algo")] == [
        "--device",
        "cpu",
        "--num-threads",
        "1",
        "--conf-file",
        str(DEFAULT_CONF_FILE),
        "--storage",
        f"sqlite:///{Path('somewhere') / 'friq_optuna.db'}",
        "--study-name",
        "friq_Acrobot-v1",
    ]
    given = [
        "--algo",
        "friq",
        "--conf-file",
        "x.yml",
        "--device",
        "cuda",
        "-optimize",
        "--storage",
        "s.log",
        "--study-name",
        "z",
    ]
    assert with_defaults("train", given) == ["--device", "cpu", "--num-threads", "1", *given]
    assert with_defaults("train", ["--algo", "dqn"]) == ["--algo", "dqn"]
    assert with_defaults("enjoy", ["--algo", "friq"])[-4:] == ["-f", "logs", "--algo", "friq"]
    with pytest.raises(ValueError, match="train"):
        with_defaults("plot", [])
    with pytest.raises(SystemExit):
        main([])


def test_default_conf_file_is_package_data() -> None:
    # Inside the package (so that an installed wheel has it), not in the source tree's benchmarks/.
    assert DEFAULT_CONF_FILE.is_file()
    assert DEFAULT_CONF_FILE.parent.parent == Path(sb3_friq.__file__).resolve().parent


def test_missing_conf_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="not found"):
        main(["train", "--algo", "friq", "--conf-file", str(tmp_path / "none.yml"), "-f", str(tmp_path)])


def test_register_fills_every_rl_zoo3_table() -> None:
    import rl_zoo3
    import rl_zoo3.enjoy
    import rl_zoo3.exp_manager
    import rl_zoo3.hyperparams_opt
    import rl_zoo3.train

    register()
    for module in (rl_zoo3, rl_zoo3.train, rl_zoo3.exp_manager, rl_zoo3.enjoy):
        assert module.ALGOS["friq"] is FRIQ
    assert callable(rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER["friq"])
    assert callable(rl_zoo3.hyperparams_opt.HYPERPARAMS_CONVERTER["friq"])


def test_yml_cartpole_entry_mirrors_the_preset() -> None:
    entry = read_hyperparams(DEFAULT_CONF_FILE, "CartPole-v1")
    expected = preset("CartPole-v1")
    kwargs = entry["kwargs"]
    assert entry["n_timesteps"] == 50_000 and entry["policy"] == "FiveRuleBase"
    assert kwargs == expected == dict(averaging_start=0.1)
    # Both are the package defaults with the earlier mean: the default alpha, so the default traces come with it.
    env = gym.make("CartPole-v1")
    from_yml, from_preset = FRIQ("FiveRuleBase", env, seed=0, **kwargs), FRIQ("FiveRuleBase", env, seed=0, **expected)
    for model in (from_yml, from_preset):
        assert (model.averaging_start, model.trace_decay, model.trace_kind, model.gamma) == (0.1, 0.9, "replacing", 0.99)
        assert model.lr_schedule(1.0) == pytest.approx(0.5) and model.lr_schedule(0.0) == 0.0
    assert [list(c) for c in from_yml.policy.state_cores] == [list(c) for c in from_preset.policy.state_cores]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_every_yml_entry_builds_a_model(env_id: str) -> None:
    entry = read_hyperparams(DEFAULT_CONF_FILE, env_id)
    env = gym.make(env_id, **entry["env_kwargs"])
    if entry["wrapper_class"] is not None:
        env = entry["wrapper_class"](env)
    with warnings.catch_warnings():
        # A shipped entry says nothing doubtful (the acrobot's and the mountain car's lam=2 is within their window).
        warnings.simplefilter("error")
        model = FRIQ(entry["policy"], env, seed=0, **entry["kwargs"])
    assert model.policy.n_rules > 0
    if isinstance(env.action_space, gym.spaces.Box):
        low, high = env.action_space.low[0], env.action_space.high[0]
        assert all(low <= a <= high for a in model.policy.action_cores)


def test_yml_default_entry_for_unlisted_envs() -> None:
    entry = read_hyperparams(DEFAULT_CONF_FILE, "LunarLander-v3")
    assert entry["policy"] == "FiveRuleBase" and entry["kwargs"] == {}


@pytest.mark.parametrize("env_id", ["CartPole-v1", "Acrobot-v1", "Pendulum-v1", None])
def test_sampler_returns_valid_friq_kwargs(env_id: str | None) -> None:
    sampler = FRIQSampler(env_id)
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0), direction="maximize")
    env = gym.make(env_id or "CartPole-v1")
    seen_replay, seen_averaging, seen_window, seen_target = set(), set(), set(), set()
    for _ in range(12):
        trial = study.ask()
        kwargs = sampler(trial, 0, 1, {})
        # The converter turns a study's stored params back into the same arguments (rl_zoo3 --trial-id).
        assert repr(sampler.convert(trial.params)) == repr(kwargs)
        model = FRIQ("FiveRuleBase", env, seed=0, **kwargs)
        assert 0 < model.gamma < 1
        # The sampled schedule overrides the yml's (which has exploration_initial_eps: 0 for several envs): never rising.
        assert "exploration_initial_eps" in kwargs and model.exploration_final_eps <= model.exploration_initial_eps
        window = trial.params["neighbourhood"] == "1"
        seen_window.add(window)
        assert model.policy.neighbourhood == (1 if window else None)
        if window:  # its own cores and lambda, on a grid of at most max_window_rules
            assert model.policy.n_rules <= sampler.max_window_rules
            # One count per state dimension the rules see (with angle_pairs, each pair's angle is one).
            assert [len(c) for c in model.policy.state_cores] == [trial.params["window_cores"]] * model.policy.n_state_dims
            assert model.policy.lam == trial.params["window_lam"]
            assert 1.0 <= model.policy.lam <= env.observation_space.shape[0] + 1
        else:
            assert model.policy.n_rules <= sampler.max_rules
        if env_id is not None and not window:
            assert model.policy.lam == pytest.approx(trial.params["lam_factor"] * (env.observation_space.shape[0] + 1))
        if isinstance(env.action_space, gym.spaces.Box):
            assert len(model.policy.action_cores) == trial.params["action_cores"]
        seen_replay.add(model.replay)
        assert model.n_steps == trial.params.get("n_steps", 1) and (model.replay or model.n_steps == 1)
        seen_averaging.add(model.averaging_start)
        assert model.target_update_interval == (
            None if trial.params["target_update_interval"] == "none" else int(trial.params["target_update_interval"])
        )
        seen_target.add(model.target_update_interval)
        study.tell(trial, 0.0)
    assert seen_replay == {False, True}
    assert None in seen_target and len(seen_target) >= 3
    assert seen_averaging == {None, 0.5, 0.75}
    assert seen_window == {False, True}


def test_sampler_draws_angle_pairs_only_where_the_observations_hold_them() -> None:
    # Pendulum-v1 and Acrobot-v1 unwrapped: some trials learn on the angles, some on the cosines and sines.
    for env_id, pairs in (("Pendulum-v1", [[0, 1]]), ("Acrobot-v1", [[0, 1], [2, 3]])):
        sampler = FRIQSampler(env_id)
        assert sampler.has_angle_pairs
        study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
        seen = set()
        for _ in range(6):
            trial = study.ask()
            kwargs = sampler(trial)
            assert repr(sampler.convert(trial.params)) == repr(kwargs)
            model = FRIQ("FiveRuleBase", env_id, seed=0, **kwargs)
            assert [list(p) for p in model.policy.angle_pairs] == (pairs if trial.params["angle_pairs"] == "auto" else [])
            assert model.policy.n_rules <= max(sampler.max_rules, sampler.max_window_rules)
            seen.add(trial.params["angle_pairs"])
        assert seen == {"none", "auto"}
    # Elsewhere (CartPole-v1, or the yml's CosSinToAngle-wrapped envs) nothing is drawn: earlier studies keep their draws.
    entry = read_hyperparams(DEFAULT_CONF_FILE, "Pendulum-v1")
    for sampler in (FRIQSampler("CartPole-v1"), FRIQSampler("Pendulum-v1", wrapper_class=entry["wrapper_class"])):
        assert not sampler.has_angle_pairs
        trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0)).ask()
        assert "angle_pairs" not in sampler(trial) and "angle_pairs" not in trial.params


def test_sampled_trials_fit_an_n_step_entry() -> None:
    # Pendulum-v1's entry has replay with n_steps: 3 (issue 12, seventh round); rl_zoo3 puts each trial's values over
    # it, and an online trial must not inherit the n-step returns (FRIQ refuses n_steps > 1 without replay).
    entry = read_hyperparams(DEFAULT_CONF_FILE, "Pendulum-v1")
    assert entry["kwargs"]["n_steps"] == 3 and entry["kwargs"]["replay"] is True
    sampler = FRIQSampler("Pendulum-v1", wrapper_class=entry["wrapper_class"])
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=1))
    env = entry["wrapper_class"](gym.make("Pendulum-v1"))
    seen = set()
    for _ in range(16):
        merged = {**entry["kwargs"], **sampler(study.ask())}
        model = FRIQ("FiveRuleBase", env, seed=0, **merged)
        seen.add((model.replay, model.n_steps))
    assert (False, 1) in seen and any(replay and n > 1 for replay, n in seen)


def test_sampler_reaches_the_horizons_of_shortest_path_tasks() -> None:
    # Tasks with -1 per step until a goal (MountainCar-v0, Acrobot-v1) learnt best with gamma 0.999 or 1 (issue 12,
    # sixth round): the sampled discount reaches 0.999 and stays below 1 (the optimistic q_init is 1 / (1 - gamma)).
    sampler = FRIQSampler("MountainCar-v0")
    trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0)).ask()
    sampler(trial)
    distribution = trial.distributions["one_minus_gamma"]
    longest = sampler.convert({**trial.params, "one_minus_gamma": distribution.low, "q_init": "optimistic"})
    assert 0.999 <= longest["gamma"] < 1.0
    assert longest["policy_kwargs"]["q_init"] == pytest.approx(1.0 / distribution.low)


def test_sampled_epsilon_never_rises_over_the_yml_settings() -> None:
    # MountainCar-v0's yml entry sets exploration_initial_eps: 0; rl_zoo3 puts the sampled values over the entry.
    entry = read_hyperparams(DEFAULT_CONF_FILE, "MountainCar-v0")["kwargs"]
    assert entry["exploration_initial_eps"] == 0.0
    sampler = FRIQSampler("MountainCar-v0")
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=3))
    for _ in range(20):
        merged = {**entry, **sampler(study.ask())}
        assert merged["exploration_final_eps"] <= merged["exploration_initial_eps"]
    # A trial stored before the initial epsilon was sampled converts as it ran (the yml's initial epsilon).
    old = {key: value for key, value in study.trials[0].params.items() if key != "exploration_initial_eps"}
    assert "exploration_initial_eps" not in sampler.convert(old)
    # ... and one stored before averaging was sampled, without averaging (as it ran).
    older = {key: value for key, value in old.items() if key != "averaging_start"}
    assert sampler.convert(older)["averaging_start"] is None
    assert sampler.convert({**old, "averaging_start": "0.5"})["averaging_start"] == 0.5
    # ... and one stored before the window was sampled, without it.
    windowless = {key: value for key, value in old.items() if key not in ("neighbourhood", "window_cores", "window_lam")}
    assert "neighbourhood" not in sampler.convert(windowless)["policy_kwargs"]
    # ... and one stored before the target's interval was sampled, without a target rule base: the yml entry's
    # interval (MountainCar-v0: 500) does not reach a trial that did not draw one.
    assert read_hyperparams(DEFAULT_CONF_FILE, "MountainCar-v0")["kwargs"]["target_update_interval"] == 500
    targetless = {key: value for key, value in old.items() if key != "target_update_interval"}
    assert {**entry, **sampler.convert(targetless)}["target_update_interval"] is None
    assert {**entry, **sampler.convert({**old, "target_update_interval": "1000"})}["target_update_interval"] == 1000


def test_sampler_reaches_the_window_entries_of_the_yml() -> None:
    # friq.yml's Acrobot-v1 (13^4 x 3 rules, lam 2 within neighbourhood=1; issue 12, twelfth round) and MountainCar-v0
    # (25 x 25 x 3) lie inside the space of window trials: a study can find them.
    acrobot = FRIQSampler("Acrobot-v1", wrapper_class=read_hyperparams(DEFAULT_CONF_FILE, "Acrobot-v1")["wrapper_class"])
    assert acrobot.max_window_cores() == 16  # 16^4 * 3 = 196,608 rules; 17^4 * 3 > 200,000
    assert FRIQSampler("MountainCar-v0").max_window_cores() == 25
    assert FRIQSampler("Acrobot-v1").max_window_cores() == 6  # the raw 6-D observation: 6^6 * 3 = 139,968
    assert FRIQSampler("Acrobot-v1", max_window_rules=1000).max_window_cores() == 2  # 3^6 * 3 > 1000; 2 at least
    trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0)).ask()
    acrobot(trial)
    params = {**trial.params, "neighbourhood": "1", "window_cores": 13, "window_lam": 2.0}
    assert acrobot.convert(params)["policy_kwargs"] | dict(q_init=0.0) == dict(
        state_cores=13, q_init=0.0, lam=2.0, scaling=["ruspini"] * 4 + [float(params["action_factor"])], neighbourhood=1
    )
    with pytest.raises(ValueError, match="max_window_rules must be >= 2"):
        FRIQSampler(max_window_rules=1)


def test_sampler_caps_the_grid() -> None:
    assert FRIQSampler("CartPole-v1").max_cores() == 10  # 10^4 * 2 = 20,000 rules
    assert FRIQSampler("Acrobot-v1").max_cores() == 4  # 4^6 * 3 = 12,288 rules; 5^6 * 3 > 20,000
    assert FRIQSampler("Acrobot-v1", max_rules=46_875).max_cores() == 5
    assert FRIQSampler("Pendulum-v1").max_cores() == 9  # 9^3 * 21 action cores; 10^3 * 21 > 20,000
    # friq.yml's Pendulum-v1 grid (14 x 14 after CosSinToAngle, found by a study in issue 12's eighteenth round; 13
    # angle cores before it) lies inside the full-grid space: up to 15^2 * 21 rules.
    pendulum = read_hyperparams(DEFAULT_CONF_FILE, "Pendulum-v1")
    angle = FRIQSampler("Pendulum-v1", wrapper_class=pendulum["wrapper_class"])
    assert angle.max_cores() == 15 and FRIQSampler("MountainCar-v0").max_cores() == 15
    assert 13 < pendulum["kwargs"]["policy_kwargs"]["state_cores"] <= angle.max_cores()
    with pytest.raises(ValueError, match="max_rules"):
        FRIQSampler(max_rules=1)


def test_sampler_sees_the_yml_env_wrapper() -> None:
    wrapper = read_hyperparams(DEFAULT_CONF_FILE, "Acrobot-v1")["wrapper_class"]
    sampler = FRIQSampler("Acrobot-v1", wrapper_class=wrapper)
    assert sampler.n_state_dims == 4
    trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=1)).ask()
    model = FRIQ("FiveRuleBase", wrapper(gym.make("Acrobot-v1")), **sampler(trial))
    cores = trial.params["window_cores" if trial.params["neighbourhood"] == "1" else "cores"]
    assert model.policy.n_rules == cores**4 * 3


def test_cos_sin_to_angle() -> None:
    from sb3_friq.wrappers import CosSinToAngle

    env = gym.make("Acrobot-v1")
    wrapped = CosSinToAngle(env, pairs=[[0, 1], [2, 3]])
    raw, _ = env.reset(seed=3)
    obs, _ = wrapped.reset(seed=3)
    assert wrapped.observation_space.shape == (4,)
    assert obs[0] == pytest.approx(np.arctan2(raw[1], raw[0])) and obs[1] == pytest.approx(np.arctan2(raw[3], raw[2]))
    assert obs[2:] == pytest.approx(raw[4:])
    for _ in range(50):
        obs, *_ = wrapped.step(wrapped.action_space.sample())
        assert wrapped.observation_space.contains(obs)
    with pytest.raises(ValueError, match="pairs"):
        CosSinToAngle(env, pairs=[[0, 0]])
    with pytest.raises(ValueError, match="pairs"):
        CosSinToAngle(env, pairs=[[0, 9]])


def test_rl_zoo3_algorithms_on_other_spaces_never_build_friqs_sampler_on_them(monkeypatch, tmp_path) -> None:
    # FrozenLake-v1 has a Discrete observation space: FRIQ's sampler cannot read it, and --algo ppo does not need it.
    import rl_zoo3.train

    calls = []
    monkeypatch.setattr(rl_zoo3.train, "train", lambda: calls.append(True))
    main(["train", "--algo", "ppo", "--env", "FrozenLake-v1", "-f", str(tmp_path)])
    assert calls == [True]
    with pytest.raises(ValueError, match="flat Box observation space"):  # FRIQ itself on it: the sampler names why
        main(["train", "--algo", "friq", "--env", "FrozenLake-v1", "-f", str(tmp_path)])
