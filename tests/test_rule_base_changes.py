"""Rule bases that grow and shrink: insert / remove, don't care, export / import, construction, save / load."""

import json
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.logger import configure

from sb3_friq import FRIQ, FiveRuleBase
from sb3_friq.construction import RulePlaces, StopOnRuleBaseConvergence, corner_points
from sb3_friq.paper import paper_policy_kwargs
from sb3_friq.reduction import reduce_rule_base
from sb3_friq.rule_io import export_rules, import_rules, read_rules
from tests.envs import GridWorld

BOX2 = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float64)


def sparse_policy(**kwargs):
    points = [[-1.0, -1.0, 0.0], [1.0, -1.0, 1.0], [0.0, 0.5, 0.0], [1.0, 1.0, 1.0]]
    return FiveRuleBase(BOX2, spaces.Discrete(2), rules={"points": points, "q": [1.0, -2.0, 3.5, 0.25]}, **kwargs)


def test_inserting_at_an_existing_point_is_refused_and_nothing_changes():
    policy = sparse_policy()
    before = policy.rule_q.clone()
    with pytest.raises(ValueError, match="a rule already sits at"):
        policy.insert_rules([[0.5, 0.5, 1.0], [0.0, 0.5, 0.0]], [7.0, 8.0])
    assert policy.n_rules == 4 and th.equal(policy.rule_q, before)
    policy.insert_rules([0.5, 0.5, 1.0], 7.0)
    assert policy.n_rules == 5 and th.equal(policy.rule_q[:4], before) and policy.rule_q[4] == 7.0
    assert policy.has_rule([0.5, 0.5, 1.0]) and not policy.has_rule([0.5, 0.5, 0.0])
    for points in ([[0.5, 1.0]], [[0.5, 0.5, 0.0, 1.0]], [[[0.5, 0.5, 0.0]]]):  # not [K, 3]: named, nothing changes
        with pytest.raises(ValueError, match=r"points of shape \[K, 3\]"):
            policy.insert_rules(points, 1.0)
    assert policy.n_rules == 5


def test_a_rule_that_snapping_puts_on_an_existing_one_is_refused_and_nothing_changes(tmp_path):
    # Within 1e-9 of a bound or an action core, a value is put on it: 1e-12 off an existing rule is that rule.
    policy = sparse_policy()
    before = policy.rule_q.clone()
    for near in ([-1.0 - 1e-12, -1.0, 0.0], [1.0, -1.0, 1.0 + 1e-12]):
        assert not policy.has_rule(near)
        with pytest.raises(ValueError, match=r"a rule already sits at \[-?1\.0, -1\.0, [01]\.0\]"):
            policy.insert_rules(near, 9.0)
        assert policy.n_rules == 4 and th.equal(policy.rule_q, before)
    points = policy.rule_points.clone()
    points[2] = th.tensor([1.0, 1.0, 1.0 - 1e-12], dtype=th.float64)  # rule 3 would become rule 4
    with pytest.raises(ValueError, match=r"repeat a point \(once values within 1e-9 .*duplicated: \[1\.0, 1\.0, 1\.0\]"):
        policy.set_rules(points, policy.rule_q)
    assert policy.n_rules == 4 and th.equal(policy.rule_q, before)
    # The rule base still saves a file that loads.
    policy.save(tmp_path / "policy.pth")
    assert th.equal(FiveRuleBase.load(tmp_path / "policy.pth").rule_q, before)


def test_removing_rules_keeps_the_others_consequents():
    policy = sparse_policy()
    policy.remove_rules([1, 3])
    assert policy.rule_q.tolist() == [1.0, 3.5]
    assert policy.rule_points.tolist() == [[-1.0, -1.0, 0.0], [0.0, 0.5, 0.0]]
    with pytest.raises(ValueError, match="cannot remove every rule"):
        policy.remove_rules([0, 1])
    with pytest.raises(ValueError, match="rule indices must be in"):
        policy.remove_rules([2])


