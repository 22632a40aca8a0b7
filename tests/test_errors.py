"""Bad input gets a clear error that names the problem, and nothing is half-built or half-written."""

import warnings
import zipfile

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecFrameStack
from stable_baselines3.dqn.policies import DQNPolicy

from sb3_friq import FRIQ, FiveRuleBase
from tests.envs import GridWorld, ScriptedEnv


class SpaceEnv(gym.Env):
    def __init__(self, observation_space, action_space):
        self.observation_space, self.action_space = observation_space, action_space

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, False, False, {}


BOX2 = spaces.Box(-1.0, 1.0, shape=(2,))


@pytest.mark.parametrize(
    "observation_space, match",
    [
        (spaces.Dict({"a": BOX2}), "Box observation space"),
        (spaces.Discrete(3), "Box observation space"),
        # The space as given, not as SB3's image wrapping would transpose it (3, 8, 8).
        (spaces.Box(0, 255, shape=(8, 8, 3), dtype=np.uint8), r"flat.*\(8, 8, 3\)"),
    ],
)
def test_unsupported_observation_spaces(observation_space, match):
    with pytest.raises(ValueError, match=match):
        FRIQ("FiveRuleBase", SpaceEnv(observation_space, spaces.Discrete(2)))


@pytest.mark.parametrize(
    "action_space, match",
    [
        (spaces.MultiDiscrete([2, 2]), "Discrete and 1-D Box"),
        (spaces.MultiBinary(2), "Discrete and 1-D Box"),
        (spaces.Box(-1.0, 1.0, shape=(2,)), r"shape \(1,\)"),
        (spaces.Discrete(1), "at least 2"),
        # An integer Box would round the stored action cores (-1.6 ... 1.6 to -1, 0, 1) and credit the wrong ones.
        (spaces.Box(-2, 2, shape=(1,), dtype=np.int64), "floating-point Box action space.*int64.*Discrete"),
        # FRIQ's ValueError, not SB3's AssertionError (which python -O removes).
        (spaces.Box(-np.inf, np.inf, shape=(1,)), "finite bounds on a Box action space"),
    ],
)
def test_unsupported_action_spaces(action_space, match):
    with pytest.raises(ValueError, match=match):
        FRIQ("FiveRuleBase", SpaceEnv(BOX2, action_space), policy_kwargs=dict(state_cores=3))


def test_what_is_no_env_gets_sb3s_error():
    with pytest.raises(ValueError, match="not a Gymnasium environment"):
        FRIQ("FiveRuleBase", 3)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(state_cores=[[0.0, 1.0], [1.0, 0.5]]), "strictly increasing"),
        (dict(state_cores=[[0.0, 1.0], [0.5, 0.5, 1.0]]), "strictly increasing"),
        (dict(state_cores=[[0.0, 1.0], [0.0, float("nan")]]), "finite"),
        (dict(state_cores=[[0.0, 1.0], [0.0, float("inf")]]), "finite"),
        (dict(state_cores=[[0.0, 1.0], [0.5]]), "at least 2"),
        (dict(state_cores=[[0.0, 1.0]]), "one sequence of cores per observation dimension"),
        (dict(state_cores=1), "at least 2"),
        (dict(state_cores=3, scaling=["ruspini", "ruspini", 0.0]), "> 0"),
        (dict(state_cores=3, scaling=["ruspini", "ruspini", float("nan")]), "> 0"),
        (dict(state_cores=3, scaling=["ruspini", "ruspini"]), "one entry per antecedent"),
        (dict(state_cores=3, scaling=["ruspini", {"points": [1.0, 0.0], "values": [1, 1]}, "ruspini"]), "strictly increasing"),
        (dict(state_cores=3, scaling="steep"), "unknown scaling"),
        (dict(state_cores=3, lam=0.0), "lam"),
        (dict(state_cores=3, lam=-2.0), "lam"),
        (dict(state_cores=3, q_init=float("nan")), "q_init"),
        (dict(rules={"points": [[0.0, 0.0]], "q": [1.0]}), r"shape \[R >= 1, 3\]"),
        (dict(rules={"points": [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]}), "duplicated"),
        (dict(rules={"points": [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], "q": [1.0]}), "one consequent per rule"),
        (dict(state_cores=3, action_cores=[0.0, 1.0, 2.0]), "exactly 2 action cores"),
    ],
)
def test_bad_rule_base_settings(kwargs, match):
    with pytest.raises(ValueError, match=match):
        FiveRuleBase(BOX2, spaces.Discrete(2), **kwargs)


