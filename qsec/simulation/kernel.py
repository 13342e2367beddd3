"""The compiled (numba) kernels of the closed loop: plant step, blended operators, step loop.

Per step k, for every Monte Carlo run (:func:`closed_loop`, runs after runs; compilation is
cached on disk next to this module):

1. fuzzy bases h(z-hat(k)) of (24) from the observer state (premises z2, phi, phi', theta,
   theta'), by :func:`qsec.model.fuzzy.bases_at`, the kernel that
   :class:`~qsec.model.fuzzy.FuzzyBases` runs too;
2. controller (34): U(k) = U0 + sum_j h_j (K1_j X-hat + K2_j (X-hat - X-bar_r));
3. downlink (5): U_p(k) = (1 - delta) U(k) + delta U(k - tau_1);
4. sensor (6): Y(k) = C X + n + D f_s, uplink (4): Y_p(k) = (1 - beta) Y(k) + beta Y(k - tau_2);
5. plant (6), Euler-Maruyama (:func:`plant_step`): X(k+1) = X + h (f + g (U_p + f_a) + v)
   + sigma(X) dW;
6. observer (32): X-hat(k+1) = sum_i h_i (A-bar_i X-hat + B-bar_i (U - U0) + L_i (Y_p - C-bar_i
   X-hat));
7. reference model (13): X_r(k+1) = A_r X_r + (I - A_r) r(k) (precomputed, an input).

Sums over rules are :class:`BlendedOperator` s: the rule-0 matrix once, plus the blended
differences of the entries that vary. Nothing is compiled with ``fastmath`` (no
floating-point contraction or reassociation), so the numbers do not depend on what LLVM
inlines. Set ``NUMBA_DISABLE_JIT=1`` to run the same code as plain Python (slow; for
debugging).

Notes
-----
Numba's disk cache of a function is keyed on its own source file only. :func:`closed_loop`
compiles :func:`qsec.model.fuzzy.bases_at` into itself, so after editing the grade kernels in
``qsec/model/fuzzy.py`` delete this module's cache (``qsec/simulation/__pycache__/kernel.*.nb?``)
or touch this file. ``tests/test_fuzzy_grades.py`` compares :func:`fuzzy_bases` (compiled
here, cached with this file) with :class:`~qsec.model.fuzzy.FuzzyBases` (compiled there): a
partial guard, it sees a stale cache when that wrapper was cached before the edit too.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from qsec.model.fuzzy import bases_at

__all__ = ["BlendedOperator", "plant_constants", "plant_step", "blend_apply", "fuzzy_bases",
           "closed_loop"]


class BlendedOperator:
    """y = sum_i w_i M_i z for a stack M (rules, p, q), packed for the compiled engine.

    M_i = M_0 + Delta_i: M_0 is applied once (dense or as sparse rows), and only the entries
    where some Delta_i is non-zero are blended (Delta is taken against M_0, not a rounded
    mean, so entries equal across rules are exact; sum_i w_i = 1 is used). Identical stacks
    cost one product.

    The varying entries (rules x entries, ``Delta``) are blended in one of two forms:

    * exact (default): sum_i w_i Delta_i[e] over the rules in ascending order, skipping
      w_i = 0 (a skipped term adds an exact zero). These are the numbers of the engine
      before the low-rank form, bit for bit.
    * low rank (``compress=True``, taken only where it saves at least a fifth of the
      multiply-adds): Delta = U W from the singular value decomposition, truncated where
      the singular values drop below ``1e-13 max |M|``; the kernel blends the r
      coefficients c = U^T w, then sum_k c_k W_k. Since |w|_2 <= sum_i w_i = 1, every
      blended entry differs from the exact sum by at most the first dropped singular value,
      plus rounding. Per-rule gains whose variation spans few directions in rule space
      (scaled copies, gains shared by the rules that differ only in z2) cost r instead of
      M - 1 terms; gains that vary independently in all 32 rules keep the exact form.

    Parameters
    ----------
    stack : array_like, shape (M, p, q) or (p, q)
    compress : bool
        Allow the low-rank form (changes rounding; the engine asks for it only with
        rule-dependent gains, so that common gains keep their numbers bit for bit).
    """

    RANK_TOLERANCE = 1e-13
    """Singular values of Delta below this times max |M| are dropped (``compress=True``)."""

    def __init__(self, stack, compress: bool = False):
        S = np.asarray(stack, dtype=float)
        if S.ndim == 2:
            S = S[None]
        self.rules, self.p, self.q = S.shape
        base = S[0]
        # Tall operators (the observer) run fastest dense, column by column (out += z_c M[:, c]
        # vectorizes over the rows); short ones (the controller, 4 rows) as sparse rows. Either
        # way each row sums its terms in ascending column order (the same numbers for finite z).
        dense = self.p >= 8
        rows, cols = np.nonzero(base) if not dense else (np.zeros(0, int), np.zeros(0, int))
        self.indptr = np.searchsorted(rows, np.arange(self.p + 1)).astype(np.int64)
        self.indices = cols.astype(np.int64)
        self.values = np.ascontiguousarray(base[rows, cols])
        self.dense_T = np.ascontiguousarray(base.T if dense else np.zeros((0, self.p)))
        delta = S - base
        # column-major, so that consecutive entries update different rows (no store-to-load
        # chain); each row still adds its entries in ascending column order
        v_cols, v_rows = np.nonzero((delta != 0).any(axis=0).T)
        self.varying = self.rules > 1 and v_rows.size > 0
        self.varying_rows = v_rows.astype(np.int64)
        self.varying_cols = v_cols.astype(np.int64)
        # (M, entries), padded with zero entries to a multiple of 4 (the kernel blends four
        # entries at a time in registers)
        self.varying_values = _pad4(delta[:, v_rows, v_cols])
        # runs of consecutive rows in one column (first entry, row, column, length): the
        # blended entries are added to the output as contiguous, vectorizable slices
        start = np.ones(v_rows.size, dtype=bool)
        start[1:] = (v_cols[1:] != v_cols[:-1]) | (v_rows[1:] != v_rows[:-1] + 1)
        first = np.flatnonzero(start)
        self.segments = np.ascontiguousarray(np.stack(
            [first, v_rows[first], v_cols[first], np.diff(np.append(first, v_rows.size))],
            axis=1).astype(np.int64).reshape(-1, 4))
        self.basis = np.zeros((self.rules, 0))     # empty: the exact form
        self.rank = self.rules - 1 if self.varying else 0
        if compress and self.varying:
            self._compress(self.RANK_TOLERANCE * float(np.max(np.abs(S))))

    def _compress(self, tolerance):
        """Replace the varying values by W (r, entries) and ``basis`` U (M, r) if cheaper."""
        V = self.varying_values
        U, s, Wt = np.linalg.svd(V, full_matrices=False)
        r = int(np.count_nonzero(s > tolerance))
        exact_cost = (self.rules - 1) * V.shape[1]
        if r == 0 or self.rules * r + r * V.shape[1] > 0.8 * exact_cost:
            return
        self.basis = np.ascontiguousarray(U[:, :r])
        self.varying_values = _pad4(s[:r, None] * Wt[:r])
        self.rank = r
        # the bound of the class docstring: |sum_i w_i (Delta_i - (U W)_i)| <= s_(r+1)
        self.truncation = float(s[r]) if r < s.size else 0.0

    @property
    def entries(self) -> int:
        """Number of varying entries (the blended ones)."""
        return self.varying_rows.size

    @property
    def packed(self) -> tuple:
        """The arrays the compiled kernels take, in their argument order."""
        return (self.indptr, self.indices, self.values, self.dense_T, self.segments,
                self.varying_values, self.basis)

    def apply(self, w, z):
        """w: (R, M) fuzzy bases (ignored for a constant stack); z: (R, q). Returns (R, p)."""
        z = np.ascontiguousarray(z, dtype=float)
        w = None if w is None else np.ascontiguousarray(w, dtype=float)
        out = np.empty((z.shape[0], self.p))
        if w is None or self.rules == 1:
            w = np.zeros((z.shape[0], max(self.rules, 1)))
        scratch = np.empty(self.varying_values.shape[1] + self.basis.shape[1])
        for r in range(z.shape[0]):
            blend_apply(*self.packed, w[r], z[r], out[r], scratch)
        return out


def _pad4(values):
    """values (rows, entries) with zero columns appended up to a multiple of 4 entries."""
    rows, entries = values.shape
    out = np.zeros((rows, -(-entries // 4) * 4))
    out[:, :entries] = values
    return out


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

    ``hv`` is h v + [0, .., -h g, .., 0] (gravity folded in), ``gdw`` the Wiener gain times
    dW, ``c`` from :func:`plant_constants`. The same arithmetic as
    :func:`qsec.model.quadrotor.euler_maruyama_step` up to rounding (tested).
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
def blend_apply(indptr, indices, values, dense_T, segments, v_values, basis, w, z, out,
                scratch):
    """out = M_0 z + sum_e (blended Delta[e]) z[col e] of a :class:`BlendedOperator`.

    ``scratch`` holds the blended entries, then (low-rank form) the r coefficients U^T w.
    """
    if dense_T.shape[0] > 0:
        out[:] = 0.0
        for c in range(dense_T.shape[0]):
            zc = z[c]
            for r in range(out.size):           # contiguous: vectorized by LLVM
                out[r] += dense_T[c, r] * zc
    else:
        for r in range(out.size):
            acc = 0.0
            for j in range(indptr[r], indptr[r + 1]):
                acc += values[j] * z[indices[j]]
            out[r] = acc
    n_var = v_values.shape[1]
    if n_var == 0:
        return
    rank = basis.shape[1]
    if rank == 0:                               # exact form: the rules themselves
        # four entries at a time in registers, each summed over the rules in ascending
        # order (Delta_0 = 0 is left out; a rule with w_i = 0 adds exact zeros)
        for e in range(0, n_var, 4):
            a0 = a1 = a2 = a3 = 0.0
            for i in range(1, v_values.shape[0]):
                wi = w[i]
                a0 += wi * v_values[i, e]
                a1 += wi * v_values[i, e + 1]
                a2 += wi * v_values[i, e + 2]
                a3 += wi * v_values[i, e + 3]
            scratch[e] = a0
            scratch[e + 1] = a1
            scratch[e + 2] = a2
            scratch[e + 3] = a3
    else:                                       # low-rank form: c = U^T w, then sum_k c_k W_k
        for k in range(rank):
            ck = 0.0
            for i in range(basis.shape[0]):
                ck += w[i] * basis[i, k]
            scratch[n_var + k] = ck
        scratch[:n_var] = 0.0
        for k in range(rank):
            ck = scratch[n_var + k]
            for e in range(n_var):              # contiguous: vectorized by LLVM
                scratch[e] += ck * v_values[k, e]
    for s in range(segments.shape[0]):       # entry by entry in column-major order
        e0, r0, zc = segments[s, 0], segments[s, 1], z[segments[s, 2]]
        for t in range(segments[s, 3]):
            out[r0 + t] += scratch[e0 + t] * zc


@njit(cache=True)
def _receive(history, k, delayed, delay, received):
    """Eqs. (4)/(5): the packet sent at k - tau if delayed, else the one sent at k.

    ``history`` is a ring of the last d_M + 1 packets (slot k mod (d_M + 1)); slots not
    yet written are zero, the signal before k = 0 (Assumption 2).
    """
    slot = (k - delay) % history.shape[0] if delayed else k % history.shape[0]
    received[:] = history[slot]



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
                noise, wiener, fa, dl_on, dl_delay, L1, ul_on, ul_delay, L2,
                o_ptr, o_idx, o_val, o_den, o_seg, o_vval, o_bas,
                c_ptr, c_idx, c_val, c_den, c_seg, c_vval, c_bas,
                y_ptr, y_idx, y_val, y_den, y_seg, y_vval, y_bas,
                controller_reads_reference, need_bases, limited, u_low, u_high,
                premises, lower, inverse_span, out_idx, plant, bound, q1, q2, lag,
                actuator_coefficients, deterministic_energy,
                keep, X, XH, U_s, UP_s, Y_s, YP_s,
                tracking, estimation, attack, werr, energy, div_step):
    """The step loop of the closed loop (6), (32), (34), one run after the other.

    Each run is computed from its own draws only, so its numbers do not depend on which
    runs share the call (chunking invariance). Writes trajectories when ``keep``, and always
    the per-sample squared errors; a diverged run gets its step in ``div_step`` and NaN from
    there on. The arguments are flat arrays (the ``packed`` forms of the
    :class:`BlendedOperator` s, observer ``o_*``, controller ``c_*``, output map ``y_*``) so
    that one compiled signature serves every design. When ``limited``, the actuator input
    U_p + f_a is clipped to [u_low, u_high] before it enters the plant (actuator limits, a
    deviation that is off by default). Compiled with ``nogil``: the engine runs chunks of
    runs on threads (each call touches only its own runs' arrays).

    Longer than 80 lines on purpose: the per-step body (errors, controller, channels, plant,
    observer) stays one loop. Split into @njit helpers (called, or inlined by numba) it gave
    the same numbers bit for bit but ran 15-30 % slower (100 runs of 6000 steps), so only the
    per-run parts are helpers (:func:`_disturbance_energy`, :func:`_mark_diverged`).
    """
    R, T = noise.shape[0], noise.shape[1]
    n = xhat0.size
    n_att = n - 12
    na = 4 * (lag + 1)
    w = np.zeros(2 ** premises.size)
    x = np.empty(12)
    xhat = np.empty(n)
    x_new = np.empty(12)
    xhat_new = np.empty(n)
    z_c = np.empty(n + 12 if controller_reads_reference else n)
    z_o = np.empty(n + 10)
    u_dev = np.empty(4)
    up = np.empty(4)
    u_in = np.empty(4)
    yp = np.empty(6)
    yhat = np.empty(6)
    scratch_o = np.empty(max(o_vval.shape[1] + o_bas.shape[1], y_vval.shape[1] + y_bas.shape[1]))
    scratch_c = np.empty(c_vval.shape[1] + c_bas.shape[1])
    buf_u = np.empty((L1, 4))
    buf_y = np.empty((L2, 6))
    att = np.empty(max(n_att, 1))
    for r in range(R):
        x[:] = x0
        xhat[:] = xhat0
        buf_u[:] = 0.0                 # signals before k = 0 are zero (Assumption 2)
        buf_y[:] = 0.0
        div_step[r] = -1
        _disturbance_energy(noise[r], fa[r], actuator_coefficients, lag, deterministic_energy,
                            energy[r])
        for k in range(T + 1):
            # squared errors of sample k: tracking X - X_r, estimation X - X-hat, attacks
            et, eo, ea, wsum = 0.0, 0.0, 0.0, 0.0
            for i in range(12):
                d_t = x[i] - xr[k, i]
                d_o = x[i] - xhat[i]
                et += d_t * d_t
                eo += d_o * d_o
                wsum += q1[i] * d_o * d_o + q2[i] * d_t * d_t
            if n_att > 0:
                for lg in range(lag + 1):     # F(k) = [f(k); ..; f(k - d)], f(T) := f(T - 1)
                    src = min(k - lg, T - 1)
                    for j in range(4):
                        att[4 * lg + j] = fa[r, src, j] if src >= 0 else 0.0
                    att[na + lg] = true_attack_fs[src] if src >= 0 else 0.0
                for i in range(n_att):
                    d_a = att[i] - xhat[12 + i]
                    ea += d_a * d_a
                    wsum += q1[12 + i] * d_a * d_a
            tracking[r, k] = et
            estimation[r, k] = eo
            attack[r, k] = ea
            werr[r, k] = wsum
            if keep:
                X[r, k] = x
                XH[r, k] = xhat
            if k == T:
                break
            # controller (34) on the fuzzy bases (24) of the observer state
            if need_bases:
                bases_at(xhat, premises, lower, inverse_span, w)
            z_c[:n] = xhat
            if controller_reads_reference:
                z_c[n:] = xr[k]
            blend_apply(c_ptr, c_idx, c_val, c_den, c_seg, c_vval, c_bas, w, z_c,
                        u_dev, scratch_c)
            for j in range(4):
                u_dev[j] += feedforward[k, j]
            # downlink (5), then sensor (6) and uplink (4)
            for j in range(4):
                buf_u[k % L1, j] = u0[j] + u_dev[j]
            _receive(buf_u, k, dl_on[r, k], dl_delay[r, k], up)
            for j in range(6):
                buf_y[k % L2, j] = x[out_idx[j]] + (noise[r, k, j] + sensor_offset[k, j])
            _receive(buf_y, k, ul_on[r, k], ul_delay[r, k], yp)
            if keep:
                for j in range(4):
                    U_s[r, k, j] = buf_u[k % L1, j]
                    UP_s[r, k, j] = up[j]
                for j in range(6):
                    Y_s[r, k, j] = buf_y[k % L2, j]
                    YP_s[r, k, j] = yp[j]
            # plant (6), Euler-Maruyama, with the actuator attack on the received input
            for j in range(4):
                u_in[j] = up[j] + fa[r, k, j]
            if limited:                  # actuator limits (NaN passes: caught as divergence)
                for j in range(4):
                    if u_in[j] < u_low[j]:
                        u_in[j] = u_low[j]
                    elif u_in[j] > u_high[j]:
                        u_in[j] = u_high[j]
            plant_step(x, u_in, hv[k], plant[13] * wiener[r, k], plant, x_new)
            # observer (32): sum_i h_i (A_i X-hat + B_i (U - U0) + L_i (Y_p - C X-hat))
            blend_apply(y_ptr, y_idx, y_val, y_den, y_seg, y_vval, y_bas, w, xhat,
                        yhat, scratch_o)
            z_o[:n] = xhat
            z_o[n:n + 4] = u_dev
            for j in range(6):
                z_o[n + 4 + j] = yp[j] - yhat[j]
            blend_apply(o_ptr, o_idx, o_val, o_den, o_seg, o_vval, o_bas, w, z_o,
                        xhat_new, scratch_o)
            # a non-finite X-hat reaches X through U one step later, so checking X suffices
            ok = True
            for i in range(12):
                if not abs(x_new[i]) <= bound[i]:
                    ok = False
            if not ok:
                div_step[r] = k + 1
                _mark_diverged(r, k + 1, keep, tracking, estimation, attack, werr, X, XH, U_s,
                               UP_s, Y_s, YP_s)
                break
            x[:] = x_new
            xhat[:] = xhat_new
