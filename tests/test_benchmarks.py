"""The benchmark scripts' --quick modes never overwrite the committed full-run results."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"


def load(name: str):
    spec = importlib.util.spec_from_file_location(f"benchmark_{name}", BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_cartpole_quick_writes_its_own_files(tmp_path):
    cartpole = load("cartpole")
    full, quick = cartpole.result_paths(tmp_path, quick=False), cartpole.result_paths(tmp_path, quick=True)
    assert full["table"].name == "cartpole.md" and full["figure"].name == "cartpole_curves.png"
    assert {path.name for path in quick.values()} == {
        "cartpole_quick.md",
        "cartpole_quick.json",
        "cartpole_quick_curves.png",
        "eval_quick",
    }
    assert not set(full.values()) & set(quick.values())
    # FRIQ without settings (--friq defaults) writes beside them, overwriting neither.
    defaults, defaults_quick = (cartpole.result_paths(tmp_path, quick=q, friq="defaults") for q in (False, True))
    assert defaults["table"].name == "cartpole_defaults.md" and defaults_quick["evaluations"].name == "eval_defaults_quick"
    assert len(set(full.values()) | set(quick.values()) | set(defaults.values()) | set(defaults_quick.values())) == 16
    # The committed results are the full run's.
    assert (BENCHMARKS / "results" / full["table"].name).is_file()


def test_run_resume_keeps_earlier_runs_and_refuses_another_protocol(tmp_path, monkeypatch):
    import json
    import sys

    import pytest

    run = load("run")
    base = ["run.py", "--envs", "CartPole-v1", "--algos", "friq", "--budget-scale", "0.004", "--evals", "2"]
    base += ["--episodes", "1", "--out", str(tmp_path)]
    monkeypatch.setattr(sys, "argv", [*base, "--seeds", "1"])
    run.main()
    first = json.loads((tmp_path / "CartPole-v1.json").read_text())["rows"]
    monkeypatch.setattr(sys, "argv", [*base, "--seeds", "2", "--resume"])
    run.main()
    data = json.loads((tmp_path / "CartPole-v1.json").read_text())
    assert [(r["algo"], r["seed"]) for r in data["rows"]] == [("friq", 0), ("friq", 1)]
    assert data["rows"][0] == first[0]  # seed 0 was kept, not run again
    assert len(data["commands"]) == 2 and "--resume" in data["commands"][1]["command"]
    assert "--resume" in (tmp_path / "run.md").read_text()
    monkeypatch.setattr(sys, "argv", [*base[:-2], "--out", str(tmp_path), "--evals", "3", "--seeds", "3", "--resume"])
    with pytest.raises(SystemExit, match="use another --out"):
        run.main()
    # Other FRIQ settings for the env (a changed friq.yml) do not mix with the runs already written either.
    from sb3_friq.zoo import DEFAULT_CONF_FILE

    changed = tmp_path / "friq.yml"
    changed.write_text(DEFAULT_CONF_FILE.read_text().replace("averaging_start: 0.1", "averaging_start: 0.2", 1))
    monkeypatch.setattr(sys, "argv", [*base, "--seeds", "3", "--resume", "--conf-file", str(changed)])
    with pytest.raises(SystemExit, match="use another --out"):
        run.main()
    assert len(json.loads((tmp_path / "CartPole-v1.json").read_text())["rows"]) == 2


def test_run_perturb_moves_each_initial_consequent_on_its_own_and_is_recorded(tmp_path, monkeypatch):
    import json
    import sys

    import numpy as np
    import pytest

    from sb3_friq.zoo import DEFAULT_CONF_FILE

    run = load("run")
    plain, _ = run.make_model("friq", "CartPole-v1", 0, DEFAULT_CONF_FILE)
    moved = {k: run.make_model("friq", "CartPole-v1", 0, DEFAULT_CONF_FILE, 1e-3, k)[0] for k in (1, 2)}
    q_plain = plain.policy.rule_q.numpy()
    shifts = {k: model.policy.rule_q.numpy() - q_plain for k, model in moved.items()}
    for k, model in moved.items():
        assert np.all(np.abs(shifts[k]) <= 1e-3) and np.unique(shifts[k]).size == plain.policy.n_rules
        assert np.array_equal(model.policy.rule_points.numpy(), plain.policy.rule_points.numpy())
    assert not np.allclose(shifts[1], shifts[2])  # --perturb-seed picks the draws
    again, _ = run.make_model("friq", "CartPole-v1", 0, DEFAULT_CONF_FILE, 1e-3, 1)
    assert np.array_equal(again.policy.rule_q.numpy(), moved[1].policy.rule_q.numpy())
    # The protocol records it, and --resume does not mix perturbed runs with plain ones or with other draws.
    base = ["run.py", "--envs", "CartPole-v1", "--algos", "friq", "--budget-scale", "0.004", "--evals", "2"]
    base += ["--episodes", "1", "--out", str(tmp_path), "--seeds", "1"]
    monkeypatch.setattr(sys, "argv", [*base, "--perturb", "1e-9", "--perturb-seed", "3"])
    run.main()
    protocol = json.loads((tmp_path / "CartPole-v1.json").read_text())["protocol"]
    assert (protocol["perturb"], protocol["perturb_seed"]) == (1e-9, 3)
    for other in ([], ["--perturb", "1e-9", "--perturb-seed", "4"]):
        monkeypatch.setattr(sys, "argv", [*base, *other, "--resume"])
        with pytest.raises(SystemExit, match="use another --out"):
            run.main()


def test_summarize_sweep_keeps_the_first_row_and_compares_seed_by_seed(tmp_path, capsys, monkeypatch):
    import json
    import sys

    summarize = load("summarize_sweep")
    assert summarize.parse_seeds("0-2,140,150-151") == [0, 1, 2, 140, 150, 151]
    rows = [
        dict(setting="base", seed=1, final20=400.0),
        dict(setting="base", seed=2, final20=500.0),
        dict(setting="new", seed=1, final20=480.0),
        dict(setting="new", seed=2, final20=450.0),
        dict(candidate="new", seed=3, final=490.0),  # sweep.py's keys; seed 3 has no baseline row
    ]
    first = tmp_path / "first.jsonl"
    first.write_text("\n".join(json.dumps(row) for row in rows) + "\nnot a row\n")
    later = tmp_path / "later.jsonl"
    later.write_text(json.dumps(dict(setting="new", seed=1, final20=0.0)) + "\n")  # a repeat: the first row wins
    assert summarize.load_finals([first, later])["new"] == {1: 480.0, 2: 450.0, 3: 490.0}
    monkeypatch.setattr(sys, "argv", ["summarize_sweep.py", str(first), str(later), "--seeds", "1-3", "--baseline", "base"])
    summarize.main()
    lines = capsys.readouterr().out.splitlines()
    assert "| base | 2 (of 3) | 1 | 450.0 |  |" in lines
    assert "| new | 3 | 2 | 473.3 | 1 / 1 |" in lines
    # --env keeps one env's rows of a file that holds several (benchmarks/defaults_elsewhere.py's).
    mixed = tmp_path / "mixed.jsonl"
    mixed.write_text(
        "\n".join(json.dumps(dict(env=env, candidate="c", seed=1, final20=value)) for env, value in (("A", -1.0), ("B", -2.0)))
    )
    assert summarize.load_finals([mixed], env="B") == {"c": {1: -2.0}} and summarize.load_finals([mixed])["c"] == {1: -1.0}


def test_summarize_ensemble_checks_each_goal_and_the_spread_over_perturbations(tmp_path, capsys, monkeypatch):
    import json
    import sys

    import numpy as np

    summarize = load("summarize_ensemble")
    assert summarize.goal_met("Acrobot-v1", np.array([-80.0, -90.0])) and not summarize.goal_met(
        "Acrobot-v1", np.array([-80.0, -90.1])
    )
    assert not summarize.goal_met("MountainCar-v0", np.array([-100.0, -100.0, -110.5]))
    assert summarize.goal_met("MountainCar-v0", np.array([-100.0, -110.0]))
    assert not summarize.goal_met("CartPole-v1", np.array([500.0] * 4 + [474.9]))
    assert summarize.goal_met("CartPole-v1", np.array([475.0] * 5))
    for name, protocol, finals in [
        ("plain", {}, {0: -90.0, 1: -80.0, 2: -70.0}),
        ("p1", dict(perturb=1e-6, perturb_seed=1), {0: -100.0, 1: -80.0}),  # seed 2 missing: left out
    ]:
        (tmp_path / name).mkdir()
        rows = [dict(algo="friq", seed=s, final_mean=v) for s, v in finals.items()] + [dict(algo="dqn", seed=0, final_mean=0)]
        (tmp_path / name / "Acrobot-v1.json").write_text(json.dumps(dict(protocol=protocol, rows=rows)))
    monkeypatch.setattr(sys, "argv", ["summarize_ensemble.py", str(tmp_path / "plain"), str(tmp_path / "p1")])
    summarize.main()
    out = capsys.readouterr().out
    assert "Acrobot-v1, seeds 0, 1;" in out
    assert "| plain (as it is) | -90.00 | -80.00 | -85.00 | yes |" in out
    assert "| p1 (perturb 1e-06, draw 1) | -100.00 | -80.00 | -90.00 | no |" in out
    assert "| mean over the 2 runs | -95.00 | -80.00 | -87.50 | |" in out
    assert "goal met by 1 of 2; per-seed range of the finals 10.00, 0.00 (median 5.00)" in out
    assert "all agree: 1 of 2" in out and "CartPole-v1" not in out


def test_summarize_ensemble_against_pairs_each_seed_run_with_the_baselines_of_the_same_seed_and_draw(
    tmp_path, capsys, monkeypatch
):
    import json
    import sys

    import pytest

    summarize = load("summarize_ensemble")

    def folder(name, protocol, finals):
        (tmp_path / name).mkdir()
        rows = [dict(algo="friq", seed=s, final_mean=v, final_std=-v / 10) for s, v in finals.items()]
        (tmp_path / name / "Pendulum-v1.json").write_text(json.dumps(dict(protocol=protocol, rows=rows)))
        return str(tmp_path / name)

    draw1 = dict(perturb=1e-6, perturb_seed=1)
    candidate = [folder("c0", {}, {0: -150.0, 1: -160.0}), folder("c1", draw1, {0: -140.0, 1: -200.0})]
    # The baseline's folders come in another order, and its seed 1 of draw 1 is missing: left out of the pairs.
    baseline = [folder("b1", draw1, {0: -150.0}), folder("b0", {}, {0: -170.0, 1: -150.0})]
    monkeypatch.setattr(sys, "argv", ["summarize_ensemble.py", *candidate, "--against", *baseline])
    summarize.main()
    out = capsys.readouterr().out
    # Pairs: (plain, 0) +20, (plain, 1) -10, (draw 1, 0) +10.
    assert "3 seed-runs paired by seed and draw (1 of the candidate unpaired, left out): mean -150.00 against -156.67" in out
    # Differences 20, -10, 10: standard deviation 15.28, standard error 15.28 / sqrt(3); per seed (0: 20 and 10, 1: -10)
    # the mean differences 15 and -10, standard error 12.5.
    assert "difference +6.67 (standard error 8.82; over the 2 seeds' mean differences 12.50), higher in 2, lower in 1" in out
    # Pendulum's goal threshold is -170: of the 4 candidate seed-runs in the table, -200 lies below it.
    assert "seed-runs below -170: 1 of 4; worst -200.00" in out
    # The episodes' spread of the table's 4 seed-runs: 15, 16, 14 and 20, median 15.5.
    assert "median standard deviation over a seed-run's final episodes 15.50" in out
    monkeypatch.setattr(sys, "argv", ["summarize_ensemble.py", *candidate, "--against", *baseline, "--without-below", "-160"])
    summarize.main()
    # Without the pair whose baseline ended below -160 (plain seed 0, -170): differences -10 and 10.
    assert "without the 1 pairs whose --against run ended below -160: difference +0.00 (standard error 10.00)" in (
        capsys.readouterr().out
    )
    monkeypatch.setattr(sys, "argv", ["summarize_ensemble.py", *candidate, "--against", *baseline, "--without-below", "0"])
    summarize.main()
    assert "every --against run of these pairs ended below 0" in capsys.readouterr().out
    # The baseline's -170 is a paired run's; its unpaired runs do not count (b1 has none below it, so add one).
    assert "worst paired seed-run -160.00 against -170.00" in out
    other = folder("b2", dict(perturb=1e-6, perturb_seed=2), {0: -500.0})  # a draw the candidate lacks: no pair
    monkeypatch.setattr(sys, "argv", ["summarize_ensemble.py", *candidate, "--against", *baseline, other])
    summarize.main()
    assert "worst paired seed-run -160.00 against -170.00" in capsys.readouterr().out
    (tmp_path / "longer").mkdir()
    rows = [dict(algo="friq", seed=0, final_mean=-1.0)]
    (tmp_path / "longer" / "Pendulum-v1.json").write_text(json.dumps(dict(protocol=dict(episodes=50), rows=rows)))
    (tmp_path / "c0" / "Pendulum-v1.json").write_text(
        json.dumps(dict(protocol=dict(episodes=20), rows=[dict(algo="friq", seed=0, final_mean=-150.0)]))
    )
    monkeypatch.setattr(sys, "argv", ["summarize_ensemble.py", str(tmp_path / "c0"), "--against", str(tmp_path / "longer")])
    with pytest.raises(SystemExit, match="another protocol"):
        summarize.main()
    repeated = [baseline[1], folder("b0again", {}, {0: -170.0})]  # seed 0 of the plain draw twice
    monkeypatch.setattr(sys, "argv", ["summarize_ensemble.py", *candidate, "--against", *repeated])
    with pytest.raises(SystemExit, match="the same draw"):
        summarize.main()
    # One draw split over two folders of other seeds (run.py in two processes) reads as one run of that draw.
    split = [folder("c0a", {}, {0: -150.0}), folder("c0b", {}, {1: -160.0}), candidate[1]]
    capsys.readouterr()
    monkeypatch.setattr(sys, "argv", ["summarize_ensemble.py", *split, "--against", *baseline])
    summarize.main()
    merged = capsys.readouterr().out
    assert "| c0a+c0b (as it is) | -150.00 | -160.00 | -155.00 |" in merged
    # Pairs: seeds 0 and 1 as they are (-150 against -170, -160 against -150) and seed 0 of draw 1 (-140 against -150).
    assert "3 seed-runs paired by seed and draw" in merged and "difference +6.67" in merged
    assert "higher in 2, lower in 1" in merged
    folder("c0c", {"episodes": 50}, {1: -160.0})
    monkeypatch.setattr(sys, "argv", ["summarize_ensemble.py", split[0], str(tmp_path / "c0c")])
    with pytest.raises(SystemExit, match="under other protocols"):
        summarize.main()
    twice = [dict(algo="friq", seed=0, final_mean=-150.0), dict(algo="friq", seed=0, final_mean=-100.0)]
    (tmp_path / "b1" / "Pendulum-v1.json").write_text(json.dumps(dict(protocol=draw1, rows=twice)))
    monkeypatch.setattr(sys, "argv", ["summarize_ensemble.py", *candidate, "--against", *baseline])
    with pytest.raises(SystemExit, match="a seed more than once"):
        summarize.main()


def test_summarize_swap_refuses_repeated_seeds_and_mixed_files_and_pools_draws(tmp_path, capsys, monkeypatch):
    import json
    import sys

    import pytest

    summarize = load("summarize_swap")

    def write(name, rows, episodes=100):
        path = tmp_path / name
        returns = [{"as learnt": {"held_out": w}, "every rule": {"held_out": e}} for _, w, e in rows]
        records = [dict(env="Acrobot-v1", seed=row[0], episodes=episodes, returns=r) for row, r in zip(rows, returns)]
        path.write_text("\n".join(json.dumps(r) for r in records) + "\n")
        return str(path)

    plain = write("plain.jsonl", [(100, -90.0, -80.0), (101, -90.0, -95.0)])
    draw = write("draw.jsonl", [(100, -100.0, -70.0), (101, -90.0, -90.0)])
    monkeypatch.setattr(sys, "argv", ["summarize_swap.py", plain])
    summarize.main()
    assert "| every rule | -80.00, -95.00 | -87.50 | 1 / 1 |" in capsys.readouterr().out
    for argv, match in [([plain, draw], "more than once"), ([plain, write("other.jsonl", [(102, 0, 0)], 20)], "mix episodes")]:
        monkeypatch.setattr(sys, "argv", ["summarize_swap.py", *argv])
        with pytest.raises(SystemExit, match=match):
            summarize.main()
    monkeypatch.setattr(sys, "argv", ["summarize_swap.py", "--pooled", plain, draw])
    summarize.main()
    out = capsys.readouterr().out
    assert "4 (file, seed) pairs from 2 files; as learnt: mean -92.50" in out
    assert "| every rule | mean -83.75 | higher / lower 2 / 1 | gain median 5.00, smallest -5.00, largest 30.00 |" in out


def test_averaged_evals_counts_drops_and_restores_the_rule_base(monkeypatch):
    import numpy as np

    from sb3_friq import FRIQ

    monkeypatch.syspath_prepend(str(BENCHMARKS))  # the script imports cartpole_sweep's settings, as when run from there
    averaged = load("averaged_evals")
    assert averaged.no_drop([100.0, 480.0, 500.0], 490.0)
    assert not averaged.no_drop([100.0, 480.0, 470.0], 500.0)  # a drop after the first 475
    assert not averaged.no_drop([500.0, 500.0], 474.0)  # the final return counts
    assert not averaged.no_drop([100.0, 200.0], 300.0)  # never reached
    assert averaged.no_drop([100.0, 200.0], 480.0)  # reached at the end only
    model = FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=dict(state_cores=3), seed=0)
    before = np.array(model.policy.q_array, copy=True)
    # Consequents that make action 1 win everywhere: the cart drifts and the pole falls fast.
    pushing_right = np.tile([0.0, 1.0], model.policy.n_rules // 2)
    assert averaged.evaluate_with(model, pushing_right, seed=0, episodes=2) < 50
    np.testing.assert_array_equal(model.policy.q_array, before)


def test_averaged_evals_summary_counts_runs_without_a_drop(tmp_path, monkeypatch):
    import json

    monkeypatch.syspath_prepend(str(BENCHMARKS))
    averaged = load("averaged_evals")
    rows = [
        dict(setting="base", seed=1, final20=dict(online=500.0), no_drop=dict(online=False)),
        dict(setting="base", seed=2, final20=dict(online=400.0), no_drop=dict(online=False)),
        dict(setting="new", seed=1, final20=dict(online=None, predict=480.0), no_drop=dict(predict=True)),
        dict(setting="new", seed=2, final20=dict(online=None, predict=490.0), no_drop=dict(predict=True)),
        dict(setting="new", seed=9, final20=dict(online=None, predict=0.0), no_drop=dict(predict=False)),  # not chosen
    ]
    path = tmp_path / "runs.jsonl"
    path.write_text("\n".join(json.dumps(row) for row in rows) + "\n")
    lines = averaged.summarize([str(path)], seeds=[1, 2], baseline="base:online")
    assert "| base | online | 2 | 0 | 1 | 450.0 |  |" in lines
    assert "| new | predict | 2 | 2 | 2 | 485.0 | 1 / 1 |" in lines
    assert not any("| new | online |" in line for line in lines)  # no final return: no row


def test_run_set_changes_the_entries_of_the_envs_run_and_the_protocol_records_it(tmp_path, monkeypatch):
    import json
    import sys

    import pytest
    import yaml

    from sb3_friq.zoo import DEFAULT_CONF_FILE

    run = load("run")
    changed = run.conf_with_settings(DEFAULT_CONF_FILE, ["CartPole-v1"], ["gamma=0.9", "consequent_bounds=[0.0, 20.0]"])
    conf, default = yaml.safe_load(changed.read_text()), yaml.safe_load(DEFAULT_CONF_FILE.read_text())
    assert conf["CartPole-v1"] == {**default["CartPole-v1"], "gamma": 0.9, "consequent_bounds": [0.0, 20.0]}
    assert {env: entry for env, entry in conf.items() if env != "CartPole-v1"} == {
        env: entry for env, entry in default.items() if env != "CartPole-v1"
    }
    model, _ = run.make_model("friq", "CartPole-v1", 0, changed)
    assert model.gamma == 0.9 and model.consequent_bounds == (0.0, 20.0)
    # YAML 1.1 reads 1e-4 as a string; the values here are read as numbers.
    exponents = run.conf_with_settings(
        DEFAULT_CONF_FILE, ["Pendulum-v1"], ["learning_rate=1e-4", "consequent_bounds=[-8.14e2, 0]"]
    )
    entry = yaml.safe_load(exponents.read_text())["Pendulum-v1"]
    assert entry["learning_rate"] == 1e-4 and entry["consequent_bounds"] == [-814.0, 0]
    assert run.make_model("friq", "Pendulum-v1", 0, exponents)[0].consequent_bounds == (-814.0, 0.0)
    for bad in (["gamma"], ["=0.9"], ["gamma="]):
        with pytest.raises(SystemExit, match="key=value"):
            run.conf_with_settings(DEFAULT_CONF_FILE, ["CartPole-v1"], bad)
    with pytest.raises(SystemExit, match="no entry for Nope-v0"):
        run.conf_with_settings(DEFAULT_CONF_FILE, ["Nope-v0"], ["gamma=0.9"])
    base = ["run.py", "--envs", "CartPole-v1", "--algos", "friq", "--budget-scale", "0.004", "--evals", "2"]
    base += ["--episodes", "1", "--out", str(tmp_path), "--seeds", "1"]
    monkeypatch.setattr(sys, "argv", [*base, "--set", "gamma=0.9"])
    run.main()
    protocol = json.loads((tmp_path / "CartPole-v1.json").read_text())["protocol"]
    assert "'gamma': 0.9" in protocol["friq_settings"]
    assert "FRIQ settings: sb3_friq/hyperparams/friq.yml with gamma=0.9 in CartPole-v1" in (tmp_path / "run.md").read_text()
    monkeypatch.setattr(sys, "argv", [*base, "--resume"])  # the entry as it is does not mix with the candidate
    with pytest.raises(SystemExit, match="use another --out"):
        run.main()


def test_study_trials_ranks_the_trials_and_writes_the_entries_they_trained_with(tmp_path, capsys):
    import optuna
    import pytest
    import yaml

    from sb3_friq import FRIQ
    from sb3_friq.zoo import DEFAULT_CONF_FILE, FRIQSampler, read_hyperparams

    study_trials = load("study_trials")
    storage = f"sqlite:///{tmp_path / 'friq_optuna.db'}"
    entry = read_hyperparams(DEFAULT_CONF_FILE, "Pendulum-v1")
    sampler = FRIQSampler("Pendulum-v1", wrapper_class=entry["wrapper_class"])
    study = optuna.create_study(
        study_name="friq_Pendulum-v1", storage=storage, sampler=optuna.samplers.RandomSampler(seed=0), direction="maximize"
    )
    for value in (-500.0, -150.0, -300.0):
        trial = study.ask()
        sampler(trial)
        study.tell(trial, value)
    pruned = study.ask()
    sampler(pruned)
    study.tell(pruned, state=optuna.trial.TrialState.PRUNED)
    study_trials.main(["--storage", storage, "--env", "Pendulum-v1", "--top", "2", "--write-conf", str(tmp_path / "conf")])
    out = capsys.readouterr().out
    assert "4 trials (complete 3, pruned 1)" in out
    rows = [line for line in out.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert [row.split(" | ")[0:2] for row in rows] == [["| 1", "-150.00"], ["| 2", "-300.00"]]  # best first, top 2 only
    assert sorted(path.name for path in (tmp_path / "conf").iterdir()) == ["trial1.yml", "trial2.yml"]
    # The written entry is the trial's values over the yml entry (the wrapper and unsampled keys kept), and it builds
    # the model the trial built; every other entry is the shipped file's.
    written = yaml.safe_load((tmp_path / "conf" / "trial1.yml").read_text())
    shipped = yaml.safe_load(DEFAULT_CONF_FILE.read_text())
    params = study.trials[1].params
    assert written["Pendulum-v1"] == {**shipped["Pendulum-v1"], **sampler.convert_for_rl_zoo3(params)}
    assert {env: e for env, e in written.items() if env != "Pendulum-v1"} == {
        env: e for env, e in shipped.items() if env != "Pendulum-v1"
    }
    rerun = read_hyperparams(tmp_path / "conf" / "trial1.yml", "Pendulum-v1")
    assert rerun["wrapper_class"] is not None
    env = rerun["wrapper_class"](__import__("gymnasium").make("Pendulum-v1"))
    model = FRIQ("FiveRuleBase", env, seed=0, **rerun["kwargs"])
    expected = FRIQ("FiveRuleBase", env, seed=0, **sampler.convert(params))
    assert model.policy.n_rules == expected.policy.n_rules and model.gamma == expected.gamma
    assert model.target_update_interval == expected.target_update_interval and model.replay == expected.replay
    with pytest.raises(SystemExit, match="no study named 'friq_Acrobot-v1'"):
        study_trials.main(["--storage", storage, "--env", "Acrobot-v1"])
    # --enqueue: the next trial the sampler draws has these values (numbers for the string choices read as meant).
    enqueued = ["cores=13", "replay=true", "n_steps=3", "batch_size=32", "target_update_interval=500", "neighbourhood=none"]
    study_trials.main(["--storage", storage, "--env", "Pendulum-v1", "--enqueue", *enqueued])
    kwargs = sampler(study.ask())
    assert kwargs["policy_kwargs"]["state_cores"] == 13 and kwargs["replay"] and kwargs["n_steps"] == 3
    assert (
        kwargs["batch_size"] == 32
        and kwargs["target_update_interval"] == 500
        and "neighbourhood" not in kwargs["policy_kwargs"]
    )
    for bad in (["cores"], ["nope=1"], ["cores="]):
        with pytest.raises(SystemExit, match="is not key=value with a key of FRIQSampler"):
            study_trials.main(["--storage", storage, "--env", "Pendulum-v1", "--enqueue", *bad])


def test_cartpole_study_scores_runs_by_the_goal_and_its_preset_point_is_the_preset(tmp_path, monkeypatch, capsys):
    import json

    import pytest

    from sb3_friq.presets import preset

    study_script = load("cartpole_study")
    # A run scores its worst return from the first one at >= 475 on (the final included), else its final return.
    assert study_script.run_score([100.0, 480.0, 500.0], 490.0) == 480.0
    assert study_script.run_score([100.0, 480.0, 470.0], 500.0) == 470.0  # a drop: below 475
    assert study_script.run_score([500.0, 500.0], 474.0) == 474.0  # the final return counts
    assert study_script.run_score([100.0, 300.0], 200.0) == 200.0  # never reached: the final return
    # When a run first reaches 475, and how many evaluations from a step on (the final included) are below it, whether
    # or not the run had reached 475 by then: a later first reach does not spare a setting its early dips.
    assert study_script.first_step_at([100.0, 480.0, 470.0], 500.0) == 10_000
    assert study_script.first_step_at([100.0, 300.0], 480.0) == 10_000  # only the final (at the last evaluation's step)
    assert study_script.first_step_at([100.0, 300.0], 200.0) is None
    curve = [100.0, 200.0, 480.0, 470.0, 500.0]
    assert study_script.below_from(curve, 500.0, 5_000) == 3  # 100, 200 and 470
    assert study_script.below_from(curve, 474.0, 20_000) == 2  # 470 at 20,000 and the final 474
    assert study_script.below_from(curve, 500.0, 25_000) == 0
    assert study_script.below_from(curve, 474.0, 0) == 4  # from the start: every evaluation and the final
    assert study_script.cores_for(5, 2.0, 1.0) == [-2.0, -1.0, 0.0, 1.0, 2.0]
    packed = study_script.cores_for(7, 0.21, 2.0)
    assert packed[0] == -0.21 and packed[3] == 0.0 and packed[-1] == 0.21 and packed[4] == pytest.approx(0.21 / 9, abs=1e-6)
    # The enqueued point is the preset up to its cores' spacing (within 0.01 of each hand-placed core).
    point = study_script.friq_kwargs(study_script.PRESET_POINT)
    documented = preset("CartPole-v1", hand_placed=True)  # the documented settings when the study ran
    assert point["gamma"] == documented["gamma"] and point["averaging_start"] == documented["averaging_start"]
    assert point["policy_kwargs"]["q_init"] == pytest.approx(documented["policy_kwargs"]["q_init"])
    for ours, theirs in zip(point["policy_kwargs"]["state_cores"], documented["policy_kwargs"]["state_cores"]):
        assert ours == pytest.approx(theirs, abs=0.01)
    for progress in (1.0, 0.5, 0.25, 0.0):
        assert point["learning_rate"](progress) == pytest.approx(documented["learning_rate"](progress))

    # A study over stand-in runs: the trial's value is the mean run score, pruned trials keep their runs.
    def stand_in(kwargs, seed, steps=50_000):
        final = 500.0 if kwargs["gamma"] > 0.95 else 300.0
        return dict(seed=seed, evals=[480.0], final20=final, score=study_script.run_score([480.0], final), wall=0.0)

    monkeypatch.setattr(study_script, "run", stand_in)
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    monkeypatch.setattr(
        "sys.argv",
        ["cartpole_study.py", "--storage", storage, "--enqueue-preset", "--trials", "3", "--seeds", "1", "2", "--top", "3"],
    )
    study_script.main()
    out = capsys.readouterr().out
    first = json.loads(out.splitlines()[0])
    assert first["number"] == 0 and first["params"]["one_minus_gamma"] == 0.05 and first["value"] == 300.0
    study = study_script.load(storage, "friq_cartpole")
    assert len(study.trials) == 3
    for trial in study.trials:
        expected = 480.0 if trial.params["one_minus_gamma"] < 0.05 else 300.0
        assert trial.value == expected and len(trial.user_attrs["runs"]) == 2
    assert "| 0 | 300.0 | 0/2 | 0/2 | 300.0 | 300.0, 300.0 |" in out

    # --rerun runs the preset and the named trials on other seeds; --summarize pairs each with the preset seed by seed.
    out = tmp_path / "runs.jsonl"
    monkeypatch.setattr(
        "sys.argv", ["cartpole_study.py", "--storage", storage, "--rerun", "0", "1", "--seeds", "7", "--out", str(out)]
    )
    study_script.main()
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert [(row["setting"], row["seed"]) for row in rows] == [("preset", 7), ("trial0", 7), ("trial1", 7)]
    assert rows[0]["final20"] == 300.0  # the preset's gamma is 0.95: the stand-in's 300
    lines = study_script.summarize([str(out)], seeds=[7])
    # (the stand-in's one evaluation, 480 at 5,000 steps; from 15,000 on only its final 300 counts, below 475)
    assert "| preset | 1 | 0 | 0 | 300.0 | 300.0 |  | 5,000 | 0 | 1 |" in lines
    higher = "1 / 0" if study.trials[1].params["one_minus_gamma"] < 0.05 else "0 / 0"
    assert any(line.startswith("| trial1 | 1 |") and f"| {higher} | 5,000 |" in line for line in lines)

    # --export writes the runs a trial scored in the study, in the rerun format.
    exported = tmp_path / "study_runs.jsonl"
    monkeypatch.setattr("sys.argv", ["cartpole_study.py", "--storage", storage, "--export", "0", "--out", str(exported)])
    study_script.main()
    rows = [json.loads(line) for line in exported.read_text().splitlines()]
    assert [(row["setting"], row["seed"], row["final20"]) for row in rows] == [("trial0", 1, 300.0), ("trial0", 2, 300.0)]

    # --variants runs named settings without a study: the preset with replacing traces differs from it in those keys only.
    named = study_script.variants()
    traced = named["preset+replacing0.9"]
    assert set(named["preset"]) == set(documented) and set(traced) == set(documented) | {"trace_decay", "trace_kind"}
    for key, value in documented.items():
        if key == "learning_rate":  # a schedule object: compare its values
            assert [traced[key](p) for p in (1.0, 0.5, 0.0)] == [value(p) for p in (1.0, 0.5, 0.0)]
        else:
            assert traced[key] == value and named["preset"][key] == value
    assert (traced["trace_decay"], traced["trace_kind"]) == (0.9, "replacing")
    variant_runs = tmp_path / "variants.jsonl"
    monkeypatch.setattr(
        "sys.argv",
        ["cartpole_study.py", "--variants", "preset+replacing0.9", "preset", "--seeds", "4", "--out", str(variant_runs)],
    )
    study_script.main()
    rows = [json.loads(line) for line in variant_runs.read_text().splitlines()]
    assert [(row["setting"], row["seed"]) for row in rows] == [("preset+replacing0.9", 4), ("preset", 4)]
    with pytest.raises(ValueError, match="unknown variants"):
        study_script.run_variants(["preset+dutch"], [4], str(variant_runs))


def test_gym_reduction_validates_with_the_tolerance_asked_for_and_records_it(monkeypatch, capsys, tmp_path):
    import json
    import sys

    from sb3_friq.rule_io import read_rules

    monkeypatch.syspath_prepend(str(BENCHMARKS))
    reduction_script = load("gym_reduction")
    tolerances = []

    lockstep = []

    seeds = []

    class RecordingValidator(reduction_script.GreedyValidator):
        def __init__(self, *args, **kwargs):
            tolerances.append(kwargs["reward_tolerance"])
            seeds.append(kwargs["seed"])
            super().__init__(*args, **kwargs)
            lockstep.append(self.lockstep)

    monkeypatch.setattr(reduction_script, "GreedyValidator", RecordingValidator)
    argv = ["gym_reduction.py", "--env", "CartPole-v1", "--settings", "defaults", "--seeds", "3", "--budget", "300"]
    argv += ["--max-candidates", "1", "--validation-episodes", "1", "--held-out-episodes", "1"]
    monkeypatch.setattr(sys, "argv", [*argv, "--validation-tolerance", "0.025", "--export-rules", str(tmp_path)])
    reduction_script.main()
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert tolerances == [0.025] and result["validation_tolerance"] == 0.025
    assert result["rules_after"] <= result["rules_before"]
    # The reduced controller is written out, one row per rule.
    exported = read_rules(tmp_path / "CartPole-v1_defaults_seed3_reduced.csv")
    assert len(exported["q"]) == result["rules_after"]
    plain_rules = (tmp_path / "CartPole-v1_defaults_seed3_reduced.csv").read_text()
    perturb = ["--perturb", "1e-6", "--perturb-seed", "2", "--export-rules", str(tmp_path)]
    monkeypatch.setattr(sys, "argv", [*argv, *perturb])  # 5 % unless asked otherwise
    reduction_script.main()
    assert tolerances == [0.025, 0.05]
    perturbed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert perturbed["validation_tolerance"] == 0.05 and (perturbed["perturb"], perturbed["perturb_seed"]) == (1e-6, 2)
    # A perturbed twin writes its own file and leaves the plain run's.
    assert len(read_rules(tmp_path / "CartPole-v1_defaults_seed3_perturb2_reduced.csv")["q"]) == perturbed["rules_after"]
    assert (tmp_path / "CartPole-v1_defaults_seed3_reduced.csv").read_text() == plain_rules
    # The validation episodes run in lockstep unless --sequential-validation asks for one after the other.
    monkeypatch.setattr(sys, "argv", [*argv, "--validation-tolerance", "0.025", "--sequential-validation"])
    reduction_script.main()
    sequential = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert lockstep == [True, True, False] and sequential["sequential_validation"] and not result["sequential_validation"]
    assert {
        key: value
        for key, value in sequential.items()
        if key not in ("train_s", "reduce_s", "report", "sequential_validation")
    } == {
        key: value for key, value in result.items() if key not in ("train_s", "reduce_s", "report", "sequential_validation")
    }  # the same run, reduced the same way
    assert result["confirm_episodes"] == 0 and result["confirmation"] is None
    # --confirm-episodes: a second validator, on reset seeds 40,000 + i and with the same tolerance, checks the result.
    monkeypatch.setattr(sys, "argv", [*argv, "--validation-tolerance", "0.025", "--confirm-episodes", "2"])
    reduction_script.main()
    confirmed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert tolerances[-2:] == [0.025, 0.025] and seeds[-2:] == [20_000, 40_000] and confirmed["confirm_episodes"] == 2
    confirmation = confirmed["confirmation"]
    # (stepping back keeps an earlier, so no smaller, rule base)
    assert confirmation["rules_kept"] == confirmed["rules_after"] >= confirmation["rules_reduced"]
    assert confirmation["checks"] >= 1
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    assert "confirmed on 2 ep." in load("summarize_reduction").protocol(confirmed)


def test_gym_reduction_replays_exported_rules_to_the_digit_and_reports_the_paired_standard_error(
    monkeypatch, capsys, tmp_path
):
    import json
    import sys

    monkeypatch.syspath_prepend(str(BENCHMARKS))
    reduction_script = load("gym_reduction")
    argv = ["gym_reduction.py", "--env", "CartPole-v1", "--settings", "defaults", "--seeds", "3", "--budget", "300"]
    argv += ["--max-candidates", "1", "--validation-episodes", "1", "--held-out-episodes", "3"]
    monkeypatch.setattr(sys, "argv", [*argv, "--export-rules", str(tmp_path)])
    reduction_script.main()
    reduced = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert reduced["rules_after"] < reduced["rules_before"]
    monkeypatch.setattr(sys, "argv", [*argv, "--rules-from", str(tmp_path), "--episode-returns"])
    reduction_script.main()
    replayed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    before, after = replayed.pop("held_out_returns_before"), replayed.pop("held_out_returns_after")
    assert len(before) == len(after) == 3 and "held_out_returns_before" not in reduced
    assert np.mean(before) == reduced["held_out_before"] and np.mean(after) == reduced["held_out_after"]
    # The same training, then the exported rules instead of a reduction: every held-out figure repeats.
    for key in ("rules_before", "rules_after", "held_out_before", "held_out_after", "held_out_change_standard_error"):
        assert replayed[key] == reduced[key], key
    assert replayed["report"] == [f"rules from {tmp_path / 'CartPole-v1_defaults_seed3_reduced.csv'}"]
    monkeypatch.setattr(sys, "argv", [*argv, "--rules-from", str(tmp_path), "--perturb", "1e-6"])
    with pytest.raises(FileNotFoundError, match=r"seed3_perturb0_reduced\.csv"):
        reduction_script.main()  # the perturbed twin's file was never written
    # after - before = 0, 1, 2: standard deviation 1 over 3 episodes, as a fraction of |mean(before)| = 2.
    assert reduction_script.paired_standard_error([1.0, 2.0, 3.0], [1.0, 3.0, 5.0]) == pytest.approx(1 / 3**0.5 / 2)
    assert reduction_script.paired_standard_error([1.0], [2.0]) is None


def test_compare_controllers_pairs_two_reductions_episode_by_episode(monkeypatch, capsys, tmp_path):
    import json
    import sys

    monkeypatch.syspath_prepend(str(BENCHMARKS))
    compare = load("compare_controllers")

    def run(seed: int, after: list[float], rules: int, before: list[float] | None = None) -> str:
        before = before or [-100.0, -100.0, -100.0]
        return json.dumps(
            dict(env="Pendulum-v1", seed=seed, perturb=0.0, perturb_seed=0, rules_after=rules,
                 held_out_returns_before=before, held_out_returns_after=after)
        )  # fmt: skip

    first, second = tmp_path / "a.jsonl", tmp_path / "b.jsonl"
    first.write_text(run(0, [-110.0, -100.0, -90.0], 80) + "\n" + run(1, [-100.0] * 3, 90) + "\n")
    second.write_text(run(1, [-95.0, -100.0, -99.0], 50) + "\n" + run(0, [-108.0, -97.0, -85.0], 40) + "\n")
    rows = compare.compare(compare.read_runs(str(first)), compare.read_runs(str(second)))
    # Seed 0: B - A = 2, 3, 5 (mean 10/3, std 1.528 over 3: standard error 0.882), as fractions of 100.
    assert [(row["seed"], row["rules_a"], row["rules_b"]) for row in rows] == [(0, 80, 40), (1, 90, 50)]
    assert rows[0]["difference"] == pytest.approx(10 / 3 / 100)
    assert rows[0]["standard_error"] == pytest.approx(np.std([2, 3, 5], ddof=1) / 3**0.5 / 100)
    assert rows[1]["difference"] == pytest.approx(2 / 100)
    monkeypatch.setattr(sys, "argv", ["compare_controllers.py", str(first), str(second)])
    compare.main()
    assert "B higher on 2" in capsys.readouterr().out
    # Other trained models, or runs without their episodes, are refused.
    second.write_text(run(0, [-100.0] * 3, 40, before=[-90.0] * 3) + "\n")
    with pytest.raises(ValueError, match="not the same trained model"):
        compare.compare(compare.read_runs(str(first)), compare.read_runs(str(second)))
    second.write_text(json.dumps(dict(env="Pendulum-v1", seed=0)) + "\n")
    with pytest.raises(ValueError, match="--episode-returns"):
        compare.read_runs(str(second))


def test_validation_speed_times_both_modes_on_the_same_episodes(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    speed = load("validation_speed")
    row = speed.measure("CartPole-v1", seed=0, repeats=1, budget=300)
    assert row["same_episodes"] and row["episodes"] == speed.EPISODES["CartPole-v1"] == 30 and row["rules"] == 1250
    assert row["steps"] >= 30 and row["sequential_s"] > 0 and row["lockstep_s"] > 0
    assert row["speed_up"] > 0


def test_summarize_reduction_checks_both_halves_of_the_goal(tmp_path):
    import json

    summary = load("summarize_reduction")
    base = dict(env="Acrobot-v1", rules_before=85683, held_out_episodes=100, return_before=-90.0, return_after=-90.0)
    runs = [
        dict(base, seed=0, rules_after=26, held_out_before=-90.0, held_out_after=-94.0),  # 4.4 % lower: met
        dict(base, seed=1, rules_after=83, held_out_before=-90.0, held_out_after=-95.0),  # 5.6 % lower: missed
        dict(base, seed=2, rules_after=101, held_out_before=-90.0, held_out_after=-80.0),  # too many rules
        dict(base, seed=0, rules_after=17, held_out_before=-90.0, held_out_after=-85.0, perturb=1e-6, perturb_seed=1),
    ]
    path = tmp_path / "runs.jsonl"
    path.write_text("\n".join(json.dumps(run) for run in runs) + "\n")
    lines = summary.summarize(summary.read_runs([str(path)]))
    rows = [line for line in lines if line.startswith("| Acrobot-v1")]
    assert [row.split(" | ")[1:3] for row in rows] == [["0", "plain"], ["1", "plain"], ["2", "plain"], ["0", "1"]]
    assert [row.rstrip(" |").rsplit(" | ", 1)[1] for row in rows] == ["met", "missed", "missed", "met"]
    assert "-4.4 %" in rows[0] and "+5.6 %" in rows[3]
    assert lines[-1] == "Acrobot-v1: 2 of 4 runs at most 100 rules within 5 %"
    assert summary.summarize(summary.read_runs([str(path)]), tolerance=0.06)[-1].startswith("Acrobot-v1: 3 of 4")


def test_acrobot_study_starts_from_the_entry_and_writes_a_trial_back_as_an_entry(tmp_path, monkeypatch, capsys):
    import json

    import numpy as np
    import pytest

    from sb3_friq.zoo import DEFAULT_CONF_FILE, read_hyperparams

    monkeypatch.syspath_prepend(str(BENCHMARKS))
    study_script = load("acrobot_study")
    sweep = load("sweep")
    entry = read_hyperparams(DEFAULT_CONF_FILE, "Acrobot-v1")["kwargs"]
    import yaml

    def written_back(point):
        """friq.yml with the study point's entry, read as the zoo reads it."""
        conf = tmp_path / "friq.yml"
        with open(DEFAULT_CONF_FILE) as file:
            full = yaml.safe_load(file)
        full["Acrobot-v1"] = study_script.yml_entry(study_script.entry_values(point))
        conf.write_text(yaml.safe_dump(full, sort_keys=False))
        return read_hyperparams(conf, "Acrobot-v1")

    # The enqueued point, written over today's entry, is the entry the study started from (before the twenty-second
    # round: lin_0.5, gamma 0.99, batches of 8, 8-step returns, no exploration, 13^4 cores over +-pi, +-6, +-12, lam 2).
    start = written_back(study_script.ENTRY_POINT)["kwargs"]
    assert "learning_rate_fraction" not in start and start["learning_rate"](0.5) == pytest.approx(0.25)
    assert (start["gamma"], start["batch_size"], start["n_steps"]) == (0.99, 8, 8)
    assert start["exploration_initial_eps"] == start["exploration_final_eps"] == 0.0
    assert "target_update_interval" not in start and "averaging_start" not in start
    expected = [np.linspace(-b, b, 13) for b in (np.pi, np.pi, 6.0, 12.0)]
    for ours, theirs in zip(start["policy_kwargs"]["state_cores"], expected, strict=True):
        np.testing.assert_allclose(ours, theirs)
    assert start["policy_kwargs"]["lam"] == 2.0

    # A trial written back as a yml entry reads as the entry with the trial's values over it.
    point = dict(study_script.ENTRY_POINT, alpha=0.3, learning_rate_fraction=0.8, velocity2_bound=10.0, lam=2.5,
                 target_update_interval="250", epsilon=0.02)  # fmt: skip
    written = written_back(point)
    kwargs = written["kwargs"]
    assert written["wrapper_class"] is not None and written["n_timesteps"] == 100_000
    # lin_0.3 with learning_rate_fraction 0.8: the LinearSchedule(0.3, 0, 0.8) of the trial (tests/test_zoo.py).
    assert kwargs["learning_rate"](1.0) == pytest.approx(0.3) and kwargs["learning_rate_fraction"] == 0.8
    assert kwargs["target_update_interval"] == 250 and kwargs["exploration_final_eps"] == 0.02
    policy = kwargs["policy_kwargs"]
    assert policy["lam"] == 2.5 and policy["neighbourhood"] == 1 and policy["answer_interpolation"] == {"neighbourhood": None}
    assert policy["state_cores"][3][0] == -10.0 and policy["state_cores"][2] == list(np.linspace(-6.0, 6.0, 13))
    assert policy["scaling"] == entry["policy_kwargs"]["scaling"]

    # sweep.build puts a replaced policy_kwargs over the entry's, key by key.
    model, _ = sweep.build("MountainCar-v0", "yml", 0, DEFAULT_CONF_FILE, policy_kwargs=dict(lam=3.5))
    mountain_car = read_hyperparams(DEFAULT_CONF_FILE, "MountainCar-v0")["kwargs"]["policy_kwargs"]
    assert model.policy.lam == 3.5 and mountain_car["lam"] != 3.5
    assert [list(c) for c in model.policy.state_cores] == [list(c) for c in mountain_car["state_cores"]]
    assert model.policy.neighbourhood == mountain_car["neighbourhood"] == 1

    # A study over stand-in runs: the trial's value is the mean final return over the seeds.
    def stand_in(values, seed):
        final = -80.0 - seed if values["n_steps"] == 8 else -120.0
        return dict(env="Acrobot-v1", candidate="yml", seed=seed, evals=[], final20=final, rules=7, wall=1.0)

    monkeypatch.setattr(study_script, "run", stand_in)
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    monkeypatch.setattr(
        "sys.argv",
        ["acrobot_study.py", "--storage", storage, "--enqueue-entry", "--trials", "3", "--seeds", "1", "2", "--top", "3"],
    )
    study_script.main()
    out = capsys.readouterr().out
    first = json.loads(out.splitlines()[0])
    assert first["number"] == 0 and first["params"] == study_script.ENTRY_POINT and first["value"] == -81.5
    study = study_script.load(storage, "friq_acrobot")
    for trial in study.trials:
        assert trial.value == (-81.5 if trial.params["n_steps"] == 8 else -120.0)
        assert [run["seed"] for run in trial.user_attrs["runs"]] == [1, 2]
    assert "| 0 | -81.50 | -81.00, -82.00 | 7 | 1 |" in out


