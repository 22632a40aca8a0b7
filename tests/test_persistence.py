"""Nothing is lost on save, load or resume: split training equals training in one go."""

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