def test_box_action_cores_outside_bounds():
    with pytest.raises(ValueError, match="within the action bounds"):
        FiveRuleBase(BOX2, spaces.Box(-1.0, 1.0, shape=(1,)), state_cores=3, action_cores=[-2.0, 0.0])


def test_unbounded_observations_need_cores():
    with pytest.raises(ValueError, match="no finite bounds"):
        FiveRuleBase(spaces.Box(-np.inf, np.inf, shape=(2,)), spaces.Discrete(2))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(learning_rate=-0.1), r"learning_rate \(alpha\) must be in \[0, 1\]"),
        (dict(learning_rate=1.5), r"learning_rate \(alpha\) must be in \[0, 1\]"),
        (dict(seed=-1), r"seed must be None or an integer between 0 and 2\*\*32 - 1"),
        (dict(seed=2**32), r"seed must be None or an integer between 0 and 2\*\*32 - 1"),
        (dict(gamma=1.01), r"gamma must be in \[0, 1\]"),
        (dict(gamma=-0.1), r"gamma must be in \[0, 1\]"),
        (dict(exploration_initial_eps=2.0), "exploration_initial_eps"),
        (dict(exploration_final_eps=-0.5), "exploration_final_eps"),
        (dict(exploration_fraction=1.5), "exploration_fraction"),
        (dict(batch_size=0), "batch_size"),
    ],
)
def test_hyperparameters_out_of_range(kwargs, match):
    with pytest.raises(ValueError, match=match):
        FRIQ("FiveRuleBase", GridWorld(3), **kwargs)


def test_nan_observation_names_the_dimension_and_updates_nothing():
    observations = np.array([[0.25, 0.5], [0.5, 0.25], [0.75, float("nan")]])
    env = ScriptedEnv(observations, rewards=[1.0, 1.0, 1.0])
    model = FRIQ("FiveRuleBase", env, policy_kwargs=dict(state_cores=[[0.0, 1.0], [0.0, 1.0]]), seed=0)
    with pytest.raises(ValueError, match=r"NaN or inf in dimension\(s\) \[1\]"):
        model.learn(10)
    # The first transition was learnt; the one into the NaN observation changed no rule.
    q_after_first = model.policy.rule_q.clone()
    assert model._n_updates == 1
    with pytest.raises(ValueError, match="NaN or inf"):
        model.policy.q_values(th.tensor([[float("inf"), 0.0]]))
    assert th.equal(model.policy.rule_q, q_after_first)


@pytest.fixture
def saved(tmp_path):
    model = FRIQ("FiveRuleBase", GridWorld(3), policy_kwargs=dict(state_cores=3), seed=0)
    model.learn(30)
    path = tmp_path / "model.zip"
    model.save(path)
    return model, path


def test_load_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no FRIQ model file"):
        FRIQ.load(tmp_path / "absent")


def test_load_not_a_zip(tmp_path):
    path = tmp_path / "notes.zip"
    path.write_text("hello")
    with pytest.raises(ValueError, match="not a zip archive"):
        FRIQ.load(path)


