"""TensorBoard logs: run directory naming and the train/ keys, read back with TensorBoard's reader."""

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from sb3_friq import FRIQ

TRAIN_KEYS = {
    "train/learning_rate",
    "train/td_error",
    "train/n_updates",
    "train/n_rules",
    "train/q_mean",
    "train/q_abs_max",
    "train/exact_hit_rate",
}


def read(run_dir):
    events = EventAccumulator(str(run_dir), size_guidance={"scalars": 0, "histograms": 0})
    events.Reload()
    return events


def test_tensorboard_keys_and_continuation(tmp_path):
    model = FRIQ("FiveRuleBase", "CartPole-v1", tensorboard_log=str(tmp_path), policy_kwargs=dict(state_cores=3), seed=0)
    model.learn(300, log_interval=1)
    assert (tmp_path / "FRIQ_1").is_dir()
    events = read(tmp_path / "FRIQ_1")
    scalars = set(events.Tags()["scalars"])
    assert scalars >= TRAIN_KEYS
    assert {"rollout/exploration_rate", "rollout/ep_rew_mean", "rollout/ep_len_mean", "time/fps"} <= scalars
    assert "train/q_histogram" in events.Tags()["histograms"]
    n_rules = events.Scalars("train/n_rules")
    assert n_rules[-1].value == 3**4 * 2
    last_step = events.Scalars("train/n_updates")[-1].step
    # The defaults average the consequents over the last half of learn() (averaging_start="auto"): 150 updates by its end.
    averaged = events.Scalars("train/averaged_updates")
    assert 0 < averaged[-1].value <= 150 and averaged[-1].step > 150

    model.learn(300, log_interval=1, reset_num_timesteps=False)
    assert not (tmp_path / "FRIQ_2").exists()
    steps = [e.step for e in read(tmp_path / "FRIQ_1").Scalars("train/n_updates")]
    assert max(steps) > last_step

    model.learn(100, log_interval=1)
    assert (tmp_path / "FRIQ_2").is_dir()
