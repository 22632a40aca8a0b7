"""The benchmark scripts' --quick modes never overwrite the committed full-run results."""

import importlib.util
from pathlib import Path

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
    changed.write_text(DEFAULT_CONF_FILE.read_text().replace("gamma: 0.95", "gamma: 0.9", 1))
    monkeypatch.setattr(sys, "argv", [*base, "--seeds", "3", "--resume", "--conf-file", str(changed)])
    with pytest.raises(SystemExit, match="use another --out"):
        run.main()
    assert len(json.loads((tmp_path / "CartPole-v1.json").read_text())["rows"]) == 2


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
