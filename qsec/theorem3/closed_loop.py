"""The closed loop (35): the matrices listed after (35) (and after (39)) for one rule.

:func:`rule_matrices` builds every matrix of (35) for one rule (i, j, l, v) and the 'E'
matrices (delta*, beta*) of (36)-(39), from numeric gains (numpy) or gain variables (cvxpy),
with the index letters as printed or as the error equation (15) gives them
(:data:`qsec.theorem3.data.INTERPRETATIONS`). :func:`uncertainty_structures` gives the
Delta-tilde structures of (35), :func:`closed_loop_step` its right-hand side, and
:func:`mean_delay_free_matrix` the matrix A_s of the test vector of (36)/(76).

Notation as in :mod:`qsec.theorem3.data`: n = 3 n-bar, n_v = n_w + n_r, n_x = 2 n-bar + m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qsec import lmi
from qsec.gains import ObserverBasedDesign
from qsec.theorem3.data import Theorem3Constants, Theorem3Data

__all__ = ["RuleMatrices", "rule_matrices", "uncertainty_structures", "closed_loop_step",
           "mean_delay_free_matrix"]


def _bmat(rows):
    """np.block or cvxpy.bmat, whichever the blocks need."""
    if any(lmi.is_expression(b) for row in rows for b in row):
        import cvxpy as cp  # lazy: importing cvxpy costs about 1.5 s; numeric gains never need it
        return cp.bmat(rows)
    return np.block(rows)


@dataclass(frozen=True, eq=False)
class RuleMatrices:
    """The matrices of (35) for one rule (i, j, l, v), plus the 'E' matrices of (36)-(39).

    A_R(kh) = delta-tilde(kh) ``A_R_delta`` + beta-tilde(kh) ``A_R_beta``; every other ``*_R``
    is the coefficient of delta-tilde (``A_d1_R``, ``G1_R``, ``G2_R``) or beta-tilde (the rest).
    Shapes: A_*, E_tilde: n x n; D_*: n x n_v; G1_*, G2_*: 3 n_u x n; Dx_*, C_*: n x n_x.
    """

    A_D: object
    A_R_delta: object
    A_R_beta: object
    A_d1_D: object
    A_d1_R: object
    A_d2_D: object
    A_d2_R: object
    D_D: object
    D_R: object
    D_d2_D: object
    D_d2_R: object
    E_tilde: object
    G1_D: object
    G1_R: object
    G2_D: object
    G2_R: object
    Dx_D: object
    Dx_R: object
    Dx_d2_D: object
    Dx_d2_R: object
    C_D: object
    C_R: object
    Cd_D: object
    Cd_R: object
    A_E: object
    A_d1_E: object
    A_d2_E: object
    D_E: object
    D_d2_E: object
    G1_E: object
    G2_E: object
    Dx_E: object
    Dx_d2_E: object
    C_E: object
    Cd_E: object
    C_iD: object
    Cd_iD: object
    indices: tuple
    convention: str


def _gain_lists(gains, data: Theorem3Data):
    """(K1, K2, L) as per-rule lists from an ObserverBasedDesign or a (K1, K2, L) tuple."""
    K1, K2, L = ((gains.K1, gains.K2, gains.L) if isinstance(gains, ObserverBasedDesign)
                 else gains)
    out = []
    for name, g, shape in (("K1", K1, (data.nu, data.nb)), ("K2", K2, (data.nu, data.nb)),
                           ("L", L, (data.nb, data.m))):
        if isinstance(g, (list, tuple)):
            lst = list(g)
        elif lmi.is_expression(g):
            lst = [g]
        else:
            arr = np.asarray(g, float)
            lst = [arr] if arr.ndim == 2 else [arr[k] for k in range(arr.shape[0])]
        for x in lst:
            if tuple(x.shape) != shape:
                raise ValueError(f"gains.{name}: each rule's gain must be {shape}, "
                                 f"got {tuple(x.shape)}")
        if len(lst) not in (1, data.n_rules):
            raise ValueError(f"gains.{name}: need 1 or M={data.n_rules} rules, got {len(lst)}")
        out.append(lst)
    return out


class _Blocks:
    """Per-rule gain look-ups (a list of length 1 is common) and the block patterns after (35)."""

    def __init__(self, data: Theorem3Data, gains):
        self.K1s, self.K2s, self.Ls = _gain_lists(gains, data)
        self.nb, self.nu, self.m, self.nw, self.nr = data.nb, data.nu, data.m, data.nw, data.nr
        self.Z = np.zeros((data.nb, data.nb))

    @staticmethod
    def pick(lst, k):
        return lst[k if len(lst) > 1 else 0]

    def Kb(self, k):
        """K-bar_k = K1_k + K2_k."""
        return self.pick(self.K1s, k) + self.pick(self.K2s, k)

    def K2(self, k):
        return self.pick(self.K2s, k)

    def L(self, k):
        return self.pick(self.Ls, k)

    def T1(self, Bm, k):
        """[[B Kb_k, -B Kb_k, -B K2_k], same, [0, 0, 0]] (A^{d1} pattern)."""
        Z = self.Z
        a, b = Bm @ self.Kb(k), Bm @ self.K2(k)
        return _bmat([[a, -a, -b], [a, -a, -b], [Z, Z, Z]])

    def T2(self, k):
        """[[Kb_k, -Kb_k, -K2_k], same, [0, 0, 0]] (G-tilde pattern, 3 n_u rows)."""
        a, b, z = self.Kb(k), self.K2(k), np.zeros((self.nu, self.nb))
        return _bmat([[a, -a, -b], [a, -a, -b], [z, z, z]])

    def lower_left(self, X):
        """[[0, 0, 0], [X, 0, 0], [0, 0, 0]] with X n-bar x n-bar."""
        Z = self.Z
        return _bmat([[Z, Z, Z], [X, Z, Z], [Z, Z, Z]])

    def dist_mid(self, X):
        """[[0, 0], [X, 0], [0, 0]] with X n-bar x n_w: n x n_v."""
        zw, zr = np.zeros((self.nb, self.nw)), np.zeros((self.nb, self.nr))
        return _bmat([[zw, zr], [X, zr], [zw, zr]])

    def diag_mid(self, X):
        """diag{0_{nb x nb}, X (n-bar x m), 0_{nb x nb}}: n x (2 n-bar + m)."""
        Z, zm = self.Z, np.zeros((self.nb, self.m))
        return _bmat([[Z, zm, Z], [Z, X, Z], [Z, zm, Z]])


def _check_rule(data: Theorem3Data, i, j, l, v, indices: str):
    if indices not in ("printed", "derived"):
        raise ValueError(f"indices: must be 'printed' or 'derived', got {indices!r}")
    M = data.n_rules
    for name, k in (("i", i), ("j", j), ("l", l), ("v", v)):
        if not 0 <= int(k) < M:
            raise ValueError(f"{name}: rule index must lie in 0..{M - 1}, got {k}")


def _state_matrices(data: Theorem3Data, b: _Blocks, i, j, constants: Theorem3Constants):
    """A-tilde_D, A-tilde_R, A-tilde_E, E-tilde, D-tilde_D of (35) block by block, and L_j D-bar."""
    Kb, K2, L, Z = b.Kb, b.K2, b.L, b.Z
    Ai, Aj, Bi, Bj = data.A[i], data.A[j], data.B[i], data.B[j]
    Ci, Cj = data.C[i], data.C[j]
    nb, nw, nr = data.nb, data.nw, data.nr
    db, bb = constants.delta_bar, constants.beta_bar
    ds, bs = constants.delta_star, constants.beta_star
    BKj, BK2j = Bi @ Kb(j), Bi @ K2(j)
    Bdiff = (1 - db) * Bi - Bj
    A_D = _bmat([
        [Ai + (1 - db) * BKj, -(1 - db) * BKj, -(1 - db) * BK2j],
        [Bdiff @ Kb(j) - L(j) @ ((1 - bb) * Ci - Cj) + Ai - Aj,
         Aj - L(j) @ Cj - Bdiff @ Kb(j), -(Bdiff @ K2(j))],
        [Z, Z, data.Ar]])
    A_R_delta = _bmat([[-BKj, BKj, BK2j], [-BKj, BKj, BK2j], [Z, Z, Z]])
    A_R_beta = b.lower_left(L(j) @ Ci)
    A_E = _bmat([[-ds * BKj, ds * BKj, ds * BK2j],
                 [-ds * BKj + bs * (L(j) @ Ci), ds * BKj, ds * BK2j], [Z, Z, Z]])
    E_tilde = np.block([[data.E, Z, Z], [data.E, Z, Z], [Z, Z, Z]])
    LjD = L(j) @ data.D
    D_D = _bmat([[data.G, np.zeros((nb, nr))], [data.G - (1 - bb) * LjD, np.zeros((nb, nr))],
                 [np.zeros((nb, nw)), data.Br]])
    mats = {"A_D": A_D, "A_R_delta": A_R_delta, "A_R_beta": A_R_beta, "A_E": A_E,
            "E_tilde": E_tilde, "D_D": D_D}
    return mats, LjD


def _pattern_matrices(data: Theorem3Data, b: _Blocks, i, j, l, v, j_Dd2, LjD,
                      constants: Theorem3Constants) -> dict:
    """The delayed, disturbance and uncertainty matrices of (35): mean (_D) and random (_R)."""
    Bi, Cv, L = data.B[i], data.C[v], b.L
    db, bb = constants.delta_bar, constants.beta_bar
    LdD = L(j_Dd2) @ data.D
    T1, T2, lower_left, dist_mid, diag_mid = b.T1, b.T2, b.lower_left, b.dist_mid, b.diag_mid
    return dict(
        A_d1_D=db * T1(Bi, l), A_d1_R=T1(Bi, l),
        A_d2_D=lower_left(-bb * (L(j) @ Cv)), A_d2_R=lower_left(-(L(j) @ Cv)),
        D_R=dist_mid(LjD), D_d2_D=dist_mid(-bb * LdD), D_d2_R=dist_mid(-LdD),
        G1_D=(1 - db) * T2(j), G1_R=-T2(j), G2_D=db * T2(l), G2_R=T2(l),
        Dx_D=diag_mid(-(1 - bb) * L(j)), Dx_R=diag_mid(L(j)),
        Dx_d2_D=diag_mid(-bb * L(j)), Dx_d2_R=diag_mid(-L(j)),
        C_D=diag_mid(-(1 - bb) * L(j)), C_R=diag_mid(L(j)),
        Cd_D=diag_mid(-bb * L(j)), Cd_R=diag_mid(-L(j)))


def _deviation_matrices(data: Theorem3Data, b: _Blocks, i, j, j_d1E, v_d2E, LjD,
                        constants: Theorem3Constants) -> dict:
    """The 'E' matrices of (36)-(39) and C-tilde_{i,D}, C-tilde^d_{i,D} of (38)."""
    Bi, L = data.B[i], b.L
    bb = constants.beta_bar
    ds, bs = constants.delta_star, constants.beta_star
    T1, T2, lower_left, dist_mid, diag_mid = b.T1, b.T2, b.lower_left, b.dist_mid, b.diag_mid
    return dict(
        A_d1_E=ds * T1(Bi, j_d1E), A_d2_E=lower_left(-bs * (L(j) @ data.C[v_d2E])),
        D_E=dist_mid(bs * LjD), D_d2_E=dist_mid(-bs * LjD),
        G1_E=-ds * T2(j), G2_E=ds * T2(j_d1E),
        Dx_E=diag_mid(bs * L(j)), Dx_d2_E=diag_mid(-bs * L(j)),
        C_E=diag_mid(bs * L(j)), Cd_E=diag_mid(-bs * L(j)),
        C_iD=diag_mid(-(1 - bb) * L(i)), Cd_iD=diag_mid(-bb * L(i)))


def rule_matrices(data: Theorem3Data, gains, i: int, j: int, l: int, v: int,
                  constants: Theorem3Constants, indices: str = "printed") -> RuleMatrices:
    """Every matrix listed after (35) and after (39) for rule (i, j, l, v), in the print's order.

    Parameters
    ----------
    data : Theorem3Data
    gains : ObserverBasedDesign or (K1, K2, L)
        Per-rule numpy gains or cvxpy variables (lists of length M, or common).
    i, j, l, v : int
        Rules (0-based) of the plant, controller/observer, delayed controller, delayed output.
    constants : Theorem3Constants
    indices : {'printed', 'derived'}
        The index letters as printed after (35)/(39), or as (15) gives them (identical for
        M = 1).

    Returns
    -------
    RuleMatrices
    """
    _check_rule(data, i, j, l, v, indices)
    b = _Blocks(data, gains)
    derived = indices == "derived"
    j_d1E = l if derived else j      # A^{d1}_E, G_{2,E}: printed K_j
    v_d2E = v if derived else i      # A^{d2}_E: printed C_i
    j_Dd2 = j if derived else i      # D^{d2}_{D,R}: printed L_i
    state, LjD = _state_matrices(data, b, i, j, constants)
    pattern = _pattern_matrices(data, b, i, j, l, v, j_Dd2, LjD, constants)
    deviation = _deviation_matrices(data, b, i, j, j_d1E, v_d2E, LjD, constants)
    return RuleMatrices(**state, **pattern, **deviation, indices=(i, j, l, v),
                        convention=indices)


def uncertainty_structures(data: Theorem3Data, delta_f=None, delta_g=None, delta_C=None,
                           delta_D=None, delta_j=None) -> dict:
    """The Delta-tilde structures after (35) from the Delta-bar terms of (25).

    Parameters
    ----------
    data : Theorem3Data
    delta_f : ndarray (nb,), optional
        Delta-f-bar(X-bar).
    delta_g : ndarray (nb, nu), optional
        Delta-g-bar_1(X).
    delta_C : ndarray (m,), optional
        Delta-C-bar(X-bar).
    delta_D : ndarray (m, nb), optional
        Delta-D-bar(X-bar).
    delta_j : ndarray (nb,), optional
        Delta-j-bar(X-bar). Missing terms are zero.

    Returns
    -------
    dict
        'f': [Df; Df; 0], 'g1': diag{Dg, Dg, 0}, 'C': [0; DC; 0], 'D': [[0,0,0],[DD,0,0],
        [0,0,0]], 'j': [Dj; Dj; 0], and the function 'g2' mapping Delta-g-bar_2 (nb x nb) to
        [[Dg2, 0, 0], [Dg2, 0, 0], [0, 0, 0]].
    """
    nb, nu, m = data.nb, data.nu, data.m
    z = np.zeros(nb)
    df = np.zeros(nb) if delta_f is None else np.asarray(delta_f, float)
    dg = np.zeros((nb, nu)) if delta_g is None else np.asarray(delta_g, float)
    dc = np.zeros(m) if delta_C is None else np.asarray(delta_C, float)
    dd = np.zeros((m, nb)) if delta_D is None else np.asarray(delta_D, float)
    dj = np.zeros(nb) if delta_j is None else np.asarray(delta_j, float)
    Zg = np.zeros((nb, nu))
    g1 = np.block([[dg, Zg, Zg], [Zg, dg, Zg], [Zg, Zg, Zg]])
    D = np.zeros((2 * nb + m, 3 * nb))
    D[nb:nb + m, :nb] = dd

    def g2(dg2):
        dg2 = np.asarray(dg2, float)
        Z = np.zeros((nb, nb))
        return np.block([[dg2, Z, Z], [dg2, Z, Z], [Z, Z, Z]])

    return {"f": np.concatenate([df, df, z]), "g1": g1,
            "C": np.concatenate([z, dc, z]), "D": D, "j": np.concatenate([dj, dj, z]), "g2": g2}


def closed_loop_step(rm: RuleMatrices, X, X_d1, X_d2, v1, v1_d2, delta: float, beta: float,
                     constants: Theorem3Constants, dW: float = 0.0, unc: dict | None = None,
                     dg2=None, X_d2_unc: dict | None = None):
    """Right-hand side of (35) for one rule: X-tilde((k+1)h).

    Parameters
    ----------
    rm : RuleMatrices (numeric)
    X, X_d1, X_d2 : ndarray (n,)
        X-tilde at kh, kh - tau_1, kh - tau_2.
    v1, v1_d2 : ndarray (n_v,)
        v-tilde_1 at kh and kh - tau_2.
    delta, beta : float
        Realized delta(kh), beta(k) (0 or 1).
    constants : Theorem3Constants
    dW : float
        Wiener increment.
    unc, X_d2_unc : dict, optional
        :func:`uncertainty_structures` at kh and at kh - tau_2 (default none).
    dg2 : ndarray (nb, nb), optional
        Delta-g-bar_2.

    Returns
    -------
    ndarray (n,)
    """
    dt = delta - constants.delta_bar
    bt = beta - constants.beta_bar
    A = rm.A_D + dt * rm.A_R_delta + bt * rm.A_R_beta
    Ad1 = rm.A_d1_D + dt * rm.A_d1_R
    Ad2 = rm.A_d2_D + bt * rm.A_d2_R
    out = (A @ X + Ad1 @ X_d1 + Ad2 @ X_d2 + (rm.D_D + bt * rm.D_R) @ v1
           + (rm.D_d2_D + bt * rm.D_d2_R) @ v1_d2 + rm.E_tilde @ X * dW)
    if unc is not None:
        Dg1 = unc["g1"]
        out = out + Dg1 @ ((rm.G1_D + dt * rm.G1_R) @ X + (rm.G2_D + dt * rm.G2_R) @ X_d1)
        out = out + (rm.Dx_D + bt * rm.Dx_R) @ unc["D"] @ X + unc["f"]
        out = out + (rm.C_D + bt * rm.C_R) @ unc["C"] + unc["j"] * dW
        if dg2 is not None:
            out = out + unc["g2"](dg2) @ X
    if X_d2_unc is not None:
        out = out + (rm.Dx_d2_D + bt * rm.Dx_d2_R) @ X_d2_unc["D"] @ X_d2
        out = out + (rm.Cd_D + bt * rm.Cd_R) @ X_d2_unc["C"]
    return out


def mean_delay_free_matrix(rm: RuleMatrices):
    """A_s = A-tilde_D + A-tilde^{d1}_D + A-tilde^{d2}_D: the mean loop with zero delays, the
    matrix of the test vector [x, x, x, 0, 0, 0, 0] in (36)/(76)."""
    return rm.A_D + rm.A_d1_D + rm.A_d2_D
