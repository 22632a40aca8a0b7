"""
Compiled kernels (numba) for the hot loops of FIVE inference and update (11); no SB3 import.

Each kernel computes, in one pass of plain loops, what :mod:`sb3_friq.engine`'s NumPy/torch reference path computes
with a dozen array calls: per observation that overhead, not arithmetic, bounds FRIQ inside SB3's step loop.
The kernels are optional: without numba (or with ``SB3_FRIQ_NUMBA=0`` in the environment) the engine uses the
reference path, and the test suite checks both against a plainly written FIVE (``docs/method.md`` sections 3-5).

Conventions as in :mod:`sb3_friq.grid`: a full grid has ``J`` state grid points (last state dimension fastest)
times ``U`` action cores, rule ``j * U + u``; ``cores`` arrays are ``[N, K_max]`` padded with ``+inf``.
"""

from __future__ import annotations

import math
import os

import numpy as np

try:  # numba is a dependency, but the reference path must keep working without it
    import numba

    _HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only where numba is missing
    numba = None
    _HAVE_NUMBA = False

#: Whether the compiled kernels are used by default (numba importable and not switched off by SB3_FRIQ_NUMBA=0).
NUMBA_ENABLED = _HAVE_NUMBA and os.environ.get("SB3_FRIQ_NUMBA", "1") != "0"


def _jit(function, reassociate: bool = False):  # type: ignore[no-untyped-def]
    """Compile ``function``; ``reassociate`` lets sums vectorise (the same kernel always gives the same numbers, so the
    learning loop and :meth:`~sb3_friq.engine.FiveEngine.q_values` still agree bit for bit; NaN tests stay exact)."""
    if not _HAVE_NUMBA:
        return None
    fastmath = {"reassoc", "contract"} if reassociate else False
    return numba.njit(cache=True, nogil=True, fastmath=fastmath)(function)


def _shepard_power(ratio: float, half_lam: float, integer_lam: int) -> float:
    """``ratio ** (lambda / 2)`` for ``0 <= ratio <= 1``. For integer lambda up to 31 (the default is m, the number of
    antecedents) by multiplications chosen by the bits of ``lambda // 2`` (loop-invariant, so loops over rules
    vectorise) and one sqrt for odd lambda; else through exp and log."""
    if integer_lam > 0:
        half = integer_lam // 2
        r2 = ratio * ratio
        r4 = r2 * r2
        result = ratio if half & 1 else 1.0
        if half & 2:
            result *= r2
        if half & 4:
            result *= r4
        if half & 8:
            result *= r4 * r4
        if integer_lam & 1:
            result *= math.sqrt(ratio)
        return result
    if ratio <= 0.0:
        return 0.0
    return math.exp(half_lam * math.log(ratio))


def _snap_to_cores(states, rounded_cores, cores, counts):  # type: ignore[no-untyped-def]
    """Exact hits at the observation's own precision (``docs/method.md`` section 4): a value equal to a core rounded to
    the observation's dtype becomes that core. ``states`` float64 ``[B, N]`` (in place), ``rounded_cores`` the cores
    rounded to that dtype and back."""
    batch, dims = states.shape
    for b in range(batch):
        for n in range(dims):
            x = states[b, n]
            k = np.searchsorted(rounded_cores[n, : counts[n]], x)
            if k < counts[n] and rounded_cores[n, k] == x:
                states[b, n] = cores[n, k]
    return states


def _coordinates(states, kinds, cores, counts, factors):  # type: ignore[no-untyped-def]
    """Vague coordinates (``docs/method.md`` section 3) of ``[B, N]`` states: kind 0 Ruspini (``v(c_i) = i``, outer
    segments extrapolated), kind 1 a constant factor, kind 2 a factor on a universe grid (``cores[n, 0]`` its first point,
    ``cores[n, 1]`` its step, ``counts[n]`` its points). Same operations as :class:`sb3_friq.five.RuspiniScaling` and
    :class:`sb3_friq.five.UniverseScaling`."""
    batch, dims = states.shape
    out = np.empty((batch, dims))
    for b in range(batch):
        for n in range(dims):
            x = states[b, n]
            if kinds[n] == 1:
                out[b, n] = x * factors[n]
            elif kinds[n] == 2:
                index = min(max(np.floor((x - cores[n, 0]) / cores[n, 1] + 0.5), 0.0), counts[n] - 1.0)
                out[b, n] = (cores[n, 0] + index * cores[n, 1]) * factors[n]
            else:
                right = np.searchsorted(cores[n, : counts[n]], x)
                right = min(max(right, 1), counts[n] - 1)
                left_core = cores[n, right - 1]
                out[b, n] = (right - 1) + (x - left_core) / (cores[n, right] - left_core)
    return out


