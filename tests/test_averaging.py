"""Polyak-Ruppert averaging of the consequents (``averaging_start``): after ``learn()`` the rule base holds the mean of
the consequents left by the ``train()`` calls of the window, the updates themselves are unchanged, and the window
restarts with each ``learn()`` call and whenever the rules change."""

import copy

import numpy as np
import pytest
import torch as th
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import LinearSchedule

from sb3_friq import FRIQ
from sb3_friq.friq import DEFAULT_AVERAGING_START
from tests.envs import GridWorld
from tests.test_safe_load import rewrite

STEPS = 400
#: Cores between the grid's cells: every update interpolates (no exact hits).
CORES = [[0.0, 1.5, 3.0]] * 2


class RecordingFRIQ(FRIQ):
    """FRIQ that records, after every ``train()`` call, the step count, the rule base's revision and the consequents."""

    def train(self, gradient_steps: int, batch_size: int) -> None:
        super().train(gradient_steps, batch_size)
        if not hasattr(self, "records"):
            self.records = []
        q = self.policy.q_array
        values = q.copy() if isinstance(q, np.ndarray) else q.numpy().copy()
        self.records.append((self.num_timesteps, self._rule_base_revision(), values))


def grid_model(model_class: type[FRIQ] = FRIQ, backend: str | None = None, **kwargs) -> FRIQ:
    env = TimeLimit(GridWorld(4), max_episode_steps=20)
    settings = dict(learning_rate=0.3, gamma=0.9, exploration_initial_eps=0.3, exploration_final_eps=0.3, seed=0)
    model = model_class("FiveRuleBase", env, policy_kwargs=dict(state_cores=CORES, q_init=0.0), **{**settings, **kwargs})
    if backend is not None:
        model.policy.use_backend(backend)
    return model


def consequents(model: FRIQ) -> np.ndarray:
    return model.policy.rule_q.numpy().copy()


def window_mean(records: list, first_step: float, rules=None) -> np.ndarray:
    """The mean of the recorded consequents from ``first_step`` on (and of the rule base ``rules`` only, if given)."""
    chosen = [q for steps, revision, q in records if steps >= first_step and (rules is None or revision == rules)]
    assert len(chosen) > 10
    return np.mean(chosen, axis=0)


@pytest.mark.parametrize(
    "replay, backend",
    [(False, None), (True, None), (False, "torch"), (True, "torch")],
    ids=["online", "replay", "online-torch", "replay-torch"],
)
def test_learn_leaves_the_mean_of_the_window(replay, backend):
    model = grid_model(RecordingFRIQ, backend, replay=replay, averaging_start=0.5, batch_size=8)
    model.learn(STEPS)
    expected = window_mean(model.records, STEPS * 0.5)
    np.testing.assert_allclose(consequents(model), expected, rtol=1e-12, atol=1e-12)
    # The mean is not the last update's consequents, which a run without averaging keeps, and the updates are the same.
    plain = grid_model(RecordingFRIQ, backend, replay=replay, batch_size=8)
    plain.learn(STEPS)
    np.testing.assert_array_equal(consequents(plain), model.records[-1][2])
    assert not np.allclose(consequents(plain), consequents(model), atol=1e-3)
    assert np.array_equal(plain.replay_buffer.observations, model.replay_buffer.observations)


def test_each_learn_call_starts_a_new_window():
    model = grid_model(RecordingFRIQ, averaging_start=0.75)
    model.learn(STEPS)
    first = consequents(model)
    np.testing.assert_allclose(first, window_mean(model.records, STEPS * 0.75), rtol=1e-12, atol=1e-12)
    done = len(model.records)
    model.learn(STEPS, reset_num_timesteps=False)  # progress over 800 steps: the window opens at step 600
    second = model.records[done:]
    assert second[0][0] > STEPS and all(steps > STEPS for steps, _, _ in second)
    np.testing.assert_allclose(consequents(model), window_mean(second, 600), rtol=1e-12, atol=1e-12)
    # The first call's mean was where the second call's updates started from: its first update moved from there.
    assert not np.allclose(second[0][2], first)


class RemoveOneRule(BaseCallback):
    def __init__(self, at_step: int) -> None:
        super().__init__()
        self.at_step = at_step

    def _on_step(self) -> bool:
        if self.num_timesteps == self.at_step:
            self.model.policy.remove_rules([0])
        return True


def test_the_window_restarts_when_the_rules_change():
    model = grid_model(RecordingFRIQ, averaging_start=0.25)
    n_rules = model.policy.n_rules
    model.learn(STEPS, callback=RemoveOneRule(at_step=250))
    assert model.policy.n_rules == n_rules - 1
    revisions = {revision for _, revision, _ in model.records}
    assert len(revisions) == 2
    last = model._rule_base_revision()
    np.testing.assert_allclose(consequents(model), window_mean(model.records, STEPS * 0.25, rules=last), rtol=1e-12)


def test_an_averaged_model_saves_and_loads_its_mean(tmp_path):
    model = grid_model(averaging_start=0.5)
    model.learn(STEPS)
    model.save(tmp_path / "averaged.zip")
    loaded = FRIQ.load(tmp_path / "averaged.zip")
    np.testing.assert_array_equal(consequents(loaded), consequents(model))
    assert loaded.averaging_start == 0.5 and loaded._q_average_sum is None and loaded._q_average_count == 0
    with pytest.raises(ValueError, match="averaging_start must be None or a fraction"):
        FRIQ.load(rewrite(tmp_path / "averaged.zip", tmp_path / "bad.zip", data=dict(averaging_start=1.5)), trusted=True)