def test_a_window_rule_base_that_loses_a_rule_warns_and_answers_with_exact_five():
    # neighbourhood needs the full grid: once a rule is removed every conclusion comes from every rule, as a rule base
    # built without the window answers, and the user is told.
    box = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float64)
    cores = [np.linspace(-1.0, 1.0, 7).tolist()] * 2
    window = FiveRuleBase(box, spaces.Discrete(2), state_cores=cores, neighbourhood=1)
    window.rule_q.copy_(th.as_tensor(np.random.default_rng(0).normal(size=window.n_rules)))
    states = np.random.default_rng(1).uniform(-1.0, 1.0, size=(20, 2))
    exact = FiveRuleBase(box, spaces.Discrete(2), state_cores=cores)
    exact.rule_q.copy_(window.rule_q)
    assert not th.allclose(window.q_values(states), exact.q_values(states))  # the window is an approximation
    with pytest.warns(UserWarning, match="neighbourhood acts on full grids only: these 97 rules"):
        window.remove_rules([5])
    exact.remove_rules([5])
    th.testing.assert_close(window.q_values(states), exact.q_values(states), rtol=0, atol=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        window.remove_rules([0])  # already no grid: nothing new to say
    # The full grid back: the window acts again, and the next removal warns again.
    window.set_rules(window._full_grid(), th.zeros(98, dtype=th.float64))
    assert window.engine.grid is not None
    with pytest.warns(UserWarning, match="these 97 rules"):
        window.remove_rules([0])


@pytest.mark.parametrize("accept", [False, True])
def test_a_reduction_warns_once_and_only_if_the_kept_rule_base_loses_the_window(accept):
    box = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float64)
    policy = FiveRuleBase(box, spaces.Discrete(2), state_cores=[np.linspace(-1.0, 1.0, 5).tolist()] * 2, neighbourhood=1)
    policy.rule_q.copy_(th.as_tensor(np.random.default_rng(0).normal(size=policy.n_rules)))
    calls = []

    def validator(rule_base):  # the unreduced rule base passes; every candidate passes or fails with ``accept``
        calls.append(rule_base.n_rules)
        return accept or rule_base.n_rules == 50

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        report = reduce_rule_base(policy, validator, strategies=("min_q",), max_candidates=3)
    lost = [w for w in caught if "neighbourhood acts on full grids only" in str(w.message)]
    assert len(calls) == 4  # the unreduced rule base and three candidates
    if accept:
        assert report.rules_after == 47 and policy.engine.grid is None
        assert len(lost) == 1 and "the reduced 47 rules" in str(lost[0].message) and lost[0].filename == __file__
    else:  # every candidate rejected: the full grid is back, the window still acts, nothing to warn about
        assert report.rules_after == 50 and policy.engine.grid is not None and lost == []
        with pytest.warns(UserWarning, match="these 49 rules"):
            policy.remove_rules([0])