def _nearest_grid_points(coordinates, core_coordinates, counts, strides):  # type: ignore[no-untyped-def]
    """For each ``[N]`` row of vague coordinates: the nearest state grid point ``j`` and its squared distance (8)
    (per dimension the nearest core; halfway: the lower one, as :meth:`sb3_friq.grid.GridIndex.nearest`)."""
    batch, dims = coordinates.shape
    points = np.empty(batch, dtype=np.int64)
    squared = np.empty(batch)
    for b in range(batch):
        j = 0
        total = 0.0
        for n in range(dims):
            x = coordinates[b, n]
            row = core_coordinates[n, : counts[n]]
            right = min(max(np.searchsorted(row, x), 1), counts[n] - 1)
            index = right - 1 if x - row[right - 1] <= row[right] - x else right
            diff = x - row[index]
            total += diff * diff
            j += index * strides[n]
        points[b] = j
        squared[b] = total
    return points, squared


def _factored_weights(coordinates, core_coordinates, counts, action_deltas, delta_index, half_lam, integer_lam, weights):  # type: ignore[no-untyped-def]
    """
    Factored Shepard weights (9) of one observation that hits no grid rule (see
    :meth:`sb3_friq.grid.GridIndex.factored_weights`): ``weights[k, j] = (d_min^2 / (S_j + A_k))^(lambda/2)`` with
    ``S_j`` the squared state distance to grid point ``j``; returns the inverse normalisers ``[U]`` and the nearest
    grid point.
    """
    dims = coordinates.shape[0]
    n_deltas, n_points = weights.shape
    # S_j built dimension by dimension in product order (the last dimension fastest): O(J) additions.
    state_squared = np.empty(n_points)
    size = 1
    state_squared[0] = 0.0
    for n in range(dims):
        k_n = counts[n]
        for j in range(size - 1, -1, -1):
            base = state_squared[j]
            for i in range(k_n - 1, -1, -1):
                diff = coordinates[n] - core_coordinates[n, i]
                state_squared[j * k_n + i] = base + diff * diff
        size *= k_n
    nearest_point = 0
    nearest = state_squared[0]
    for j in range(1, n_points):
        if state_squared[j] < nearest:
            nearest = state_squared[j]
            nearest_point = j
    totals = np.zeros(n_deltas)
    for k in range(n_deltas):
        delta = action_deltas[k]
        total = 0.0
        for j in range(n_points):
            w = _shepard_power_jit(nearest / (state_squared[j] + delta), half_lam, integer_lam)
            weights[k, j] = w
            total += w
        totals[k] = total
    n_actions = delta_index.shape[0]
    inverse = np.empty(n_actions)
    for u in range(n_actions):
        z = 0.0
        for v in range(n_actions):
            z += totals[delta_index[u, v]]
        inverse[u] = 1.0 / z
    return inverse, nearest_point


def _grid_plan(
    state,
    kinds,
    scaling_cores,
    scaling_counts,
    factors,
    core_coordinates,
    counts,
    strides,
    action_deltas,
    delta_index,
    half_lam,
    integer_lam,
    tolerance_squared,
    largest_state,
    weights,
):  # type: ignore[no-untyped-def]
    """
    One observation on a full grid, in one call: vague coordinates (as :func:`_coordinates`), the nearest grid point
    (as :func:`_nearest_grid_points`) and, without an exact hit, the factored weights (as :func:`_factored_weights`).
    Returns ``(status, grid point, inverse normalisers)``: status 1 an exact hit, 0 a factored plan in ``weights``,
    2 a state beyond ``largest_state`` in magnitude (for the dense, rescaled path).
    """
    for n in range(state.shape[0]):
        if abs(state[n]) > largest_state:
            return 2, 0, np.empty(0)
    coordinates = _coordinates_jit(state.reshape(1, -1), kinds, scaling_cores, scaling_counts, factors)
    points, squared = _nearest_grid_points_jit(coordinates, core_coordinates, counts, strides)
    if squared[0] <= tolerance_squared:
        return 1, points[0], np.empty(0)
    inverse, nearest_point = _factored_weights_jit(
        coordinates[0], core_coordinates, counts, action_deltas, delta_index, half_lam, integer_lam, weights
    )
    return 0, nearest_point, inverse


