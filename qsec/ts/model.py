"""Takagi-Sugeno fuzzy models on python-control state-space systems.

A T-S model (Tanaka & Wang, *Fuzzy Control Systems Design and Analysis*, 2001, ch. 2) blends
r local linear models (A_i, B_i, C_i, D_i) by normalized rule weights h_i(z) of the premises z:
x' = sum_i h_i(z) (A_i x + B_i u). Each premise z_k has grades [M_low, M_high]; rule i uses
grade ``rule_table[i, k]`` of premise k and its weight is the normalized product over the
premises. :class:`TSModel` is built from local models, by linearization at operating points
(the paper's eq. (23) in general form) or by sector nonlinearity.
"""

from __future__ import annotations

import itertools

import control
import numpy as np

from ._validate import as_matrix

__all__ = ["TSModel"]

_GRADE_TOL = 1e-12       # rounding of grades computed in floating point


def _dt(sys) -> float:
    dt = sys.dt
    if dt is None or dt is True:
        raise ValueError("local: every model needs a numeric dt (0 continuous, > 0 discrete), "
                         f"got {dt!r}")
    return float(dt)


class TSModel:
    """A T-S fuzzy model: local ``control.StateSpace`` models blended by rule weights.

    Parameters
    ----------
    local : sequence of control.StateSpace
        The r local models, same shapes and ``dt`` (0 continuous, > 0 discrete).
    premises : sequence of str, optional
        Names of the P premises; ``None``: polytopic, :meth:`weights` takes the rule weights.
    grades : callable or sequence of callables, optional
        ``grades(z) -> (P, 2)`` [M_low, M_high] of each premise, or P callables z_k -> (2,).
    rule_table : array_like of int, shape (r, P), optional
        Entry (i, k) in {0, 1}: the grade of premise k rule i uses. Default: binary
        (``itertools.product`` order; needs r = 2**P).
    names : sequence of str, optional
        Rule names (default 'rule 0', 'rule 1', ...).

    Raises
    ------
    ValueError
        Mixed dt or shapes, non-finite matrices, or inconsistent premises, grades or rule table.

    Examples
    --------
    >>> import control, numpy as np
    >>> s0 = control.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]])
    >>> s1 = control.ss([[-2.0]], [[1.0]], [[1.0]], [[0.0]])
    >>> m = TSModel([s0, s1], premises=['z'], grades=[lambda z: [1 - z, z]])
    >>> m.weights([0.25])
    array([0.75, 0.25])
    >>> float(m.blend([0.25]).A[0, 0])
    -0.5
    """

    def __init__(self, local, premises=None, grades=None, rule_table=None, names=None):
        local = list(local)
        if not local or not all(isinstance(s, control.StateSpace) for s in local):
            raise ValueError("local: a non-empty sequence of control.StateSpace")
        dts = {_dt(s) for s in local}
        if len(dts) != 1:
            raise ValueError(f"local: all models must have the same dt, got {sorted(dts)}")
        shapes = {(s.nstates, s.ninputs, s.noutputs) for s in local}
        if len(shapes) != 1:
            raise ValueError(f"local: all models must have the same (states, inputs, outputs), "
                             f"got {sorted(shapes)}")
        self._dt = dts.pop()
        if self._dt < 0:
            raise ValueError(f"local: dt must be >= 0, got {self._dt}")
        self._local = tuple(local)
        n, m, p = shapes.pop()
        r = len(local)
        self._A = np.stack([as_matrix(s.A, f"local[{i}].A", (n, n)) for i, s in enumerate(local)])
        self._B = np.stack([as_matrix(s.B, f"local[{i}].B", (n, m)) for i, s in enumerate(local)])
        self._C = np.stack([as_matrix(s.C, f"local[{i}].C", (p, n)) for i, s in enumerate(local)])
        self._D = np.stack([as_matrix(s.D, f"local[{i}].D", (p, m)) for i, s in enumerate(local)])
        self.names = (tuple(f"rule {i}" for i in range(r)) if names is None
                      else tuple(str(x) for x in names))
        if len(self.names) != r:
            raise ValueError(f"names: one per rule ({r}), got {len(self.names)}")
        if premises is None:
            if grades is not None or rule_table is not None:
                raise ValueError("premises: needed when grades or rule_table are given")
            self.premises, self.grades, self.rule_table = None, None, None
            return
        self.premises = tuple(str(x) for x in premises)
        P = len(self.premises)
        if P == 0:
            raise ValueError("premises: at least one name (or None for a polytopic model)")
        if callable(grades):
            self.grades = grades
        elif grades is not None and len(grades) == P and all(callable(g) for g in grades):
            self.grades = tuple(grades)
        else:
            raise ValueError(f"grades: a callable z -> (P, 2) or {P} callables z_k -> (2,)")
        if rule_table is None:
            if r != 2 ** P:
                raise ValueError(f"local: the default binary rule table needs 2**{P} = {2**P} "
                                 f"models, got {r} (give rule_table)")
            rule_table = list(itertools.product((0, 1), repeat=P))
        table = np.asarray(rule_table)
        if table.shape != (r, P) or not np.all((table == 0) | (table == 1)):
            raise ValueError(f"rule_table: a 0/1 array of shape ({r}, {P}), got {table.shape}")
        self.rule_table = table.astype(int)

    # ---- shape and time base ---------------------------------------------------------------
    n_rules = property(lambda self: self._A.shape[0], doc="Number of rules r.")
    n_states = property(lambda self: self._A.shape[1], doc="Number of states n.")
    n_inputs = property(lambda self: self._B.shape[2], doc="Number of inputs m.")
    n_outputs = property(lambda self: self._C.shape[1], doc="Number of outputs p.")
    dt = property(lambda self: self._dt, doc="Sampling time (0: continuous time).")
    A = property(lambda self: self._A.copy(), doc="Stacked A_i, shape (r, n, n).")
    B = property(lambda self: self._B.copy(), doc="Stacked B_i, shape (r, n, m).")
    C = property(lambda self: self._C.copy(), doc="Stacked C_i, shape (r, p, n).")
    D = property(lambda self: self._D.copy(), doc="Stacked D_i, shape (r, p, m).")

    def isdtime(self) -> bool:
        """True for a discrete-time model (dt > 0).

        Examples
        --------
        >>> import control
        >>> TSModel([control.ss(0.5, 1, 1, 0, 0.1)]).isdtime()
        True
        """
        return self._dt > 0

    def __len__(self) -> int:
        return self.n_rules

    def __getitem__(self, i) -> control.StateSpace:
        return self._local[i]

    def __repr__(self) -> str:
        kind = "polytopic" if self.premises is None else f"premises {self.premises}"
        return (f"TSModel({self.n_rules} rules, n={self.n_states}, m={self.n_inputs}, "
                f"p={self.n_outputs}, dt={self._dt:g}, {kind})")

    # ---- rule weights and blending -----------------------------------------------------
    def premise_grades(self, z) -> np.ndarray:
        """Membership grades [M_low, M_high] of each premise at z, shape (P, 2).

        Examples
        --------
        >>> import control
        >>> m = TSModel([control.ss(0, 1, 1, 0)] * 2, ['z'], [lambda z: [1 - z, z]])
        >>> m.premise_grades([0.5])
        array([[0.5, 0.5]])
        """
        if self.premises is None:
            raise ValueError("z: a polytopic model has no premises (weights takes rule weights)")
        P = len(self.premises)
        z = np.asarray(z, dtype=float).reshape(-1)
        if z.shape != (P,) or not np.all(np.isfinite(z)):
            raise ValueError(f"z: {P} finite premise values {self.premises}, got {z.shape}")
        if callable(self.grades):
            g = np.asarray(self.grades(z), dtype=float)
        else:
            g = np.array([np.asarray(f(zk), dtype=float).reshape(-1)
                          for f, zk in zip(self.grades, z)])
        if g.shape != (P, 2):
            raise ValueError(f"grades: must return shape ({P}, 2), got {g.shape}")
        if not np.all((g >= -_GRADE_TOL) & (g <= 1 + _GRADE_TOL)):
            raise ValueError(f"z: grades outside [0, 1] at z = {z.tolist()} (outside the "
                             "region the model covers): " + np.array2string(g, precision=4))
        return np.clip(g, 0.0, 1.0)

    def weights(self, z) -> np.ndarray:
        """Normalized rule weights h_i(z), shape (r,), summing to 1.

        Parameters
        ----------
        z : array_like
            The P premise values; for a polytopic model the r rule weights themselves.

        Examples
        --------
        >>> import control
        >>> m = TSModel([control.ss(0, 1, 1, 0)] * 4, ['a', 'b'],
        ...             lambda z: [[1 - z[0], z[0]], [1 - z[1], z[1]]])
        >>> m.weights([0.5, 1.0])
        array([0. , 0.5, 0. , 0.5])
        """
        r = self.n_rules
        if self.premises is None:
            h = np.asarray(z, dtype=float).reshape(-1)
            if h.shape != (r,) or not np.all((h >= 0) & (h <= 1)) \
                    or abs(h.sum() - 1) > 1e-9:
                raise ValueError(f"z: a polytopic model needs {r} rule weights in [0, 1] "
                                 f"summing to 1, got {h.tolist()}")
            return h
        g = self.premise_grades(z)
        w = np.prod(g[np.arange(g.shape[0]), self.rule_table], axis=1)
        total = w.sum()
        if not total > 0:
            raise ValueError(f"z: every rule weight is zero at z = {np.ravel(z).tolist()}")
        return w / total

    def blend(self, z) -> control.StateSpace:
        """The blended model sum_i h_i(z) (A_i, B_i, C_i, D_i) as a ``control.StateSpace``.

        Examples
        --------
        >>> import control
        >>> m = TSModel([control.ss(-1, 1, 1, 0), control.ss(-3, 1, 1, 0)], ['z'],
        ...             [lambda z: [1 - z, z]])
        >>> float(m.blend([0.5]).A[0, 0])
        -2.0
        """
        h = self.weights(z)
        mats = [np.tensordot(h, M, axes=1) for M in (self._A, self._B, self._C, self._D)]
        return control.StateSpace(*mats, self._dt)

    # ---- derived models ----------------------------------------------------------------
    def _like(self, local, rows=None):
        rows = slice(None) if rows is None else rows
        if self.premises is None:
            return TSModel(local, names=np.array(self.names)[rows])
        return TSModel(local, self.premises, self.grades, self.rule_table[rows],
                       names=np.array(self.names)[rows])

    def sample(self, dt: float, method: str = "zoh") -> "TSModel":
        """Discretize every rule with ``control.sample_system`` (same premises and grades).

        Examples
        --------
        >>> import control
        >>> md = TSModel([control.ss(-1.0, 1, 1, 0)]).sample(0.1)
        >>> md.dt, round(float(md.A[0, 0, 0]), 6)
        (0.1, 0.904837)
        """
        if self.isdtime():
            raise ValueError("dt: the model is already discrete-time")
        if not dt > 0:
            raise ValueError(f"dt: must be > 0, got {dt}")
        return self._like([control.sample_system(s, dt, method=method) for s in self._local])

    def subset(self, rules) -> "TSModel":
        """The model of the given rules only (weights renormalized over them).

        Examples
        --------
        >>> import control
        >>> m = TSModel([control.ss(-1, 1, 1, 0), control.ss(-3, 1, 1, 0)])
        >>> len(m.subset([1]))
        1
        """
        idx = [int(i) for i in rules]
        if not idx or len(set(idx)) != len(idx) or min(idx) < 0 or max(idx) >= self.n_rules:
            raise ValueError(f"rules: distinct indices in [0, {self.n_rules}), got {idx}")
        return self._like([self._local[i] for i in idx], np.array(idx))

    # ---- constructors ------------------------------------------------------------------
    @classmethod
    def from_linearization(cls, sys, operating_points, premises, grades, rule_table=None, *,
                           inputs=None) -> "TSModel":
        """Local models by linearizing a nonlinear system at operating points (paper eq. (23)).

        Rule i is the Jacobian of ``sys`` at (x_i, u_i) (``control.linearize``); the affine
        offset of a non-equilibrium point is dropped, as in eq. (23).

        Parameters
        ----------
        sys : control.NonlinearIOSystem
        operating_points : sequence of (x_i, u_i)
            One per rule.
        premises, grades, rule_table
            As in :class:`TSModel`.
        inputs : sequence of int, optional
            Inputs of ``sys`` kept in B and D (default all); the others are held at u_i.

        Examples
        --------
        >>> import control, numpy as np
        >>> pend = control.nlsys(lambda t, x, u, p: [x[1], np.sin(x[0]) + u[0]], None,
        ...                      states=2, inputs=1, outputs=2)
        >>> m = TSModel.from_linearization(pend, [([0, 0], [0]), ([1, 0], [0])], ['x1'],
        ...                                [lambda z: [1 - z, z]])
        >>> round(float(m.A[1, 1, 0]), 6)
        0.540302
        """
        if not isinstance(sys, control.NonlinearIOSystem):
            raise ValueError("sys: must be a control.NonlinearIOSystem")
        local = []
        for i, op in enumerate(operating_points):
            try:
                x, u = op
            except (TypeError, ValueError):
                raise ValueError(f"operating_points[{i}]: must be a pair (x, u)") from None
            x = as_matrix(x, f"operating_points[{i}] x", (sys.nstates,))
            u = as_matrix(u, f"operating_points[{i}] u", (sys.ninputs,))
            local.append(control.linearize(sys, x, u))
        if inputs is not None:
            idx = [int(k) for k in inputs]
            if not idx or min(idx) < 0 or max(idx) >= sys.ninputs:
                raise ValueError(f"inputs: indices in [0, {sys.ninputs}), got {idx}")
            local = [control.StateSpace(s.A, s.B[:, idx], s.C, s.D[:, idx], s.dt)
                     for s in local]
        return cls(local, premises, grades, rule_table)

    @classmethod
    def from_sector(cls, A_of, B_of, C, D, bounds, premises, terms, dt: float = 0.0
                    ) -> "TSModel":
        """Exact T-S model by sector nonlinearity of bounded terms (Tanaka & Wang 2001, ch. 2).

        For x' = A(theta) x + B(theta) u, y = C x + D u with terms theta_k = term_k(z) in
        [lo_k, hi_k]: theta_k = M_k hi_k + (1 - M_k) lo_k, M_k = (theta_k - lo_k)/(hi_k - lo_k) the
        high grade; rule i takes hi_k where bit P-1-k of i is 1. If A, B are affine in theta,
        ``blend(z)`` is the nonlinear system wherever every term lies in its bounds.

        Parameters
        ----------
        A_of, B_of : callable
            ``A_of(theta) -> (n, n)``, ``B_of(theta) -> (n, m)``, affine in the term vector.
        C, D : array_like
            Output matrices (common to all rules).
        bounds : sequence of (lo_k, hi_k)
            Sector of each term, lo_k < hi_k.
        premises : sequence of str
        terms : sequence of callable
            ``terms[k](z) -> float``.
        dt : float
            0 (continuous) or the sampling time.

        Examples
        --------
        The pendulum x1' = x2, x2' = a sin(x1) + b u, theta = sin(x1)/x1 on |x1| <= 80 deg:

        >>> import numpy as np
        >>> a, b, x1max = 9.8, 1.0, np.deg2rad(80)
        >>> m = TSModel.from_sector(lambda th: [[0, 1], [a * th[0], 0]], lambda th: [[0], [b]],
        ...                         np.eye(2), np.zeros((2, 1)),
        ...                         [(np.sin(x1max) / x1max, 1.0)], ['x1'],
        ...                         [lambda z: np.sinc(z[0] / np.pi)])
        >>> x = np.array([0.7, -0.2])
        >>> f = m.blend([x[0]]).A @ x
        >>> bool(np.isclose(f[1], a * np.sin(x[0])))
        True
        """
        premises = tuple(premises)
        P = len(premises)
        bnd = as_matrix(bounds, "bounds", (P, 2))
        if not np.all(bnd[:, 0] < bnd[:, 1]):
            raise ValueError("bounds: each (lo_k, hi_k) needs lo_k < hi_k")
        terms = list(terms)
        if len(terms) != P or not all(callable(t) for t in terms):
            raise ValueError(f"terms: {P} callables z -> float")
        C = np.atleast_2d(np.asarray(C, dtype=float))
        D = np.atleast_2d(np.asarray(D, dtype=float))
        local = []
        for bits in itertools.product((0, 1), repeat=P):
            theta = bnd[np.arange(P), bits]
            local.append(control.StateSpace(np.asarray(A_of(theta), dtype=float),
                                            np.asarray(B_of(theta), dtype=float), C, D, dt))
        lo, width = bnd[:, 0], bnd[:, 1] - bnd[:, 0]

        def grades(z):
            theta = np.array([float(t(z)) for t in terms])
            high = (theta - lo) / width
            return np.column_stack([1.0 - high, high])

        return cls(local, premises, grades)
