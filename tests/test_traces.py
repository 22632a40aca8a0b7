"""Watkins's Q(lambda) over the rules (``trace_decay``): tabular Q(lambda) on exact hits, and the paper's update at 0."""

import numpy as np
import pytest
import torch as th
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_friq import FRIQ
from sb3_friq.friq import DEFAULT_AVERAGING_START, DEFAULT_TRACE_DECAY, DEFAULT_TRACE_KIND
from tests.envs import GridWorld
from tests.test_safe_load import rewrite

SIZE, MAX_STEPS = 4, 20


class RecordAllActions(BaseCallback):
    """The action of every env at every step."""

    def __init__(self) -> None:
        super().__init__()
        self.actions: list[list[int]] = []

    def _on_step(self) -> bool:
        self.actions.append([int(a) for a in np.asarray(self.locals["actions"]).reshape(-1)])
        return True


def tabular_watkins_q_lambda(
    actions: list[list[int]],
    alpha: float,
    gamma: float,
    lam: float,
    n_envs: int,
    replacing: bool = False,
    half_visits: float | None = None,
    action_gap: float = 0.0,
) -> tuple[np.ndarray, list[bool], int, int]:
    """
    Textbook Watkins's Q(lambda) with accumulating traces on GridWorld, written independently of FRIQ, replaying the
    actions FRIQ took. An action is exploratory when its value is below the state's maximum at the time it was chosen
    (before the updates of its step); the trace is then cut before it is incremented. Every env has its own trace,
    zeroed at the end of each episode (termination or truncation; truncation still bootstraps). ``replacing``: the
    visited pair's trace is set to 1 instead of incremented. ``half_visits``: each pair learns at
    ``alpha / (1 + n / half_visits)``, ``n`` its visits before this update. ``action_gap``: advantage learning's
    target, ``delta`` minus ``action_gap * (max_b Q(x, y, b) - Q(x, y, a))`` (Bellemare et al., 2016).

    :return: the table, the exploratory flags (step by step, env by env), terminations and truncations
    """
    envs = [TimeLimit(GridWorld(SIZE), max_episode_steps=MAX_STEPS) for _ in range(n_envs)]
    q = np.zeros((SIZE, SIZE, 4))
    visits = np.zeros_like(q)
    traces = [np.zeros_like(q) for _ in range(n_envs)]
    states = [env.reset()[0] for env in envs]
    flags, terminations, truncations = [], 0, 0
    for step_actions in actions:
        cells = [(int(s[0]), int(s[1])) for s in states]
        explored = [q[x, y, a] < q[x, y].max() for (x, y), a in zip(cells, step_actions, strict=True)]
        flags += explored
        for k, env in enumerate(envs):
            (x, y), a = cells[k], step_actions[k]
            next_state, reward, terminated, truncated, _ = env.step(a)
            nx, ny = int(next_state[0]), int(next_state[1])
            if explored[k]:
                traces[k][:] = 0.0
            else:
                traces[k] *= gamma * lam
            traces[k][x, y, a] = 1.0 if replacing else traces[k][x, y, a] + 1.0
            delta = reward + (0.0 if terminated else gamma * q[nx, ny].max()) - q[x, y, a]
            delta -= action_gap * (q[x, y].max() - q[x, y, a])
            rates = alpha if half_visits is None else alpha / (1.0 + visits / half_visits)
            q += rates * delta * traces[k]
            visits[x, y, a] += 1.0
            if terminated or truncated:
                traces[k][:] = 0.0
                terminations += terminated
                truncations += truncated and not terminated
                states[k] = env.reset()[0]
            else:
                states[k] = next_state
    return q, flags, terminations, truncations


