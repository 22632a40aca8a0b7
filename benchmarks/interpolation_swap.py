"""
The learnt consequents under other interpolations (issue 12, fourteenth round): trains an env's friq.yml entry, then
evaluates its rule base unchanged on 20 held-out greedy episodes (reset seeds 30,000 + i, as gym_reduction.py) as it
learnt (the entry's own settings: the neighbourhood window where it has one), as the entry answers (where it has an
``answer_interpolation``), from the k rules nearest each state-action pair (``nearest_rules=k`` without the window, for
each ``--nearest-rules`` k), and from every rule (neither), also with other Shepard powers (``--every-rule-lams``), and
within wider windows (``--windows``). A reduced window rule base answers from its nearest rules (it is no full grid),
so the gap between "as learnt" and the nearest rules is what a reduction starts from.

    python benchmarks/interpolation_swap.py --env Acrobot-v1 --seeds 100 --nearest-rules 81 16
    python benchmarks/interpolation_swap.py --env MountainCar-v0 --seeds 100 --nearest-rules 9 4
    python benchmarks/interpolation_swap.py --env Acrobot-v1 --seeds 100 --every-rule --windows 2 --every-rule-lams 3
    python benchmarks/interpolation_swap.py --env Acrobot-v1 --seeds 100 --every-rule --episodes 100 --rules-dir /tmp/rules

Training is deterministic per seed on one machine, so a seed's rows agree across runs there (not always across
machines: see docs/guide/guarantees.md); ``--rules-dir`` keeps the learnt rules so that
another interpolation can be tried on them without training again.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from sb3_friq import FRIQ

sys.path.insert(0, str(Path(__file__).resolve().parent))
from gym_reduction import env_maker, greedy_returns
from run import ENVS, perturb_consequents
from sweep import CANDIDATES, DEFAULT_CONF_FILE, build, settings


def learning_policy_kwargs(entry: dict[str, Any]) -> dict[str, Any]:
    """The entry's policy settings with its ``answer_interpolation`` dropped: it answers as it learns."""
    return {**entry["kwargs"].get("policy_kwargs", {}), "answer_interpolation": None}


def with_interpolation(model: FRIQ, env_id: str, **interpolation: Any) -> FRIQ:
    """
    A FRIQ on the same env whose rule base holds ``model``'s rules, with its policy settings replaced; it answers with
    the interpolation so set (the entry's ``answer_interpolation``, if any, is dropped).
    """
    entry = settings(env_id, "yml", DEFAULT_CONF_FILE)
    policy_kwargs = {**learning_policy_kwargs(entry), **interpolation}
    other = FRIQ(entry["policy"], model.get_env(), **{**entry["kwargs"], "policy_kwargs": policy_kwargs})
    other.policy.set_rules(model.policy.rule_points.clone(), model.policy.rule_q.clone())
    return other


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", required=True, choices=list(CANDIDATES))
    parser.add_argument("--seeds", type=int, nargs="*", default=[100])
    parser.add_argument("--nearest-rules", type=int, nargs="*", default=[])
    parser.add_argument("--every-rule", action="store_true", help="also from every rule (slow on large grids)")
    parser.add_argument("--windows", type=int, nargs="*", default=[], help="also within neighbourhood=h, for each h")
    parser.add_argument("--every-rule-lams", type=float, nargs="*", default=[], help="also from every rule with this lam")
    parser.add_argument("--episodes", type=int, default=20, help="held-out episodes per evaluation")
    parser.add_argument(
        "--check-learning", action="store_true",
        help="also train the entry without its answer_interpolation and say whether the learnt rules are the same",
    )  # fmt: skip
    parser.add_argument(
        "--rules-dir", type=Path, default=None,
        help="keep each seed's learnt rules here (<env>_seed<seed>.npz) and reuse them when there: no training then",
    )  # fmt: skip
    parser.add_argument(
        "--perturb", type=float, default=0.0,
        help="move each initial consequent by its own uniform draw from [-x, x] (as benchmarks/run.py --perturb)",
    )  # fmt: skip
    parser.add_argument("--perturb-seed", type=int, default=0, help="seeds the --perturb draws")
    args = parser.parse_args()
    if args.perturb and (args.rules_dir is not None or args.check_learning):
        parser.error("--perturb does not go with --rules-dir or --check-learning (their rules are the plain run's)")
    th.set_num_threads(1)
    for seed in args.seeds:
        model, make = build(args.env, "yml", seed, DEFAULT_CONF_FILE)
        if args.perturb:
            perturb_consequents(model, args.perturb, args.perturb_seed)
        saved = None if args.rules_dir is None else args.rules_dir / f"{args.env.replace('/', '_')}_seed{seed}.npz"
        train_s = None
        if saved is not None and saved.exists():
            with np.load(saved) as rules:
                model.policy.set_rules(th.as_tensor(rules["points"]), th.as_tensor(rules["q"]))
        else:
            start = time.perf_counter()
            model.learn(ENVS[args.env]["budget"])
            train_s = round(time.perf_counter() - start, 1)
            if saved is not None:
                saved.parent.mkdir(parents=True, exist_ok=True)
                np.savez(saved, points=model.policy.rule_points.numpy(), q=model.policy.rule_q.numpy())

        held_out = range(30_000, 30_000 + args.episodes)
        make_env = env_maker(args.env, make["env_kwargs"], make["wrapper_class"])
        # "as learnt": the interpolation the rules learn with; "as the entry answers": with its answer_interpolation.
        variants: list[tuple[str, FRIQ]] = [("as learnt", with_interpolation(model, args.env))]
        if model.policy.answer_interpolation is not None:
            variants.append(("as the entry answers", model))
        variants += [(f"nearest_rules={k}", with_interpolation(model, args.env, neighbourhood=None, nearest_rules=k))
                     for k in args.nearest_rules]  # fmt: skip
        if args.every_rule:
            variants.append(("every rule", with_interpolation(model, args.env, neighbourhood=None, nearest_rules=None)))
        variants += [(f"neighbourhood={h}", with_interpolation(model, args.env, neighbourhood=h, nearest_rules=None))
                     for h in args.windows]  # fmt: skip
        variants += [(f"every rule, lam={lam:g}",
                      with_interpolation(model, args.env, neighbourhood=None, nearest_rules=None, lam=lam))
                     for lam in args.every_rule_lams]  # fmt: skip
        returns = {}
        for name, variant in variants:
            start = time.perf_counter()
            returns[name] = dict(held_out=float(np.mean(greedy_returns(variant, make_env, held_out))),
                                 seconds=round(time.perf_counter() - start, 1))  # fmt: skip
        record = dict(env=args.env, seed=seed, rules=int(model.policy.n_rules), train_s=train_s, episodes=args.episodes,
                      returns=returns)  # fmt: skip
        if args.perturb:
            record.update(perturb=args.perturb, perturb_seed=args.perturb_seed)
        if args.check_learning:
            entry = settings(args.env, "yml", DEFAULT_CONF_FILE)
            twin, _ = build(args.env, "yml", seed, DEFAULT_CONF_FILE, policy_kwargs=learning_policy_kwargs(entry))
            twin.learn(ENVS[args.env]["budget"])
            learnt, untouched = model.policy, twin.policy
            same = th.equal(learnt.rule_points, untouched.rule_points) and th.equal(learnt.rule_q, untouched.rule_q)
            record["same_rules_without_answer_interpolation"] = same
        print(json.dumps(record), flush=True)


if __name__ == "__main__":
    main()