def _window_plan(
    coordinates, core_coordinates, counts, strides, window_sizes, action_squared, half_lam, integer_lam, weights, rules
):  # type: ignore[no-untyped-def]
    """
    The neighbourhood window of one observation that hits no rule (as :meth:`sb3_friq.grid.GridIndex.window`): the
    ``W`` grid points within ``h`` cores of the nearest core per dimension (shifted inwards at the edges), with every
    action core, and their normalised Shepard weights (9) for every action core, ``weights [U, W * U]``, ``rules
    [W * U]`` (rule indices). Returns the anchor (the heaviest rule of the first action core).
    """
    dims = coordinates.shape[0]
    n_actions = action_squared.shape[0]
    first = np.empty(dims, dtype=np.int64)
    for n in range(dims):
        x = coordinates[n]
        row = core_coordinates[n, : counts[n]]
        right = min(max(np.searchsorted(row, x), 1), counts[n] - 1)
        index = right - 1 if x - row[right - 1] <= row[right] - x else right
        half = window_sizes[n] // 2
        first[n] = min(max(index - half, 0), counts[n] - window_sizes[n])
    n_points = 1
    for n in range(dims):
        n_points *= window_sizes[n]
    state_squared = np.empty(n_points)
    offset = np.zeros(dims, dtype=np.int64)
    nearest = np.inf
    for w in range(n_points):
        total = 0.0
        point = 0
        for n in range(dims):
            core = first[n] + offset[n]
            diff = coordinates[n] - core_coordinates[n, core]
            total += diff * diff
            point += core * strides[n]
        state_squared[w] = total
        if total < nearest:
            nearest = total
        for v in range(n_actions):
            rules[w * n_actions + v] = point * n_actions + v
        # Next offset in product order (the last dimension fastest).
        n = dims - 1
        while n >= 0:
            offset[n] += 1
            if offset[n] < window_sizes[n]:
                break
            offset[n] = 0
            n -= 1
    anchor = 0
    for u in range(n_actions):
        nearest_u = np.inf
        for v in range(n_actions):
            candidate = nearest + action_squared[u, v]
            if candidate < nearest_u:
                nearest_u = candidate
        total = 0.0
        for w in range(n_points):
            for v in range(n_actions):
                value = _shepard_power_jit(nearest_u / (state_squared[w] + action_squared[u, v]), half_lam, integer_lam)
                weights[u, w * n_actions + v] = value
                total += value
        inverse = 1.0 / total
        best = -1.0
        for i in range(n_points * n_actions):
            weights[u, i] *= inverse
            if u == 0 and weights[0, i] > best:
                best = weights[0, i]
                anchor = rules[i]
    return anchor


def _raw_grid_plan(
    raw_state,
    snap,
    rounded_cores,
    cores,
    core_counts,
    kinds,
    scaling_cores,
    scaling_counts,
    factors,
    core_coordinates,
    counts,
    strides,
    action_deltas,
    delta_index,
    half_lam,
    integer_lam,
    tolerance_squared,
    largest_state,
    weights,
):  # type: ignore[no-untyped-def]
    """
    :func:`_grid_plan` of an observation as the env gave it (float32 or float64): converted to float64, checked
    (status 3: NaN or inf, for the caller to name), and with ``snap`` each value equal to a core rounded to the
    observation's dtype becomes that core (as :func:`_snap_to_cores`).
    """
    dims = raw_state.shape[0]
    state = np.empty(dims)
    for n in range(dims):
        x = np.float64(raw_state[n])
        if not np.isfinite(x):
            return 3, 0, np.empty(0)
        if snap:
            k = np.searchsorted(rounded_cores[n, : core_counts[n]], x)
            if k < core_counts[n] and rounded_cores[n, k] == x:
                x = cores[n, k]
        state[n] = x
    return _grid_plan_jit(
        state, kinds, scaling_cores, scaling_counts, factors, core_coordinates, counts, strides, action_deltas,
        delta_index, half_lam, integer_lam, tolerance_squared, largest_state, weights,
    )  # fmt: skip


def _factored_q_values(weights, q, delta_index, inverse, anchor, out):  # type: ignore[no-untyped-def]
    """``Q~(s, A_u)`` (9) of a factored plan, shifted by ``c = q[anchor]``: ``c + sum_k w_k (q_k - c)``, so that equal
    consequents give exactly equal conclusions (exact ties, first maximum)."""
    n_deltas, n_points = weights.shape
    n_actions = delta_index.shape[0]
    c = q[anchor]
    per_delta = np.empty((n_deltas, n_actions))
    for k in range(n_deltas):
        row = weights[k]
        for v in range(n_actions):
            s = 0.0
            for j in range(n_points):
                s += row[j] * (q[j * n_actions + v] - c)
            per_delta[k, v] = s
    for u in range(n_actions):
        s = 0.0
        for v in range(n_actions):
            s += per_delta[delta_index[u, v], v]
        out[u] = c + s * inverse[u]
    return out


def _factored_q_value(weights, q, delta_index, inverse, anchor, action):  # type: ignore[no-untyped-def]
    """``Q~(s, A_action)`` of a factored plan, the same operations as :func:`_factored_q_values` for that action."""
    n_points = weights.shape[1]
    n_actions = delta_index.shape[0]
    c = q[anchor]
    s = 0.0
    for v in range(n_actions):
        row = weights[delta_index[action, v]]
        part = 0.0
        for j in range(n_points):
            part += row[j] * (q[j * n_actions + v] - c)
        s += part
    return c + s * inverse[action]


