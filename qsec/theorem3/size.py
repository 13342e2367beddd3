"""The size of (36)-(39) for any (M, d), computed before building anything.

:func:`theorem3_size` counts the side and number of every LMI of Theorem 3, the scalar
variables and the memory a solver needs. (36) has side 5n + 2 n_v (Lambda-tilde*) + 7n
(W-tilde_1) + 3n (W-tilde_2) = 15 n + 2 n_v and is imposed M^4 times, once per rule
(i, j, l, v), like the slacks N1, N2, O1, O2, Y1, Y2, Y3 and (39); (37)-(38) depend on one
rule index each. :func:`paper_size` is the paper's example (n-bar = 12 + 5(d+1) with attack
states), :func:`data_size` any :class:`~qsec.theorem3.data.Theorem3Data`. Notation as in
:mod:`qsec.theorem3.data`.
"""

from __future__ import annotations

from dataclasses import dataclass

from qsec import lmi
from qsec.theorem3.data import Theorem3Data

__all__ = ["Theorem3Size", "theorem3_size", "paper_size", "data_size"]


_tri = lmi.psd_cone_entries          # s (s + 1) / 2 entries of a symmetric cone of side s


@dataclass(frozen=True)
class Theorem3Size:
    """Size of (36)-(39) for one (M, n-bar, ...): ``lmis`` maps a name to (side, count);
    ``scalar_variables`` counts W, S1..S4, M1..M8, the per-rule slacks and the gains."""

    n_rules: int
    nb: int
    n: int
    nv: int
    lmi36_side: int
    n_lmi36: int
    lmis: dict
    scalar_variables: int
    cone_entries: int
    memory_scs: float
    memory_clarabel: float


def theorem3_size(n_rules: int, nb: int, nu: int = 4, m: int = 6, nw: int = 23,
                  nr: int = 12) -> Theorem3Size:
    """Side and number of every LMI of (36)-(39), scalar variables, solver memory.

    Parameters
    ----------
    n_rules : int
        M.
    nb : int
        n-bar = dim X-bar (12 + 5(d+1) with attack states, 12 without).
    nu, m, nw, nr : int
        Inputs, outputs, dim v-bar, dim r.

    Returns
    -------
    Theorem3Size
    """
    for name, val in (("n_rules", n_rules), ("nb", nb), ("nu", nu), ("m", m), ("nw", nw),
                      ("nr", nr)):
        if int(val) != val or val < 1:
            raise ValueError(f"{name}: must be a positive integer, got {val}")
    M = int(n_rules)
    n, nv, nx = 3 * nb, nw + nr, 2 * nb + m
    ng = 3 * nu
    side36 = 15 * n + 2 * nv
    M4 = M ** 4
    lmis = {
        "(36)": (side36, M4),
        "(37) M1, M3, M4 Schur": (nx + n, 3 * M),
        "(37) M2 Schur": (nv + n, M),
        "(37) Theta_P": (2 * n, 1),
        "(37) M_k <= Theta_k I, k=1..4": (None, 4),
        "(38) M5, M7, M8 Schur": (nx + n, 3 * M),
        "(38) M6 Schur": (nv + n, M),
        "(38) M_k <= Theta_k I, k=5..8": (None, 4),
        "(39) Y1, Y2": (n + 2 * ng, 2 * M4),
        "(39) Y3": (2 * n, M4),
        "W, S1..S4 > 0": (n, 5),
        "M1..M8 > 0": (None, 8),
        "N1, N2, O1, O2 > 0": (n, 4 * M4),
    }
    msides = [nx, nv, nx, nx, nx, nv, nx, nx]
    # the M_k rows (side None): M_k <= Theta_k I and M_k > 0, each M_k twice
    entries = (sum(count * _tri(side) for side, count in lmis.values() if side is not None)
               + 2 * sum(_tri(s) for s in msides))
    variables = (5 * _tri(n) + sum(_tri(s) for s in msides) + 7 * M4 * _tri(n)
                 + M * (2 * nu * nb + nb * m))
    lmis_out = {k: (v[0] if v[0] is not None else "M_k side", v[1]) for k, v in lmis.items()}
    return Theorem3Size(n_rules=M, nb=nb, n=n, nv=nv, lmi36_side=side36, n_lmi36=M4,
                        lmis=lmis_out, scalar_variables=int(variables), cone_entries=int(entries),
                        memory_scs=entries * lmi.SCS_BYTES_PER_CONE_ENTRY,
                        memory_clarabel=float(sum(
                            c * 8.0 * _tri(s) ** 2 for s, c in lmis.values() if s is not None)))


def paper_size(n_rules: int, lag: int, attack_states: bool = True) -> Theorem3Size:
    """:func:`theorem3_size` for the paper's example: n-bar = 12 + 5(d+1) (or 12), m = 6,
    n_u = 4, n_w = 23, n_r = 12.

    Examples
    --------
    >>> paper_size(1, 3).lmi36_side
    1510
    """
    if int(lag) != lag or lag < 0:
        raise ValueError(f"lag: must be an integer >= 0, got {lag}")
    nb = 12 + 5 * (lag + 1) if attack_states else 12
    return theorem3_size(n_rules, nb)


def data_size(data: Theorem3Data) -> Theorem3Size:
    """:func:`theorem3_size` for a :class:`Theorem3Data`."""
    return theorem3_size(data.n_rules, data.nb, data.nu, data.m, data.nw, data.nr)
