"""The blended operators of the closed loop, packed for the compiled kernels.

:class:`BlendedOperator` turns a stack of local matrices M_i (the observer's [A-bar_i, B-bar_i,
L_i], the controller's gains) into the flat arrays :func:`qsec.simulation.kernel.blend_lanes`
applies: the rule-0 matrix by its non-zero entries, and the entries that vary blended in the
cheapest exact-enough form. Plain Python; the arithmetic is in :mod:`qsec.simulation.kernel`.
"""

from __future__ import annotations

import numpy as np

from qsec.simulation.kernel import blend_lanes, full_mask
from qsec.simulation.kernel import scratch_rows as kernel_scratch_rows

__all__ = ["BlendedOperator"]


class BlendedOperator:
    """y = sum_i h_i M_i z for a stack M (rules, p, q), packed for the compiled engine.

    M_i = M_0 + Delta_i: M_0 is applied once (its non-zero entries, column by column), and
    only the entries where some Delta_i is non-zero are blended, in one of three forms:

    * exact (default): sum_{i >= 1} h_i Delta_i[e] over the rules in ascending order from 0.0;
    * by premise (``compress=True``): an entry that depends on the premises S only is blended
      with the 2^|S| marginal weights prod_{q in S} G_q of (24), which sum to the same value
      (gains scheduled on (phi, theta) cost 3 terms instead of 31);
    * low rank (``compress=True``): Delta = U W from the SVD truncated below ``1e-13 max |M|``;
      the kernel blends c = U^T h, then sum_k c_k W_k. Since |h|_2 <= 1, every entry differs
      from the exact sum by at most the first dropped singular value, plus rounding.

    With ``compress=True`` the cheaper of the last two is taken when it saves at least a fifth
    of the exact form's multiply-adds (both change rounding; the engine asks for them only
    with rule-dependent gains, so that common gains keep their numbers bit for bit).

    Parameters
    ----------
    stack : array_like, shape (M, p, q) or (p, q)
        M = 1 or 2^P for P premises (32; 64 with the yaw premise), rules numbered as
        :func:`qsec.model.fuzzy.rule_table`.
    compress : bool
        Allow the premise and low-rank forms.
    """

    RANK_TOLERANCE = 1e-13
    """Singular values of Delta below this times max |M| are dropped (``compress=True``)."""

    def __init__(self, stack, compress: bool = False):
        S = np.asarray(stack, dtype=float)
        if S.ndim == 2:
            S = S[None]
        if S.ndim != 3 or S.shape[0] < 1 or S.shape[0] & (S.shape[0] - 1):
            raise ValueError(f"stack: must be (p, q) or (M, p, q) with M = 1 or a power of 2 "
                             f"(2^premises), got {S.shape}")
        self.rules, self.p, self.q = S.shape
        # premises behind the rules (5 for one rule: nothing is blended then)
        self.n_premises = self.rules.bit_length() - 1 if self.rules > 1 else 5
        self.full_mask = int(full_mask(self.n_premises))
        base = S[0]
        # column by column, ascending rows: each row adds its terms in ascending column order
        cols, rows = np.nonzero(base.T)
        self.column_pointer = np.searchsorted(cols, np.arange(self.q + 1)).astype(np.int64)
        self.base_rows = rows.astype(np.int64)
        self.base_values = np.ascontiguousarray(base[rows, cols])
        delta = S - base
        v_cols, v_rows = np.nonzero((delta != 0).any(axis=0).T)     # column-major
        self.varying = self.rules > 1 and v_rows.size > 0
        self.basis = np.zeros((self.rules, 0))     # empty: not the low-rank form
        self.form = "exact" if self.varying else "constant"
        self.rank = self.rules - 1 if self.varying else 0
        masks = np.full(v_rows.size, self.full_mask, dtype=np.int64)
        if compress and self.varying:
            varying = delta[:, v_rows, v_cols]
            premise_masks = _premise_masks(varying)
            svd = np.linalg.svd(varying, full_matrices=False)
            r = int(np.count_nonzero(svd[1] > self.RANK_TOLERANCE * float(np.max(np.abs(S)))))
            self.form = self._cheapest_form(premise_masks, r)
            if self.form == "premise":
                masks = premise_masks
        order = np.lexsort((v_rows, v_cols, masks))     # by group, then column-major
        self.varying_rows = v_rows[order].astype(np.int64)
        self.varying_cols = v_cols[order].astype(np.int64)
        self._groups(delta, masks[order])
        if self.form == "premise":
            self.rank = int(max(g[3] - 1 for g in self.groups))
        elif self.form == "low rank":     # all masks full: the entries stay column-major
            self._low_rank(svd, r)
        self._segments()

    def _groups(self, delta, masks):
        """(group rows: mask, first entry, end entry, terms) and the values (terms, entries)."""
        values = np.zeros((self.rules, self.varying_rows.size))
        groups = []
        for mask in np.unique(masks):
            idx = np.flatnonzero(masks == mask)
            reps = (_representative_rules(int(mask), self.n_premises) if self.rules > 1
                    else np.zeros(1, int))
            values[:reps.size, idx] = delta[reps][:, self.varying_rows[idx],
                                                  self.varying_cols[idx]]
            groups.append([int(mask), int(idx[0]), int(idx[-1]) + 1, reps.size, 0])
        # where each premise group's marginal weights sit in the scratch (after the entries)
        offset = self.varying_rows.size
        for g in groups:
            if g[0] != self.full_mask:
                g[4], offset = offset, offset + g[3]
        self.groups = np.array(groups, dtype=np.int64).reshape(-1, 5)
        self.varying_values = np.ascontiguousarray(values)

    def _cheapest_form(self, premise_masks, r: int) -> str:
        """'premise', 'low rank' (rank r) or 'exact': the cheapest, if it saves a fifth."""
        entries = premise_masks.size
        exact_cost = (self.rules - 1) * entries
        premise_cost = 0
        for mask in np.unique(premise_masks):
            terms = 2 ** len(_rule_bits(int(mask), self.n_premises))
            premise_cost += (terms - 1) * int(np.sum(premise_masks == mask))
            premise_cost += terms if mask != self.full_mask else 0     # the marginal weights
        rank_cost = self.rules * r + r * entries
        if min(premise_cost, rank_cost) > 0.8 * exact_cost:
            return "exact"
        return "premise" if premise_cost <= rank_cost else "low rank"

    def _low_rank(self, svd, r: int):
        """Replace the varying values by W (r, entries) and ``basis`` U (M, r)."""
        U, s, Wt = svd
        self.basis = np.ascontiguousarray(U[:, :r])
        self.varying_values = np.ascontiguousarray(s[:r, None] * Wt[:r])
        self.groups = np.zeros((0, 5), dtype=np.int64)
        self.rank = r
        # the bound of the class docstring: |sum_i h_i (Delta_i - (U W)_i)| <= s_(r+1)
        self.truncation = float(s[r]) if r < s.size else 0.0

    def _segments(self):
        """Runs of consecutive rows in one column and group: (first entry, row, column, length,
        group; -1 in the low-rank form), added to the output as slices in entry order."""
        v_rows, v_cols = self.varying_rows, self.varying_cols
        group = np.full(v_rows.size, -1, dtype=np.int64)
        for g, row in enumerate(self.groups):
            group[row[1]:row[2]] = g
        start = np.ones(v_rows.size, dtype=bool)
        start[1:] = ((v_cols[1:] != v_cols[:-1]) | (v_rows[1:] != v_rows[:-1] + 1)
                     | (group[1:] != group[:-1]))
        first = np.flatnonzero(start)
        self.segments = np.ascontiguousarray(np.stack(
            [first, v_rows[first], v_cols[first], np.diff(np.append(first, v_rows.size)),
             group[first]], axis=1).astype(np.int64).reshape(-1, 5))

    @property
    def entries(self) -> int:
        """Number of varying entries (the blended ones)."""
        return self.varying_rows.size

    @property
    def multiply_adds(self) -> int:
        """Multiply-adds of one application (base entries, blend, blended entries)."""
        if not self.varying:
            return int(self.base_values.size)
        if self.form == "low rank":
            blend = self.rules * self.rank + self.rank * self.entries
        else:
            blend = int(sum((g[3] - 1) * (g[2] - g[1]) for g in self.groups))
        return int(self.base_values.size + blend + self.entries)

    @property
    def scratch_rows(self) -> int:
        """Rows of lane scratch the kernels need (:func:`qsec.simulation.kernel.scratch_rows`)."""
        return int(kernel_scratch_rows(self.varying_values, self.basis, self.groups,
                                       self.n_premises))

    @property
    def packed(self) -> tuple:
        """The arrays the compiled kernels take, in their argument order."""
        return (self.column_pointer, self.base_rows, self.base_values, self.segments,
                self.varying_values, self.basis, self.groups)

    def apply(self, w, z, grades=None):
        """y_r = sum_i w_ri M_i z_r for every row r.

        Parameters
        ----------
        w : array_like (R, M)
            Fuzzy bases (ignored for a constant stack).
        z : array_like (R, q)
        grades : array_like (R, P), optional
            The premise grades G_q behind ``w`` (the premise form blends with them); default
            their marginals sum_{i: rule i picks G_q} w_i.

        Returns
        -------
        ndarray (R, p)
        """
        z = np.ascontiguousarray(z, dtype=float)
        R = z.shape[0]
        w = np.zeros((R, self.rules)) if w is None else np.asarray(w, dtype=float)
        if grades is None:
            grades = (_marginal_grades(w) if self.rules > 1
                      else np.zeros((R, self.n_premises)))
        grades = np.asarray(grades, dtype=float)
        out = np.empty((self.p, R))
        scratch = np.empty((self.scratch_rows, R))
        wl = np.ascontiguousarray(w.T) if self.rules > 1 else np.zeros((1, R))
        blend_lanes(*self.packed, wl, np.ascontiguousarray(grades.T), np.ascontiguousarray(z.T),
                    out, scratch, R)
        return out.T.copy()


