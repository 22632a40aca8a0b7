"""Loading runs no code from the file, and refuses what does not fit, all or nothing."""

import base64
import json
import pickle
import zipfile

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecNormalize

from sb3_friq import FRIQ, FiveRuleBase, TakagiSugenoRuleBase
from sb3_friq.persistence import UnsafeModelError
from tests.envs import GridWorld

GRID = dict(state_cores=3)
LABELS = [["L", "M", "H"]] * 4 + [["left", "right"]]


class Payload:
    """Unpickling this runs code: it writes ``marker``."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (exec, (f"open({self.marker!r}, 'w').write('ran')",))


def serialized(value, **shown) -> dict:
    """An entry as SB3 writes a pickled one (``shown``: the readable attributes SB3 adds beside it)."""
    return {":type:": "<class 'object'>", ":serialized:": base64.b64encode(pickle.dumps(value)).decode(), **shown}


def rewrite(source, target, data=None, members=None, dropped=()):
    """A copy of a model archive with some ``data`` entries and some members replaced, and the ``dropped`` data keys
    removed (a file from before they existed)."""
    with zipfile.ZipFile(source) as archive:
        contents = {name: archive.read(name) for name in archive.namelist()}
    stored = json.loads(contents["data"])
    stored.update(data or {})
    for key in dropped:
        del stored[key]
    contents["data"] = json.dumps(stored).encode()
    contents.update(members or {})
    with zipfile.ZipFile(target, "w") as archive:
        for name, content in contents.items():
            archive.writestr(name, content)
    return target


def torch_bytes(value) -> bytes:
    import io

    buffer = io.BytesIO()
    th.save(value, buffer)
    return buffer.getvalue()


@pytest.fixture
def saved(tmp_path):
    model = FRIQ("FiveRuleBase", GridWorld(3), policy_kwargs=GRID, seed=0)
    model.learn(40)
    model.save(tmp_path / "model.zip")
    return model, tmp_path / "model.zip"


@pytest.mark.parametrize("key", ["extra_entry", "learning_rate", "observation_space", "policy_class"])
def test_a_pickled_payload_in_the_data_runs_no_code(saved, tmp_path, key):
    _, path = saved
    marker = tmp_path / "marker"
    # Dressed up as FRIQ's (the readable __module__ beside a pickled policy class), so that only unpickling can tell.
    payload = serialized(Payload(str(marker)), __module__="sb3_friq.policies")
    crafted = rewrite(path, tmp_path / "crafted.zip", data={key: payload})
    with pytest.raises(UnsafeModelError, match=rf"entry '{key}'.*builtins\.exec.*trusted=True"):
        FRIQ.load(crafted)
    assert not marker.exists()
    # set_parameters reads the rules (and, to check them, the spaces and policy_kwargs) but never the other entries.
    model = FRIQ("FiveRuleBase", GridWorld(3), policy_kwargs=GRID, seed=1)
    if key == "observation_space":
        with pytest.raises(UnsafeModelError, match="observation_space"):
            model.set_parameters(crafted)
    else:
        model.set_parameters(crafted)
        assert th.equal(model.policy.rule_q, saved[0].policy.rule_q)
    assert not marker.exists()
    # The payload is real: with trusted=True (SB3's cloudpickle) it runs.
    with pytest.raises(Exception):  # noqa: B017  (whatever the rebuilt model makes of exec's None)
        FRIQ.load(crafted, trusted=True) if key != "extra_entry" else FRIQ.load(crafted, trusted=True).no_such_attribute
    assert marker.read_text() == "ran"


def test_a_pickled_payload_in_the_tensors_runs_no_code(saved, tmp_path):
    model, path = saved
    marker = tmp_path / "marker"
    state = dict(model.policy.state_dict(), extra=Payload(str(marker)))
    crafted = rewrite(path, tmp_path / "crafted.zip", members={"policy.pth": torch_bytes(state)})
    with pytest.raises(UnsafeModelError, match=r"'policy\.pth'.*trusted=True"):
        FRIQ.load(crafted)
    with pytest.raises(UnsafeModelError):
        FRIQ("FiveRuleBase", GridWorld(3), policy_kwargs=GRID).set_parameters(crafted)
    assert not marker.exists()


@pytest.mark.parametrize(
    "make",
    [
        lambda: FRIQ("FiveRuleBase", GridWorld(3), policy_kwargs=GRID, learning_rate=LinearSchedule(0.5, 0.0, 1.0)),
        lambda: FRIQ(
            "FiveRuleBase",
            gym.wrappers.TimeLimit(GridWorld(3, continuous_action=True), max_episode_steps=8),
            policy_kwargs=GRID,
            train_freq=(1, "episode"),
        ),
        lambda: FRIQ("TakagiSugenoRuleBase", GridWorld(3), policy_kwargs=GRID, replay=True),
        lambda: FRIQ("FiveRuleBase", GridWorld(3), policy_kwargs=dict(GRID, construct=True), min_division=0.25),
        lambda: FRIQ("FiveRuleBase", VecNormalize(make_vec_env("MountainCar-v0", n_envs=2, seed=0)), policy_kwargs=GRID),
        lambda: FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=dict(state_cores=3, labels=LABELS)),
    ],
)
def test_every_kind_of_friq_model_loads_without_cloudpickle(make, tmp_path, monkeypatch):
    model = make()
    model.learn(60)
    model.save(tmp_path / "model")
    import cloudpickle

    def refuse(*args, **kwargs):
        raise AssertionError("cloudpickle.loads was called")

    monkeypatch.setattr(cloudpickle, "loads", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    loaded = FRIQ.load(tmp_path / "model", env=model.get_env())
    assert type(loaded.policy) is type(model.policy)
    assert th.equal(loaded.policy.rule_points.nan_to_num(7.0), model.policy.rule_points.nan_to_num(7.0))
    assert th.equal(loaded.policy.rule_q, model.policy.rule_q)
    assert loaded.lr_schedule(0.5) == model.lr_schedule(0.5) and loaded.train_freq == model.train_freq
    loaded.learn(20, reset_num_timesteps=False)


def test_custom_objects_need_trust_or_a_replacement(tmp_path):
    model = FRIQ("FiveRuleBase", GridWorld(3), learning_rate=lambda progress: 0.2 * progress + 0.1, policy_kwargs=GRID)
    model.save(tmp_path / "custom")
    with pytest.raises(UnsafeModelError, match=r"entry 'learning_rate'.*custom_objects=\{'learning_rate': \.\.\.\}"):
        FRIQ.load(tmp_path / "custom")
    assert FRIQ.load(tmp_path / "custom", custom_objects={"learning_rate": 0.3}).lr_schedule(1.0) == 0.3
    trusted = FRIQ.load(tmp_path / "custom", trusted=True)
    assert trusted.lr_schedule(1.0) == pytest.approx(0.3) and trusted.lr_schedule(0.0) == pytest.approx(0.1)


@pytest.mark.parametrize(
    "data, match",
    [
        (dict(gamma=5.0), r"gamma must be in \[0, 1\]"),
        (dict(action_gap=1.0), r"action_gap must be in \[0, 1\)"),
        (dict(batch_size="32"), "batch_size must be an integer"),
        (dict(num_timesteps=-3), "num_timesteps is -3"),
        (dict(_positions_trained=10**9), "more replay-buffer positions"),
        (dict(exploration_rate=7.0), "exploration_rate"),
        (dict(learn=1), "would replace the method or property FRIQ.learn"),
        (dict(policy_kwargs=[1, 2]), "policy_kwargs is"),
        (dict(policy_kwargs=dict(state_cores=[[0.0, 1.0, 2.0], [0.0, 2.0]], scaling={"action": 100.0})), "other state_cores"),
        (dict(policy_kwargs=dict(state_cores=3, scaling=["ruspini", "ruspini", 50.0])), "other scaling"),
        (dict(policy_kwargs=dict(state_cores=3, labels=[["a", "b", "c"], ["a", "b", "c"], list("abcd")])), "other labels"),
        (dict(policy_kwargs=dict(state_cores=1)), "do not build a rule base: every dimension needs at least 2 cores"),
        (dict(_saved_rng_state=serialized(("MT19937", np.zeros(3, dtype=np.uint32), 0, 0, 0.0))), "random state"),
        (dict(_last_obs=serialized(np.full((1, 2), np.nan, dtype=np.float32))), "_last_obs holds NaN"),
        (dict(ep_info_buffer=serialized([1, 2])), "ep_info_buffer"),
    ],
)
def test_a_damaged_file_is_refused_with_its_entry_named(saved, tmp_path, data, match):
    _, path = saved
    with pytest.raises(ValueError, match=match):
        FRIQ.load(rewrite(path, tmp_path / "crafted.zip", data=data))


@pytest.mark.parametrize(
    "override, match",
    [(dict(gamma=2.0), r"gamma must be in \[0, 1\]"), (dict(action_gap=1.5), r"action_gap must be in \[0, 1\)")],
)
def test_settings_given_to_load_pass_the_constructors_checks(saved, override, match):
    _, path = saved
    with pytest.raises(ValueError, match=match):
        FRIQ.load(path, **override)
    assert FRIQ.load(path, gamma=0.5).gamma == 0.5  # a valid one replaces the file's


@pytest.mark.parametrize(
    "saved_settings, override, match",
    [
        (dict(trace_decay=0.9), dict(replay=True), "trace_decay > 0"),
        (dict(qdiff_neg_boundary=-5.0, qdiff_pos_boundary=1.0), dict(qdiff_neg_boundary=3.0), "qdiff_neg_boundary <="),
    ],
)
def test_settings_given_to_load_meet_the_files_settings_under_the_constructors_rules(
    tmp_path, saved_settings, override, match
):
    path = tmp_path / "model.zip"
    FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=dict(state_cores=3), seed=0, **saved_settings).save(path)
    with pytest.raises(ValueError, match=match):
        FRIQ.load(path, **override)
    with pytest.raises(ValueError, match=match):  # the constructor refuses the same combination
        FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=dict(state_cores=3), **{**saved_settings, **override})


def state_with(model, **changes):
    state = {key: value.clone() for key, value in model.policy.state_dict().items()}
    state.update(changes)
    return state


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda p, q: dict(rule_q=q.clone().fill_(np.nan)), "finite consequents"),
        (lambda p, q: dict(rule_q=q[:-1]), "one consequent per rule"),
        (lambda p, q: dict(rule_q=q.reshape(-1, 1)), "one consequent per rule"),
        (lambda p, q: dict(rule_q=th.full_like(q, 1e200)), r"within \+-1e\+100"),
        (lambda p, q: dict(rule_points=th.cat([p[:1], p[:-1]])), "must not repeat a point"),
        (lambda p, q: dict(rule_points=p[:, :2]), r"shape \[R, 3\]"),
        (lambda p, q: dict(rule_points=th.where(p == 2.0, 1e308, p)), "outside that dimension's cores"),
        (lambda p, q: dict(rule_points=th.where(p == 3.0, 2.5, p)), "not one of the action cores"),
        (lambda p, q: dict(rule_points=p.to(th.bool)), "must hold numbers"),
        (lambda p, q: dict(extra=q), "unexpected"),
    ],
)
def test_a_bad_rule_base_is_refused_by_load_and_set_parameters_all_or_nothing(saved, tmp_path, change, match):
    model, path = saved
    points, q = model.policy.rule_points.clone(), model.policy.rule_q.clone()
    state = state_with(model, **change(points, q))
    with pytest.raises(ValueError, match=match):
        FRIQ.load(rewrite(path, tmp_path / "crafted.zip", members={"policy.pth": torch_bytes(state)}))
    with pytest.raises(ValueError, match=match):
        model.set_parameters({"policy": state})
    with pytest.raises(ValueError, match=match):
        model.policy.load_state_dict(state)
    assert th.equal(model.policy.rule_points, points) and th.equal(model.policy.rule_q, q)
    # Nothing half-done: the model still saves a file that loads.
    model.save(tmp_path / "after")
    assert th.equal(FRIQ.load(tmp_path / "after").policy.rule_q, q)


def test_set_parameters_refuses_rules_of_a_rule_base_with_other_cores(tmp_path):
    from sb3_friq.presets import preset

    model = FRIQ("FiveRuleBase", "CartPole-v1", **preset("CartPole-v1", hand_placed=True), seed=0)
    other = FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=dict(state_cores=[[-2.4, 0.0, 2.4]] * 4), seed=0)
    assert (model.policy.n_rules, other.policy.n_rules) == (2450, 162)
    q = model.policy.rule_q.clone()
    with pytest.raises(ValueError, match="other scaling, state_cores"):
        model.set_parameters(other.get_parameters())
    other.save(tmp_path / "other")
    with pytest.raises(ValueError, match="other scaling, state_cores"):
        model.set_parameters(tmp_path / "other.zip")
    assert model.policy.n_rules == 2450 and th.equal(model.policy.rule_q, q)
    with pytest.raises(ValueError, match="unknown names"):
        model.set_parameters({"policy": model.get_parameters()["policy"], "policy.optimizer": {}})
    with pytest.raises(ValueError, match="no 'policy' entry"):
        model.set_parameters({})
    with pytest.raises(ValueError, match="differs from the model's"):
        FRIQ("FiveRuleBase", GridWorld(3), policy_kwargs=GRID).set_parameters(tmp_path / "other.zip")


def test_set_parameters_with_exact_match_off_takes_only_new_consequents(saved):
    model, _ = saved
    points = model.policy.rule_points.clone()
    model.set_parameters({"policy": {"rule_q": th.arange(model.policy.n_rules, dtype=th.float64)}}, exact_match=False)
    assert th.equal(model.policy.rule_points, points) and model.policy.rule_q[5] == 5.0
    with pytest.raises(ValueError, match="one consequent per rule"):
        model.set_parameters({"policy": {"rule_q": th.zeros(3)}}, exact_match=False)


def test_a_grown_rule_base_loads_into_a_fresh_policy(saved):
    model, _ = saved
    keep = th.arange(0, model.policy.n_rules, 3)
    state = {"rule_points": model.policy.rule_points[keep], "rule_q": model.policy.rule_q[keep]}
    fresh = FiveRuleBase(model.observation_space, model.action_space, **GRID)
    result = fresh.load_state_dict(state)
    assert fresh.n_rules == len(keep) and list(result.missing_keys) == list(result.unexpected_keys) == []


def test_policy_files_are_pickle_free_and_old_ones_need_trust(tmp_path):
    policy = TakagiSugenoRuleBase(spaces.Box(0.0, 2.0, shape=(2,)), spaces.Discrete(4), state_cores=3)
    policy.set_rules(policy.rule_points, th.arange(policy.n_rules, dtype=th.float64))
    policy.save(tmp_path / "policy.pt")
    assert th.load(tmp_path / "policy.pt", weights_only=True)["format"] == "sb3_friq policy"
    loaded = TakagiSugenoRuleBase.load(tmp_path / "policy.pt")
    assert th.equal(loaded.rule_q, policy.rule_q) and loaded.observation_space == policy.observation_space
    with pytest.raises(ValueError, match="load it with that class"):
        FiveRuleBase.load(tmp_path / "policy.pt")
    # SB3's format (sb3_friq 0.1): pickled spaces, so possibly code.
    BasePolicy.save(policy, tmp_path / "old.pt")
    with pytest.raises(UnsafeModelError, match="trusted=True"):
        TakagiSugenoRuleBase.load(tmp_path / "old.pt")
    assert th.equal(TakagiSugenoRuleBase.load(tmp_path / "old.pt", trusted=True).rule_q, policy.rule_q)
    marker = tmp_path / "marker"
    th.save({"state_dict": policy.state_dict(), "data": Payload(str(marker))}, tmp_path / "crafted.pt")
    with pytest.raises(UnsafeModelError):
        TakagiSugenoRuleBase.load(tmp_path / "crafted.pt")
    assert not marker.exists()
    with pytest.raises(ValueError, match="not a policy file"):
        (tmp_path / "text.pt").write_text("hello")
        FiveRuleBase.load(tmp_path / "text.pt")


def test_load_does_not_roll_out_the_env(saved, tmp_path):
    # A crafted file with counted cores over unbounded dimensions would need data: refused, the env is not stepped.
    _, path = saved
    env = gym.make("CartPole-v1")
    data = dict(
        observation_space=serialized(env.observation_space),
        action_space=serialized(env.action_space),
        policy_kwargs=dict(state_cores=3),
    )
    with pytest.raises(ValueError, match="counts that need data"):
        FRIQ.load(rewrite(path, tmp_path / "crafted.zip", data=data), env=env)


def test_a_file_with_counted_cores_over_bounds_loads_as_it_was_built(saved, tmp_path):
    # Files written before FRIQ checked bounded dimensions for loose bounds keep "state_cores": 3 in their settings:
    # load() spreads them over the bounds again (it never rolls out the env) and gets the saved rule base.
    model, path = saved
    crafted = rewrite(path, tmp_path / "counted.zip", data=dict(policy_kwargs={**model.policy_kwargs, "state_cores": 3}))
    # An old file has no entries for the checks that came later (rewrite only replaces entries: remove them here).
    with zipfile.ZipFile(crafted) as archive:
        contents = {name: archive.read(name) for name in archive.namelist()}
    stored = json.loads(contents["data"])
    assert stored.pop("_check_loose_bounds") is False and stored.pop("_derive_q_init") is False
    contents["data"] = json.dumps(stored).encode()
    with zipfile.ZipFile(crafted, "w") as archive:
        for member, content in contents.items():
            archive.writestr(member, content)
    loaded = FRIQ.load(crafted, env=GridWorld(3))
    assert loaded.policy.state_cores == model.policy.state_cores
    assert th.equal(loaded.policy.rule_q, model.policy.rule_q)


@pytest.mark.parametrize("visits", [[-1.0], [float("nan")], "many"])
def test_bad_visit_counts_are_refused(tmp_path, visits):
    model = FRIQ("FiveRuleBase", GridWorld(3), alpha_half_visits=5.0, policy_kwargs=GRID, seed=0).learn(30)
    model.save(tmp_path / "visits.zip")
    counts = model.rule_visits.tolist()
    bad = visits if isinstance(visits, str) else counts[:-1] + visits
    with pytest.raises(ValueError, match="visit counts"):
        FRIQ.load(rewrite(tmp_path / "visits.zip", tmp_path / "bad.zip", data=dict(rule_visits=bad)), trusted=True)


@pytest.mark.parametrize("traces", ["nan", "short", "text"])
def test_bad_traces_are_refused(tmp_path, traces):
    model = FRIQ("FiveRuleBase", GridWorld(3), trace_decay=0.5, policy_kwargs=GRID, seed=0).learn(30)
    model.save(tmp_path / "traces.zip")
    rules = model.policy.n_rules
    bad = {"nan": [[float("nan")] * rules], "short": [[0.0] * (rules - 1)], "text": "traces"}[traces]
    with pytest.raises(ValueError, match="eligibility traces"):
        FRIQ.load(rewrite(tmp_path / "traces.zip", tmp_path / "bad.zip", data=dict(_traces=bad)), trusted=True)
    # The file as saved loads (its traces are one finite number per rule).
    assert len(FRIQ.load(tmp_path / "traces.zip")._traces) == 1


def test_traces_and_counts_written_as_lists_load_as_arrays_and_train(tmp_path):
    model = FRIQ("FiveRuleBase", GridWorld(3), trace_decay=0.5, alpha_half_visits=5.0, policy_kwargs=GRID, seed=0).learn(30)
    model.save(tmp_path / "traces.zip")
    lists = dict(_traces=[trace.tolist() for trace in model._traces], rule_visits=model.rule_visits.tolist())
    loaded = FRIQ.load(
        rewrite(tmp_path / "traces.zip", tmp_path / "lists.zip", data=lists), env=GridWorld(3), force_reset=False
    )
    assert isinstance(loaded._traces[0], np.ndarray) and loaded._traces[0].dtype == np.float64
    assert isinstance(loaded.rule_visits, np.ndarray)
    loaded._last_obs = loaded.env.reset()
    loaded.learn(20, reset_num_timesteps=False)
    assert loaded.rule_visits.sum() == pytest.approx(50.0)


def test_a_damaged_tensor_member_is_called_damaged_not_unsafe(saved, tmp_path):
    _, path = saved
    crafted = rewrite(path, tmp_path / "damaged.zip", members={"policy.pth": b"garbage"})
    with pytest.raises(ValueError, match=r"'policy\.pth' is damaged") as raised:
        FRIQ.load(crafted)
    assert not isinstance(raised.value, UnsafeModelError)  # trusted=True would not help: nothing to send the user to
    (tmp_path / "policy.pt").write_bytes(b"garbage")
    with pytest.raises(ValueError, match=r"is not a policy file saved by FiveRuleBase\.save") as raised:
        FiveRuleBase.load(tmp_path / "policy.pt")
    assert not isinstance(raised.value, UnsafeModelError)


@pytest.mark.parametrize(
    "custom, match",
    [
        (dict(gamma=2.0), r"gamma must be in \[0, 1\]"),
        (dict(batch_size=0), "batch_size must be an integer >= 1"),
        (dict(averaging_start="x"), "averaging_start"),
        (dict(trace_decay=0.5), "trace_decay"),  # with the file's replay=True: refused as by the constructor
    ],
)
def test_custom_objects_pass_the_constructors_checks(tmp_path, custom, match):
    model = FRIQ("FiveRuleBase", GridWorld(3), policy_kwargs=GRID, replay=True, seed=0)
    model.save(tmp_path / "replay")
    with pytest.raises(ValueError, match=match):
        FRIQ.load(tmp_path / "replay", custom_objects=custom)
    with pytest.raises(ValueError, match=match):  # the same as a keyword
        FRIQ.load(tmp_path / "replay", **custom)


def test_custom_objects_may_still_stop_learning_as_rl_zoo3s_enjoy_does(tmp_path):
    model = FRIQ("FiveRuleBase", GridWorld(3), policy_kwargs=GRID, seed=0)
    model.save(tmp_path / "model")
    loaded = FRIQ.load(tmp_path / "model", custom_objects={"learning_rate": 0.0, "lr_schedule": lambda _: 0.0})
    assert loaded.lr_schedule(1.0) == 0.0
    assert FRIQ.load(tmp_path / "model", custom_objects={"gamma": 0.5}).gamma == 0.5


@pytest.mark.parametrize("serialization", [dict(pickle_protocol=4), dict(_use_new_zipfile_serialization=False)])
def test_pickled_policy_files_in_other_serializations_are_unsafe_and_load_when_trusted(tmp_path, serialization):
    policy = FRIQ("FiveRuleBase", GridWorld(3), policy_kwargs=GRID, seed=0).policy
    sb3_format = {"state_dict": policy.state_dict(), "data": policy._get_constructor_parameters()}
    th.save(sb3_format, tmp_path / "p.pt", **serialization)
    with pytest.raises(UnsafeModelError, match="trusted=True"):  # not "damaged": torch's scanner cannot read these
        FiveRuleBase.load(tmp_path / "p.pt")
    assert th.equal(FiveRuleBase.load(tmp_path / "p.pt", trusted=True).rule_q, policy.rule_q)


class SaveAt(BaseCallback):
    """Saves the model before the rollout that starts at step ``at``."""

    def __init__(self, at: int, path) -> None:
        super().__init__()
        self.at, self.path = at, path

    def _on_rollout_start(self) -> None:
        if self.num_timesteps == self.at:
            self.model.save(self.path)

    def _on_step(self) -> bool:
        return True


@pytest.mark.parametrize("window", ["nan", "short", "count"])
def test_a_bad_saved_averaging_window_is_refused(tmp_path, window):
    saver = SaveAt(40, tmp_path / "window.zip")  # inside the window of the last half of 60 steps
    FRIQ("FiveRuleBase", GridWorld(3), averaging_start=0.5, policy_kwargs=GRID, seed=0).learn(60, callback=saver)
    loaded = FRIQ.load(tmp_path / "window.zip")
    rules = loaded.policy.n_rules
    assert loaded._resume_q.shape == (rules,) and loaded._resume_average_count >= 1  # the file as saved loads
    bad = {
        "nan": dict(_resume_q=[float("nan")] * rules),
        "short": dict(_resume_average_sum=[0.0] * (rules - 1)),
        "count": dict(_resume_average_count=0),
    }[window]
    with pytest.raises(ValueError, match="averaging window saved with it"):
        FRIQ.load(rewrite(tmp_path / "window.zip", tmp_path / "bad.zip", data=bad), trusted=True)