def test_nearest_rules_take_over_from_the_window_without_a_warning():
    # On the full grid the window acts and nearest_rules changes nothing (the same conclusions, bit for bit); once a
    # rule is removed the k nearest rules answer, as a rule base built with nearest_rules alone, and the user asked for
    # it, so there is nothing to warn about.
    box = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float64)
    cores = [np.linspace(-1.0, 1.0, 7).tolist()] * 2
    settings = dict(state_cores=cores, neighbourhood=1, lam=2.0, scaling=["ruspini", "ruspini", 100.0])
    window = FiveRuleBase(box, spaces.Discrete(2), **settings)
    both = FiveRuleBase(box, spaces.Discrete(2), nearest_rules=9, **settings)
    q = th.as_tensor(np.random.default_rng(0).normal(size=window.n_rules))
    window.rule_q.copy_(q)
    both.rule_q.copy_(q)
    states = np.random.default_rng(1).uniform(-1.0, 1.0, size=(20, 2))
    assert th.equal(window.q_values(states), both.q_values(states))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        both.remove_rules([5, 60])
    assert both.engine.grid is None and both.n_rules == 96
    nearest = FiveRuleBase(
        box, spaces.Discrete(2), state_cores=cores, lam=2.0, scaling=["ruspini", "ruspini", 100.0], nearest_rules=9,
        rules={"points": both.rule_points.tolist(), "q": both.rule_q.tolist()},
    )  # fmt: skip
    th.testing.assert_close(both.q_values(states), nearest.q_values(states), rtol=0, atol=1e-12)
    # Each conclusion weighs 9 rules of its own action (the action scaling keeps the other action's rules far).
    for state in states[:5]:
        for action in (0, 1):
            rows = both.explain(state, action, threshold=0.0)
            assert len(rows) == 9 and {row["antecedents"][-1] for row in rows} == {float(action)}
    # And they differ from every rule weighing in (lam 2 over 96 rules), which is what the window lost would give.
    exact = FiveRuleBase(
        box, spaces.Discrete(2), state_cores=cores, lam=2.0, scaling=["ruspini", "ruspini", 100.0],
        rules={"points": both.rule_points.tolist(), "q": both.rule_q.tolist()},
    )  # fmt: skip
    assert (both.q_values(states) - exact.q_values(states)).abs().max() > 0.1


def test_nearest_rules_leave_learning_on_the_full_grid_with_a_window_unchanged():
    # friq.yml's MountainCar-v0 adds nearest_rules=9 to its window for reductions: learning must be the same, bit for bit.
    window = dict(state_cores=5, neighbourhood=1, lam=2.0, scaling=["ruspini"] * 4 + [100.0])
    models = []
    for extra in ({}, {"nearest_rules": 81}):  # built and trained one after the other: replay samples from np.random
        model = FRIQ("FiveRuleBase", "CartPole-v1", replay=True, batch_size=8, policy_kwargs=dict(window, **extra), seed=2)
        models.append(model.learn(400))
    assert th.equal(models[0].policy.rule_q, models[1].policy.rule_q)
    assert not th.all(models[0].policy.rule_q == 0.0)


def test_a_reduction_with_nearest_rules_does_not_warn_that_the_window_is_lost():
    box = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float64)
    policy = FiveRuleBase(
        box, spaces.Discrete(2), state_cores=[np.linspace(-1.0, 1.0, 5).tolist()] * 2, neighbourhood=1, nearest_rules=9
    )
    policy.rule_q.copy_(th.as_tensor(np.random.default_rng(0).normal(size=policy.n_rules)))
    seen = []

    def validator(rule_base):
        seen.append(rule_base.engine.nearest)  # the k nearest answer for every candidate, the full grid has the window
        return True

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        report = reduce_rule_base(policy, validator, strategies=("min_q",), max_candidates=3)
    assert report.rules_after == 47 and policy.engine.grid is None and policy.engine.nearest == 9
    assert seen == [None, 9, 9, 9]


def test_dont_care_antecedent_adds_no_distance():
    # One rule that does not care about s0: its distance (and so Q~) cannot depend on s0.
    rules = {"points": [[np.nan, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 1.0, 1.0]], "q": [1.0, 5.0, -1.0, 2.0]}
    policy = FiveRuleBase(BOX2, spaces.Discrete(2), state_cores=[[-1, 1], [-1, 1]], rules=rules)
    q = policy.q_values(th.tensor([[-0.9, 0.0], [0.3, 0.0], [0.8, 0.0]], dtype=th.float64))
    assert th.allclose(q[:, 0], th.ones(3, dtype=th.float64))  # exact hit on the don't-care rule for any s0
    varied = policy.q_values(th.tensor([[-0.9, 0.4], [0.8, 0.4]], dtype=th.float64))
    assert not th.allclose(varied[0], varied[1])  # the other rules do care
    assert policy.rules_table()[0]["antecedents"][0] != policy.rules_table()[0]["antecedents"][0]  # NaN


