"""The compiled (numba) kernels of the closed loop: plant step, blended operators, step loop.

Every compiled function of the simulator lives here, so that numba's disk cache (keyed on this
file) never mixes versions; :class:`qsec.simulation.blend.BlendedOperator` packs the operators.
Per step k, for every Monte Carlo run (:func:`closed_loop`):

1. fuzzy bases h(z-hat(k)) of (24) from the observer state, the arithmetic of
   :func:`qsec.model.fuzzy.bases_at`;
2. controller (34): U(k) = U0 + sum_j h_j (K1_j X-hat + K2_j (X-hat - X-bar_r));
3. downlink (5): U_p(k) = (1 - delta) U(k) + delta U(k - tau_1);
4. sensor (6): Y(k) = C X + n + D f_s, uplink (4): Y_p(k) = (1 - beta) Y(k) + beta Y(k - tau_2);
5. plant (6), Euler-Maruyama (:func:`plant_step`): X(k+1) = X + h (f + g (U_p + f_a) + v)
   + sigma(X) dW;
6. observer (32): X-hat(k+1) = sum_i h_i (A-bar_i X-hat + B-bar_i (U - U0) + L_i (Y_p - C-bar_i
   X-hat));
7. reference model (13): X_r(k+1) = A_r X_r + (I - A_r) r(k) (precomputed, an input).

The random inputs are read from a realization's arrays or drawn per lane by
:func:`qsec.simulation.philox.philox_run`. The loop advances up to :data:`LANES` runs side by
side, states stored (state, lane), so every multiply-add is one vector operation over the
lanes; each lane does exactly the arithmetic of one run alone, in the same order (no
``fastmath``), so a run's numbers do not depend on its lane or its neighbours.
``NUMBA_DISABLE_JIT=1`` runs the same code as plain Python (slow; for debugging).

Notes
-----
Numba's disk cache is keyed on a function's own source file only. The step loop compiles
:func:`qsec.model.fuzzy.premise_grade`, :func:`~qsec.model.fuzzy.kron_pair` and
:func:`~qsec.simulation.philox.philox_run` into itself, so after editing those delete this
module's cache (``qsec/simulation/__pycache__/kernel.*.nb?``) or touch this file
(``tests/test_draws.py`` and ``tests/test_fuzzy_grades.py`` are partial guards).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from qsec.model.fuzzy import bases_at, premise_grade
from qsec.simulation.philox import philox_run

__all__ = ["LANES", "full_mask", "plant_constants", "plant_step", "blend_lanes", "scratch_rows",
           "fuzzy_bases", "closed_loop"]

LANES = 64
"""Runs the engine advances side by side in one step loop (at most; fewer in a smaller chunk)."""

SCALAR_LANES = 4
"""Fewer lanes than this run the blend lane by lane, scalar (see :func:`blend_lanes`)."""


@njit(cache=True)
def full_mask(n_premises):
    """The mask of a blend group over all premises (weights the bases h_i): 31 for five."""
    return (1 << n_premises) - 1


def plant_constants(quad, h: float) -> np.ndarray:
    """Constants of the compiled Euler-Maruyama step :func:`plant_step`, one float array.

    [h/m, then per axis pair i = 0..5 the diagonal 1 + h a_ii of the velocity/rate row, then
    h/J_phi, h/J_theta, h/J_psi, then h (J_theta - J_psi)/J_phi, h (J_psi - J_phi)/J_theta,
    h (J_phi - J_theta)/J_psi (gyroscopic products), then the Wiener gain].
    """
    m = quad.mass
    jp, jt, js = quad.inertia
    damping = [c / m for c in quad.translational_damping] + [
        quad.rotational_damping[0] / jp, quad.rotational_damping[1] / jt,
        quad.rotational_damping[2] / js]
    return np.array([h / m] + [1.0 - h * c for c in damping] + [h / jp, h / jt, h / js]
                    + [h * ((jt - js) / jp), h * ((js - jp) / jt), h * ((jp - jt) / js)]
                    + [quad.wiener_gain, h])


@njit(cache=True)
def plant_step(x, u, hv, gdw, c, out):
    """out = X + h (f(X) + g(X) u + v) + sigma(X) dW for one state, eq. (6).

    ``hv`` is h v with -h g folded in, ``gdw`` the Wiener gain times dW, ``c`` from
    :func:`plant_constants`; :func:`qsec.model.quadrotor.euler_maruyama_step` up to rounding.
    """
    h_over_m, h = c[0], c[14]
    for i in range(6):           # kinematics x_{2i} += h x_{2i+1}; damped velocities and rates
        out[2 * i] = x[2 * i] + h * x[2 * i + 1] + hv[2 * i]
        out[2 * i + 1] = c[1 + i] * x[2 * i + 1]
    out[1] += hv[1]
    out[3] += hv[3]
    out[5] += hv[5]
    out[7] = out[7] + c[7] * u[1] + hv[7]
    out[9] = out[9] + c[8] * u[2] + hv[9]
    out[11] = out[11] + c[9] * u[3] + hv[11]
    cf, sf = np.cos(x[6]), np.sin(x[6])
    ct, st = np.cos(x[8]), np.sin(x[8])
    cp, sp = np.cos(x[10]), np.sin(x[10])
    thrust = u[0] * h_over_m
    cfst_t = cf * st * thrust
    sf_t = sf * thrust
    out[1] += cfst_t * cp + sf_t * sp
    out[3] += cfst_t * sp - sf_t * cp
    out[5] += thrust * (cf * ct)
    out[7] += c[10] * x[9] * x[11]
    out[9] += c[11] * x[11] * x[7]
    out[11] += c[12] * x[7] * x[9]
    out[1] += x[1] * gdw
    out[3] += x[3] * gdw
    out[5] += x[5] * gdw


@njit(cache=True)
def fuzzy_bases(xhat, premises, lower, inverse_span, w):
    """:func:`qsec.model.fuzzy.bases_at` as compiled into this module's kernels (see Notes)."""
    bases_at(xhat, premises, lower, inverse_span, w)