@pytest.mark.parametrize(
    "lam, n_envs, kind, half",
    [
        (0.5, 1, "accumulating", None),
        (1.0, 1, "accumulating", None),
        (0.5, 2, "accumulating", None),
        (1.0, 2, "accumulating", None),
        (0.9, 1, "replacing", None),
        (0.9, 2, "replacing", None),
        (0.5, 1, "accumulating", 3.0),
        (0.9, 2, "replacing", 3.0),
    ],
)
def test_exact_hits_reproduce_tabular_watkins_q_lambda(lam, n_envs, kind, half):
    steps, alpha, gamma = 400, 0.5, 0.9
    env = DummyVecEnv([lambda: TimeLimit(GridWorld(SIZE), max_episode_steps=MAX_STEPS)] * n_envs)
    model = FRIQ(
        "FiveRuleBase",
        env,
        learning_rate=alpha,
        gamma=gamma,
        trace_decay=lam,
        trace_kind=kind,
        alpha_half_visits=half,
        exploration_initial_eps=0.3,
        exploration_final_eps=0.3,
        policy_kwargs=dict(state_cores=[list(range(SIZE))] * 2, q_init=0.0),
        seed=0,
    )
    recorder = RecordAllActions()
    model.learn(steps * n_envs, callback=recorder)
    q_table, flags, terminations, truncations = tabular_watkins_q_lambda(
        recorder.actions, alpha, gamma, lam, n_envs, replacing=kind == "replacing", half_visits=half
    )

    np.testing.assert_allclose(model.policy.rule_q.numpy(), q_table.reshape(-1), rtol=0, atol=1e-12)
    assert model._explored is not None
    assert model._explored[: len(recorder.actions)].reshape(-1).tolist() == flags
    assert model._hit_count == model._stat_count  # every update was an exact hit
    # The run exercised what the traces do: cuts, several episodes ending both ways, and traces over several rules.
    assert 0 < sum(flags) < len(flags) / 2 and terminations > 2 and truncations > 0
    one_step, _, _, _ = tabular_watkins_q_lambda(recorder.actions, alpha, gamma, 0.0, n_envs, half_visits=half)
    assert not np.allclose(one_step, q_table)
    # Each variant changes the result: the other trace kind, and the rate without visit counts.
    other, _, _, _ = tabular_watkins_q_lambda(
        recorder.actions, alpha, gamma, lam, n_envs, replacing=kind != "replacing", half_visits=half
    )
    assert not np.allclose(other, q_table)
    if half is not None:
        assert model.rule_visits is not None and model.rule_visits.sum() == steps * n_envs
        constant, _, _, _ = tabular_watkins_q_lambda(recorder.actions, alpha, gamma, lam, n_envs, kind == "replacing")
        assert not np.allclose(constant, q_table)


def test_visit_counted_alpha_reproduces_tabular_q_learning():
    # trace_decay = 0 with alpha_half_visits: the one-step update (11) at each rule's own rate, on exact hits the
    # tabular Q-learning with alpha / (1 + n / h).
    steps, alpha, gamma, half = 400, 0.8, 0.9, 2.0
    env = DummyVecEnv([lambda: TimeLimit(GridWorld(SIZE), max_episode_steps=MAX_STEPS)])
    model = FRIQ(
        "FiveRuleBase", env, learning_rate=alpha, gamma=gamma, alpha_half_visits=half, exploration_initial_eps=0.3,
        exploration_final_eps=0.3, policy_kwargs=dict(state_cores=[list(range(SIZE))] * 2, q_init=0.0), seed=0,
    )  # fmt: skip
    recorder = RecordAllActions()
    model.learn(steps, callback=recorder)
    q_table, _, _, _ = tabular_watkins_q_lambda(recorder.actions, alpha, gamma, 0.0, 1, half_visits=half)
    np.testing.assert_allclose(model.policy.rule_q.numpy(), q_table.reshape(-1), rtol=0, atol=1e-12)
    assert model.rule_visits.max() > 10  # some pairs' rates fell to a fraction of alpha


