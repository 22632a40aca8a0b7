"""FiveRuleBase: the factored inference equals plain FIVE, explain / rules_table, scaling choices."""

import itertools

import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_friq import FiveRuleBase, five

BOX3 = spaces.Box(-2.0, 2.0, shape=(3,))


def reference_q_values(policy: FiveRuleBase, obs: th.Tensor) -> th.Tensor:
    """Q~(s, A_u) through five.five_conclusion on the concatenated (state, action) points."""
    rows = []
    for state in obs.to(th.float64):
        points = th.stack([th.cat([state, th.tensor([a], dtype=th.float64)]) for a in policy.action_cores])
        coordinates = five.vague_coordinates(points, policy.scalings)
        rows.append(five.five_conclusion(coordinates, policy.rule_coordinates, policy.rule_q, policy.lam))
    return th.stack(rows)


@pytest.mark.parametrize(
    "scaling",
    ["ruspini", [2.0, "ruspini", {"points": [-2.0, 0.0, 2.0], "values": [1.0, 3.0, 0.5]}, 10.0]],
)
def test_factored_inference_equals_plain_five(scaling):
    policy = FiveRuleBase(BOX3, spaces.Discrete(3), state_cores=[[-1, 0, 1], [-2, 2], [-1.5, 0.5, 1.5]], scaling=scaling)
    policy.rule_q.copy_(th.tensor(np.random.default_rng(0).normal(size=policy.n_rules) * 10))
    obs = th.tensor(np.random.default_rng(1).uniform(-3, 3, size=(40, 3)))
    obs[0] = th.tensor([0.0, 2.0, 0.5])  # on a grid point: exact hits
    np.testing.assert_allclose(policy.q_values(obs).numpy(), reference_q_values(policy, obs).numpy(), rtol=1e-10, atol=1e-10)
    weights = policy.rule_weights(obs, th.full((40,), 2))
    np.testing.assert_allclose(weights.sum(dim=1).numpy(), 1.0, atol=1e-12)
    np.testing.assert_allclose((weights @ policy.rule_q).numpy(), policy.q_values(obs)[:, 2].numpy(), rtol=1e-10, atol=1e-10)


def test_huge_observations_take_the_overflow_free_path():
    policy = FiveRuleBase(BOX3, spaces.Discrete(2), state_cores=3)
    policy.rule_q.copy_(th.linspace(-5, 5, policy.n_rules, dtype=th.float64))
    q = policy.q_values(th.tensor([[1e300, -1e300, 1e299], [1e-300, 0.0, -1e-300]], dtype=th.float64))
    assert th.isfinite(q).all()
    assert (q >= -5).all() and (q <= 5).all()
    # 1e-300 from the core 0 in every dimension is an exact hit of the rule at (0, 0, 0).
    centre = [k for k, p in enumerate(policy.rule_points.tolist()) if p[:3] == [0.0, 0.0, 0.0]]
    assert q[1].tolist() == [policy.rule_q[centre[0]].item(), policy.rule_q[centre[1]].item()]


def test_rules_table_is_the_full_grid_in_product_order():
    cores = [[-1.0, 1.0], [-2.0, 0.0, 2.0], [0.0, 1.0]]
    policy = FiveRuleBase(BOX3, spaces.Discrete(2), state_cores=cores, q_init=1.5)
    table = policy.rules_table()
    assert [row["rule"] for row in table] == list(range(1, 2 * 3 * 2 * 2 + 1))
    assert [row["antecedents"] for row in table] == list(itertools.product(*cores, [0.0, 1.0]))
    assert all(row["q"] == 1.5 for row in table) and "labels" not in table[0]


def test_explain_lists_the_weighted_rules_sorted_by_number():
    policy = FiveRuleBase(BOX3, spaces.Discrete(2), state_cores=[[-1, 0, 1]] * 3)
    policy.rule_q.copy_(th.arange(policy.n_rules, dtype=th.float64))
    obs = np.array([0.4, -0.2, 0.9])
    rows = policy.explain(obs, action=1, threshold=0.02)
    weights = policy.rule_weights(th.as_tensor(obs).unsqueeze(0), th.tensor([1]))[0]
    expected = [k + 1 for k in range(policy.n_rules) if weights[k] > 0.02]
    assert [row["rule"] for row in rows] == expected and len(rows) > 1
    for row in rows:
        k = row["rule"] - 1
        assert row["weight"] == pytest.approx(float(weights[k]))
        assert row["q"] == float(k) and row["antecedents"] == tuple(policy.rule_points[k].tolist())
    # The nearest rule (0, 0, 1, action 1) has the largest weight.
    top = max(rows, key=lambda row: row["weight"])
    assert top["antecedents"] == (0.0, 0.0, 1.0, 1.0)


def test_explain_box_action_off_the_cores_and_labels():
    policy = FiveRuleBase(
        spaces.Box(-1.0, 1.0, shape=(1,)),
        spaces.Box(-1.0, 1.0, shape=(1,)),
        state_cores=[[-1.0, 1.0]],
        action_cores=[-1.0, 0.0, 1.0],
        labels=[["N", "P"], ["L", "Z", "R"]],
    )
    rows = policy.explain(np.array([1.0]), action=0.5, threshold=0.0)
    by_labels = {row["labels"]: row["weight"] for row in rows}
    # Action 0.5 lies midway between the cores Z and R on the state core P: those two share the top weight.
    assert by_labels[("P", "Z")] == pytest.approx(by_labels[("P", "R")])
    assert by_labels[("P", "Z")] > by_labels[("P", "L")] > 0
    assert sum(by_labels.values()) == pytest.approx(1.0)


def test_device_follows_the_rules():
    policy = FiveRuleBase(BOX3, spaces.Discrete(2), state_cores=3)
    assert policy.device == th.device("cpu") and list(policy.parameters()) == []
    assert policy.to(th.float64).device == policy.rule_q.device


def test_scaling_by_state_and_action():
    cores = [[-1, 0, 1], [-2, 2], [-1.5, 0.5, 1.5]]
    short = FiveRuleBase(BOX3, spaces.Discrete(3), state_cores=cores, scaling={"action": 100.0})
    spelled = FiveRuleBase(BOX3, spaces.Discrete(3), state_cores=cores, scaling=["ruspini"] * 3 + [100.0])
    assert short.scalings == spelled.scalings
    assert th.equal(short.rule_coordinates, spelled.rule_coordinates)
    constant = FiveRuleBase(BOX3, spaces.Discrete(3), state_cores=cores, scaling={"state": 2.0})
    assert constant.scalings[0] == five.ConstantScaling(2.0) and isinstance(constant.scalings[-1], five.RuspiniScaling)
    with pytest.raises(ValueError, match="keys 'state' and 'action'"):
        FiveRuleBase(BOX3, spaces.Discrete(3), state_cores=cores, scaling={"points": [0, 1], "values": [1, 1]})