@njit(cache=True, nogil=True)
def blend_lanes(column_pointer, base_rows, base_values, segments, v_values, basis, groups,
                w, grades, z, out, scratch, nl):
    """out[:, b] = M_0 z[:, b] + sum_e (blended Delta[e]) z[col e, b] for lanes b < nl.

    The packed arrays of a :class:`~qsec.simulation.blend.BlendedOperator`; ``w`` (M, lanes)
    the fuzzy bases, ``grades`` (P, lanes) the premise grades behind them, ``scratch``
    (:func:`scratch_rows`, lanes). Innermost loops run over the contiguous lanes, for LLVM's
    loop vectorizer; below :data:`SCALAR_LANES` lanes :func:`_blend_lane` does the same
    operations in the same order lane by lane.
    """
    full, n_prem = full_mask(grades.shape[0]), grades.shape[0]
    if nl < SCALAR_LANES:
        for b in range(nl):
            _blend_lane(column_pointer, base_rows, base_values, segments, v_values, basis,
                        groups, w, grades, z, out, scratch, b)
        return
    for r in range(out.shape[0]):
        for b in range(nl):
            out[r, b] = 0.0
    for c in range(column_pointer.size - 1):
        for j in range(column_pointer[c], column_pointer[c + 1]):
            r, v = base_rows[j], base_values[j]
            for b in range(nl):
                out[r, b] += v * z[c, b]
    n_var = v_values.shape[1]
    if n_var == 0:
        return
    rank = basis.shape[1]
    if rank > 0:                      # low-rank form: c = U^T h, then sum_k c_k W_k
        for k in range(rank):
            for b in range(nl):
                scratch[n_var + k, b] = 0.0
            for i in range(basis.shape[0]):
                u = basis[i, k]
                for b in range(nl):
                    scratch[n_var + k, b] += w[i, b] * u
        for e in range(n_var):
            for b in range(nl):
                scratch[e, b] = 0.0
        for k in range(rank):
            for e in range(n_var):
                v = v_values[k, e]
                for b in range(nl):
                    scratch[e, b] += scratch[n_var + k, b] * v
    else:                             # exact or premise form, group by group
        for g in range(groups.shape[0]):
            mask, e0, e1, terms, wo = groups[g, 0], groups[g, 1], groups[g, 2], groups[g, 3], \
                groups[g, 4]
            if mask == full:
                _blend_group(w, v_values, e0, e1, terms, scratch, nl)
                continue
            # marginal weights: kron of the grade pairs, lane-inner (the products of _kron_lane)
            weights = scratch[wo:wo + terms]
            size = 1
            for q in range(n_prem):
                if mask >> (n_prem - 1 - q) & 1:
                    size = _kron_lanes(weights, size, grades[q], nl)
            if terms > 4:
                _blend_group(weights, v_values, e0, e1, terms, scratch, nl)
    for s in range(segments.shape[0]):       # entry by entry in column-major order
        e0, r0, c, g = segments[s, 0], segments[s, 1], segments[s, 2], segments[s, 4]
        terms = groups[g, 3] if g >= 0 else 0
        if g < 0 or groups[g, 0] == full or terms > 4:
            for t in range(segments[s, 3]):
                for b in range(nl):
                    out[r0 + t, b] += scratch[e0 + t, b] * z[c, b]
            continue
        # one or two premises: the entry blended and added in one pass (0.0 + x = x: the
        # numbers of blending into the scratch first)
        wo = groups[g, 4]
        for t in range(segments[s, 3]):
            e, r = e0 + t, r0 + t
            v1 = v_values[1, e]
            if terms == 2:
                for b in range(nl):
                    out[r, b] += (scratch[wo + 1, b] * v1) * z[c, b]
            else:
                v2, v3 = v_values[2, e], v_values[3, e]
                for b in range(nl):
                    out[r, b] += ((scratch[wo + 1, b] * v1 + scratch[wo + 2, b] * v2)
                                  + scratch[wo + 3, b] * v3) * z[c, b]