def test_visit_counts_add_up_the_weights_off_the_cores():
    # Interpolated plans: each update adds weights summing to 1 to the counts; rules near the data count far more.
    model = FRIQ("FiveRuleBase", "CartPole-v1", alpha_half_visits=50.0, exploration_fraction=0.5, seed=1)
    model.learn(500)
    visits = model.rule_visits
    assert model._hit_count < 50
    assert visits.sum() == pytest.approx(model._n_updates, rel=1e-9)
    assert visits.min() > 0 and visits.max() > 100 * visits.min() and (visits > 1).sum() > 0


def test_trace_decay_zero_is_the_paper_update_bit_for_bit():
    def rules(**kwargs):
        model = FRIQ("FiveRuleBase", "CartPole-v1", exploration_fraction=0.5, seed=3, **kwargs)
        model.learn(600)
        return model.policy.rule_q.numpy().copy()

    # The default alpha brings replacing traces with it (trace_decay="auto"); spelt out as another object, it does not.
    without_traces = rules(learning_rate=LinearSchedule(0.5, 0.0, 1.0), averaging_start=DEFAULT_AVERAGING_START)
    np.testing.assert_array_equal(rules(trace_decay=0.0), without_traces)
    assert not np.array_equal(rules(trace_decay=0.0), rules(trace_decay=0.7))


def test_traces_without_decay_equal_update_11_on_interpolated_plans():
    # gamma = 0: every trace is w(s, a) alone, so Q(lambda) is the update (11), here off the cores (interpolation).
    def rules(**kwargs):
        model = FRIQ("FiveRuleBase", "CartPole-v1", gamma=0.0, exploration_fraction=0.5, seed=1, **kwargs)
        model.learn(500)
        return model.policy.rule_q.numpy().copy(), model._hit_count

    plain, hits = rules(trace_decay=0.0)
    traced, _ = rules(trace_decay=0.9)
    assert hits < 50  # mostly interpolated
    np.testing.assert_allclose(traced, plain, rtol=0, atol=1e-12)


def test_auto_traces_come_with_the_default_alpha_where_they_can_act():
    def traces(**kwargs):
        model = FRIQ("FiveRuleBase", "CartPole-v1", seed=0, **kwargs)
        return model.trace_decay, model.trace_kind

    assert traces() == (DEFAULT_TRACE_DECAY, DEFAULT_TRACE_KIND) == (0.9, "replacing")
    assert traces(trace_kind="accumulating") == (DEFAULT_TRACE_DECAY, "accumulating")
    assert traces(trace_decay=0.5) == (0.5, "accumulating")  # an explicit lambda keeps the accumulating update
    assert traces(trace_decay=0.0) == (0.0, "accumulating")
    assert traces(learning_rate=0.3) == (0.0, "accumulating")
    assert traces(learning_rate=LinearSchedule(0.5, 0.0, 1.0)) == (0.0, "accumulating")
    assert traces(replay=True) == (0.0, "accumulating")
    assert traces(policy_kwargs=dict(construct=True)) == (0.0, "accumulating")
    with pytest.raises(ValueError, match="trace_decay must be in"):
        traces(trace_decay="automatic")


def test_default_traces_are_the_explicit_ones_step_for_step():
    def rules(**kwargs):
        model = FRIQ("FiveRuleBase", "CartPole-v1", exploration_fraction=0.5, seed=2, **kwargs)
        model.learn(400)
        return model.policy.rule_q.numpy().copy()

    defaults = rules()
    np.testing.assert_array_equal(defaults, rules(trace_decay=DEFAULT_TRACE_DECAY, trace_kind=DEFAULT_TRACE_KIND))
    assert not np.array_equal(defaults, rules(trace_decay=DEFAULT_TRACE_DECAY, trace_kind="accumulating"))