def labelled_policy():
    labels = [["N", "Z", "P"], ["N", "P"], ["L", "R"]]
    return FiveRuleBase(BOX2, spaces.Discrete(2), state_cores=[[-1, 0, 1], [-1, 1]], labels=labels)


@pytest.mark.parametrize("suffix", [".csv", ".json"])
def test_export_then_import_gives_identical_q_values(tmp_path, suffix):
    policy = FiveRuleBase(
        BOX2, spaces.Discrete(2), state_cores=[[-1, 0, 1], [-1, 1]], labels=[["N", "Z", "P"], ["N", "P"], ["L", "R"]]
    )
    policy.rule_q.copy_(th.as_tensor(np.random.default_rng(0).normal(size=policy.n_rules) / 3.0))
    policy.remove_rules([2, 5])
    policy.insert_rules([[np.nan, 0.25, 1.0]], [0.1 + 1e-17])
    path = tmp_path / f"rules{suffix}"
    export_rules(policy, path)
    fresh = FiveRuleBase(
        BOX2, spaces.Discrete(2), state_cores=[[-1, 0, 1], [-1, 1]], labels=[["N", "Z", "P"], ["N", "P"], ["L", "R"]]
    )
    import_rules(fresh, path)
    assert th.equal(fresh.rule_q, policy.rule_q)
    assert th.equal(fresh.rule_points.nan_to_num(9.0), policy.rule_points.nan_to_num(9.0))
    obs = th.as_tensor(np.random.default_rng(1).uniform(-1, 1, (25, 2)))
    assert th.equal(fresh.q_values(obs), policy.q_values(obs))
    text = path.read_text()
    assert ("N" in text) and (("null" in text) if suffix == ".json" else (",," in text or text.count("\n,") > 0))
    assert read_rules(path)["antecedents"] == ["s0", "s1", "action"]


def test_import_checks_the_file(tmp_path):
    policy = sparse_policy()
    bad = tmp_path / "rules.json"
    bad.write_text(json.dumps({"rules": 3}))
    with pytest.raises(ValueError, match="is not a rule file"):
        import_rules(policy, bad)
    with pytest.raises(ValueError, match=r"rule files are \.csv or \.json"):
        export_rules(policy, tmp_path / "rules.txt")
    wide = FiveRuleBase(spaces.Box(-1.0, 1.0, shape=(3,)), spaces.Discrete(2), state_cores=2)
    export_rules(wide, tmp_path / "wide.csv")
    with pytest.raises(ValueError, match="antecedents"):
        import_rules(policy, tmp_path / "wide.csv")
    assert policy.n_rules == 4


def test_places_snap_and_refine():
    places = RulePlaces([[0.0, 1.0], [0.0, 4.0]], min_division=[0.2, 1.5])
    assert places.snap([0.45, 0.9]).tolist() == [0.5, 0.0]  # middle half of [0, 1]: a new place; 0.9 is nearer 0
    assert places.places[0] == [0.0, 0.5, 1.0]
    assert places.snap([0.3, 2.2]).tolist() == [0.25, 2.0]  # refined again (0.25 >= 0.2); [0, 4] -> 2
    # [0, 0.25]: half spacing 0.125 < 0.2, nearer place; 1.0 is halfway in [0, 2]: the upper place (section 6)
    assert places.snap([0.2, 1.0]).tolist() == [0.25, 2.0]
    assert places.snap([-3.0, 9.0]).tolist() == [0.0, 4.0]
    with pytest.raises(ValueError, match="min_division"):
        RulePlaces([[0.0, 1.0]], [0.0])