@njit(cache=True)
def scratch_rows(v_values, basis, groups, n_premises):
    """Rows of lane scratch :func:`blend_lanes` needs: the blended entries, then the low-rank
    coefficients or every premise group's marginal weights (the exact form reads the bases
    from ``w``)."""
    weights = 0
    full = full_mask(n_premises)
    for g in range(groups.shape[0]):
        if groups[g, 0] != full:
            weights += groups[g, 3]
    return v_values.shape[1] + max(basis.shape[1], weights, 1)


@njit(cache=True, nogil=True)
def _blend_lane(column_pointer, base_rows, base_values, segments, v_values, basis, groups,
                w, grades, z, out, scratch, b):
    """:func:`blend_lanes` on lane b alone, scalar: the same operations in the same order."""
    for r in range(out.shape[0]):
        out[r, b] = 0.0
    for c in range(column_pointer.size - 1):
        zc = z[c, b]
        for j in range(column_pointer[c], column_pointer[c + 1]):
            out[base_rows[j], b] += base_values[j] * zc
    n_var = v_values.shape[1]
    if n_var == 0:
        return
    rank = basis.shape[1]
    if rank == 0:
        n_prem = grades.shape[0]
        full = full_mask(n_prem)
        for g in range(groups.shape[0]):
            mask, e0, e1, terms = groups[g, 0], groups[g, 1], groups[g, 2], groups[g, 3]
            if mask == full:
                _blend_group_lane(w, v_values, e0, e1, terms, scratch, b)
            else:
                weights = scratch[groups[g, 4]:groups[g, 4] + terms]
                size = 1
                for q in range(n_prem):
                    if mask >> (n_prem - 1 - q) & 1:
                        size = _kron_lane(weights, size, grades[q, b], b)
                _blend_group_lane(weights, v_values, e0, e1, terms, scratch, b)
    else:
        for k in range(rank):
            ck = 0.0
            for i in range(basis.shape[0]):
                ck += w[i, b] * basis[i, k]
            scratch[n_var + k, b] = ck
        for e in range(n_var):
            scratch[e, b] = 0.0
        for k in range(rank):
            ck = scratch[n_var + k, b]
            for e in range(n_var):
                scratch[e, b] += ck * v_values[k, e]
    for s in range(segments.shape[0]):
        e0, r0, zc = segments[s, 0], segments[s, 1], z[segments[s, 2], b]
        for t in range(segments[s, 3]):
            out[r0 + t, b] += scratch[e0 + t, b] * zc


