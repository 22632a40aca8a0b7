"""Properties of the FIVE mathematics (docs/method.md sections 3-5)."""

import math

import numpy as np
import pytest
import torch as th
from hypothesis import given, settings
from hypothesis import strategies as st

from sb3_friq import five
from sb3_friq.five import ConstantScaling, PiecewiseLinearScaling, RuspiniScaling


def plain_five(point: np.ndarray, rules: np.ndarray, q: np.ndarray, lam: float, tol: float = five.HIT_TOLERANCE) -> float:
    """docs/method.md section 4 written as a plain loop, in numpy."""
    distances = [math.sqrt(sum((p - r) ** 2 for p, r in zip(point, rule))) for rule in rules]
    hits = [k for k, d in enumerate(distances) if d <= tol]
    if hits:
        return float(np.mean([q[k] for k in hits]))
    weights = [d**-lam for d in distances]
    return sum(w * qk for w, qk in zip(weights, q)) / sum(weights)


# Coordinates on a fine lattice plus an irrational offset for points: no distance falls within rounding of the
# hit tolerance, where "hit" and "not hit" are both right and the two implementations may round differently.
lattice = st.integers(-40, 40).map(lambda i: i / 8)
off_lattice = st.one_of(lattice, st.floats(-6, 6).map(lambda x: x + math.pi * 1e-3))
rule_bases = st.integers(min_value=1, max_value=4).flatmap(
    lambda m: st.tuples(
        st.just(m),
        st.lists(st.lists(lattice, min_size=m, max_size=m), min_size=1, max_size=12, unique_by=tuple),
        st.lists(st.lists(off_lattice, min_size=m, max_size=m), min_size=1, max_size=5),
    )
)


@settings(max_examples=200, deadline=None)
@given(rule_bases, st.floats(0.5, 12), st.integers(0, 2**31 - 1))
def test_weights_are_a_convex_combination(rule_base, lam, seed):
    _, rules, points = rule_base
    rule_coords, point_coords = th.tensor(rules, dtype=th.float64), th.tensor(points, dtype=th.float64)
    q = th.tensor(np.random.default_rng(seed).normal(size=len(rules)) * 100)
    weights = five.shepard_weights(five.squared_scaled_distance(point_coords, rule_coords), lam)
    assert th.all(weights >= 0)
    assert th.allclose(weights.sum(-1), th.ones(len(points), dtype=th.float64), atol=1e-12)
    conclusion = five.interpolate(weights, q)
    assert th.all(conclusion >= q.min() - 1e-9) and th.all(conclusion <= q.max() + 1e-9)
    assert th.all(th.isfinite(conclusion))


@settings(max_examples=150, deadline=None)
@given(rule_bases, st.floats(0.5, 12))
def test_batched_equals_plain_loop(rule_base, lam):
    _, rules, points = rule_base
    rule_coords, point_coords = th.tensor(rules, dtype=th.float64), th.tensor(points, dtype=th.float64)
    q = th.linspace(-3.0, 7.0, len(rules), dtype=th.float64)
    batched = five.five_conclusion(point_coords, rule_coords, q, lam)
    expected = [plain_five(np.array(p), np.array(rules), q.numpy(), lam) for p in points]
    np.testing.assert_allclose(batched.numpy(), expected, rtol=1e-9, atol=1e-9)


@settings(max_examples=100, deadline=None)
@given(rule_bases, st.data())
def test_exact_hit_returns_that_rule(rule_base, data):
    m, rules, _ = rule_base
    k = data.draw(st.integers(0, len(rules) - 1))
    rule_coords = th.tensor(rules, dtype=th.float64)
    q = th.arange(len(rules), dtype=th.float64) * 3.0 - 5.0
    hit = rule_coords[k : k + 1].clone()
    assert five.five_conclusion(hit, rule_coords, q, lam=m + 1).item() == q[k].item()
    weights = five.shepard_weights(five.squared_scaled_distance(hit, rule_coords), m + 1)
    assert weights[0, k].item() == 1.0 and weights.sum().item() == 1.0


def test_coinciding_rules_give_their_mean():
    rules = th.tensor([[0.0, 0.0], [0.0, 0.0], [1.0, 1.0]], dtype=th.float64)
    q = th.tensor([2.0, 4.0, 100.0], dtype=th.float64)
    assert five.five_conclusion(th.zeros(1, 2, dtype=th.float64), rules, q, lam=3).item() == pytest.approx(3.0)


def test_hit_tolerance_is_the_documented_one():
    rules = th.zeros(2, 1, dtype=th.float64)
    rules[1, 0] = 1.0
    q = th.tensor([1.0, 2.0], dtype=th.float64)
    inside = th.tensor([[0.9 * five.HIT_TOLERANCE]], dtype=th.float64)
    outside = th.tensor([[10 * five.HIT_TOLERANCE]], dtype=th.float64)
    assert five.five_conclusion(inside, rules, q, lam=2).item() == 1.0
    # Just outside the tolerance it interpolates, but the nearest rule still dominates completely.
    assert 1.0 < five.five_conclusion(outside, rules, q, lam=2).item() < 1.0 + 1e-12


def test_ruspini_coordinates_count_cores_and_extrapolate():
    cores = (-2.0, -0.5, 0.0, 3.0)
    scaling = RuspiniScaling(cores)
    v = scaling.coordinates(th.tensor(cores, dtype=th.float64))
    assert v.tolist() == [0.0, 1.0, 2.0, 3.0]
    mid = scaling.coordinates(th.tensor([-1.25, 1.5], dtype=th.float64))
    assert mid.tolist() == pytest.approx([0.5, 2.5])
    # Beyond the outer cores the outer segment's slope continues.
    outside = scaling.coordinates(th.tensor([-3.5, 6.0], dtype=th.float64))
    assert outside.tolist() == pytest.approx([-1.0, 4.0])