def test_load_truncated(saved, tmp_path):
    _, path = saved
    truncated = tmp_path / "truncated.zip"
    truncated.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(ValueError, match="truncated or damaged"):
        FRIQ.load(truncated)
    # Cut near the end instead: the zip directory survives but the data does not add up.
    cut = tmp_path / "cut.zip"
    data = bytearray(path.read_bytes())
    data[len(data) // 3] ^= 0xFF  # one damaged byte inside a member
    cut.write_bytes(bytes(data))
    with pytest.raises(ValueError, match=r"damaged|unreadable"):
        FRIQ.load(cut)


def test_load_zip_that_is_not_a_model(tmp_path):
    path = tmp_path / "other.zip"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("readme.txt", "hi")
    with pytest.raises(ValueError, match="not an SB3 model"):
        FRIQ.load(path)


def test_load_model_of_another_algorithm(tmp_path):
    DQN("MlpPolicy", "CartPole-v1", learning_starts=0).save(tmp_path / "dqn.zip")
    with pytest.raises(ValueError, match="another algorithm"):
        FRIQ.load(tmp_path / "dqn.zip")


def test_load_with_mismatched_env(saved):
    _, path = saved
    with pytest.raises(ValueError, match="Observation spaces do not match"):
        FRIQ.load(path, env=gym.make("CartPole-v1"))


def test_failed_save_keeps_the_earlier_file(saved, monkeypatch):
    model, path = saved
    before = path.read_bytes()

    def broken_state_dict(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(model.policy, "state_dict", broken_state_dict)
    with pytest.raises(RuntimeError, match="disk full"):
        model.save(path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in path.parent.iterdir()) == ["model.zip"]  # no temporary left behind
    monkeypatch.undo()
    assert FRIQ.load(path).policy.n_rules == model.policy.n_rules


def test_learning_rate_schedule_out_of_range_updates_nothing():
    model = FRIQ("FiveRuleBase", GridWorld(3), learning_rate=lambda progress: 1.5, policy_kwargs=dict(state_cores=3))
    q_before = model.policy.rule_q.clone()
    with pytest.raises(ValueError, match=r"alpha = 1.5, outside \[0, 1\]"):
        model.learn(5)
    assert th.equal(model.policy.rule_q, q_before)


def test_doubtful_lambda_warns():
    with pytest.warns(UserWarning, match="well below the number of antecedents"):
        FiveRuleBase(BOX2, spaces.Discrete(2), state_cores=3, lam=1.0)


def test_low_lambda_within_a_neighbourhood_does_not_warn_until_the_window_is_lost():
    # Within a window only its rules weigh in, so a small lam only smooths there; once the rule base stops being a full
    # grid every rule weighs in, and the window-lost warning says that the small lam now reaches every rule.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        policy = FiveRuleBase(BOX2, spaces.Discrete(2), state_cores=3, lam=1.0, neighbourhood=1)
    with pytest.warns(UserWarning, match=r"exact FIVE\), and with lam=1.0 \(below 3 / 2\) Shepard interpolation then lets"):
        policy.remove_rules([0])
    with pytest.warns(UserWarning) as caught:
        FiveRuleBase(BOX2, spaces.Discrete(2), state_cores=3, neighbourhood=1).remove_rules([0])
    assert "lam=" not in str(caught[0].message)


def test_low_lambda_over_the_nearest_rules_does_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        FiveRuleBase(BOX2, spaces.Discrete(2), state_cores=3, lam=1.0, nearest_rules=4)


@pytest.mark.parametrize("value", [0, -3, True, 2.5, "4"])
def test_bad_nearest_rules_are_refused(value):
    with pytest.raises(ValueError, match="nearest_rules must be None or an integer >= 1"):
        FiveRuleBase(BOX2, spaces.Discrete(2), state_cores=3, nearest_rules=value)


def test_takagi_sugeno_takes_no_nearest_rules():
    with pytest.raises(ValueError, match="TakagiSugenoRuleBase takes no nearest_rules"):
        FRIQ("TakagiSugenoRuleBase", GridWorld(size=3), policy_kwargs=dict(state_cores=3, nearest_rules=4))


def test_the_window_lost_warning_names_nearest_rules():
    with pytest.warns(UserWarning, match="build the rule base with nearest_rules=k"):
        FiveRuleBase(BOX2, spaces.Discrete(2), state_cores=3, neighbourhood=1).remove_rules([0])


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(gamma=np.float32(0.99)),
        dict(learning_rate=np.float64(0.5)),
        dict(batch_size=np.int64(32), replay=np.bool_(True)),
        dict(learning_starts=np.int32(5), buffer_size=np.int64(1000), train_freq=np.int64(2), gradient_steps=np.int64(2)),
        dict(exploration_fraction=np.float32(0.2), exploration_initial_eps=np.float16(1), exploration_final_eps=np.float64(0)),
        dict(buffer_size=1e5),  # YAML's 1e5 is a float
        dict(seed=np.int64(3)),  # SB3 (and DQN) refuse a NumPy seed
        dict(policy_kwargs=dict(state_cores=np.int64(3), q_init=np.float32(20), lam=np.float32(3))),
    ],
)
def test_numpy_scalars_are_accepted_as_python_numbers(kwargs, tmp_path):
    model = FRIQ("FiveRuleBase", GridWorld(3), **kwargs)
    for name, value in kwargs.items():
        if name == "train_freq":
            assert model.train_freq.frequency == value and type(model.train_freq.frequency) is int
        elif name != "policy_kwargs":
            stored = model.lr_schedule(1.0) if name == "learning_rate" else getattr(model, name)
            assert stored == value and type(stored) in (int, float, bool)
    model.learn(20)
    model.save(tmp_path / "model")
    assert FRIQ.load(tmp_path / "model").gamma == model.gamma


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(batch_size=32.5), "batch_size must be an integer >= 1"),
        (dict(batch_size=True), "batch_size must be an integer >= 1"),
        (dict(gamma=np.float32("nan")), r"gamma must be in \[0, 1\]"),
        (dict(gamma=True), r"gamma must be in \[0, 1\]"),
        (dict(learning_starts=-1), "learning_starts must be an integer >= 0"),
        (dict(train_freq=(4, "steps")), "train_freq must be"),
        (dict(train_freq=0), "train_freq must be an integer >= 1"),
        (dict(gradient_steps=-2), "gradient_steps must be"),
        (dict(replay="yes"), "replay must be True or False"),
        (dict(core_quantiles=(0.5, 0.1)), "core_quantiles"),
        (dict(qdiff_pos_boundary=-5.0, qdiff_neg_boundary=1.0), "qdiff_neg_boundary <= qdiff_pos_boundary"),
    ],
)
def test_more_hyperparameters_out_of_range(kwargs, match):
    with pytest.raises(ValueError, match=match):
        FRIQ("FiveRuleBase", GridWorld(3), **kwargs)