@njit(cache=True)
def _blend_group_lane(weights, v_values, e0, e1, terms, scratch, b):
    """:func:`_blend_group` on lane b alone."""
    for e in range(e0, e1):
        acc = 0.0
        for i in range(1, terms):
            acc += weights[i, b] * v_values[i, e]
        scratch[e, b] = acc


@njit(cache=True)
def _blend_group(weights, v_values, e0, e1, terms, scratch, nl):
    """scratch[e, b] = sum_{i = 1}^{terms - 1} weights[i, b] Delta_i[e], ascending from 0.0."""
    for e in range(e0, e1):
        for b in range(nl):
            scratch[e, b] = 0.0
        for i in range(1, terms):     # Delta_0 = 0 is left out
            v = v_values[i, e]
            for b in range(nl):
                scratch[e, b] += weights[i, b] * v


@njit(cache=True)
def _kron_lanes(w, size, g2, nl):
    """:func:`qsec.model.fuzzy.kron_pair` on lanes 0 .. nl - 1 of w (rules, lanes) at once."""
    if size == 1:
        for b in range(nl):
            w[0, b] = 1.0 - g2[b]
            w[1, b] = g2[b]
        return 2
    for i in range(size - 1, -1, -1):
        for b in range(nl):
            wi = w[i, b]
            w[2 * i + 1, b] = wi * g2[b]
            w[2 * i, b] = wi * (1.0 - g2[b])
    return 2 * size


@njit(cache=True)
def _kron_lane(w, size, g2, b):
    """:func:`qsec.model.fuzzy.kron_pair` on lane b of w (rules, lanes)."""
    g1 = 1.0 - g2
    if size == 1:
        w[0, b], w[1, b] = g1, g2
        return 2
    for i in range(size - 1, -1, -1):
        wi = w[i, b]
        w[2 * i, b], w[2 * i + 1, b] = wi * g1, wi * g2
    return 2 * size


@njit(cache=True)
def _disturbance_energy(noise, fa, actuator_coefficients, lag, deterministic_energy, energy):
    """energy[k] = |v|^2 + |delta_s|^2 (given) + |n|^2 + |delta_a|^2 of one run, delta_a of (7).

    Zero at k = T - 1 for delta_a (no f(T)) and at k = T; kept for diverged runs too (it is an
    input). ``noise`` (T, 6) and ``fa`` (T, 4) are the run's draws.
    """
    T = noise.shape[0]
    for k in range(T):
        e_n = 0.0
        for j in range(6):
            e_n += noise[k, j] * noise[k, j]
        e_a = 0.0
        if k < T - 1:
            for j in range(4):
                pred = 0.0
                for lg in range(lag + 1):
                    pred += actuator_coefficients[lg] * (fa[k - lg, j] if k >= lg else 0.0)
                da = fa[k + 1, j] - pred
                e_a += da * da
        energy[k] = (deterministic_energy[k] + e_n) + e_a
    energy[T] = 0.0


@njit(cache=True)
def _mark_diverged(r, k, keep, tracking, estimation, attack, werr, X, XH, U_s, UP_s, Y_s, YP_s):
    """NaN from sample k on (signals from step k on) for run r, which left the bound at k."""
    T = tracking.shape[1] - 1
    for kk in range(k, T + 1):
        tracking[r, kk] = np.nan
        estimation[r, kk] = np.nan
        attack[r, kk] = np.nan
        werr[r, kk] = np.nan
        if keep:
            X[r, kk] = np.nan
            XH[r, kk] = np.nan
            if kk < T:
                U_s[r, kk] = np.nan
                UP_s[r, kk] = np.nan
                Y_s[r, kk] = np.nan
                YP_s[r, kk] = np.nan