def test_construction_starts_from_the_corners_and_inserts_on_large_qdiff():
    model = FRIQ(
        "FiveRuleBase",
        GridWorld(size=4),
        learning_rate=0.5,
        gamma=0.9,
        exploration_initial_eps=1.0,
        exploration_final_eps=1.0,
        qdiff_pos_boundary=0.01,
        qdiff_neg_boundary=-0.01,
        policy_kwargs=dict(state_cores=[[0, 1, 2, 3], [0, 1, 2, 3]], construct=True),
        seed=0,
    )
    assert model.policy.n_rules == 2**3
    np.testing.assert_array_equal(model.policy.rule_points.numpy(), corner_points(model.policy.cores))
    model.learn(400)
    points = model.policy.rule_points.numpy()
    assert 2**3 < model.policy.n_rules <= 4 * 4 * 4
    assert set(np.unique(points[:, 0])) <= {0.0, 1.0, 2.0, 3.0}  # on the places (the cores: no refinement)
    assert len(np.unique(points, axis=0)) == len(points)


def test_grown_and_reduced_rule_bases_round_trip_through_save_and_load(tmp_path):
    env = gym.make("sb3_friq/CartPolePaper-v0", initial_state="framework", quantize="two_s1")
    kwargs = paper_policy_kwargs()
    kwargs["construct"] = True
    model = FRIQ(
        "FiveRuleBase", env, gamma=1.0, exploration_initial_eps=0.0, exploration_final_eps=0.0, policy_kwargs=kwargs, seed=0
    )
    model.learn(1500)
    grown = model.policy.n_rules
    assert grown > 32
    for name, change in (("grown", None), ("reduced", [0, 5, grown - 1])):
        if change is not None:
            model.policy.remove_rules(change)
        model.save(tmp_path / name)
        loaded = FRIQ.load(tmp_path / name, env=env)
        assert loaded.policy.n_rules == model.policy.n_rules
        assert th.equal(loaded.policy.rule_points, model.policy.rule_points)
        assert th.equal(loaded.policy.rule_q, model.policy.rule_q)
        assert loaded.rule_places.places == model.rule_places.places
        obs = th.as_tensor(np.random.default_rng(0).uniform(-1, 1, (10, 4)))
        assert th.equal(loaded.policy.q_values(obs), model.policy.q_values(obs))


def test_rule_counts_are_logged(tmp_path):
    model = FRIQ(
        "FiveRuleBase",
        GridWorld(size=3),
        qdiff_pos_boundary=0.01,
        qdiff_neg_boundary=-0.01,
        policy_kwargs=dict(state_cores=[[0, 1, 2], [0, 1, 2]], construct=True),
        seed=0,
    )
    model.set_logger(configure(str(tmp_path), ["json"]))
    model.learn(300, log_interval=1)
    records = [json.loads(line) for line in (tmp_path / "progress.json").read_text().splitlines()]
    counts = [r["rules/count"] for r in records if "rules/count" in r]
    inserted = [r["rules/inserted_per_episode"] for r in records if "rules/inserted_per_episode" in r]
    assert counts[-1] == model.policy.n_rules > 8 and sum(inserted) > 0


def test_convergence_callback_stops_on_two_identical_good_episodes():
    class Model:
        policy = sparse_policy()

    callback = StopOnRuleBaseConvergence(good_reward=10.0, q_tolerance=0.5)
    callback.model = Model()  # type: ignore[assignment]
    callback._on_training_start()
    episode = [{"episode": {"r": 12.0, "l": 30}}]
    no_episode = [{}]
    callback.locals = {"infos": no_episode}
    assert callback._on_step()
    callback.locals = {"infos": episode}
    assert callback._on_step()  # first good episode
    Model.policy.rule_q[0] += 1.0  # a rule moved by more than the tolerance
    assert callback._on_step()
    assert not callback._on_step()  # identical again, nothing moved: converged
    assert callback.converged_at == 3
    bad = StopOnRuleBaseConvergence(good_reward=100.0)
    bad.model = Model()  # type: ignore[assignment]
    bad._on_training_start()
    bad.locals = {"infos": episode}
    assert bad._on_step() and bad._on_step()  # identical but not good enough


