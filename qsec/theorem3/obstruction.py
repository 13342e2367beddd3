"""Why (36)-(39) cannot hold for the paper's example: a solver-free argument (App. C).

:func:`infeasibility_test` tests (36) on the vector of (76), z = [x, x, x, 0, 0, 0, 0], and
combines it with (37)-(39); :class:`ObstructionResult` says which argument proves
infeasibility for every gain, every W and every rho, or that none applies (the test then
proves nothing either way). The matrices are those of (35) (:mod:`qsec.theorem3.closed_loop`);
no solver is needed. (76) prints P-tilde_1 and P-tilde_2 swapped against (75); the argument
uses (36) itself (:data:`qsec.theorem3.data.INTERPRETATIONS`).

Derivation (ours; in full in docs/reproduction/details/theorem3.md). With P = W^{-1}, the
Schur complement of (36) on z leaves, with A_s = A_D + A^{d1}_D + A^{d2}_D
(:func:`~qsec.theorem3.closed_loop.mean_delay_free_matrix`) and c of :func:`_constant_term`::

    2 x*A_s^T P A_s x + x*(W - 2I)x + c |x|^2 <= 0.

(i) Every eigenvalue of A_s needs |lam| <= r = (2 - c)/(2 sqrt 2) (Cauchy-Schwarz on
x*Wx >= |x|^2 / a, a = x*Px/|x|^2). (ii) W <= (2 - c) I, with W >= I/Theta_P of (37):
1/Theta_P <= 2 - c. (iii) (39) caps ||K-bar||, (iv) (38) caps ||L|| (P >= I/(2 - c));
the eigenvalues of the controlled block of A-bar_i + B-bar_i K-bar (resp. A-bar_i -
L C-bar_i) lie in |z| <= r only if a trace bound holds, which needs a least gain norm.
Gain-invariant eigenvalues of A_s(i,i,i,i) (uncontrollable or unobservable modes,
spec A-bar_r) are found by PBH and confirmed on random gains.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from qsec.theorem3.closed_loop import _gain_lists, mean_delay_free_matrix, rule_matrices
from qsec.theorem3.data import Theorem3Constants, Theorem3Data

__all__ = ["ObstructionResult", "infeasibility_test"]


@dataclass(frozen=True)
class ObstructionResult:
    """Outcome of :func:`infeasibility_test`.

    Attributes
    ----------
    infeasible : bool
        True only if an argument *proves* that (36)-(39) have no solution for any gains, W,
        slack variables and rho.
    arguments : tuple of str
        'constant' (c >= 2), 'theta_p' (1/Theta_P > 2 - c), 'eigenvalue' (a gain-invariant
        eigenvalue of A_s beyond r), 'gain_cap_K', 'gain_cap_L' (the gains needed exceed the
        caps of (37)-(39)). Empty: inconclusive (it proves nothing either way).
    eigenvalue_bound : float
        r = (2 - c) / (2 sqrt 2): every eigenvalue of A_s must satisfy |lambda| <= r.
    constant_term : float
        c of the module docstring.
    fixed_eigenvalues : tuple of complex
        Eigenvalues of A_s(i,i,i,i) that no K, L moves, worst rule.
    fixed_spectral_radius : float
    invariance_check : float
        Largest distance from a fixed eigenvalue to spec A_s over random and given gains.
    K_cap, K_required : float
        Bound ||K-bar||_2 < K_cap from (39) with (36); ||K-bar||_2 >= K_required for all
        eigenvalues of the controlled block of A-bar_i + B-bar_i K-bar to lie in |z| <= r.
    L_cap, L_required : float
        Same for ||L||_2 from (37)-(38) with W <= (2 - c) I.
    details : dict
    """

    infeasible: bool
    arguments: tuple
    eigenvalue_bound: float
    constant_term: float
    fixed_eigenvalues: tuple
    fixed_spectral_radius: float
    invariance_check: float
    K_cap: float
    K_required: float
    L_cap: float
    L_required: float
    details: dict = field(default_factory=dict)

    def summary(self) -> str:
        """A few lines for people (rounded numbers)."""
        lines = [f"eigenvalue bound r = (2 - c)/(2 sqrt 2) = {self.eigenvalue_bound:.4f} "
                 f"(c = {self.constant_term:.4f})",
                 f"gain-invariant spectral radius of A_s = {self.fixed_spectral_radius:.4f}",
                 f"||K-bar|| cap {self.K_cap:.4g} vs needed {self.K_required:.4g}; "
                 f"||L|| cap {self.L_cap:.4g} vs needed {self.L_required:.4g}"]
        if self.infeasible:
            lines.append("INFEASIBLE for every gain, W and rho; arguments: "
                         + ", ".join(self.arguments))
        else:
            lines.append("inconclusive: no argument applies (this does not prove feasibility)")
        return "\n".join(lines)


def _pbh_fixed(A, Bc, tol):
    """Eigenvalues lam of A with sigma_min([lam I - A, Bc]) <= tol * scale (PBH)."""
    out = []
    scale = max(1.0, np.linalg.norm(A, 2), np.linalg.norm(Bc, 2))
    for lam in np.linalg.eigvals(A):
        Mt = np.hstack([lam * np.eye(A.shape[0]) - A, Bc])
        s = np.linalg.svd(Mt, compute_uv=False)[-1]
        if s <= tol * scale:
            out.append((complex(lam), float(s)))
    return out


def _constant_term(c: Theorem3Constants) -> float:
    """c: the multiple of |x|^2 that (36) leaves on the test vector, the sum of
    :attr:`~qsec.theorem3.data.Theorem3Constants.epsilon_terms` (Lambda*_1 and Lambda*_3)."""
    c1, c3a, c3b = c.epsilon_terms
    return c1 + c3a + c3b


def _fixed_eigenvalues(data: Theorem3Data, r: float, pbh_tol: float):
    """Gain-invariant eigenvalues of A_s(i,i,i,i) (uncontrollable and unobservable modes by
    PBH, and spec A-bar_r) of the worst rule: (fixed, worst_rule, worst_radius, pbh), with
    ``pbh`` the PBH modes outside |z| <= r and their smallest singular values."""
    fixed_all, worst_rule, worst_rad = [], 0, -1.0
    pbh = {}
    for i in range(data.n_rules):
        unc = _pbh_fixed(data.A[i], data.B[i], pbh_tol)
        uno = _pbh_fixed(data.A[i].T, data.C[i].T, pbh_tol)
        fx = [lam for lam, _ in unc] + [lam for lam, _ in uno]
        fx += [complex(z) for z in np.linalg.eigvals(data.Ar)]
        rad = max(abs(z) for z in fx) if fx else 0.0
        if rad > worst_rad:
            worst_rad, worst_rule, fixed_all = rad, i, fx
            pbh = {"uncontrollable": [(lam, s) for lam, s in unc if abs(lam) > r],
                   "unobservable": [(lam, s) for lam, s in uno if abs(lam) > r]}
    fixed = tuple(sorted(set(np.round(np.array(fixed_all), 12)), key=lambda z: -abs(z)))
    return fixed, worst_rule, worst_rad, pbh


def _invariance_check(data: Theorem3Data, constants: Theorem3Constants, fixed: tuple,
                      r: float, worst_rule: int, gains, trials: int, seed: int) -> float:
    """Largest distance from a fixed eigenvalue (those outside |z| <= r, else the first
    three) to spec A_s(w, w, w, w) over seeded random gains and the given ones."""
    rng = np.random.default_rng(seed)
    gain_sets = [(rng.standard_normal((data.nu, data.nb)), rng.standard_normal((data.nu, data.nb)),
                  rng.standard_normal((data.nb, data.m))) for _ in range(trials)]
    if gains is not None:
        K1s, K2s, Ls = _gain_lists(gains, data)
        gain_sets.append((K1s, K2s, Ls))
    inv = 0.0
    big = [z for z in fixed if abs(z) > r]
    check_list = big if big else list(fixed[:3])
    for gs in gain_sets:
        rm = rule_matrices(data, gs, worst_rule, worst_rule, worst_rule, worst_rule, constants)
        spec = np.linalg.eigvals(mean_delay_free_matrix(rm))
        for z in check_list:
            inv = max(inv, float(np.min(np.abs(spec - z))))
    return inv


def _gain_caps(c: Theorem3Constants, cterm: float):
    """Caps on ||K-bar|| from (39) with (36) and on ||L|| from (37)-(38) with W <= (2 - c) I:
    (K_cap, L_cap, K coefficient, room 2 - c - 1/Theta_P, the L caps of M5, M7, M1, M3, M6,
    M4)."""
    th, tp, e = c.theta, c.theta_p, c.epsilon
    db, bb = c.delta_bar, c.beta_bar
    coefK = tp * e[1] ** 2 * (32 * ((1 - db) ** 2 + db ** 2) + 48 * db * (1 - db))
    room = 2 - cterm - 1 / tp
    K_cap = math.inf if coefK == 0 else (math.sqrt(room / coefK) if room > 0 else 0.0)
    caps = []
    two_c = max(2 - cterm, 0.0)
    bs2 = bb * (1 - bb)
    for theta_k, coef in ((th[4], (1 - bb) ** 2), (th[6], (1 - bb) ** 2), (th[0], bs2),
                          (th[2], bs2), (th[5], bb ** 2), (th[3], bs2)):
        if coef > 0:
            caps.append(math.sqrt(theta_k * two_c / coef))
    L_cap = min(caps) if caps else math.inf
    return K_cap, L_cap, coefK, room, caps


def _required_gains(data: Theorem3Data, r: float):
    """Smallest ||K-bar||, ||L|| that can move the trace of the controlled block of
    A-bar_i + B-bar_i K-bar (resp. of A-bar_i - L C-bar_i) to n_c r (resp. n-bar r), worst
    rule: (K_required, L_required)."""
    sl = data.controlled
    K_req, L_req = 0.0, 0.0
    nc = sl.stop - sl.start
    for i in range(data.n_rules):
        Fc, Bc = data.A[i][sl, sl], data.B[i][sl]
        rk = np.linalg.matrix_rank(Bc)
        nB = np.linalg.norm(Bc, 2)
        need = (abs(np.trace(Fc)) - nc * r)
        if need > 0:
            K_req = max(K_req, math.inf if rk == 0 or nB == 0 else need / (rk * nB))
        Ci = data.C[i]
        rkc, nC = np.linalg.matrix_rank(Ci), np.linalg.norm(Ci, 2)
        needL = abs(np.trace(data.A[i])) - data.nb * r
        if needL > 0:
            L_req = max(L_req, math.inf if rkc == 0 or nC == 0 else needL / (rkc * nC))
    return K_req, L_req


def infeasibility_test(data: Theorem3Data, constants: Theorem3Constants,
                       gains=None, trials: int = 3, seed: int = 0,
                       pbh_tol: float = 1e-9) -> ObstructionResult:
    """Solver-free test whether (36)-(39) can have a solution, from the test vector of (76).

    The arguments (i)-(iv) of the module docstring, each applied where it proves infeasibility.

    Parameters
    ----------
    data : Theorem3Data
    constants : Theorem3Constants
    gains : ObserverBasedDesign or (K1, K2, L), optional
        Extra gains on which gain invariance is confirmed.
    trials : int
        Random gain sets (seeded) for the invariance check.
    seed : int
    pbh_tol : float
        Relative tolerance on the PBH smallest singular value.

    Returns
    -------
    ObstructionResult
    """
    tp = constants.theta_p
    cterm = _constant_term(constants)
    r = (2 - cterm) / (2 * math.sqrt(2))
    args = []
    if cterm >= 2:
        args.append("constant")
    if 1 / tp > 2 - cterm:
        args.append("theta_p")
    fixed, worst_rule, worst_rad, pbh = _fixed_eigenvalues(data, r, pbh_tol)
    inv = _invariance_check(data, constants, fixed, r, worst_rule, gains, trials, seed)
    if worst_rad > r:
        args.append("eigenvalue")
    K_cap, L_cap, coefK, room, caps = _gain_caps(constants, cterm)
    K_req, L_req = _required_gains(data, r)
    if K_req > K_cap:
        args.append("gain_cap_K")
    if L_req > L_cap:
        args.append("gain_cap_L")
    sl = data.controlled
    details = {"worst_rule": worst_rule, "pbh_sigma_min_above_bound": pbh,
               "findings_bound_1_over_sqrt2": 1 / math.sqrt(2), "K_cap_coefficient": coefK,
               "room_2_minus_c_minus_1_over_thetaP": room,
               "L_caps_M5_M7_M1_M3_M6_M4": caps, "controlled_states": [sl.start, sl.stop],
               "W_upper_bound": 2 - cterm, "W_lower_bound": 1 / tp}
    return ObstructionResult(infeasible=bool(args), arguments=tuple(args), eigenvalue_bound=r,
                             constant_term=cterm, fixed_eigenvalues=fixed,
                             fixed_spectral_radius=float(max(worst_rad, 0.0)),
                             invariance_check=inv, K_cap=K_cap, K_required=K_req, L_cap=L_cap,
                             L_required=L_req, details=details)