@pytest.mark.parametrize(
    "observation_space, action_space, kwargs, match",
    [
        (BOX2, spaces.Box(1.0, 1.0, shape=(1,)), dict(state_cores=3), "low < high on a Box action space"),
        (spaces.Box(-1.0, 1.0, shape=(0,)), spaces.Discrete(2), {}, "at least one observation dimension"),
        (spaces.Box(np.array([0.0, 1.0]), np.array([1.0, 1.0]), dtype=np.float64), spaces.Discrete(2), {}, "zero-width"),
        (spaces.Box(-1e29, 1e29, shape=(2,)), spaces.Discrete(2), {}, r"bounds at or beyond \+-1e\+10 count as unbounded"),
        (BOX2, spaces.Discrete(2), dict(state_cores=True), "not bools"),
        (BOX2, spaces.Discrete(2), dict(state_cores=[True, 3]), "not bools"),
        (BOX2, spaces.Discrete(2), dict(state_cores=[[0.0, 1.0], True]), "not bools"),
        (BOX2, spaces.Discrete(2), dict(state_cores=[[0.0, 1.0], 7.5]), "must be a sequence of numbers"),
        (BOX2, spaces.Discrete(2), dict(state_cores=3, q_init=1e308), r"q_init must be a finite number within \+-1e\+100"),
    ],
)
def test_degenerate_spaces_and_settings_are_named(observation_space, action_space, kwargs, match):
    with pytest.raises(ValueError, match=match):
        FiveRuleBase(observation_space, action_space, **kwargs)