def test_constant_scaling():
    v = ConstantScaling(21.486).coordinates(th.tensor([0.0, 0.5, -2.0], dtype=th.float64))
    assert v.tolist() == pytest.approx([0.0, 10.743, -42.972])


def test_piecewise_scaling_integrates_exactly():
    points, values = (0.0, 1.0, 3.0), (2.0, 0.0, 4.0)
    scaling = PiecewiseLinearScaling(points, values)
    at_knots = scaling.coordinates(th.tensor(points, dtype=th.float64))
    # Trapezoids: (2 + 0) / 2 * 1 = 1, then (0 + 4) / 2 * 2 = 4.
    assert at_knots.tolist() == pytest.approx([0.0, 1.0, 5.0])
    # Inside a segment: v(x) = 2x - x^2 on [0, 1] (s = 2 - 2x); v(2) = 1 + integral_1^2 2(t-1) dt = 2.
    inside = scaling.coordinates(th.tensor([0.5, 2.0], dtype=th.float64))
    assert inside.tolist() == pytest.approx([0.75, 2.0])
    # Constant scaling outside the end points.
    outside = scaling.coordinates(th.tensor([-1.0, 4.0], dtype=th.float64))
    assert outside.tolist() == pytest.approx([-2.0, 9.0])
    # The derivative of v is the scaling function everywhere (central differences).
    x = th.linspace(-0.5, 3.5, 41, dtype=th.float64)
    h = 1e-6
    derivative = (scaling.coordinates(x + h) - scaling.coordinates(x - h)) / (2 * h)
    expected = np.interp(x.numpy(), points, values)
    np.testing.assert_allclose(derivative.numpy(), expected, atol=1e-5)


@pytest.mark.parametrize("magnitude", [1e-300, 1e-200, 1e-12, 1.0, 1e12, 1e200, 1e300])
@pytest.mark.parametrize("lam", [1.0, 5.0, 50.0])
def test_no_overflow_or_underflow(magnitude, lam):
    rules = th.tensor([[0.0], [3.0 * magnitude]], dtype=th.float64)
    q = th.tensor([10.0, -10.0], dtype=th.float64)
    point = th.tensor([[magnitude]], dtype=th.float64)
    value = five.five_conclusion(point, rules, q, lam).item()
    assert math.isfinite(value)
    if 3.0 * magnitude <= five.HIT_TOLERANCE:
        assert value == 0.0  # both rules within the hit tolerance: their mean
    else:
        # Distances 1 and 2 units of `magnitude`: weights 2^lam : 1, whatever the magnitude.
        expected = (10.0 * 2**lam - 10.0) / (2**lam + 1)
        assert value == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("offset", [0.0, 1e-300, 1e-100, 1e-10])
def test_distances_near_zero_are_hits(offset):
    rules = th.tensor([[0.0, 0.0], [1.0, 0.0]], dtype=th.float64)
    q = th.tensor([4.0, -4.0], dtype=th.float64)
    value = five.five_conclusion(th.tensor([[offset, offset]], dtype=th.float64), rules, q, lam=50.0)
    assert value.item() == 4.0


def test_keep_nearest_rules_is_shepard_over_the_k_nearest():
    rng = np.random.default_rng(21)
    squared = th.as_tensor(rng.uniform(0.1, 9.0, size=(6, 12)))
    squared[0, 3] = 0.0  # an exact hit
    weights = five.shepard_weights(squared, 2.5)
    kept = five.keep_nearest_rules(weights, 4)
    for row in range(6):
        nearest = np.argsort(squared[row].numpy(), kind="stable")[:4]
        expected = np.zeros(12)
        expected[nearest] = five.shepard_weights(squared[row, nearest], 2.5).numpy()
        np.testing.assert_allclose(kept[row].numpy(), expected, rtol=1e-12, atol=1e-15)
    assert kept[0, 3] == 1.0 and th.count_nonzero(kept[0]) == 1  # the hit keeps all the weight
    assert th.equal(five.keep_nearest_rules(weights, 12), weights)  # k >= R: every rule
    rules, local = five.nearest_rules_weights(weights, 4)
    # Compacted: the union of the rows' 4 nearest (the hit row's too, at weight 0), the same weights over it.
    assert set(th.nonzero(kept)[:, 1].tolist()) <= set(rules.tolist()) and len(rules) <= 6 * 4
    th.testing.assert_close(local, kept[:, rules], rtol=0, atol=0)


@pytest.mark.parametrize("levels", [3, 50, None])  # None: no two weights equal; 3: a few values, ties everywhere
def test_nearest_rules_mask_is_a_stable_sorts_first_k(levels):
    rng = np.random.default_rng(5)
    raw = rng.uniform(size=(2, 7, 40)) if levels is None else rng.integers(1, levels + 1, size=(2, 7, 40)) / levels
    weights = th.as_tensor(raw / raw.sum(-1, keepdims=True))
    for k in (1, 2, 7, 20, 39, 40):
        mask = five.nearest_rules_mask(weights, k)
        # The reference: a stable sort by descending weight (equal weights in rule order), its first k.
        order = np.argsort(-weights.numpy(), axis=-1, kind="stable")[..., :k]
        expected = np.zeros(weights.shape, dtype=bool)
        np.put_along_axis(expected, order, True, axis=-1)
        np.testing.assert_array_equal(mask.numpy(), expected)
        assert (mask.sum(-1) == k).all()