@njit(cache=True, nogil=True)
def closed_loop(x0, xhat0, u0, hv, sensor_offset, xr, feedforward, true_attack_fs,
                noise, wiener, thrust_attack, torque_noise, torque_std, dl_on, dl_delay, L1,
                ul_on, ul_delay, L2, o_ptr, o_row, o_val, o_seg, o_vval, o_bas, o_grp,
                c_ptr, c_row, c_val, c_seg, c_vval, c_bas, c_grp,
                y_ptr, y_row, y_val, y_seg, y_vval, y_bas, y_grp,
                controller_reads_reference, need_bases, limited, u_low, u_high,
                premises, lower, inverse_span, out_idx, plant, bound, q1, q2, lag,
                actuator_coefficients, deterministic_energy,
                keep, X, XH, U_s, UP_s, Y_s, YP_s,
                tracking, estimation, attack, werr, energy, div_step, lanes,
                draws_inside, key0, key1, first_run, draw_params):
    """The step loop of the closed loop (6), (32), (34), ``lanes`` runs side by side.

    Writes trajectories when ``keep`` and always the per-sample squared errors; a diverged run
    gets its step in ``div_step`` and NaN from there on. The operators come as flat arrays
    (``packed`` of the observer ``o_*``, controller ``c_*``, output map ``y_*``), so one
    compiled signature serves every design. With ``limited`` U_p + f_a is clipped to
    [u_low, u_high] (actuator limits, off by default); f_a(k) = [f_a,1(k), torque_std *
    torque_noise(k)] is formed per lane. With ``draws_inside`` the draw arrays are empty and
    each lane draws run ``first_run + r`` with :func:`philox_run` (key (key0, key1),
    ``draw_params``) when its group of lanes starts. ``nogil``: chunks run on threads. One long
    loop on purpose: only the per-run parts are helpers.
    """
    R, T = div_step.size, tracking.shape[1] - 1
    n = xhat0.size
    n_att = n - 12
    na = 4 * (lag + 1)
    n_prem = premises.size
    M = 2 ** n_prem
    w = np.zeros((M, lanes))
    grades = np.zeros((n_prem, lanes))
    x = np.empty((lanes, 12))
    x_t = np.empty((12, lanes))        # x transposed, for the lane-inner error sums
    x_new = np.empty((lanes, 12))
    e_t = np.empty(lanes)
    e_o = np.empty(lanes)
    e_w = np.empty(lanes)
    xhat = np.empty((n, lanes))
    xhat_new = np.empty((n, lanes))
    z_c = np.empty((n + 12 if controller_reads_reference else n, lanes))
    z_o = np.empty((n + 10, lanes))
    u_dev = np.empty((4, lanes))
    yhat = np.empty((6, lanes))
    up = np.empty((lanes, 4))
    u_in = np.empty((lanes, 4))
    yp = np.empty((lanes, 6))
    scratch_o = np.empty((max(scratch_rows(o_vval, o_bas, o_grp, n_prem),
                              scratch_rows(y_vval, y_bas, y_grp, n_prem)), lanes))
    scratch_c = np.empty((scratch_rows(c_vval, c_bas, c_grp, n_prem), lanes))
    buf_u = np.empty((L1, lanes, 4))
    buf_y = np.empty((L2, lanes, 6))
    att = np.empty(max(n_att, 1))
    run = np.empty(lanes, dtype=np.int64)
    live = np.empty(lanes, dtype=np.bool_)
    fa_lane = np.empty((lanes, T, 4))
    row = np.empty(lanes, dtype=np.int64)      # the row of a lane's run in the draw arrays
    if draws_inside:                           # the lanes' own draws, refilled per group
        noise_d = np.empty((lanes, T, 6))
        wiener_d = np.empty((lanes, T))
        torque_d = np.empty((lanes, T, 3))
        dl_on_d = np.empty((lanes, T), dtype=np.bool_)
        dl_delay_d = np.empty((lanes, T), dtype=np.int64)
        ul_on_d = np.empty((lanes, T), dtype=np.bool_)
        ul_delay_d = np.empty((lanes, T), dtype=np.int64)
    else:
        noise_d, wiener_d, torque_d = noise, wiener, torque_noise
        dl_on_d, dl_delay_d, ul_on_d, ul_delay_d = dl_on, dl_delay, ul_on, ul_delay
    for first in range(0, R, lanes):
        nl = min(lanes, R - first)
        for b in range(nl):
            run[b] = first + b
            live[b] = True
            if draws_inside:
                row[b] = b
                philox_run(key0, key1, first_run + first + b, draw_params, noise_d[b],
                           wiener_d[b], torque_d[b], dl_on_d[b], dl_delay_d[b], ul_on_d[b],
                           ul_delay_d[b])
            else:
                row[b] = first + b
            for k in range(T):         # f_a of (7): the thrust pulses and the torque attacks
                fa_lane[b, k, 0] = thrust_attack[k]
                for j in range(3):
                    fa_lane[b, k, 1 + j] = torque_d[row[b], k, j] * torque_std[j]
            x[b] = x0
            for i in range(12):
                x_t[i, b] = x0[i]
            for i in range(n):
                xhat[i, b] = xhat0[i]
        buf_u[:] = 0.0                 # signals before k = 0 are zero (Assumption 2)
        buf_y[:] = 0.0
        for b in range(nl):
            if live[b]:      # (all are, at the start)
                r = run[b]
                div_step[r] = -1
                _disturbance_energy(noise_d[row[b]], fa_lane[b], actuator_coefficients, lag,
                                    deterministic_energy, energy[r])
        for k in range(T + 1):
            # squared errors of sample k: tracking X - X_r, estimation X - X-hat (lane-inner,
            # each lane summing over the states in ascending order), then the attacks
            for b in range(nl):
                e_t[b] = 0.0
                e_o[b] = 0.0
                e_w[b] = 0.0
            for i in range(12):
                for b in range(nl):
                    d_t = x_t[i, b] - xr[k, i]
                    d_o = x_t[i, b] - xhat[i, b]
                    e_t[b] += d_t * d_t
                    e_o[b] += d_o * d_o
                    e_w[b] += q1[i] * d_o * d_o + q2[i] * d_t * d_t
            n_live = 0
            for b in range(nl):
                if not live[b]:
                    continue
                n_live += 1
                r = run[b]
                ea, wsum = 0.0, e_w[b]
                if n_att > 0:
                    for lg in range(lag + 1):     # F(k) = [f(k); ..; f(k - d)], f(T) := f(T - 1)
                        src = min(k - lg, T - 1)
                        for j in range(4):
                            att[4 * lg + j] = fa_lane[b, src, j] if src >= 0 else 0.0
                        att[na + lg] = true_attack_fs[src] if src >= 0 else 0.0
                    for i in range(n_att):
                        d_a = att[i] - xhat[12 + i, b]
                        ea += d_a * d_a
                        wsum += q1[12 + i] * d_a * d_a
                tracking[r, k] = e_t[b]
                estimation[r, k] = e_o[b]
                attack[r, k] = ea
                werr[r, k] = wsum
                if keep:
                    X[r, k] = x[b]
                    for i in range(n):
                        XH[r, k, i] = xhat[i, b]
            if k == T or n_live == 0:
                break
            # controller (34) on the fuzzy bases (24) of the observer state
            if need_bases:           # the arithmetic of qsec.model.fuzzy.bases_at, lane-inner
                size = 1
                for q in range(n_prem):
                    for b in range(nl):
                        grades[q, b] = premise_grade(xhat[premises[q], b], lower[q],
                                                     inverse_span[q])
                    size = _kron_lanes(w, size, grades[q], nl)
            for i in range(n):
                for b in range(nl):
                    z_c[i, b] = xhat[i, b]
            if controller_reads_reference:
                for i in range(12):
                    for b in range(nl):
                        z_c[n + i, b] = xr[k, i]
            blend_lanes(c_ptr, c_row, c_val, c_seg, c_vval, c_bas, c_grp, w, grades, z_c,
                        u_dev, scratch_c, nl)
            for j in range(4):
                for b in range(nl):
                    u_dev[j, b] += feedforward[k, j]
            # downlink (5), then sensor (6) and uplink (4), eqs. (4)/(5): the packet sent at
            # k - tau if delayed, else the one sent at k (a ring of the last d_M + 1 packets;
            # slots not yet written are zero, the signal before k = 0, Assumption 2)
            for b in range(nl):
                r, d = run[b], row[b]
                for j in range(4):
                    buf_u[k % L1, b, j] = u0[j] + u_dev[j, b]
                slot = (k - dl_delay_d[d, k]) % L1 if dl_on_d[d, k] else k % L1
                for j in range(4):
                    up[b, j] = buf_u[slot, b, j]
                for j in range(6):
                    buf_y[k % L2, b, j] = x[b, out_idx[j]] + (noise_d[d, k, j]
                                                              + sensor_offset[k, j])
                slot = (k - ul_delay_d[d, k]) % L2 if ul_on_d[d, k] else k % L2
                for j in range(6):
                    yp[b, j] = buf_y[slot, b, j]
                if keep and live[b]:
                    for j in range(4):
                        U_s[r, k, j] = buf_u[k % L1, b, j]
                        UP_s[r, k, j] = up[b, j]
                    for j in range(6):
                        Y_s[r, k, j] = buf_y[k % L2, b, j]
                        YP_s[r, k, j] = yp[b, j]
                # plant (6), Euler-Maruyama, with the actuator attack on the received input
                for j in range(4):
                    u_in[b, j] = up[b, j] + fa_lane[b, k, j]
                if limited:              # actuator limits (NaN passes: caught as divergence)
                    for j in range(4):
                        if u_in[b, j] < u_low[j]:
                            u_in[b, j] = u_low[j]
                        elif u_in[b, j] > u_high[j]:
                            u_in[b, j] = u_high[j]
                plant_step(x[b], u_in[b], hv[k], plant[13] * wiener_d[d, k], plant, x_new[b])
            # observer (32): sum_i h_i (A_i X-hat + B_i (U - U0) + L_i (Y_p - C X-hat))
            blend_lanes(y_ptr, y_row, y_val, y_seg, y_vval, y_bas, y_grp, w, grades, xhat,
                        yhat, scratch_o, nl)
            for i in range(n):
                for b in range(nl):
                    z_o[i, b] = xhat[i, b]
            for j in range(4):
                for b in range(nl):
                    z_o[n + j, b] = u_dev[j, b]
            for j in range(6):
                for b in range(nl):
                    z_o[n + 4 + j, b] = yp[b, j] - yhat[j, b]
            blend_lanes(o_ptr, o_row, o_val, o_seg, o_vval, o_bas, o_grp, w, grades, z_o,
                        xhat_new, scratch_o, nl)
            # a non-finite X-hat reaches X through U one step later, so checking X suffices
            for b in range(nl):
                if not live[b]:
                    continue
                ok = True
                for i in range(12):
                    if not abs(x_new[b, i]) <= bound[i]:
                        ok = False
                if not ok:
                    r = run[b]
                    div_step[r] = k + 1
                    _mark_diverged(r, k + 1, keep, tracking, estimation, attack, werr, X, XH,
                                   U_s, UP_s, Y_s, YP_s)
                    live[b] = False
            for b in range(nl):
                for i in range(12):
                    x[b, i] = x_new[b, i]
                    x_t[i, b] = x_new[b, i]
            for i in range(n):
                for b in range(nl):
                    xhat[i, b] = xhat_new[i, b]