def test_huge_finite_bounds_get_cores_from_data():
    # Bounds of +-1e29 stand for "unbounded": spread evenly, every observation would fall into the middle cell.
    env = SpaceEnv(spaces.Box(-1e29, 1e29, shape=(2,)), spaces.Discrete(2))
    env.observation_space.seed(0)
    env.step = lambda action: (np.random.default_rng().uniform(-1, 1, 2).astype(np.float32), 0.0, False, False, {})
    model = FRIQ("FiveRuleBase", env, core_samples=200, seed=0)
    cores = np.asarray(model.policy.state_cores)
    # 25 cores per dimension: the 1,250-rule default budget over 2 state dimensions and 2 actions (default_core_count).
    assert np.abs(cores).max() <= 1.0 + 1e-6 and cores.shape == (2, 25)


def test_zero_width_bounds_are_named_when_cores_come_from_data():
    space = spaces.Box(np.array([-np.inf, 2.0]), np.array([np.inf, 2.0]), dtype=np.float64)
    with pytest.raises(ValueError, match=r"dimension\(s\) \[1\] have zero-width bounds"):
        FRIQ("FiveRuleBase", SpaceEnv(space, spaces.Discrete(2)))


def test_stochastic_predict_refuses_a_wrong_observation_size():
    model = FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=dict(state_cores=3), seed=0)
    model.exploration_rate = 0.5
    for shape in [(8,), (3,), (2, 8)]:
        with pytest.raises(ValueError, match="Unexpected observation shape"):
            model.predict(np.zeros(shape, dtype=np.float32))
    assert model.predict(np.zeros((3, 4), dtype=np.float32))[0].shape == (3,)
    assert np.ndim(model.predict(np.zeros(4, dtype=np.float32))[0]) == 0


def test_stochastic_predict_answers_as_the_deterministic_path_does():
    # Whatever the coin flips: a NaN is always refused, a dict gets SB3's message, one observation gives a 0-d array.
    model = FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=dict(state_cores=3), seed=0)
    model.exploration_rate = 0.9
    for _ in range(20):
        with pytest.raises(ValueError, match="NaN or inf"):
            model.predict(np.array([np.nan, 0.0, 0.0, 0.0], dtype=np.float32))
    with pytest.raises(AssertionError, match="observation provided is a dict"):
        model.predict({"obs": np.zeros(4, dtype=np.float32)})
    single = [model.predict(np.zeros(4, dtype=np.float32))[0] for _ in range(20)]
    assert all(isinstance(a, np.ndarray) and a.shape == () and a.dtype == np.int64 for a in single)
    assert {int(a) for a in single} == {0, 1}  # exploration did act
    box = FRIQ("FiveRuleBase", "Pendulum-v1", policy_kwargs=dict(state_cores=3), seed=0)
    box.exploration_rate = 0.9
    greedy = box.predict(np.zeros((6, 3), dtype=np.float32), deterministic=True)[0]
    actions = [box.predict(np.zeros((6, 3), dtype=np.float32))[0] for _ in range(5)]
    assert all(a.shape == greedy.shape == (6, 1) and a.dtype == greedy.dtype == np.float32 for a in actions)
    assert set(np.concatenate(actions).ravel().tolist()) <= set(np.float32(box.policy.action_cores).tolist())
    assert any(not np.array_equal(a, greedy) for a in actions)
    assert box.predict(np.zeros(3, dtype=np.float32))[0].shape == (1,)