def _rule_bits(mask: int, n: int) -> list:
    """Premises (ascending) of an n-bit mask whose bit n - 1 - q is premise q."""
    return [q for q in range(n) if mask >> (n - 1 - q) & 1]


def _representative_rules(mask: int, n: int) -> np.ndarray:
    """Rule of each grade pattern s of the premises in ``mask`` (the others at their first
    operating point), s numbered like the kron of those premises' grade pairs."""
    qs = _rule_bits(mask, n)
    out = np.zeros(2 ** len(qs), dtype=int)
    for s in range(out.size):
        for t, q in enumerate(qs):
            if s >> (len(qs) - 1 - t) & 1:
                out[s] |= 1 << (n - 1 - q)
    return out


def _premise_masks(values) -> np.ndarray:
    """Mask of the premises each column of values (M, entries) depends on (exact equality)."""
    masks = np.zeros(values.shape[1], dtype=np.int64)
    rules = np.arange(values.shape[0])
    n = values.shape[0].bit_length() - 1
    for q in range(n):
        bit = 1 << (n - 1 - q)
        depends = (values != values[rules ^ bit]).any(axis=0)
        masks[depends] |= bit
    return masks


def _marginal_grades(w) -> np.ndarray:
    """G_q = sum of the bases of the rules at premise q's second operating point."""
    rules = np.arange(w.shape[1])
    n = w.shape[1].bit_length() - 1
    return np.stack([w[:, (rules >> (n - 1 - q) & 1) == 1].sum(axis=1) for q in range(n)],
                    axis=1)