def test_files_from_before_the_default_traces_load_as_they_learnt(tmp_path):
    model = FRIQ("FiveRuleBase", "CartPole-v1", seed=0)  # the defaults: replacing Q(0.9)
    model.learn(100)
    model.save(tmp_path / "traced.zip")
    loaded = FRIQ.load(tmp_path / "traced.zip")
    assert (loaded.trace_decay, loaded.trace_kind) == (DEFAULT_TRACE_DECAY, DEFAULT_TRACE_KIND)
    # A file from before trace_decay and trace_kind existed learnt without traces: it loads without them, although
    # the constructor that load() calls gives the default alpha the "auto" traces.
    rewrite(tmp_path / "traced.zip", tmp_path / "old.zip", dropped=["trace_decay", "trace_kind", "_traces"])
    old = FRIQ.load(tmp_path / "old.zip")
    assert (old.trace_decay, old.trace_kind) == (0.0, "accumulating")
    rewrite(tmp_path / "traced.zip", tmp_path / "no_kind.zip", dropped=["trace_kind"])
    assert FRIQ.load(tmp_path / "no_kind.zip").trace_kind == "accumulating"


def test_traces_with_several_envs_and_train_freq():
    env = make_vec_env("CartPole-v1", n_envs=2, seed=0)
    model = FRIQ("FiveRuleBase", env, trace_decay=0.8, train_freq=4, learning_starts=50, seed=0)
    model.learn(400)
    assert model._traces is not None and len(model._traces) == 2
    assert np.isfinite(model.policy.rule_q.numpy()).all()


def test_visit_rates_and_trace_kinds_are_refused_where_they_cannot_act():
    for bad in (0.0, -1.0, float("inf"), "10"):
        with pytest.raises(ValueError, match="alpha_half_visits"):
            FRIQ("FiveRuleBase", "CartPole-v1", alpha_half_visits=bad)
    with pytest.raises(ValueError, match="replay=False"):
        FRIQ("FiveRuleBase", "CartPole-v1", alpha_half_visits=10.0, replay=True)
    with pytest.raises(ValueError, match="construct"):
        FRIQ("FiveRuleBase", "CartPole-v1", alpha_half_visits=10.0, policy_kwargs=dict(construct=True))
    with pytest.raises(ValueError, match="trace_kind"):
        FRIQ("FiveRuleBase", "CartPole-v1", trace_decay=0.5, trace_kind="dutch")


def test_trace_decay_is_refused_where_it_cannot_act():
    with pytest.raises(ValueError, match="trace_decay"):
        FRIQ("FiveRuleBase", "CartPole-v1", trace_decay=1.5)
    with pytest.raises(ValueError, match="replay=False"):
        FRIQ("FiveRuleBase", "CartPole-v1", trace_decay=0.5, replay=True)
    with pytest.raises(ValueError, match="construct"):
        FRIQ("FiveRuleBase", "CartPole-v1", trace_decay=0.5, policy_kwargs=dict(construct=True))


def test_traces_survive_save_and_load(tmp_path):
    model = FRIQ("FiveRuleBase", "CartPole-v1", trace_decay=0.9, seed=0)
    model.learn(300)
    model.save(tmp_path / "friq")
    loaded = FRIQ.load(tmp_path / "friq", env=make_vec_env("CartPole-v1", n_envs=1, seed=1))
    assert loaded.trace_decay == 0.9
    loaded.learn(200)
    assert np.isfinite(loaded.policy.rule_q.numpy()).all()


def test_visit_counts_survive_save_and_load(tmp_path):
    model = FRIQ("FiveRuleBase", "CartPole-v1", alpha_half_visits=20.0, trace_decay=0.5, trace_kind="replacing", seed=0)
    model.learn(300)
    model.save(tmp_path / "friq")
    loaded = FRIQ.load(tmp_path / "friq", env=make_vec_env("CartPole-v1", n_envs=1, seed=1))
    assert (loaded.alpha_half_visits, loaded.trace_kind) == (20.0, "replacing")
    np.testing.assert_array_equal(loaded.rule_visits, model.rule_visits)
    loaded.learn(200)
    assert loaded.rule_visits.sum() == pytest.approx(500.0)