@pytest.mark.parametrize("value", [-0.1, 1.0, 1.5, float("nan"), True, "0.5"])
def test_bad_averaging_starts_are_refused(value):
    with pytest.raises(ValueError, match="averaging_start must be None or a fraction of learn"):
        grid_model(averaging_start=value)


def test_auto_averages_with_the_default_alpha_only():
    env = TimeLimit(GridWorld(4), max_episode_steps=20)
    kwargs = dict(policy_kwargs=dict(state_cores=CORES, q_init=0.0), seed=0)
    assert FRIQ("FiveRuleBase", env, **kwargs).averaging_start == DEFAULT_AVERAGING_START
    assert FRIQ("FiveRuleBase", env, learning_rate=0.3, **kwargs).averaging_start is None
    assert FRIQ("FiveRuleBase", env, learning_rate=LinearSchedule(0.5, 0.0, 1.0), **kwargs).averaging_start is None
    assert FRIQ("FiveRuleBase", env, averaging_start=None, **kwargs).averaging_start is None
    assert FRIQ("FiveRuleBase", env, learning_rate=0.3, averaging_start=0.5, **kwargs).averaging_start == 0.5


def test_files_from_before_averaging_load_without_it(tmp_path):
    model = grid_model(averaging_start=0.5)
    model.learn(50)
    model.save(tmp_path / "averaged.zip")
    rewrite(tmp_path / "averaged.zip", tmp_path / "old.zip", dropped=["averaging_start"])
    assert FRIQ.load(tmp_path / "averaged.zip").averaging_start == 0.5
    assert FRIQ.load(tmp_path / "old.zip").averaging_start is None


#: Observations across the grid (between and on the cells) at which the greedy actions are compared.
PROBES = np.random.default_rng(0).uniform(0.0, 3.0, size=(200, 2)).astype(np.float32)


class WindowProbe(BaseCallback):
    """
    At ``at_step`` (inside the window): records ``model.predict`` at the probes, the online rule base's own choice, how
    many ``train()`` calls came before, and a copy of the policy to give the mean to later; saves the model if asked.
    """

    def __init__(self, at_step: int, save_to=None) -> None:
        super().__init__()
        self.at_step, self.save_to = at_step, save_to

    def _on_step(self) -> bool:
        if self.num_timesteps == self.at_step:
            self.predicted = self.model.predict(PROBES, deterministic=True)[0]
            self.online = self.model.policy.predict(PROBES, deterministic=True)[0]
            self.online_q = consequents(self.model)
            self.train_calls = len(self.model.records)
            self.policy_copy = copy.deepcopy(self.model.policy)
            if self.save_to is not None:
                self.model.save(self.save_to)
        return True


def mean_policy_actions(probe: WindowProbe, mean: np.ndarray) -> np.ndarray:
    probe.policy_copy.rule_q[...] = th.as_tensor(mean, dtype=probe.policy_copy.rule_q.dtype)
    return probe.policy_copy.predict(PROBES, deterministic=True)[0]


@pytest.mark.parametrize("backend", [None, "torch"])
def test_predict_and_save_within_the_window_answer_from_the_mean_so_far(tmp_path, backend):
    probe = WindowProbe(at_step=300, save_to=tmp_path / "during.zip")
    model = grid_model(RecordingFRIQ, backend, averaging_start=0.5)
    model.learn(STEPS, callback=probe)
    mean_so_far = window_mean(model.records[: probe.train_calls], STEPS * 0.5)
    # predict answered from the mean of the updates so far, which chooses otherwise than the last consequents somewhere.
    np.testing.assert_array_equal(probe.predicted, mean_policy_actions(probe, mean_so_far))
    assert not np.array_equal(probe.predicted, probe.online)
    # The file holds that mean; the rule base went on learning from the last consequents.
    np.testing.assert_allclose(consequents(FRIQ.load(tmp_path / "during.zip")), mean_so_far, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(probe.online_q, model.records[probe.train_calls - 1][2])
    plain = grid_model(RecordingFRIQ, backend, averaging_start=0.5)
    plain.learn(STEPS)
    np.testing.assert_array_equal(consequents(plain), consequents(model))


def test_before_the_window_predict_answers_from_the_last_consequents():
    probe = WindowProbe(at_step=100)
    model = grid_model(RecordingFRIQ, averaging_start=0.5)
    model.learn(STEPS, callback=probe)
    np.testing.assert_array_equal(probe.predicted, probe.online)


class StopAt(BaseCallback):
    def __init__(self, at_step: int) -> None:
        super().__init__()
        self.at_step = at_step

    def _on_step(self) -> bool:
        if self.num_timesteps == self.at_step:
            raise KeyboardInterrupt
        return True


def test_an_interrupted_learn_leaves_and_predicts_from_its_last_consequents():
    model = grid_model(RecordingFRIQ, averaging_start=0.5)
    with pytest.raises(KeyboardInterrupt):
        model.learn(STEPS, callback=StopAt(at_step=300))
    np.testing.assert_array_equal(consequents(model), model.records[-1][2])
    assert model._q_average_count == 0
    online = model.policy.predict(PROBES, deterministic=True)[0]
    np.testing.assert_array_equal(model.predict(PROBES, deterministic=True)[0], online)
