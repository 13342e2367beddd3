"""The level of each channel: from one input group to one output group, certified with P.

A certificate P of (MS-BRL) at level rho also certifies every channel (inputs I of w, outputs
O of z) at a level rho_IO <= rho computed from P alone: with the blocks at vertex v summed
over the delay modes theta with probabilities p_theta, ::

    X_O = sum p A^T P A + h W^T P W + C_O^T C_O - P,   S_I = sum p A^T P B_I,
    R_I = sum p B_I^T P B_I,

the restricted (MS-BRL) holds for every rho > rho_IO(P) = max_v lambda_max(R_I + S_I^T
(-X_O)^{-1} S_I), provided X_O < 0 (true when the full certificate holds, since
C_O^T C_O <= C_z^T C_z). The level is proven like the full certificate, at rho_IO (1 + slack);
the rigorous lower bound of a channel is the H-infinity norm of its delay-mean system
(:func:`qsec.certify.bounds.mean_system_hinf`), max over the vertices.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from qsec.certify.bounds import mean_system_hinf
from qsec.certify.lifted import LiftedLoop
from qsec.ts.proof import verify_certificate

__all__ = ["channel_groups", "restricted_loop", "channel_level", "channel_levels",
           "CHANNEL_SLACK"]

CHANNEL_SLACK = 1e-3
"""Relative slack above the computed rho_IO(P) at which a channel level is proven."""


def channel_groups(loop: LiftedLoop) -> tuple:
    """(inputs, outputs): dicts name -> column indices of w, row indices of z.

    'thrust', 'roll/pitch torque', 'yaw torque' are the actuator attack's channels 1, 2-3, 4;
    'attack estimation' (the attack states of e) is absent without attack states.
    """
    nb = loop.slices["e"].stop - loop.slices["e"].start
    inputs = {"v": np.arange(0, 12), "n": np.arange(12, 18), "thrust": np.array([18]),
              "roll/pitch torque": np.array([19, 20]), "yaw torque": np.array([21]),
              "sensor": np.array([22]), "r": np.arange(23, 35)}
    outputs = {"tracking": np.arange(nb, nb + 12), "state estimation": np.arange(0, 12)}
    if nb > 12:
        outputs["attack estimation"] = np.arange(12, nb)
    return inputs, outputs


def restricted_loop(loop: LiftedLoop, inputs, outputs) -> LiftedLoop:
    """The loop with the disturbance columns ``inputs`` and the output rows ``outputs`` only."""
    inputs = np.asarray(inputs, dtype=int)
    outputs = np.asarray(outputs, dtype=int)
    names = tuple(loop.input_names[i] for i in inputs)
    return dataclasses.replace(loop, B=np.ascontiguousarray(loop.B[..., inputs]),
                               Cz=np.ascontiguousarray(loop.Cz[outputs]), input_names=names)


def channel_level(loop: LiftedLoop, P) -> float:
    """rho_IO(P) of the module docstring for a (restricted) loop; inf if X_O is not < 0."""
    P = np.asarray(P, dtype=float)
    N = loop.n_states
    worst = 0.0
    for v in range(loop.n_vertices):
        X = loop.h * loop.W.T @ P @ loop.W + loop.Cz.T @ loop.Cz - P
        S = np.zeros((N, loop.n_inputs))
        R = np.zeros((loop.n_inputs, loop.n_inputs))
        for t, p in enumerate(loop.probabilities):
            A, B = loop.A[v, t], loop.B[v, t]
            PA, PB = P @ A, P @ B
            X += p * A.T @ PA
            S += p * A.T @ PB
            R += p * B.T @ PB
        X = 0.5 * (X + X.T)
        try:
            Lc = np.linalg.cholesky(-X)
        except np.linalg.LinAlgError:
            return float("inf")
        Y = np.linalg.solve(Lc, S)
        M = R + Y.T @ Y
        worst = max(worst, float(np.linalg.eigvalsh(0.5 * (M + M.T))[-1]))
    return worst


def channel_levels(loop: LiftedLoop, P, n_freq: int = 120, relative_margin: float = 1e-10,
                   design: str = "", precision: str = "extended") -> list:
    """One row per (input group, output group): level certified with P, lower bound, proof.

    Parameters
    ----------
    loop : LiftedLoop
        The certified loop (all vertices of the certificate).
    P : ndarray
        Its certificate matrix.
    n_freq : int
        Frequency grid of the lower bound.
    relative_margin, precision
        Of :func:`~qsec.ts.proof.verify_certificate`.
    design : str
        Name put in every row.

    Returns
    -------
    list of dict
        Keys 'design', 'input', 'output', 'level' (rho_IO(P) (1 + :data:`CHANNEL_SLACK`)),
        'lower_bound' (rigorous), 'certified' (the proof passed at 'level').
    """
    inputs, outputs = channel_groups(loop)
    rows = []
    for iname, icols in inputs.items():
        for oname, orows in outputs.items():
            sub = restricted_loop(loop, icols, orows)
            lb = max(mean_system_hinf(sub, v, n_freq)[0] for v in range(sub.n_vertices))
            level = channel_level(sub, P) * (1 + CHANNEL_SLACK)
            ok = bool(np.isfinite(level) and verify_certificate(
                sub, P, max(level, 1e-300), relative_margin, congruence="P",
                precision=precision).passed)
            rows.append({"design": design, "input": iname, "output": oname,
                         "level": float(level), "lower_bound": float(lb), "certified": ok})
    return rows
