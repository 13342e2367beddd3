"""The LMIs (36)-(39) of Theorem 3, exactly as printed, in cvxpy.

:func:`build_theorem3_lmis` builds, for M rules, the M^4 LMIs (36) (one per rule (i, j, l, v),
from the matrices of (35), :mod:`qsec.theorem3.closed_loop`), the bounds (37)-(38) on the
slacks M1..M8 and W (one rule index each), the M^4 pairs of (39) on Y1, Y2, Y3 and the
positivity of every matrix variable, as one feasibility problem (:class:`Theorem3Program`).
Readings of the print: :data:`qsec.theorem3.data.INTERPRETATIONS`; strict inequalities are
relaxed to >= 0 (an infeasible relaxation proves the strict LMIs infeasible). A problem whose
SCS memory estimate (:func:`qsec.theorem3.size.theorem3_size`) exceeds the budget is refused
before anything is built. The order in which variables and constraints are created decides
SCS's iterates, so it is part of the behaviour.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from qsec import lmi
from qsec.theorem3.closed_loop import RuleMatrices, rule_matrices
from qsec.theorem3.data import Theorem3Constants, Theorem3Data
from qsec.theorem3.size import Theorem3Size, data_size

__all__ = ["Theorem3Program", "build_theorem3_lmis"]


@dataclass(eq=False)
class Theorem3Program:
    """The cvxpy feasibility problem (36)-(39) and its parts.

    Attributes
    ----------
    problem : cvxpy.Problem
    variables : dict
        'W', 'S' (4), 'M' (8), 'K1', 'K2', 'L' (lists per rule), and per rule (i, j, l, v)
        'N1', 'N2', 'O1', 'O2', 'Y1', 'Y2', 'Y3' (dicts keyed by the tuple).
    lmis : dict
        name -> list of (symmetric cvxpy expression F, sense) with sense '<=0' or '>=0'.
    size : Theorem3Size
    """

    problem: object
    variables: dict
    lmis: dict
    size: Theorem3Size
    data: Theorem3Data
    constants: Theorem3Constants

    def max_violation(self) -> dict:
        """After a solve: the worst eigenvalue violation of every LMI group at the returned
        point, from the assembled numeric matrices (not SCS's residuals)."""
        out = {}
        for name, items in self.lmis.items():
            worst = -math.inf
            for F, sense in items:
                val = np.asarray(F.value, float)
                w = np.linalg.eigvalsh((val + val.T) / 2)
                worst = max(worst, w[-1] if sense == "<=0" else -w[0])
            out[name] = float(worst)
        return out


def _checked_size(data: Theorem3Data, memory_budget, budget_fraction) -> Theorem3Size:
    """:func:`data_size`, after refusing (ValueError) a problem above the memory budget."""
    size = data_size(data)
    budget = lmi.default_memory_budget(budget_fraction) if memory_budget is None else memory_budget
    lmi.require_within_budget(
        size.memory_scs, budget,
        f"Theorem 3 with M={size.n_rules}, n-bar={size.nb}: {size.n_lmi36} LMIs (36) of side "
        f"{size.lmi36_side}, {size.scalar_variables:,} scalar variables")
    return size


def _slack_sides(data: Theorem3Data) -> list:
    """Sides of M1..M8: (2 n-bar + m) except M2 and M6 (n_v), see INTERPRETATIONS."""
    nx, nv = 2 * data.nb + data.m, data.nv
    return [nx, nv, nx, nx, nx, nv, nx, nx]


def _shared_variables(data: Theorem3Data) -> dict:
    """The variables common to all rules, in this order: W, S1..S4, M1..M8, K1, K2, L."""
    import cvxpy as cp  # lazy: only building needs it

    M, nb, nu, m, n = data.n_rules, data.nb, data.nu, data.m, data.n
    W = cp.Variable((n, n), symmetric=True, name="W")
    S = [cp.Variable((n, n), symmetric=True, name=f"S{k + 1}") for k in range(4)]
    Mv = [cp.Variable((s, s), symmetric=True, name=f"M{k + 1}")
          for k, s in enumerate(_slack_sides(data))]
    K1 = [cp.Variable((nu, nb), name=f"K1_{j}") for j in range(M)]
    K2 = [cp.Variable((nu, nb), name=f"K2_{j}") for j in range(M)]
    L = [cp.Variable((nb, m), name=f"L_{j}") for j in range(M)]
    return {"W": W, "S": S, "M": Mv, "K1": K1, "K2": K2, "L": L}


def _rule_variables(n: int, key: tuple) -> dict:
    """The per-rule variables N1, N2, O1, O2, Y1, Y2, Y3 of rule ``key`` = (i, j, l, v)."""
    import cvxpy as cp  # lazy: only building needs it

    i, j, l, v = key
    return {s: cp.Variable((n, n), symmetric=True, name=f"{s}_{i}{j}{l}{v}")
            for s in ("N1", "N2", "O1", "O2", "Y1", "Y2", "Y3")}


def _lambda_constants(data: Theorem3Data, c: Theorem3Constants) -> dict:
    """The rule-free scalars of Lambda*_1, Lambda*_3: the delay-bound factors
    d_M - d_m + 1, the epsilon-Theta sums, and Q-tilde."""
    d1 = c.downlink_bounds[1] - c.downlink_bounds[0] + 1
    d2 = c.uplink_bounds[1] - c.uplink_bounds[0] + 1
    const1, c3a, c3b = c.epsilon_terms
    const3 = c3a + c3b
    return {"d1": d1, "d2": d2, "const1": const1, "const3": const3, "Qt": data.Q_tilde}


def _lmi36(rm: RuleMatrices, rv: dict, shared: dict, data: Theorem3Data,
           c: Theorem3Constants, k: dict):
    """The matrix of (36) for one rule: Lambda-tilde* (Gamma_2 blocks 0..6), the Pi-tilde^T
    and Xi-tilde^T columns, and -W-tilde_1 (blocks 7..13), -W-tilde_2 (blocks 14..16)."""
    n, nv = data.n, data.nv
    I = np.eye(n)
    W, S = shared["W"], shared["S"]
    N1, N2, O1, O2 = rv["N1"], rv["N2"], rv["O1"], rv["O2"]
    Y1, Y2, Y3 = rv["Y1"], rv["Y2"], rv["Y3"]
    s10 = math.sqrt(10.0)
    Lam1 = (k["const1"] * I + Y1 + Y3 + k["Qt"] + S[1] + S[0] - 2 * I + W - 2 * N1 - 2 * N2
            + k["d1"] * S[2] + k["d2"] * S[3])
    Lam2 = Y2 - S[0]
    Lam3 = k["const3"] * I - S[1]
    Lam6 = 2 * (-2 * I + W) - 2 * O1
    Lam7 = 2 * (-2 * I + W) - 2 * O2
    # Gamma_2 blocks 0..6, W-tilde_1 blocks 7..13, W-tilde_2 blocks 14..16
    sizes = [n, n, n, nv, nv, n, n] + [n] * 7 + [n] * 3
    up = {(0, 0): Lam1, (0, 1): N1.T, (0, 2): N2.T, (0, 5): O1 + N1.T,
          (0, 6): O2 + N2.T, (1, 1): Lam2, (1, 5): -O1, (2, 2): Lam3,
          (2, 6): -O2, (3, 3): -(c.rho / 2) * np.eye(nv),
          (4, 4): -(c.rho / 2) * np.eye(nv), (5, 5): Lam6, (6, 6): Lam7}
    Pi = [rm.A_E, rm.A_d1_E, rm.A_d2_E, rm.D_E, rm.D_d2_E]
    for b in range(5):
        up[(b, 7 + b)] = s10 * Pi[b].T           # Pi-tilde^T
    up[(5, 12)] = I
    up[(6, 13)] = I
    Xi = [rm.A_D, rm.A_d1_D, rm.A_d2_D, rm.D_D, rm.D_d2_D]
    for b in range(5):
        up[(b, 14)] = Xi[b].T                    # Xi-tilde^T
    up[(5, 15)] = I
    up[(6, 16)] = I
    for b in range(7):
        up[(7 + b, 7 + b)] = -W
    up[(14, 14)] = -W / 2
    up[(15, 15)] = -W
    up[(16, 16)] = -W
    return lmi.symmetric_block_matrix(up, sizes)


def _lmis39(rm: RuleMatrices, rv: dict, W, data: Theorem3Data, c: Theorem3Constants) -> list:
    """(39) for one rule: the Schur complements of Y1, Y2 (G-tilde_1, G-tilde_2) and Y3
    (E-tilde)."""
    n, ng = data.n, 3 * data.nu
    tp, eps2 = c.theta_p, c.epsilon[1]
    out = []
    # Y1/Y2 bottom-right blocks: 1/(16 Theta_P eps2^2) I and 1/(12 Theta_P eps2^2) I
    if eps2 > 0:
        a16 = 1.0 / (16 * tp * eps2 ** 2)
        a12 = 1.0 / (12 * tp * eps2 ** 2)
        for Y, GD, GE in ((rv["Y1"], rm.G1_D, rm.G1_E), (rv["Y2"], rm.G2_D, rm.G2_E)):
            F = lmi.symmetric_block_matrix(
                {(0, 0): Y, (0, 1): GD.T, (0, 2): GE.T,
                 (1, 1): a16 * np.eye(ng), (2, 2): a12 * np.eye(ng)},
                [n, ng, ng])
            out.append((F, ">=0"))
    else:   # eps2 = 0: the terms vanish, (39) reduces to Y1, Y2 > 0
        out.append((rv["Y1"], ">=0"))
        out.append((rv["Y2"], ">=0"))
    F = lmi.symmetric_block_matrix({(0, 0): rv["Y3"], (0, 1): rm.E_tilde.T,
                                    (1, 1): W / (2 * c.h)}, [n, n])
    out.append((F, ">=0"))
    return out


def _schur_lmis(pairs, W, n: int) -> list:
    """[[M_k, T^T], [T, W]] >= 0 for each (M_k, T): the Schur forms of (37)-(38)."""
    return [(lmi.symmetric_block_matrix({(0, 0): Mk, (0, 1): T.T, (1, 1): W},
                                        [Mk.shape[0], n]), ">=0") for Mk, T in pairs]


def _lmis37_38(data: Theorem3Data, gains, shared: dict, c: Theorem3Constants,
               indices: str) -> tuple:
    """(37) and (38): one rule index each (j for (37), i for (38) as printed), then the
    Theta_P LMI of (37) and M_k <= Theta_k I. Returns the (37) and (38) lists."""
    n, W, Mv = data.n, shared["W"], shared["M"]
    th, tp = c.theta, c.theta_p
    I = np.eye(n)
    out37, out38 = [], []
    for j in range(data.n_rules):
        rm = rule_matrices(data, gains, 0, j, 0, 0, c, indices=indices)
        out37 += _schur_lmis(((Mv[0], rm.Dx_E), (Mv[1], rm.D_d2_E), (Mv[2], rm.C_E),
                              (Mv[3], rm.Cd_E)), W, n)
    for i in range(data.n_rules):
        # (38): D-tilde_{x,D} and D-tilde^{d2}_D carry ijlv (printed: L_j resp. L_i);
        # take j = v = l = i's own index for the rule-free parts
        rm = rule_matrices(data, gains, i, i, i, i, c, indices=indices)
        out38 += _schur_lmis(((Mv[4], rm.Dx_D), (Mv[5], rm.D_d2_D), (Mv[6], rm.C_iD),
                              (Mv[7], rm.Cd_iD)), W, n)
    out37.append((lmi.symmetric_block_matrix({(0, 0): tp * I, (0, 1): I, (1, 1): W},
                                             [n, n]), ">=0"))
    for k, s in enumerate(_slack_sides(data)):
        (out37 if k < 4 else out38).append((th[k] * np.eye(s) - Mv[k], ">=0"))
    return out37, out38


def _feasibility_problem(lmis: dict):
    """The cvxpy problem 'find a point with every LMI', constraints in the order of ``lmis``."""
    import cvxpy as cp  # lazy: only building needs it

    constraints = [(-F if sense == "<=0" else F) >> 0
                   for items in lmis.values() for F, sense in items]
    return cp.Problem(cp.Minimize(0), constraints)


def build_theorem3_lmis(data: Theorem3Data, constants: Theorem3Constants,
                        memory_budget: float | None = None, indices: str = "printed",
                        budget_fraction: float = 0.5) -> Theorem3Program:
    """Build the LMIs (36)-(39) of Theorem 3, exactly as printed, as a cvxpy problem.

    The block order of (36) is Gamma_2's [X, X_tau1, X_tau2, v1, v1_tau2, sum eta_1,
    sum eta_2] (Lambda-tilde*), the seven W's of W-tilde_1, then W-tilde_2 = diag{W/2, W, W}.
    Steps, in the order SCS sees them: the budget check, the shared variables, then per rule
    (i, j, l, v) its variables, (36), (39) and N1, N2, O1, O2 >= 0; then (37)-(38) and the
    positivity of W, S1..S4, M1..M8.

    Parameters
    ----------
    data : Theorem3Data
    constants : Theorem3Constants
    memory_budget : float, optional
        Bytes; default ``budget_fraction`` of this machine's available memory.
    indices : {'printed', 'derived'}
        Of :func:`~qsec.theorem3.closed_loop.rule_matrices`.
    budget_fraction : float

    Returns
    -------
    Theorem3Program

    Raises
    ------
    ValueError
        If the SCS memory estimate of :func:`~qsec.theorem3.size.theorem3_size` exceeds the
        budget (naming the number and side of the LMIs), before anything is built.
    """
    size = _checked_size(data, memory_budget, budget_fraction)
    shared = _shared_variables(data)
    gains = (shared["K1"], shared["K2"], shared["L"])
    per_rule = {k: {} for k in ("N1", "N2", "O1", "O2", "Y1", "Y2", "Y3")}
    lmis = {"(36)": [], "(37)": [], "(38)": [], "(39)": [], "positivity": []}
    k = _lambda_constants(data, constants)
    for key in itertools.product(range(data.n_rules), repeat=4):
        rm = rule_matrices(data, gains, *key, constants, indices=indices)
        rv = _rule_variables(data.n, key)
        for name, var in rv.items():
            per_rule[name][key] = var
        lmis["(36)"].append((_lmi36(rm, rv, shared, data, constants, k), "<=0"))
        lmis["(39)"] += _lmis39(rm, rv, shared["W"], data, constants)
        for name in ("N1", "N2", "O1", "O2"):
            lmis["positivity"].append((rv[name], ">=0"))
    out37, out38 = _lmis37_38(data, gains, shared, constants, indices)
    lmis["(37)"] += out37
    lmis["(38)"] += out38
    for var in [shared["W"]] + shared["S"] + shared["M"]:
        lmis["positivity"].append((var, ">=0"))
    return Theorem3Program(problem=_feasibility_problem(lmis), variables={**shared, **per_rule},
                           lmis=lmis, size=size, data=data, constants=constants)
