"""Rule bases on angles instead of (cos, sin) pairs: sb3_friq.angles, FiveRuleBase(angle_pairs=...), FRIQ's "auto"."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env

from sb3_friq import FRIQ
from sb3_friq.angles import (
    angle_observations,
    angle_space,
    check_angle_pairs,
    detect_angle_pairs,
    doubtful_angle_pairs,
    observation_angles,
    recorded_states,
)
from sb3_friq.callbacks import RuleBaseSliceCallback
from sb3_friq.policies import FiveRuleBase
from sb3_friq.reduction import path_prototypes
from sb3_friq.wrappers import CosSinToAngle

ACROBOT_PAIRS = [[0, 1], [2, 3]]


def _unit_observations(rng: np.random.Generator, n: int, pairs: list[list[int]], n_dims: int) -> np.ndarray:
    """float32 observations with a cosine and a sine at each pair, other dimensions uniform in [-5, 5]."""
    observations = rng.uniform(-5, 5, (n, n_dims))
    for c, s in pairs:
        angle = rng.uniform(-np.pi, np.pi, n)
        observations[:, c], observations[:, s] = np.cos(angle), np.sin(angle)
    return observations.astype(np.float32)


def test_angles_are_atan2_of_each_pair_in_the_observations_precision() -> None:
    observations = _unit_observations(np.random.default_rng(0), 2_000, ACROBOT_PAIRS, 6)
    states = observation_angles(observations, check_angle_pairs(ACROBOT_PAIRS, 6))
    assert states.shape == (2_000, 4) and states.dtype == np.float32
    # Element by element, as CosSinToAngle computed them before it shared this function: the same bits.
    for row, state in zip(observations[:50], states[:50]):
        expected = [np.arctan2(row[1], row[0]), np.arctan2(row[3], row[2]), row[4], row[5]]
        assert np.array_equal(np.array(expected, dtype=np.float32).view(np.uint32), state.view(np.uint32))
    back = angle_observations(states, check_angle_pairs(ACROBOT_PAIRS, 6))
    assert np.allclose(back, observations, atol=1e-6)
    assert observation_angles(np.array([[1, 0, 3]]), ((0, 1),)).dtype == np.float64  # integers: float64 angles
    # Recorded (float64) observations give the float32 angles the engine computes from the env's float32 observations.
    recorded = recorded_states(observations.astype(np.float64), check_angle_pairs(ACROBOT_PAIRS, 6), np.float32)
    assert recorded.dtype == np.float64 and np.array_equal(recorded, states.astype(np.float64))
    assert np.array_equal(angle_observations(states, ()), states)  # no pairs: the states are the observations
    assert np.array_equal(recorded_states(back, (), np.float32), back)


@pytest.mark.parametrize(
    "pairs, match",
    [
        ([[0, 0]], "distinct"),
        ([[0, 9]], "below 6"),
        ([[0]], "distinct"),
        ([[0.0, 1]], "distinct"),
        ("auto", "auto"),
        (3, "list"),
    ],
)
def test_bad_pairs_are_refused(pairs, match) -> None:
    with pytest.raises(ValueError, match=match):
        check_angle_pairs(pairs, 6)


def test_angle_space_bounds_the_angles_by_pi() -> None:
    space = gym.make("Acrobot-v1").observation_space
    angles = angle_space(space, check_angle_pairs(ACROBOT_PAIRS, 6))
    assert angles.low.tolist() == pytest.approx([-np.pi, -np.pi, -4 * np.pi, -9 * np.pi])
    assert angles == CosSinToAngle(gym.make("Acrobot-v1"), ACROBOT_PAIRS).observation_space


@pytest.mark.parametrize("env_id, expected", [("Pendulum-v1", [[0, 1]]), ("Acrobot-v1", ACROBOT_PAIRS), ("CartPole-v1", [])])
def test_detection_finds_the_pairs_of_the_classic_control_tasks(env_id, expected) -> None:
    env = gym.make(env_id)
    env.action_space.seed(0)
    observations = [env.reset(seed=0)[0]]
    for _ in range(300):
        observation, _, terminated, truncated, _ = env.step(env.action_space.sample())
        observations.append(env.reset()[0] if terminated or truncated else observation)
    assert detect_angle_pairs(env.observation_space, np.array(observations)) == expected


def test_detection_needs_unit_bounds_and_the_unit_circle() -> None:
    rng = np.random.default_rng(1)
    space = gym.spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)
    on_circle = _unit_observations(rng, 500, [[1, 2]], 3)
    on_circle[:, 0] = rng.uniform(-1, 1, 500)
    assert detect_angle_pairs(space, on_circle) == [[1, 2]]  # dimension 0 pairs with neither neighbour
    off_circle = on_circle.copy()
    off_circle[7, 1:] *= 0.99  # one observation 2 % inside the circle
    assert detect_angle_pairs(space, off_circle) == []
    wide = gym.spaces.Box(np.array([-1, -1, -2], np.float32), np.array([1, 1, 2], np.float32))
    assert detect_angle_pairs(wide, on_circle) == []  # [1, 2] is on the circle, but dimension 2 is not bounded by 1


def _pendulum_pair(rng: np.random.Generator) -> tuple[FiveRuleBase, FiveRuleBase]:
    """The same rules on Pendulum-v1's angle: once through angle_pairs, once on CosSinToAngle's space."""
    env = gym.make("Pendulum-v1")
    on_pairs = FiveRuleBase(env.observation_space, env.action_space, state_cores=5, angle_pairs=[[0, 1]])
    wrapped = CosSinToAngle(env, [[0, 1]])
    on_angles = FiveRuleBase(wrapped.observation_space, wrapped.action_space, state_cores=5)
    q = th.as_tensor(rng.normal(size=on_pairs.n_rules))
    on_pairs.set_rules(on_pairs.rule_points.clone(), q)
    on_angles.set_rules(on_angles.rule_points.clone(), q)
    return on_pairs, on_angles


def test_a_rule_base_on_pairs_answers_as_on_the_wrapped_angles() -> None:
    rng = np.random.default_rng(2)
    on_pairs, on_angles = _pendulum_pair(rng)
    assert on_pairs.n_state_dims == 2 and on_pairs.n_observation_dims == 3 and on_pairs.n_rules == 5 * 5 * 11
    assert on_pairs.state_cores == on_angles.state_cores
    observations = _unit_observations(rng, 200, [[0, 1]], 3)
    observations[:5, :2] = [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [np.cos(0.5), np.sin(0.5)]]  # hits too
    angles = observation_angles(observations, ((0, 1),))
    assert th.equal(on_pairs.q_values(observations), on_angles.q_values(angles))
    assert np.array_equal(on_pairs.predict(observations)[0], on_angles.predict(angles)[0])
    assert on_pairs.explain(observations[4], 0.0) == on_angles.explain(angles[4], 0.0)
    assert np.array_equal(on_pairs.observation_states(observations), on_angles.observation_states(angles))
    with pytest.raises(ValueError, match=r"shape \[3\]"):
        on_pairs.q_values(angles)  # the rules' states are not the env's observations
    with pytest.raises(ValueError, match=r"dimension\(s\) \[1\]"):
        on_pairs.q_values(np.array([1.0, np.nan, 0.0]))  # NaN named in the observation's dimensions


def test_infinite_cosines_are_refused_on_every_path() -> None:
    on_pairs, _ = _pendulum_pair(np.random.default_rng(3))
    for observation in (np.array([np.inf, 0.0, 0.0], np.float32), np.array([[0.0, -np.inf, 1.0]])):
        with pytest.raises(ValueError, match="NaN or inf"):
            on_pairs.engine.plan_of(observation)  # the fused path too: atan2 of an inf is finite
        with pytest.raises(ValueError, match="NaN or inf"):
            on_pairs.q_values(observation)


def test_pairs_under_vecnormalize_are_refused() -> None:
    from stable_baselines3.common.vec_env import VecNormalize

    env = VecNormalize(make_vec_env("Pendulum-v1", seed=0))
    for pairs in ([[0, 1]], "auto"):
        with pytest.raises(ValueError, match="VecNormalize"):
            FRIQ("FiveRuleBase", env, policy_kwargs=dict(angle_pairs=pairs))
    # set_env is no way round it, and refuses before anything changes.
    model = FRIQ("FiveRuleBase", make_vec_env("Pendulum-v1", seed=0), seed=0, policy_kwargs=dict(angle_pairs="auto"))
    before = model.get_env()
    with pytest.raises(ValueError, match="VecNormalize"):
        model.set_env(env)
    assert model.get_env() is before
    model.set_env(VecNormalize(make_vec_env("Pendulum-v1", seed=1), norm_obs=False))  # rewards only: the cosines stay
    model.learn(50)


def test_construction_on_pairs_is_refused() -> None:
    env = gym.make("Pendulum-v1")
    with pytest.raises(ValueError, match="construct=True"):
        FiveRuleBase(env.observation_space, env.action_space, construct=True, angle_pairs=[[0, 1]])


@pytest.mark.parametrize("env_id, pairs", [("Pendulum-v1", [[0, 1]]), ("Acrobot-v1", ACROBOT_PAIRS)])
def test_auto_learns_as_the_wrapped_env_bit_for_bit(env_id, pairs) -> None:
    on_pairs = FRIQ("FiveRuleBase", make_vec_env(env_id, seed=3), seed=3, policy_kwargs=dict(angle_pairs="auto"))
    on_pairs.learn(600)
    wrapper = lambda env: CosSinToAngle(env, pairs)  # noqa: E731
    wrapped = FRIQ("FiveRuleBase", make_vec_env(env_id, seed=3, wrapper_class=wrapper), seed=3)
    wrapped.learn(600)
    assert on_pairs.policy_kwargs["angle_pairs"] == pairs
    assert on_pairs.observation_space == gym.make(env_id).observation_space  # the model takes the env's observations
    assert on_pairs.policy.state_cores == wrapped.policy.state_cores
    assert th.equal(on_pairs.policy.rule_q, wrapped.policy.rule_q)
    assert (on_pairs.policy.rule_q != on_pairs.policy.q_init).any()  # it learnt something


def test_auto_without_pairs_changes_nothing() -> None:
    plain = FRIQ("FiveRuleBase", make_vec_env("CartPole-v1", seed=4), seed=4)
    plain.learn(300)
    auto = FRIQ("FiveRuleBase", make_vec_env("CartPole-v1", seed=4), seed=4, policy_kwargs=dict(angle_pairs="auto"))
    auto.learn(300)
    assert auto.policy_kwargs["angle_pairs"] == [] and auto.policy.angle_pairs == ()
    assert th.equal(plain.policy.rule_q, auto.policy.rule_q)


def test_auto_needs_the_rollout() -> None:
    cores = [np.linspace(-np.pi, np.pi, 5).tolist(), np.linspace(-8, 8, 5).tolist()]
    with pytest.raises(ValueError, match="angle_pairs='auto'"):
        FRIQ("FiveRuleBase", "Pendulum-v1", policy_kwargs=dict(angle_pairs="auto", state_cores=cores))


def test_a_model_on_pairs_saves_and_loads(tmp_path) -> None:
    model = FRIQ("FiveRuleBase", make_vec_env("Pendulum-v1", seed=5), seed=5, policy_kwargs=dict(angle_pairs=[[0, 1]]))
    model.learn(300)
    model.save(tmp_path / "pendulum")
    loaded = FRIQ.load(tmp_path / "pendulum")
    observations = _unit_observations(np.random.default_rng(5), 50, [[0, 1]], 3)
    assert loaded.policy.angle_pairs == ((0, 1),)
    assert th.equal(loaded.policy.q_values(observations), model.policy.q_values(observations))
    assert loaded.policy.settings()["angle_pairs"] == [[0, 1]]
    # The same cores without the pairs are another rule base: its rules are not these.
    cores = [list(c) for c in model.policy.state_cores] + [[0.0, 1.0]]
    other = FRIQ("FiveRuleBase", "Pendulum-v1", policy_kwargs=dict(state_cores=cores))
    with pytest.raises(ValueError, match="angle_pairs"):
        other.set_parameters(str(tmp_path / "pendulum.zip"))


def test_slices_and_prototypes_are_over_the_angles() -> None:
    model = FRIQ("FiveRuleBase", make_vec_env("Pendulum-v1", seed=6), seed=6, policy_kwargs=dict(angle_pairs=[[0, 1]]))
    model.learn(300)
    callback = RuleBaseSliceCallback(dims=(0, 1), resolution=5, annotate=False)
    callback.init_callback(model)
    observations, angles, velocities = callback.slice_observations()
    assert observations.shape == (25, 3) and angles[0] == pytest.approx(-np.pi) and angles[-1] == pytest.approx(np.pi)
    states = model.policy.observation_states(observations)
    # Each end of the angle axis on its own side (float32's pi, the top core, lies a little above pi).
    assert np.allclose(states[:, 0], np.tile(angles, 5), atol=1e-6)
    assert np.allclose(states[:, 1], np.repeat(velocities, 5))
    # Rules at +pi worth 10 and at -pi worth -10: the slice's right end shows 10, its left end -10.
    points = model.policy.rule_points.clone()
    top, bottom = model.policy.state_cores[0][-1], model.policy.state_cores[0][0]
    model.policy.set_rules(points, th.where(points[:, 0] == top, 10.0, th.where(points[:, 0] == bottom, -10.0, 0.0)))
    callback.render()
    # Rows 0 and -1 lie on the velocity's outermost cores, where the slice's ends are exact hits.
    for row in (0, -1):
        assert callback.max_q[row, -1] == pytest.approx(10.0) and callback.max_q[row, 0] == pytest.approx(-10.0)
    path = _unit_observations(np.random.default_rng(6), 40, [[0, 1]], 3)
    path[:, 2] = np.clip(path[:, 2], -8, 8)
    points, q = path_prototypes(model.policy, path, k=4)
    n_actions = model.policy.n_actions
    assert points.shape == (4 * n_actions, 3)  # an angle, a velocity, the action
    assert np.abs(points[:, 0]).max() <= np.pi
    # A path at both ends of the angle axis: the prototypes there carry those ends' answers (10 and -10).
    ends = np.array([[-1.0, 0.0, -8.0]] * 20, dtype=np.float32)  # theta = +pi (atan2(+0, -1)), the lowest velocity core
    ends[10:, 1] = -1e-7  # theta just above -pi
    points, q = path_prototypes(model.policy, ends, k=2)
    by_end = {np.sign(point[0]): value for point, value in zip(points[::n_actions], q.reshape(-1, n_actions).max(axis=1))}
    assert by_end[1.0] == pytest.approx(10.0, abs=1e-3) and by_end[-1.0] == pytest.approx(-10.0, abs=1e-3)


def test_greedy_paths_usage_and_refit_targets_on_pairs_are_the_wrapped_ones() -> None:
    from sb3_friq.reduction import ConsequentRefit, GreedyValidator, rule_usage

    on_pairs = FRIQ("FiveRuleBase", make_vec_env("Pendulum-v1", seed=8), seed=8, policy_kwargs=dict(angle_pairs="auto"))
    on_pairs.learn(600)
    wrapper = lambda env: CosSinToAngle(env, [[0, 1]])  # noqa: E731
    wrapped = FRIQ("FiveRuleBase", make_vec_env("Pendulum-v1", seed=8, wrapper_class=wrapper), seed=8)
    wrapped.learn(600)
    assert th.equal(on_pairs.policy.rule_q, wrapped.policy.rule_q)
    # The greedy episodes' observations stay the env's float32 ones, so their angles are the wrapper's, bit for bit.
    usage = rule_usage(on_pairs.policy, gym.make("Pendulum-v1"), episodes=2, seed=0, max_steps=50)
    assert np.array_equal(usage, rule_usage(wrapped.policy, wrapper(gym.make("Pendulum-v1")), 2, 0, 50))
    targets = ConsequentRefit().targets(on_pairs.policy, GreedyValidator(lambda: gym.make("Pendulum-v1"), episodes=2))
    wrapped_targets = ConsequentRefit().targets(
        wrapped.policy, GreedyValidator(lambda: wrapper(gym.make("Pendulum-v1")), episodes=2)
    )
    assert np.array_equal(targets.conclusions, wrapped_targets.conclusions)
    assert np.array_equal(on_pairs.policy.observation_states(targets.observations), wrapped_targets.observations)
    # Given observations keep their float dtype too: the same path given explicitly gives the same targets.
    given = ConsequentRefit(observations=targets.observations).targets(on_pairs.policy, None)
    assert given.observations.dtype == np.float32 and np.array_equal(given.conclusions, targets.conclusions)


def test_auto_takes_one_count_per_state_dimension() -> None:
    # Acrobot-v1: 6 observation dimensions, 4 states (two angles, two velocities) once the pairs are found.
    model = FRIQ("FiveRuleBase", "Acrobot-v1", seed=0, policy_kwargs=dict(angle_pairs="auto", state_cores=[3, 3, 4, 5]))
    assert model.policy_kwargs["angle_pairs"] == ACROBOT_PAIRS
    assert [len(cores) for cores in model.policy.state_cores] == [3, 3, 4, 5]
    with pytest.raises(ValueError, match=r"one count per state dimension \(4"):
        FRIQ("FiveRuleBase", "Acrobot-v1", seed=0, policy_kwargs=dict(angle_pairs="auto", state_cores=[3] * 6))


def test_pairs_as_a_numpy_array_are_pairs() -> None:
    model = FRIQ("FiveRuleBase", "Pendulum-v1", seed=0, policy_kwargs=dict(angle_pairs=np.array([[0, 1]]), state_cores=3))
    assert model.policy.angle_pairs == ((0, 1),) and model.policy_kwargs["angle_pairs"] == [[0, 1]]


def test_a_float64_space_keeps_its_bounds_and_cores_beside_the_angles() -> None:
    space = gym.spaces.Box(np.array([-1.0, -1.0, -0.1]), np.array([1.0, 1.0, 0.1]), dtype=np.float64)
    assert angle_space(space, ((0, 1),)).dtype == np.float64
    assert angle_space(space, ((0, 1),)).high[1] == 0.1  # not float32's 0.10000000149
    on_pairs = FiveRuleBase(space, gym.spaces.Discrete(2), lambda _: 0.1, state_cores=3, angle_pairs=[[0, 1]])
    assert on_pairs.state_cores[1] == (-0.1, 0.0, 0.1)
    assert type(on_pairs.engine.plan_of(np.array([1.0, 0.0, 0.1]))).__name__ == "HitPlan"  # the bound is a core: a hit


def test_doubtful_pairs_warn() -> None:
    # MountainCar-v0's position and velocity are no cosine and sine: the space says so, and so does the rollout.
    with pytest.warns(UserWarning) as record:
        FRIQ("FiveRuleBase", "MountainCar-v0", seed=0, policy_kwargs=dict(angle_pairs=[[0, 1]]))
    messages = [str(warning.message) for warning in record]
    assert any("[0, 1]: dimension(s) [0] have bounds beyond [-1, 1]" in message for message in messages)
    assert any("[0, 1]: the random rollout's observations lie up to" in message for message in messages)
    space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
    off_circle = np.array([[1.0, 0.0], [0.5, 0.0]])
    assert detect_angle_pairs(space, off_circle) == []
    assert doubtful_angle_pairs(space, ((0, 1),)) == []  # bounded by [-1, 1]
    assert "off the unit circle" in doubtful_angle_pairs(space, ((0, 1),), off_circle)[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        FRIQ("FiveRuleBase", "Pendulum-v1", seed=0, policy_kwargs=dict(angle_pairs=[[0, 1]]))  # a true pair: no warning
        # Infinite bounds say nothing (MuJoCo's envs declare cosines and sines so): the rollout is on the circle.
        unbounded = gym.spaces.Box(-np.inf, np.inf, shape=(3,), dtype=np.float32)
        assert doubtful_angle_pairs(unbounded, ((0, 1),)) == []
        FRIQ("FiveRuleBase", UnboundedPendulum(), seed=0, policy_kwargs=dict(angle_pairs=[[0, 1]]))


class UnboundedPendulum(gym.ObservationWrapper):
    """Pendulum-v1 with its observation space declared unbounded, as MuJoCo's envs declare theirs."""

    def __init__(self) -> None:
        super().__init__(gym.make("Pendulum-v1"))
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(3,), dtype=np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return observation
