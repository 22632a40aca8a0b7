"""Nothing is lost on save, load or resume: split training equals training in one go."""

import copy

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback
from stable_baselines3.common.env_util import make_vec_env

from sb3_friq import FRIQ

SETTINGS = dict(
    learning_rate=0.3,
    exploration_initial_eps=0.2,  # exploration on: the random stream must resume exactly too
    exploration_final_eps=0.2,
    learning_starts=0,
    policy_kwargs=dict(state_cores=3),
)


class RecordActions(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.actions: list[int] = []

    def _on_step(self) -> bool:
        self.actions.extend(int(a) for a in np.asarray(self.locals["actions"]).reshape(-1))
        return True


def make_env(n_envs: int):
    return make_vec_env("CartPole-v1", n_envs=n_envs, seed=7)


@pytest.mark.parametrize("replay", [False, True])
@pytest.mark.parametrize("n_envs", [1, 2])
def test_train_save_load_train_equals_one_go(tmp_path, replay, n_envs):
    steps_n, steps_m = 300, 300
    whole = FRIQ("FiveRuleBase", make_env(n_envs), replay=replay, seed=0, **SETTINGS)
    whole_actions = RecordActions()
    whole.learn(steps_n + steps_m, callback=whole_actions)

    env = make_env(n_envs)
    first = FRIQ("FiveRuleBase", env, replay=replay, seed=0, **SETTINGS)
    first_actions = RecordActions()
    first.learn(steps_n, callback=first_actions)
    first.save(tmp_path / "model.zip")
    if replay:
        first.save_replay_buffer(tmp_path / "buffer.pkl")
    del first

    resumed = FRIQ.load(tmp_path / "model.zip", env=env, force_reset=False)
    if replay:
        resumed.load_replay_buffer(tmp_path / "buffer.pkl")
    resumed_actions = RecordActions()
    resumed.learn(steps_m, callback=resumed_actions, reset_num_timesteps=False)

    assert resumed.num_timesteps == whole.num_timesteps
    assert first_actions.actions + resumed_actions.actions == whole_actions.actions
    assert th.equal(resumed.policy.rule_q, whole.policy.rule_q)
    obs = np.random.default_rng(0).normal(scale=0.1, size=(50, 4)).astype(np.float32)
    assert np.array_equal(resumed.predict(obs, deterministic=True)[0], whole.predict(obs, deterministic=True)[0])


class RecordQ(BaseCallback):
    def __init__(self, at: int) -> None:
        super().__init__()
        self.at, self.q = at, None

    def _on_step(self) -> bool:
        if self.num_timesteps == self.at:
            self.q = self.model.policy.rule_q.clone()
        return True


def test_checkpoint_callback_checkpoints_load_with_their_rule_base(tmp_path):
    model = FRIQ("FiveRuleBase", make_env(1), seed=0, **SETTINGS)
    # The checkpoint callback runs before the rule base learns from the step it saves at; so does RecordQ.
    recorder = RecordQ(at=200)
    model.learn(400, callback=[recorder, CheckpointCallback(save_freq=200, save_path=str(tmp_path), name_prefix="friq")])
    checkpoint = tmp_path / "friq_200_steps.zip"
    assert checkpoint.is_file() and (tmp_path / "friq_400_steps.zip").is_file()
    loaded = FRIQ.load(checkpoint)
    assert loaded.num_timesteps == 200
    assert th.equal(loaded.policy.rule_q, recorder.q)
    assert not th.equal(loaded.policy.rule_q, model.policy.rule_q)


def test_transitions_pending_at_save_are_not_replaced_by_empty_slots(tmp_path):
    # Saved during warm-up: 50 transitions were pending, and the replay buffer is not part of the model file.
    env = make_env(1)
    model = FRIQ("FiveRuleBase", env, learning_starts=100, policy_kwargs=dict(state_cores=3), seed=0)
    model.learn(50)
    model.save(tmp_path / "warm")
    loaded = FRIQ.load(tmp_path / "warm", env=env, force_reset=False)
    loaded.learn(60, reset_num_timesteps=False)
    # Only the 60 transitions collected after the load exist, so only they are learnt (not 50 zero-filled slots).
    assert loaded._n_updates == 60
    assert th.isfinite(loaded.policy.rule_q).all()


def test_vecnormalize_cores_are_in_normalised_units():
    from stable_baselines3.common.vec_env import VecNormalize

    env = VecNormalize(make_vec_env("MountainCar-v0", n_envs=1, seed=0), norm_reward=False)
    model = FRIQ("FiveRuleBase", env, policy_kwargs=dict(state_cores=5), seed=0)
    velocity_cores = model.policy_kwargs["state_cores"][1]
    # The raw velocity bounds are +-0.07; normalised observations spread over about one unit or more.
    assert max(abs(c) for c in velocity_cores) > 0.5
    model.learn(100)
    assert model._n_updates == 100


class SaveBeforeRollout(BaseCallback):
    """Saves the model (and its replay buffer) and a copy of its env before the rollout that starts at step ``at``: the
    one place inside learn() where every step so far is learnt, so that a run can go on from the file exactly."""

    def __init__(self, at: int, path) -> None:
        super().__init__()
        self.at, self.path, self.env, self.window = at, path, None, None

    def _on_rollout_start(self) -> None:
        if self.num_timesteps == self.at:
            self.window = self.model._window_mean().copy()
            self.model.save(self.path / "checkpoint")
            self.model.save_replay_buffer(self.path / "buffer")
            self.env = copy.deepcopy(self.training_env)

    def _on_step(self) -> bool:
        return True


WINDOW_SETTINGS = {
    "defaults": dict(policy_kwargs=dict(state_cores=3)),  # alpha from 0.5 to 0, the mean of the last half, Q(0.9) traces
    "replay": dict(policy_kwargs=dict(state_cores=3), replay=True, batch_size=8, averaging_start=0.5),
}


@pytest.mark.parametrize("setting", sorted(WINDOW_SETTINGS))
def test_a_checkpoint_inside_the_averaging_window_goes_on_as_the_run_did(tmp_path, setting):
    kwargs = dict(WINDOW_SETTINGS[setting], seed=0)
    whole = FRIQ("FiveRuleBase", make_env(1), **kwargs)
    assert whole.averaging_start == 0.5
    saver = SaveBeforeRollout(450, tmp_path)  # the window runs from step 300 of 600
    whole.learn(600, callback=saver)

    resumed = FRIQ.load(tmp_path / "checkpoint", env=saver.env, force_reset=False)
    # The file's rules are the window's mean so far (what learn() would have returned then, and what predict answers) ...
    assert np.array_equal(resumed.policy.rule_q.numpy(), saver.window)
    resumed.load_replay_buffer(tmp_path / "buffer")
    # ... and a continued learn() goes on from the consequents learning had reached, with the window's sum and count.
    resumed.learn(150, reset_num_timesteps=False)
    assert resumed.num_timesteps == whole.num_timesteps == 600
    assert th.equal(resumed.policy.rule_q, whole.policy.rule_q)


def test_a_checkpoints_window_is_not_used_by_a_new_run_or_over_changed_rules(tmp_path):
    saver = SaveBeforeRollout(450, tmp_path)
    FRIQ("FiveRuleBase", make_env(1), seed=0, **WINDOW_SETTINGS["defaults"]).learn(600, callback=saver)

    def learnt(change_rules: bool, forget_window: bool, reset: bool) -> th.Tensor:
        model = FRIQ.load(tmp_path / "checkpoint", env=copy.deepcopy(saver.env), force_reset=False)
        if change_rules:
            model.set_parameters({"policy": {"rule_q": model.policy.rule_q + 1.0}}, exact_match=False)
        if forget_window:
            model._resume_q = None
        model.learn(150, reset_num_timesteps=reset)
        return model.policy.rule_q.clone()

    # Rules set after the load are what learning goes on from, not the saved consequents.
    assert th.equal(learnt(True, False, False), learnt(True, True, False))
    # A new run (reset_num_timesteps=True) starts from the file's rules.
    assert th.equal(learnt(False, False, True), learnt(False, True, True))
    # And the window does act where it applies.
    assert not th.equal(learnt(False, False, False), learnt(False, True, False))


def test_loading_into_another_number_of_envs_without_a_reset_names_the_counts(tmp_path):
    model = FRIQ("FiveRuleBase", make_env(2), seed=0, **SETTINGS)
    model.learn(100)
    model.save(tmp_path / "two")
    with pytest.raises(ValueError, match=r"saved with 2 env\(s\) and env has 4.*force_reset=True"):
        FRIQ.load(tmp_path / "two", env=make_env(4), force_reset=False)
    FRIQ.load(tmp_path / "two", env=make_env(4)).learn(100)  # reset first: fine


def test_load_accepts_the_policy_kwargs_the_model_was_built_from(tmp_path):
    model = FRIQ("FiveRuleBase", "CartPole-v1", seed=0, policy_kwargs=dict(state_cores=3))
    assert set(model.policy_kwargs) > {"state_cores"}  # derived entries (scaling, q_init) join the given ones
    model.save(tmp_path / "model")
    for given in (dict(state_cores=3), model.policy_kwargs):
        loaded = FRIQ.load(tmp_path / "model", policy_kwargs=given)
        assert th.equal(loaded.policy.rule_q, model.policy.rule_q) and loaded.policy_kwargs == model.policy_kwargs
    with pytest.raises(ValueError, match="policy kwargs do not equal the stored policy kwargs"):
        FRIQ.load(tmp_path / "model", policy_kwargs=dict(state_cores=4))
    cores = [np.linspace(-1.0, 1.0, 3)] * 4  # arrays compare by value
    FRIQ("FiveRuleBase", "CartPole-v1", seed=0, policy_kwargs=dict(state_cores=cores)).save(tmp_path / "arrays")
    FRIQ.load(tmp_path / "arrays", policy_kwargs=dict(state_cores=[np.linspace(-1.0, 1.0, 3)] * 4))