def test_bad_construction_input_is_refused_with_a_clear_error():
    policy = sparse_policy()
    with pytest.raises(ValueError, match="not a boolean mask"):
        policy.remove_rules(np.array([True, False, False, True]))
    with pytest.raises(ValueError, match="one consequent per point"):
        policy.insert_rules([[0.5, 0.5, 1.0], [0.25, 0.5, 1.0]], [1.0, 2.0, 3.0])
    assert policy.n_rules == 4
    grid = dict(state_cores=[[0, 1, 2], [0, 1, 2]], construct=True)
    for bad in ("0.5", [0.1, -1.0, 1.0], True):
        with pytest.raises(ValueError, match="min_division"):
            FRIQ("FiveRuleBase", GridWorld(size=3), policy_kwargs=grid, min_division=bad)
    with pytest.raises(ValueError, match="qdiff_pos_boundary must be a number"):
        FRIQ("FiveRuleBase", GridWorld(size=3), policy_kwargs=grid, qdiff_pos_boundary="1")
    with pytest.raises(ValueError, match="takes no construct"):
        FRIQ("TakagiSugenoRuleBase", GridWorld(size=3), policy_kwargs=grid)
    with pytest.warns(UserWarning, match="only act with"):
        FRIQ("FiveRuleBase", GridWorld(size=3), policy_kwargs=dict(state_cores=3), update_threshold=0.2)
    model = FRIQ("FiveRuleBase", GridWorld(size=3), policy_kwargs=grid, min_division=np.float64(0.5))
    assert model.rule_places.min_division == [0.5, 0.5, 0.5]


def test_a_nan_observation_during_construction_updates_no_rule():
    from stable_baselines3.common.vec_env import DummyVecEnv

    from tests.envs import ScriptedEnv

    good = ScriptedEnv(np.array([[0.25, 0.5], [0.5, 0.5]]), rewards=[5.0, 5.0])
    bad = ScriptedEnv(np.array([[0.25, 0.5], [np.nan, 0.5]]), rewards=[5.0, 5.0])
    model = FRIQ(
        "FiveRuleBase",
        DummyVecEnv([lambda: good, lambda: bad]),
        qdiff_pos_boundary=0.01,
        policy_kwargs=dict(state_cores=[[-1.0, 1.0], [-1.0, 1.0]], construct=True),
        seed=0,
    )
    points, q = model.policy.rule_points.clone(), model.policy.rule_q.clone()
    with pytest.raises(ValueError, match="NaN or inf in dimension"):
        model.learn(4)
    assert th.equal(model.policy.rule_points, points) and th.equal(model.policy.rule_q, q)


def test_a_change_of_the_rules_that_changes_nothing_keeps_what_belongs_to_them():
    # Visit counts (alpha_half_visits) and traces belong to the rules: removing nothing, or a reduction that kept
    # nothing, leaves them, so learning goes on as if neither call had been made.
    def model() -> FRIQ:
        kwargs = dict(alpha_half_visits=5.0, trace_decay=0.5, policy_kwargs=dict(state_cores=3), seed=0)
        return FRIQ("FiveRuleBase", GridWorld(3), **kwargs).learn(60)

    # One after the other: both draw from NumPy's global generator.
    untouched = model()
    halfway = untouched.policy.rule_q.clone()
    untouched.learn(60, reset_num_timesteps=False)
    touched = model()
    touched.policy.remove_rules([])
    rules = touched.policy.n_rules
    reduce_rule_base(touched, lambda policy: policy.n_rules == rules, strategies=("min_q",))  # every candidate rejected
    assert th.equal(touched.policy.rule_q, halfway)
    touched.learn(60, reset_num_timesteps=False)
    assert th.equal(touched.policy.rule_q, untouched.policy.rule_q)
    assert np.array_equal(touched.rule_visits, untouched.rule_visits) and touched.rule_visits.sum() > 60
    # A real removal starts them afresh (documented): the counts are those of the steps since.
    touched.policy.remove_rules([0])
    touched.learn(10, reset_num_timesteps=False)
    assert touched.rule_visits.sum() == pytest.approx(10.0)
