"""
The package as a new user gets it: the wheel is built, installed into a fresh virtual environment, and used
from a folder outside the checkout (the RL Zoo wrapper with its packaged hyperparameters, learn, save, load).

Nothing is downloaded: the wheel is built without build isolation (setuptools comes from the test environment),
installed with ``--no-deps --no-index``, and the new environment sees the test environment's packages (torch,
SB3, rl_zoo3, ...) through a ``.pth`` file placed after its own site-packages, so its own copy of sb3_friq wins.
"""

from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

import sb3_friq

ROOT = Path(__file__).resolve().parent.parent

# Run inside the new environment, from a folder outside the checkout.
CHECK_SCRIPT = """
import sys
from pathlib import Path

import numpy as np
import torch

torch.set_num_threads(1)

import sb3_friq
from sb3_friq import FRIQ
from sb3_friq.zoo import DEFAULT_CONF_FILE, main

prefix = Path(sys.prefix).resolve()
assert Path(sb3_friq.__file__).resolve().is_relative_to(prefix), sb3_friq.__file__
assert DEFAULT_CONF_FILE.is_file() and DEFAULT_CONF_FILE.resolve().is_relative_to(prefix), DEFAULT_CONF_FILE
assert (Path(sb3_friq.__file__).parent / "py.typed").is_file()

# What `python -m sb3_friq.zoo train` (run before this script) trained: the packaged friq.yml's CartPole-v1 entry.
zoo_model = FRIQ.load("logs/friq/CartPole-v1_1/CartPole-v1.zip")
assert zoo_model.num_timesteps == 300
# (the package defaults with the mean from a tenth of learn() on: 5 cores per dimension on a rollout, gamma 0.99)
assert zoo_model.averaging_start == 0.1 and zoo_model.trace_decay == 0.9, (zoo_model.averaging_start, zoo_model.trace_decay)
assert zoo_model.gamma == 0.99 and zoo_model.policy.n_rules == 1250, (zoo_model.gamma, zoo_model.policy.n_rules)

# --conf-file still overrides the packaged file.
Path("mine.yml").write_text("CartPole-v1:\\n  n_timesteps: 200\\n  policy: 'FiveRuleBase'\\n  gamma: 0.5\\n")
main(["train", "--algo", "friq", "--env", "CartPole-v1", "--conf-file", "mine.yml", "-f", "logs_mine", "--seed", "0",
      "--verbose", "0"])
mine = FRIQ.load("logs_mine/friq/CartPole-v1_1/CartPole-v1.zip")
assert mine.gamma == 0.5 and mine.num_timesteps == 200, (mine.gamma, mine.num_timesteps)

model = FRIQ("FiveRuleBase", "CartPole-v1", seed=0)
model.learn(500)
model.save("friq_cartpole")
loaded = FRIQ.load("friq_cartpole", env=model.get_env())
observations = np.random.default_rng(0).normal(scale=0.1, size=(20, 4)).astype(np.float32)
assert np.array_equal(model.predict(observations, deterministic=True)[0], loaded.predict(observations, deterministic=True)[0])
assert torch.equal(model.policy.rule_q, loaded.policy.rule_q)
loaded.learn(100, reset_num_timesteps=False)
assert loaded.num_timesteps == 600
print("sb3_friq", sb3_friq.__version__, "from", sb3_friq.__file__)
"""


def _run(command: list[str], cwd: Path, env: dict[str, str]) -> str:
    result = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, f"{command} failed ({result.returncode}):\n{result.stdout}\n{result.stderr}"
    return result.stdout


def _clean_env() -> dict[str, str]:
    """This process's environment without anything that would put the checkout on the new environment's path."""
    env = {key: value for key, value in os.environ.items() if key not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP")}
    env.update(PIP_DISABLE_PIP_VERSION_CHECK="1", PIP_NO_INPUT="1", PYTHONDONTWRITEBYTECODE="1", OMP_NUM_THREADS="1")
    return env


def _venv_python(prefix: Path) -> Path:
    return prefix / ("Scripts/python.exe" if os.name == "nt" else "bin/python")


@pytest.mark.slow
def test_wheel_installs_and_runs_outside_the_checkout(tmp_path: Path) -> None:
    env = _clean_env()

    # Build from a copy of what the wheel is made of, so that build/ and *.egg-info stay out of the checkout.
    source = tmp_path / "source"
    source.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy2(ROOT / name, source / name)
    shutil.copytree(ROOT / "sb3_friq", source / "sb3_friq", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    dist = tmp_path / "dist"
    pip_wheel = [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "--no-index"]
    _run([*pip_wheel, "-w", str(dist), str(source)], tmp_path, env)
    (wheel,) = dist.glob("sb3_friq-*.whl")

    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        dist_info = f"sb3_friq-{sb3_friq.__version__}.dist-info"
        metadata = archive.read(f"{dist_info}/METADATA").decode()
    assert wheel.name == f"sb3_friq-{sb3_friq.__version__}-py3-none-any.whl"
    for name in ("sb3_friq/py.typed", "sb3_friq/hyperparams/friq.yml", "sb3_friq/envs/cartpole_paper.py"):
        assert name in names, name
    assert f"{dist_info}/licenses/LICENSE" in names
    assert not any(name.startswith(("benchmarks/", "tests/", "docs/", "scripts/")) for name in names)
    assert f"Version: {sb3_friq.__version__}\n" in metadata
    assert "License-Expression: MIT" in metadata and "Classifier: Typing :: Typed" in metadata

    # A fresh environment with the wheel installed, which then sees this one's packages after its own (no torch
    # download). The .pth file comes after the install, so that pip never sees this environment's sb3_friq.
    prefix = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False).create(prefix)
    python = _venv_python(prefix)
    pip_install = [sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-deps", "--no-index"]
    _run([*pip_install, str(wheel)], tmp_path, env)
    purelib = "import sysconfig; print(sysconfig.get_paths()['purelib'])"
    inner_site = Path(_run([str(python), "-c", purelib], tmp_path, env).strip())
    outer_sites = [path for path in site.getsitepackages() if Path(path).is_dir()]
    (inner_site / "zz_outer_site_packages.pth").write_text("".join(f"{path}\n" for path in outer_sites))

    work = tmp_path / "elsewhere"
    work.mkdir()
    where = _run([str(python), "-c", "import sb3_friq; print(sb3_friq.__file__)"], work, env).strip()
    assert Path(where).resolve().is_relative_to(prefix.resolve()), where
    assert not Path(where).resolve().is_relative_to(ROOT)

    zoo = [str(python), "-m", "sb3_friq.zoo", "train", "--algo", "friq", "--env", "CartPole-v1", "-n", "300"]
    _run([*zoo, "--seed", "0", "-f", "logs", "--verbose", "0"], work, env)
    assert (work / "logs" / "friq" / "CartPole-v1_1" / "CartPole-v1.zip").is_file()

    (work / "check.py").write_text(CHECK_SCRIPT)
    output = _run([str(python), "check.py"], work, env)
    assert f"sb3_friq {sb3_friq.__version__} from" in output
