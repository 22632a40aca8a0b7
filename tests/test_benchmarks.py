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