def test_sweep_set_replaces_a_key_of_every_candidate_and_names_the_runs(monkeypatch, capsys):
    import argparse
    import json

    import pytest

    monkeypatch.syspath_prepend(str(BENCHMARKS))
    sweep = load("sweep")
    assert sweep.parse_set("buffer_size=10000") == ("buffer_size", 10000)
    assert sweep.parse_set("policy_kwargs={'lam': 2.0}") == ("policy_kwargs", {"lam": 2.0})
    for bad in ("buffer_size", "1x=2", "gamma=0.9.9"):
        with pytest.raises(argparse.ArgumentTypeError):
            sweep.parse_set(bad)
    calls = []

    def fake_run(env_id, candidate, seed, budget, conf_file, **replaced):
        calls.append((candidate, seed, replaced))
        return dict(env=env_id, candidate=candidate, seed=seed, evals=[], final20=-1.0, rules=1, wall=0.0)

    monkeypatch.setattr(sweep, "run", fake_run)
    argv = ["sweep.py", "--env", "Acrobot-v1", "--candidates", "yml", "--set", "buffer_size=10000", "--set", "gamma=0.98"]
    monkeypatch.setattr("sys.argv", [*argv, "--seeds", "100", "101"])
    sweep.main()
    assert calls == [("yml", s, {"buffer_size": 10000, "gamma": 0.98}) for s in (100, 101)]
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [row["candidate"] for row in rows] == ["yml+buffer_size=10000+gamma=0.98"] * 2
    # A "lin_<x>" learning rate becomes the schedule the yml's would; a key given twice is refused.
    calls.clear()
    monkeypatch.setattr("sys.argv", [*argv[:5], "--set", "learning_rate='lin_0.3'", "--seeds", "100"])
    sweep.main()
    schedule = calls[0][2]["learning_rate"]
    assert schedule(1.0) == pytest.approx(0.3) and schedule(0.0) == pytest.approx(0.0)
    monkeypatch.setattr("sys.argv", [*argv, "--set", "gamma=0.9", "--seeds", "100"])
    with pytest.raises(SystemExit):
        sweep.main()


