"""
Full-grid rule bases: exact hits in O(actions) and neighbourhood windows, in pure torch (no SB3 import).

A *full grid* rule base has one rule at every combination of the cores, in ``itertools.product`` order (first
state dimension slowest, the action fastest), so rule ``j * U + u`` sits on state grid point ``j`` and action core
``u``. Two facts of FIVE (docs/method.md sections 3-4) then save almost all of the work of (8)-(9):

* an observation whose vague coordinates are within the hit tolerance of a grid point hits exactly one rule per
  action core, and the conclusion of (9) is that rule's consequent: ``Q~(s, A_u) = q[j * U + u]``, found from the
  nearest core of each dimension in ``O(N log K + U)`` instead of ``O(U * R)``;
* rules far away in the vague environment get Shepard weights that vanish like ``delta^-lambda``: the
  *neighbourhood* option keeps only the rules whose state grid point lies within ``h`` cores of the observation's
  nearest core in every dimension (a fixed window of ``prod_n min(2h + 1, K_n)`` grid points, shifted inwards at
  the edges), with every action core. This is an approximation, bounded as :meth:`GridIndex.window` states.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import torch as th


class GridIndex:
    """
    Index of a full-grid rule base in the vague environment.

    :param state_core_coordinates: per state dimension, the vague coordinates of its cores (strictly increasing)
    :param action_squared_distance: ``[U, U]`` squared scaled distances between the action cores along the action
        antecedent (row: the action asked about, column: the rule's action core)
    :param hit_tolerance: exact-hit tolerance on the scaled distance, vague-environment units
    :param neighbourhood: ``h``, cores on each side of the nearest core per dimension; ``None``: no window
    """

    def __init__(
        self,
        state_core_coordinates: Sequence[th.Tensor],
        action_squared_distance: th.Tensor,
        hit_tolerance: float,
        neighbourhood: int | None = None,
    ) -> None:
        self.core_coordinates = [c.contiguous() for c in state_core_coordinates]
        self.counts = [len(c) for c in self.core_coordinates]
        # All dimensions in one [N, K_max] tensor, padded with +inf (rows stay sorted): one operation serves them all.
        dtype, device = action_squared_distance.dtype, action_squared_distance.device
        self._padded = th.full((len(self.counts), max(self.counts)), math.inf, dtype=dtype, device=device)
        for n, cores in enumerate(self.core_coordinates):
            self._padded[n, : len(cores)] = cores
        self._last = th.tensor([[k - 1] for k in self.counts], device=device)
        self.n_actions = int(action_squared_distance.shape[0])
        self.action_squared_distance = action_squared_distance
        # The weight of rule (j, u') for (s, A_u) depends on u and u' only through A[u, u']: Shepard weights are
        # computed once per distinct value (K of them, K = U for evenly spaced action cores; 0 is one of them).
        self.action_deltas, self.action_delta_index = th.unique(action_squared_distance, return_inverse=True)
        self.hit_tolerance = hit_tolerance
        # State grid point j = sum_n index_n * stride_n (the last state dimension fastest).
        strides = [math.prod(self.counts[n + 1 :]) for n in range(len(self.counts))]
        self.strides = th.tensor(strides, dtype=th.long, device=device)
        self.neighbourhood = neighbourhood
        if neighbourhood is not None:
            self.window_sizes = [min(2 * neighbourhood + 1, k) for k in self.counts]
            # Every offset combination within the window, [W, N], in product order.
            self.window_offsets = th.tensor(
                list(itertools.product(*(range(w) for w in self.window_sizes))), dtype=th.long, device=device
            ).reshape(-1, len(self.counts))
            self._last_window_start = th.tensor([k - w for k, w in zip(self.counts, self.window_sizes)], device=device)
            self._row_offsets = th.arange(len(self.counts), device=device) * max(self.counts)  # rows of _padded, flat

    @staticmethod
    def usable(state_core_coordinates: Sequence[th.Tensor], hit_tolerance: float) -> bool:
        """
        Whether nearest-core lookups reproduce FIVE's exact hits: the cores' coordinates must increase by more
        than twice the tolerance in every dimension, so that no point is within tolerance of two grid points.
        """
        return all(bool((c[1:] - c[:-1] > 2 * hit_tolerance).all()) for c in state_core_coordinates)

    @property
    def window_size(self) -> int:
        """Rules per window: grid points in the window times the action cores."""
        assert self.neighbourhood is not None
        return math.prod(self.window_sizes) * self.n_actions

    def nearest(self, state_coordinates: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """
        The nearest core of every dimension and the squared scaled distance to that grid point (8).

        :param state_coordinates: ``[B, N]`` vague coordinates of observations
        :return: ``[B, N]`` core indices and ``[B]`` squared distances
        """
        values = state_coordinates.T.contiguous()  # [N, B]
        right = th.minimum(th.searchsorted(self._padded, values).clamp_min(1), self._last)
        left = right - 1
        index = th.where(values - self._padded.gather(1, left) <= self._padded.gather(1, right) - values, left, right)
        diff = values - self._padded.gather(1, index)
        return index.T, (diff * diff).sum(dim=0)

    def hit_starts(self, state_coordinates: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """
        Exact hits (docs/method.md section 4): for each observation, the index of the rule at ``(its grid point, A_1)``,
        so that its rules for the action cores are ``start .. start + U - 1``; ``-1`` when it hits no rule.

        :param state_coordinates: ``[B, N]`` vague coordinates
        :return: ``[B]`` starts and ``[B, N]`` nearest core indices
        """
        indices, squared = self.nearest(state_coordinates)
        starts = (indices * self.strides).sum(dim=1) * self.n_actions
        hit = squared <= self.hit_tolerance * self.hit_tolerance
        return th.where(hit, starts, th.full_like(starts, -1)), indices

    def squared_distances(self, state_coordinates: th.Tensor) -> th.Tensor:
        """
        Squared scaled distances (8) of ``(s, A_u)`` to every rule, ``[B, U, R]``, built from one small table per
        dimension (``K_n`` squared differences) summed by broadcasting: ``O(R)`` additions instead of forming the
        ``[R, m]`` differences of the plain path.

        :param state_coordinates: ``[B, N]`` vague coordinates
        """
        batch = state_coordinates.shape[0]
        squared = self.state_squared_distances(state_coordinates)
        distances = squared.unsqueeze(1).unsqueeze(3) + self.action_squared_distance.unsqueeze(1)  # [B, U, J, U]
        return distances.reshape(batch, self.n_actions, -1)

    def state_squared_distances(self, state_coordinates: th.Tensor) -> th.Tensor:
        """
        The state part of (8) for every grid point, ``[B, J]``: one ``K_n`` table of squared differences per
        dimension, summed by broadcasting.

        :param state_coordinates: ``[B, N]`` vague coordinates
        """
        batch = state_coordinates.shape[0]
        diff = state_coordinates.unsqueeze(2) - self._padded  # [B, N, K_max], one table per dimension
        parts = diff * diff
        squared = parts[:, 0, : self.counts[0]]
        for n in range(1, len(self.counts)):
            squared = (squared.unsqueeze(2) + parts[:, n, : self.counts[n]].unsqueeze(1)).reshape(batch, -1)
        return squared

    def factored_weights(self, state_coordinates: th.Tensor, lam: float) -> tuple[th.Tensor, th.Tensor]:
        """
        Shepard weights (9) of observations that hit no rule, factored: ``W[b, k, j] = (d_min / d)^lambda`` for
        grid point ``j`` at action distance ``action_deltas[k]``, with ``d_min`` the distance to the nearest rule,
        and the normaliser of each action ``Z[b, u] = sum_u' sum_j W[b, index[u, u'], j]``; the weight of rule
        ``j * U + u'`` for ``(s, A_u)`` is ``W[b, index[u, u'], j] / Z[b, u]``. ``K * J`` powers instead of the
        ``U * U * J`` of the dense ``[U, R]`` weights.

        :param state_coordinates: ``[B, N]`` vague coordinates of observations that hit no rule
        :param lam: Shepard power
        :return: ``[B, K, J]`` weights and ``[B, U]`` normalisers
        """
        squared = self.state_squared_distances(state_coordinates)  # [B, J]
        nearest = squared.amin(dim=1, keepdim=True).unsqueeze(1)  # A[u, u] = 0: the nearest rule is the same for all u
        distances = squared.unsqueeze(1) + self.action_deltas.view(1, -1, 1)  # [B, K, J]
        # (d_min^2 / d^2)^(lambda / 2) through logarithms: ratios at most 1, no overflow, tiny ones underflow to 0.
        # One pass for the affine part: -lambda/2 * log d^2 + lambda/2 * log d_min^2, then one exponential.
        log_distances = distances.log_()
        weights = th.add((0.5 * lam) * nearest.log(), log_distances, alpha=-0.5 * lam, out=log_distances).exp_()
        totals = weights.sum(dim=2)  # [B, K]
        normalisers = totals[:, self.action_delta_index].sum(dim=2)  # [B, U]
        return weights, normalisers

    def window(self, state_coordinates: th.Tensor, nearest_indices: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """
        The rules of the neighbourhood window and their squared scaled distances to ``(s, A_u)``.

        Error bound: every rule left out lies, in some dimension, beyond the first core outside the window, so
        at a scaled distance of at least ``rho`` from the observation (``rho >= h + 1/2`` with Ruspini scaling,
        where neighbouring cores are 1 apart). With ``d`` the distance to the nearest rule, each left-out rule's
        unnormalised Shepard weight is at most ``(d / rho)^lambda`` times the nearest rule's, so the left-out
        share of the weight is ``W_out <= (R - K) (d / rho)^lambda`` and ``|Q~_window - Q~| <= W_out (max q - min q)``.
        The bound is loose for large ``R``; smooth consequents make the error far smaller, and
        ``benchmarks/speed.py`` measures it.

        :param state_coordinates: ``[B, N]`` vague coordinates
        :param nearest_indices: ``[B, N]`` from :meth:`nearest`
        :return: ``[B, K]`` rule indices and ``[B, U, K]`` squared distances, ``K`` = :attr:`window_size`
        """
        assert self.neighbourhood is not None
        batch = state_coordinates.shape[0]
        # Window start per dimension, shifted inwards at the edges so that the window always has its full size.
        first = th.minimum((nearest_indices - self.neighbourhood).clamp_min(0), self._last_window_start)  # [B, N]
        index = first.unsqueeze(1) + self.window_offsets  # [B, W, N] core indices
        cores = self._padded.reshape(-1)[index + self._row_offsets]  # their vague coordinates
        diff = state_coordinates.unsqueeze(1) - cores
        squared = (diff * diff).sum(dim=-1)  # [B, W]
        grid_points = (index * self.strides).sum(dim=-1)
        rules = (grid_points.unsqueeze(2) * self.n_actions + th.arange(self.n_actions, device=grid_points.device)).reshape(
            batch, -1
        )
        # (8) factored: state part per grid point plus the action part per (asked action, rule's action core).
        distances = squared.unsqueeze(1).unsqueeze(3) + self.action_squared_distance.unsqueeze(1)  # [B, U, W, U]
        return rules, distances.reshape(batch, self.n_actions, -1)