def test_a_full_grid_too_large_to_build_is_refused_before_it_is_allocated():
    # 12 dimensions (a frame stack of CartPole-v1) at 5 cores: 5^12 x 2 = 488 million rules.
    with pytest.raises(ValueError, match=r"488,281,250 rules, more than the 10,000,000"):
        FiveRuleBase(spaces.Box(-1.0, 1.0, shape=(12,)), spaces.Discrete(2))
    with pytest.raises(ValueError, match="488,281,250 rules"):
        FiveRuleBase(spaces.Box(-1.0, 1.0, shape=(12,)), spaces.Discrete(2), state_cores=5)
    # Construction starts from the corners (2^12 x 2 rules): that builds.
    assert FiveRuleBase(spaces.Box(-1.0, 1.0, shape=(12,)), spaces.Discrete(2), state_cores=3, construct=True).n_rules == 2**13


def test_many_state_dimensions_get_fewer_derived_cores_with_a_warning():
    env = VecFrameStack(make_vec_env("CartPole-v1", n_envs=1, seed=0), 3)  # 12 dimensions
    with pytest.warns(UserWarning, match=r"12 state dimensions: a full grid of 5 cores per dimension would have 488,281,250"):
        model = FRIQ("FiveRuleBase", env, seed=0)
    assert [len(cores) for cores in model.policy.state_cores] == [2] * 12 and model.policy.n_rules == 2**12 * 2
    with pytest.raises(ValueError, match="488,281,250 rules"):
        FRIQ("FiveRuleBase", env, seed=0, policy_kwargs=dict(state_cores=5))


def test_another_algorithms_policy_class_is_refused_by_name():
    with pytest.raises(ValueError, match=r"FRIQ's policy is a rule base.*got DQNPolicy"):
        FRIQ(DQNPolicy, "CartPole-v1")


def test_a_learning_rate_of_zero_freezes_the_rule_base_with_a_warning():
    with pytest.warns(UserWarning, match="learning_rate=0: learn"):
        model = FRIQ("FiveRuleBase", "CartPole-v1", learning_rate=0.0, policy_kwargs=dict(state_cores=3), seed=0)
    before = model.policy.rule_q.clone()
    model.learn(300)
    assert th.equal(model.policy.rule_q, before) and model.num_timesteps == 300


def test_remove_rules_refuses_fractional_indices():
    policy = FiveRuleBase(BOX2, spaces.Discrete(2), state_cores=3)
    q = policy.rule_q.clone()
    for bad in ([1.7], [np.nan], ["1"]):
        with pytest.raises(ValueError, match="integer rule indices"):
            policy.remove_rules(bad)
    assert policy.n_rules == 18 and th.equal(policy.rule_q, q)
    policy.remove_rules([1.0])  # an integral float is an index
    assert policy.n_rules == 17


@pytest.mark.parametrize(
    "action, match",
    [(-1, "one of the Discrete actions 0..1"), (0.7, "one of the Discrete actions"), (2, "Discrete actions"), ("0", "number")],
)
def test_explain_refuses_actions_that_are_not_actions(action, match):
    policy = FiveRuleBase(BOX2, spaces.Discrete(2), state_cores=3)
    with pytest.raises(ValueError, match=match):
        policy.explain([0.0, 0.0], action=action)


def test_explain_takes_exactly_one_observation_of_the_right_size():
    policy = FiveRuleBase(BOX2, spaces.Discrete(2), state_cores=3)
    for obs in ([0.0, 0.0, 0.0, 0.0], [[0.0, 0.0], [0.0, 0.0]], [0.0], [0.0, np.nan]):
        with pytest.raises(ValueError):
            policy.explain(obs, action=1)
    box = FiveRuleBase(BOX2, spaces.Box(-1.0, 1.0, shape=(1,)), state_cores=3, action_cores=[-1.0, 0.0, 1.0])
    for action in (1.5, np.inf):
        with pytest.raises(ValueError, match="within the action bounds"):
            box.explain([0.0, 0.0], action=action)
    assert [row["rule"] for row in box.explain([0.0, 0.0], action=0.0)] == [14]