def test_defaults_elsewhere_variants_join_their_changes(monkeypatch):
    import pytest

    monkeypatch.syspath_prepend(str(BENCHMARKS))
    script = load("defaults_elsewhere")
    assert script.variant_kwargs("cores20") == dict(policy_kwargs=dict(state_cores=20))
    kwargs = script.variant_kwargs("cores20+gamma1+eps0+replay+no-traces+target500+angles")
    assert kwargs == dict(
        policy_kwargs=dict(state_cores=20, angle_pairs="auto"), gamma=1.0, exploration_initial_eps=0.0,
        exploration_final_eps=0.0, replay=True, trace_decay=0.0, target_update_interval=500,
    )  # fmt: skip
    for bad in ("fast", "gammax"):
        with pytest.raises(ValueError, match=f"unknown part '{bad}'"):
            script.variant_kwargs(f"cores20+{bad}")


def test_defaults_elsewhere_conf_angles_wraps_only_the_pendulum_and_the_acrobot(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    script = load("defaults_elsewhere")
    import gymnasium as gym

    from sb3_friq.wrappers import CosSinToAngle
    from sb3_friq.zoo import read_hyperparams

    angles = script.CONF_FILES["angles"]
    for env_id, pairs in (("Pendulum-v1", [[0, 1]]), ("Acrobot-v1", [[0, 1], [2, 3]])):
        entry = read_hyperparams(angles, env_id)
        wrapped = entry["wrapper_class"](gym.make(env_id))
        assert isinstance(wrapped, CosSinToAngle) and wrapped.pairs == [tuple(p) for p in pairs]
        assert entry["kwargs"] == {}  # every FRIQ argument stays the package default
    assert read_hyperparams(angles, "MountainCar-v0")["wrapper_class"] is None


def test_n_step_cut_lengths_are_never_longer_with_the_cut(monkeypatch):
    import torch as th

    from sb3_friq import FRIQ

    monkeypatch.syspath_prepend(str(BENCHMARKS))
    script = load("n_step_cut")
    th.set_num_threads(1)
    model = FRIQ(
        "FiveRuleBase", "CartPole-v1", replay=True, n_steps=5, exploration_initial_eps=0.5, exploration_final_eps=0.5,
        policy_kwargs=dict(state_cores=3), seed=0,
    )  # fmt: skip
    model.learn(600)
    uncut, cut = script.return_lengths(model, 512, rng_seed=0)
    assert set(np.unique(uncut).tolist()) <= {1.0, 2.0, 3.0, 4.0, 5.0} and (uncut == 5).mean() > 0.5
    assert (cut <= uncut).all() and (cut < uncut).mean() > 0.2  # epsilon 0.5: many later actions are not greedy


def test_episode_returns_plays_the_episodes_it_names():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    from sb3_friq import FRIQ

    episode_returns = load("episode_returns")
    model = FRIQ("FiveRuleBase", "CartPole-v1", seed=0)
    model.learn(2000)
    entry = dict(env_kwargs=None, wrapper_class=None)
    returns = episode_returns.greedy_returns(model, entry, "CartPole-v1", 3)
    # Episode 0 is reset with seed 50,000: SB3's evaluation on an env seeded so plays the same first episode.
    first, _ = evaluate_policy(model, make_vec_env("CartPole-v1", seed=50_000), n_eval_episodes=1, deterministic=True)
    assert returns.shape == (3,) and returns[0] == first
    assert np.array_equal(returns, episode_returns.greedy_returns(model, entry, "CartPole-v1", 3))  # seeded: repeats
    assert len(set(returns.tolist())) > 1  # other reset seeds, other episodes
    # Recorded, each episode's observations are those acted on: one per step (CartPole-v1 pays 1 per step).
    states: list = []
    assert np.array_equal(episode_returns.greedy_returns(model, entry, "CartPole-v1", 3, states), returns)
    assert [len(episode) for episode in states] == returns.astype(int).tolist()
    assert np.array_equal(states[0][0], make_vec_env("CartPole-v1", seed=50_000).reset()[0])
    where = episode_returns.beyond_cores(model.policy, states, returns, long_return=float(np.median(returns)))
    visited = np.concatenate([np.array(states[i]) for i in range(3) if returns[i] <= np.median(returns)])
    last = np.array([cores[-1] for cores in model.policy.state_cores])
    first = np.array([cores[0] for cores in model.policy.state_cores])
    expected = ((visited < first) | (visited > last)).mean(axis=0)
    assert where["long"]["steps"] == len(visited) and np.allclose(where["long"]["share_beyond"], expected, atol=1e-4)
    assert where["long"]["episodes"] + where["other"]["episodes"] == 3
    assert np.allclose(where["long"]["largest"], np.abs(visited).max(axis=0), atol=1e-3)


def test_episode_returns_repeats_perturbed_twins_and_checks_the_finals(tmp_path, monkeypatch):
    import json
    import sys

    episode_returns = load("episode_returns")
    calls = []

    def fake_run(algo, env_id, seed, budget, evals, episodes, conf_file, perturb=0.0, perturb_seed=0, trained=None):
        calls.append((seed, perturb, perturb_seed))
        trained.extend(["model", "entry"])
        return dict(final_mean=-80.0 - seed)

    monkeypatch.setattr(episode_returns, "run", fake_run)
    monkeypatch.setattr(episode_returns, "greedy_returns", lambda model, entry, env_id, n, states=None: np.full(n, -90.0))
    against = tmp_path / "against.json"
    against.write_text(json.dumps(dict(rows=[dict(seed=1, final_mean=-81.0), dict(seed=2, final_mean=-99.0)])))
    out = tmp_path / "out.jsonl"
    argv = ["episode_returns.py", "--env", "Acrobot-v1", "--seeds", "1", "--episodes", "4", "--out", str(out)]
    monkeypatch.setattr(sys, "argv", [*argv, "--perturb", "1e-6", "--perturb-seed", "3", "--against", str(against)])
    episode_returns.main()
    row = json.loads(out.read_text())
    assert calls == [(1, 1e-6, 3)] and (row["perturb"], row["perturb_seed"]) == (1e-6, 3)
    assert row["final20"] == -81.0 and row["mean"] == -90.0 and row["episodes"] == 4
    # A final that does not repeat the committed one stops the script before it writes anything.
    monkeypatch.setattr(sys, "argv", [*argv, "--seeds", "2", "--against", str(against)])
    with pytest.raises(SystemExit, match="does not repeat"):
        episode_returns.main()
    assert len(out.read_text().splitlines()) == 1