def _factored_add(weights, q, delta_index, inverse, action, step):  # type: ignore[no-untyped-def]
    """Update (11) with a factored plan: ``q[j * U + v] += step * w(s, A_action)`` in place."""
    n_points = weights.shape[1]
    n_actions = delta_index.shape[0]
    scale = step * inverse[action]
    for v in range(n_actions):
        row = weights[delta_index[action, v]]
        for j in range(n_points):
            q[j * n_actions + v] += scale * row[j]


def _dense_weights(state_coordinates, rule_coordinates, action_coordinates, half_lam, integer_lam, tolerance, weights, hits):  # type: ignore[no-untyped-def]
    """
    Normalised weights (9)/(10) of one observation for every action core over any rule base: squared distances (8)
    (a NaN rule coordinate is "don't care", distance 0 there), exact hits within ``tolerance`` share the weight, else
    ``(d_min^2 / d^2)^(lambda/2)`` normalised. Returns the anchor: the heaviest rule of the first action.
    """
    n_rules, m = rule_coordinates.shape
    dims = m - 1
    state_part = np.empty(n_rules)
    for r in range(n_rules):
        total = 0.0
        for n in range(dims):
            diff = state_coordinates[n] - rule_coordinates[r, n]
            if diff == diff:  # NaN: "don't care"
                total += diff * diff
        state_part[r] = total
    squared = np.empty(n_rules)
    tolerance_squared = tolerance * tolerance
    anchor = 0
    for u in range(action_coordinates.shape[0]):
        nearest = np.inf
        n_hits = 0
        for r in range(n_rules):
            diff = action_coordinates[u] - rule_coordinates[r, dims]
            d = state_part[r] + diff * diff
            squared[r] = d
            if d < nearest:
                nearest = d
            if d <= tolerance_squared:
                n_hits += 1
        hits[u] = n_hits > 0
        total = 0.0
        if n_hits > 0:
            share = 1.0 / n_hits
            for r in range(n_rules):
                weights[u, r] = share if squared[r] <= tolerance_squared else 0.0
            total = 1.0
        else:
            for r in range(n_rules):
                w = _shepard_power_jit(nearest / squared[r], half_lam, integer_lam)
                weights[u, r] = w
                total += w
            inverse = 1.0 / total
            for r in range(n_rules):
                weights[u, r] *= inverse
        if u == 0:
            best = -1.0
            for r in range(n_rules):
                if weights[0, r] > best:
                    best = weights[0, r]
                    anchor = r
    return anchor


def _rows_q_values(weights, q, rules, hits, anchor, out):  # type: ignore[no-untyped-def]
    """``Q~(s, A_u)`` of a dense (``rules`` empty: every rule) or window plan: shifted by ``c = q[anchor]`` where
    no rule is hit; on an exact hit the plain weighted sum, so that a hit returns the hit rule's q exactly."""
    n_actions, width = weights.shape
    c = q[anchor]
    windowed = rules.shape[0] > 0
    for u in range(n_actions):
        s = 0.0
        if hits[u]:
            for i in range(width):
                w = weights[u, i]
                if w != 0.0:
                    s += w * q[rules[i] if windowed else i]
            out[u] = s
        else:
            for i in range(width):
                s += weights[u, i] * (q[rules[i] if windowed else i] - c)
            out[u] = c + s
    return out


def _rows_add(weights, q, rules, action, step):  # type: ignore[no-untyped-def]
    """Update (11) with a dense or window plan, in place."""
    width = weights.shape[1]
    if rules.shape[0] > 0:
        for i in range(width):
            q[rules[i]] += step * weights[action, i]
    else:
        for i in range(width):
            q[i] += step * weights[action, i]


_shepard_power_jit = _jit(_shepard_power)
if _shepard_power_jit is None:  # pragma: no cover
    _shepard_power_jit = _shepard_power
snap_to_cores = _jit(_snap_to_cores)
coordinates = _coordinates_jit = _jit(_coordinates)
nearest_grid_points = _nearest_grid_points_jit = _jit(_nearest_grid_points)
factored_weights = _factored_weights_jit = _jit(_factored_weights, reassociate=True)
grid_plan = _grid_plan_jit = _jit(_grid_plan, reassociate=True)
raw_grid_plan = _jit(_raw_grid_plan, reassociate=True)
window_plan = _jit(_window_plan, reassociate=True)
factored_q_values = _jit(_factored_q_values, reassociate=True)
factored_add = _jit(_factored_add)
factored_q_value = _jit(_factored_q_value, reassociate=True)
dense_weights = _jit(_dense_weights, reassociate=True)
rows_q_values = _jit(_rows_q_values, reassociate=True)
rows_add = _jit(_rows_add)
