"""
The package defaults, ``FRIQ("FiveRuleBase", env_id)`` with nothing else, on the classic control tasks besides
CartPole-v1: with the twenty-third round's default traces (``trace_decay="auto"``: replacing Q(0.9) with the default
alpha) and without them (``trace_decay=0``, the defaults before). One JSON line per (env, setting, seed), with
``benchmarks/sweep.py``'s protocol: the env's budget from ``benchmarks/run.py``, an evaluation every budget / 10 steps
over 10 deterministic episodes, then 20 at the end, on an env seeded 10,000 + seed.

    python benchmarks/defaults_elsewhere.py --envs MountainCar-v0 Pendulum-v1 --seeds 100 101 102
    python benchmarks/defaults_elsewhere.py --envs MountainCar-v0 --settings defaults --cores 9 15 --seeds 100
    python benchmarks/defaults_elsewhere.py --envs MountainCar-v0 --settings defaults --variants cores20+gamma1 eps0
    python benchmarks/defaults_elsewhere.py --envs Acrobot-v1 Pendulum-v1 --settings defaults --conf angles

``--conf angles`` reads ``benchmarks/package_defaults_angles.yml``: the same defaults on the env wrapped by
:class:`sb3_friq.wrappers.CosSinToAngle` (the angle instead of its cosine and sine); the rows then say ``"conf": "angles"``.

A variant is the defaults with the changes its ``+``-joined parts name (:func:`variant_kwargs`): ``coresK`` (K cores
per state dimension), ``gammaG``, ``eps0`` (no epsilon exploration: the optimistic ``q_init`` explores), ``replay``
(experience replay, minibatches of 32, which turns the default traces off), ``no-traces``, ``targetN`` (a target rule
base copied every N steps) and ``angles`` (``angle_pairs="auto"``: the rules on the angles of (cos, sin) pairs, which
repeats ``--conf angles``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch as th
from run import ENVS
from sweep import run

#: A conf file whose only entry is ``default:``: every env gets the package defaults.
PACKAGE_DEFAULTS = Path(__file__).with_name("package_defaults.yml")
#: The conf files of ``--conf``: the package defaults, and the same on the angles of (cos, sin) pairs.
CONF_FILES = {"package": PACKAGE_DEFAULTS, "angles": Path(__file__).with_name("package_defaults_angles.yml")}

#: The keys each setting replaces in the conf file's (empty) entry.
SETTINGS = {"defaults": {}, "defaults+no-traces": dict(trace_decay=0.0)}


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def variant_kwargs(name: str) -> dict:
    """The keys a ``+``-joined variant name (see the module's docstring) replaces in the defaults."""
    kwargs: dict = {}
    for part in name.split("+"):
        if part.startswith("cores") and part[5:].isdigit():
            kwargs.setdefault("policy_kwargs", {})["state_cores"] = int(part[5:])
        elif part.startswith("gamma") and _is_float(part[5:]):
            kwargs["gamma"] = float(part[5:])
        elif part == "eps0":
            kwargs.update(exploration_initial_eps=0.0, exploration_final_eps=0.0)
        elif part == "replay":
            kwargs["replay"] = True
        elif part == "no-traces":
            kwargs["trace_decay"] = 0.0
        elif part.startswith("target") and part[6:].isdigit():
            kwargs["target_update_interval"] = int(part[6:])
        elif part == "angles":
            kwargs.setdefault("policy_kwargs", {})["angle_pairs"] = "auto"
        else:
            raise ValueError(f"unknown part {part!r} of the variant {name!r}")
    return kwargs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    others = ["MountainCar-v0", "Acrobot-v1", "Pendulum-v1", "MountainCarContinuous-v0"]
    parser.add_argument("--envs", nargs="+", default=others, choices=others)
    parser.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS))
    parser.add_argument("--seeds", type=int, nargs="+", default=[100, 101, 102])
    parser.add_argument(
        "--cores",
        type=int,
        nargs="+",
        default=[],
        help="also the defaults with this many cores per state dimension instead of the derived ones (defaults+coresK)",
    )
    parser.add_argument("--variants", nargs="+", default=[], help="also these variants (settings defaults+<variant>)")
    parser.add_argument("--conf", default="package", choices=list(CONF_FILES), help="the conf file (see the docstring)")
    args = parser.parse_args()
    settings = {name: SETTINGS[name] for name in args.settings}
    settings.update({f"defaults+{name}": variant_kwargs(name) for name in args.variants})
    settings.update({f"defaults+cores{count}": variant_kwargs(f"cores{count}") for count in args.cores})
    th.set_num_threads(1)
    for env_id in args.envs:
        for seed in args.seeds:
            for setting, kwargs in settings.items():
                row = run(env_id, "yml", seed, ENVS[env_id]["budget"], CONF_FILES[args.conf], **kwargs)
                row = dict(row, candidate=setting)
                if args.conf != "package":
                    row["conf"] = args.conf
                print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