def test_torch_backend_traces_and_counts_load_without_trust(tmp_path):
    # The torch backend keeps traces and visit counts as tensors; the file holds NumPy arrays, which the safe loader
    # reads (no trusted=True), and learning goes on from the saved counts on either backend.
    model = FRIQ("FiveRuleBase", "CartPole-v1", alpha_half_visits=20.0, trace_decay=0.5, seed=0)
    model.policy.use_torch_plans()
    model.learn(300)
    assert type(model.rule_visits).__name__ == "Tensor"
    model.save(tmp_path / "friq")
    assert type(model.rule_visits).__name__ == "Tensor"  # save leaves the model's own arrays as they were
    # force_reset=False keeps the saved traces for the next update, which converts them (and the counts) to tensors.
    loaded = FRIQ.load(tmp_path / "friq", env=make_vec_env("CartPole-v1", n_envs=1, seed=1), force_reset=False)
    np.testing.assert_array_equal(loaded.rule_visits, model.rule_visits.numpy())
    np.testing.assert_array_equal(loaded._traces[0], model._traces[0].numpy())
    loaded.policy.use_torch_plans()
    loaded._last_obs = loaded.env.reset()  # the new env starts an episode; the traces carry on, as after force_reset=False
    loaded.learn(200, reset_num_timesteps=False)
    assert type(loaded._traces[0]).__name__ == "Tensor" and type(loaded.rule_visits).__name__ == "Tensor"
    assert float(loaded.rule_visits.sum()) == pytest.approx(500.0)


def test_a_model_saved_after_removing_rules_loads_with_fresh_traces_and_counts(tmp_path):
    # Traces and counts are resized only at the next update: saved right after a reduction they describe the old
    # rules, so the file holds none (instead of a file that load() would refuse).
    model = FRIQ("FiveRuleBase", "CartPole-v1", alpha_half_visits=20.0, trace_decay=0.5, seed=0).learn(300)
    model.policy.remove_rules([0, 1])
    model.save(tmp_path / "reduced")
    assert model.rule_visits is not None and len(model.rule_visits) == model.policy.n_rules + 2  # the model's own stay
    loaded = FRIQ.load(tmp_path / "reduced", env=make_vec_env("CartPole-v1", n_envs=1, seed=1), force_reset=False)
    assert loaded.rule_visits is None and loaded._traces is None
    loaded._last_obs = loaded.env.reset()
    loaded.learn(100, reset_num_timesteps=False)
    assert loaded.rule_visits.sum() == pytest.approx(100.0)


def test_replaced_rules_of_the_same_number_start_new_counts_and_traces():
    # Counts and traces belong to the rules they were gathered on: new rules (here the consequents of another run, the
    # same points and number) start from zero, as after a reduction that changes the number.
    model = FRIQ(
        "FiveRuleBase", GridWorld(4), alpha_half_visits=5.0, trace_decay=0.5, policy_kwargs=dict(state_cores=4), seed=0
    )
    model.learn(200)
    assert model.rule_visits.sum() == pytest.approx(200.0)
    model.policy.set_rules(model.policy.rule_points.clone(), th.zeros(model.policy.n_rules, dtype=th.float64))
    model.learn(50, reset_num_timesteps=False)
    assert model.rule_visits.sum() == pytest.approx(50.0)
    model.learn(50, reset_num_timesteps=False)  # untouched rules keep counting
    assert model.rule_visits.sum() == pytest.approx(100.0)


def test_replaced_rules_saved_before_the_next_update_start_new_counts_after_load(tmp_path):
    model = FRIQ(
        "FiveRuleBase", GridWorld(4), alpha_half_visits=5.0, trace_decay=0.5, policy_kwargs=dict(state_cores=4), seed=0
    )
    model.learn(200)
    model.policy.set_rules(model.policy.rule_points.clone(), th.zeros(model.policy.n_rules, dtype=th.float64))
    model.save(tmp_path / "replaced")
    loaded = FRIQ.load(tmp_path / "replaced", env=GridWorld(4), force_reset=False)
    loaded._last_obs = loaded.env.reset()
    loaded.learn(50, reset_num_timesteps=False)
    assert loaded.rule_visits.sum() == pytest.approx(50.0)
