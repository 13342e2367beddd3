"""Counter-based random draws compiled for the step loop: Philox4x32-10 and Box-Muller normals.

:func:`philox4x32` is the generator (Salmon, Moraes, Dror & Shaw, SC11, 2011), :func:`normal_pairs`
the normal transform with the package's own log/sin/cos (bits independent of the machine's libm),
:func:`philox_run` one run's draws, :func:`philox_runs` several: the step loop and
``draw_realization(..., draws='philox')`` share them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["philox4x32", "normal_pairs", "philox_run", "philox_runs", "PHILOX_BLOCKS"]

# Random123's philox.h: the multipliers and Weyl key increments, as uint64 (numba promotes
# uint64 mixed with int64 to float64)
_PHILOX_M0 = np.uint64(0xD2511F53)
_PHILOX_M1 = np.uint64(0xCD9E8D57)
_PHILOX_W0 = np.uint64(0x9E3779B9)
_PHILOX_W1 = np.uint64(0xBB67AE85)
_MASK32 = np.uint64(0xFFFFFFFF)
_SHIFT32 = np.uint64(32)
_TWO_M32 = 2.0 ** -32

PHILOX_BLOCKS = 6
"""Philox blocks per run and step (counter word 1), laid out in :func:`philox_run`."""


@njit(cache=True, inline="always")
def _philox_round(c0, c1, c2, c3, k0, k1):
    """One round of Random123's ``philox4x32round``."""
    p0 = _PHILOX_M0 * c0
    p1 = _PHILOX_M1 * c2
    return (p1 >> _SHIFT32) ^ c1 ^ k0, p1 & _MASK32, (p0 >> _SHIFT32) ^ c3 ^ k1, p0 & _MASK32


@njit(cache=True, nogil=True, inline="always")
def philox4x32(c0, c1, c2, c3, k0, k1):
    """Philox4x32-10 of the counter (c0, c1, c2, c3) under the key (k0, k1): 4 words.

    Words are uint64 values < 2**32. Ten rounds of Random123's ``philox4x32round``, the key
    bumped by (0x9E3779B9, 0xBB67AE85) between rounds; written out and inlined so that LLVM
    vectorizes the 32 x 32 -> 64 bit products in a loop over counters.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.uint64(0)
    >>> [f"{int(w):08x}" for w in philox4x32(z, z, z, z, z, z)]   # Random123 kat_vectors
    ['6627e8d5', 'e169c58d', 'bc57ac4c', '9b00dbd8']
    """
    c0, c1, c2, c3 = _philox_round(c0, c1, c2, c3, k0, k1)
    k0, k1 = (k0 + _PHILOX_W0) & _MASK32, (k1 + _PHILOX_W1) & _MASK32
    c0, c1, c2, c3 = _philox_round(c0, c1, c2, c3, k0, k1)
    k0, k1 = (k0 + _PHILOX_W0) & _MASK32, (k1 + _PHILOX_W1) & _MASK32
    c0, c1, c2, c3 = _philox_round(c0, c1, c2, c3, k0, k1)
    k0, k1 = (k0 + _PHILOX_W0) & _MASK32, (k1 + _PHILOX_W1) & _MASK32
    c0, c1, c2, c3 = _philox_round(c0, c1, c2, c3, k0, k1)
    k0, k1 = (k0 + _PHILOX_W0) & _MASK32, (k1 + _PHILOX_W1) & _MASK32
    c0, c1, c2, c3 = _philox_round(c0, c1, c2, c3, k0, k1)
    k0, k1 = (k0 + _PHILOX_W0) & _MASK32, (k1 + _PHILOX_W1) & _MASK32
    c0, c1, c2, c3 = _philox_round(c0, c1, c2, c3, k0, k1)
    k0, k1 = (k0 + _PHILOX_W0) & _MASK32, (k1 + _PHILOX_W1) & _MASK32
    c0, c1, c2, c3 = _philox_round(c0, c1, c2, c3, k0, k1)
    k0, k1 = (k0 + _PHILOX_W0) & _MASK32, (k1 + _PHILOX_W1) & _MASK32
    c0, c1, c2, c3 = _philox_round(c0, c1, c2, c3, k0, k1)
    k0, k1 = (k0 + _PHILOX_W0) & _MASK32, (k1 + _PHILOX_W1) & _MASK32
    c0, c1, c2, c3 = _philox_round(c0, c1, c2, c3, k0, k1)
    k0, k1 = (k0 + _PHILOX_W0) & _MASK32, (k1 + _PHILOX_W1) & _MASK32
    return _philox_round(c0, c1, c2, c3, k0, k1)


@njit(cache=True, nogil=True)
def _philox_steps(j, r0, r1, k0, k1, words):
    """words[:, k] = philox4x32(k, j, r0, r1, k0, k1) for k < words.shape[1] (vectorized)."""
    cj = np.uint64(j)
    for k in range(words.shape[1]):
        w0, w1, w2, w3 = philox4x32(np.uint64(k), cj, r0, r1, k0, k1)
        words[0, k] = w0
        words[1, k] = w1
        words[2, k] = w2
        words[3, k] = w3


_SQRT2 = np.sqrt(2.0)
_LN2_HI = 6.93147180369123816490e-01      # fdlibm's split of ln 2: e ln2_hi exact for |e| < 2**11
_LN2_LO = 1.90821492927058770002e-10
_QUARTER_PI = np.pi / 4.0
_FRACTION_MASK = np.int64((1 << 52) - 1)
_ONE_BITS = np.int64(1023 << 52)
_TWO_26 = 2.0 ** 26
_TWO_M50 = 2.0 ** -50
_TWO_50 = 2.0 ** 50
_LOG_SERIES = np.array([1.0 / (2 * i + 1) for i in range(1, 11)])
"""1/3, 1/5, .., 1/21: log m = 2 s (1 + s**2/3 + ..), s = (m - 1)/(m + 1)."""
_SIN_SERIES = np.array([(-1.0) ** i / math.factorial(2 * i + 1) for i in range(1, 8)])
"""-1/3!, 1/5!, .., -1/15!."""
_COS_SERIES = np.array([(-1.0) ** i / math.factorial(2 * i) for i in range(1, 9)])
"""-1/2!, 1/4!, .., 1/16!."""


@njit(cache=True, nogil=True, error_model="numpy")   # no ZeroDivisionError branch: vectorizes
def normal_pairs(words, z0, z1):
    """Two standard normals per Philox block: Box-Muller on 53-bit uniforms, own log and sin/cos.

    Column k of ``words`` (4, n) gives a = (w0 >> 5) 2**26 + (w1 >> 6) + 1 in [1, 2**53] and
    b = (w2 >> 5) 2**26 + (w3 >> 6) in [0, 2**53), u1 = a 2**-53 in (0, 1], u2 = b 2**-53 in
    [0, 1), and z0, z1 = sqrt(-2 log u1) (cos, sin)(2 pi u2); |z| <= 8.57.

    Log and sine/cosine from IEEE +, *, / and sqrt only, so the bits are the same on every
    machine and the loops vectorize: log u1 = e ln 2 + 2 atanh((m - 1)/(m + 1)), u1 = 2**e m,
    m in [sqrt(1/2), sqrt(2)) (series to s**21); the angle is reduced exactly on the integer b
    to an octant o = b >> 50 and x in [0, pi/4], then Taylor series of sin (to x**15) and cos
    (to x**16). Integers reach float64 as 27- and 26-bit halves (int32 conversions).

    Examples
    --------
    >>> import numpy as np
    >>> w = np.array([[0xFFFFFFFF], [0xFFFFFFFF], [0x40000000], [0]], dtype=np.uint64)
    >>> z0, z1 = np.empty(1), np.empty(1)
    >>> normal_pairs(w, z0, z1)                  # u1 = 1: the radius is 0
    >>> abs(float(z0[0])), abs(float(z1[0]))
    (0.0, 0.0)
    """
    n = words.shape[1]
    u = np.empty(n)
    m = np.empty(n)
    five, six, mask24 = np.uint64(5), np.uint64(6), np.uint64((1 << 24) - 1)
    for k in range(n):     # a = u1 2**53 exactly (< 2**53 + 1: both halves exact)
        u[k] = (float(np.int32(words[0, k] >> five)) * _TWO_26
                + float(np.int32(words[1, k] >> six))) + 1.0
    ub = u.view(np.int64)          # a's exponent and mantissa, bit by bit: a = 2**(e + 53) m
    mb = m.view(np.int64)
    for k in range(n):
        mb[k] = (ub[k] & _FRACTION_MASK) | _ONE_BITS
        ub[k] = (ub[k] >> np.int64(52)) - np.int64(1023 + 53)
    ls, ss, cs = _LOG_SERIES, _SIN_SERIES, _COS_SERIES
    for k in range(n):
        mk = m[k]
        e = float(np.int32(ub[k]))
        if mk > _SQRT2:
            mk *= 0.5
            e += 1.0
        s = (mk - 1.0) / (mk + 1.0)
        w = s * s
        series = 1.0 + w * (ls[0] + w * (ls[1] + w * (ls[2] + w * (ls[3] + w * (ls[4] + w * (
            ls[5] + w * (ls[6] + w * (ls[7] + w * (ls[8] + w * ls[9])))))))))
        log_u = (e * _LN2_HI + 2.0 * s * series) + e * _LN2_LO
        r = np.sqrt(-2.0 * log_u)
        hi = words[2, k] >> five                      # b's top 27 bits: octant, then 24
        o = np.int32(hi >> np.uint64(24))
        rem = float(np.int32(hi & mask24)) * _TWO_26 + float(np.int32(words[3, k] >> six))
        if o & 1:
            rem = _TWO_50 - rem          # the complementary angle, exact (integers < 2**51)
        x = _QUARTER_PI * (rem * _TWO_M50)
        x2 = x * x
        sin_x = x + x * x2 * (ss[0] + x2 * (ss[1] + x2 * (ss[2] + x2 * (ss[3] + x2 * (
            ss[4] + x2 * (ss[5] + x2 * ss[6]))))))
        cos_x = 1.0 + x2 * (cs[0] + x2 * (cs[1] + x2 * (cs[2] + x2 * (cs[3] + x2 * (
            cs[4] + x2 * (cs[5] + x2 * (cs[6] + x2 * cs[7])))))))
        swap = ((o + 1) >> 1) & 1
        sin_t = cos_x if swap else sin_x
        cos_t = sin_x if swap else cos_x
        if o >= 4:
            sin_t = -sin_t
        if (o + 2) & 4:
            cos_t = -cos_t
        z0[k] = r * cos_t
        z1[k] = r * sin_t


@njit(cache=True, nogil=True)
def philox_run(k0, k1, run, params, noise, wiener, torque, dl_on, dl_tau, ul_on, ul_tau):
    """Fill the draws of one run (steps = ``wiener.size``) from Philox4x32-10.

    Block j of step k of run ``run`` is ``philox4x32(k, j, run mod 2**32, run >> 32, k0, k1)``
    (j < :data:`PHILOX_BLOCKS`): blocks 0-2 give n_1..n_6 (:func:`normal_pairs` of each,
    times ``params[0]``, the noise std), block 3 dW (times ``params[1]`` = sqrt h) and torque
    normal 1, block 4 torque normals 2 and 3; block 5's words w0..w3 the channels: downlink
    delayed iff w0 2**-32 < ``params[2]``, delay ``params[3] + (w1 span_1) >> 32`` with span_1
    = ``params[4] - params[3] + 1``, uplink likewise from w2, w3 and ``params[5:8]``
    (multiply-shift: each delay within 2**-32 of 1/span, occurrences within 2**-32 of the
    probability). ``params[8] != 0`` clips the delays to k (``pre_flight_history =
    'first_packet'``).

    Examples
    --------
    >>> import numpy as np
    >>> T = 3
    >>> arrays = (np.empty((T, 6)), np.empty(T), np.empty((T, 3)), np.empty(T, np.bool_),
    ...           np.empty(T, np.int64), np.empty(T, np.bool_), np.empty(T, np.int64))
    >>> params = np.array([1.0, 1.0, 0.5, 0.0, 2.0, 0.5, 0.0, 2.0, 0.0])
    >>> philox_run(np.uint64(0), np.uint64(0), 0, params, *arrays)
    >>> round(float(arrays[1][0]), 6), arrays[4].tolist()
    (-0.443392, [0, 2, 0])
    """
    T = wiener.size
    r0 = np.uint64(run) & _MASK32
    r1 = np.uint64(run) >> _SHIFT32
    std, sqrt_h = params[0], params[1]
    span1 = np.uint64(int(params[4]) - int(params[3]) + 1)
    span2 = np.uint64(int(params[7]) - int(params[6]) + 1)
    lo1, lo2 = int(params[3]), int(params[6])
    clip = params[8] != 0.0
    words = np.empty((4, T), dtype=np.uint64)
    z0 = np.empty(T)
    z1 = np.empty(T)
    for j in range(5):                # the normals: two per block
        _philox_steps(j, r0, r1, k0, k1, words)
        normal_pairs(words, z0, z1)
        if j < 3:
            for k in range(T):
                noise[k, 2 * j] = std * z0[k]
                noise[k, 2 * j + 1] = std * z1[k]
        elif j == 3:
            for k in range(T):
                wiener[k] = sqrt_h * z0[k]
                torque[k, 0] = z1[k]
        else:
            for k in range(T):
                torque[k, 1] = z0[k]
                torque[k, 2] = z1[k]
    _philox_steps(5, r0, r1, k0, k1, words)          # the channels
    for k in range(T):
        dl_on[k] = float(np.int64(words[0, k])) * _TWO_M32 < params[2]
        d1 = lo1 + int((words[1, k] * span1) >> _SHIFT32)
        ul_on[k] = float(np.int64(words[2, k])) * _TWO_M32 < params[5]
        d2 = lo2 + int((words[3, k] * span2) >> _SHIFT32)
        dl_tau[k] = min(d1, k) if clip else d1
        ul_tau[k] = min(d2, k) if clip else d2


@njit(cache=True, nogil=True)
def philox_runs(k0, k1, first_run, params, noise, wiener, torque, dl_on, dl_tau, ul_on, ul_tau):
    """:func:`philox_run` for runs ``first_run .. first_run + R - 1`` into (R, steps, ...) arrays.

    Examples
    --------
    >>> import numpy as np
    >>> R, T = 2, 3
    >>> arrays = (np.empty((R, T, 6)), np.empty((R, T)), np.empty((R, T, 3)),
    ...           np.empty((R, T), np.bool_), np.empty((R, T), np.int64),
    ...           np.empty((R, T), np.bool_), np.empty((R, T), np.int64))
    >>> params = np.array([1.0, 1.0, 0.5, 0.0, 2.0, 0.5, 0.0, 2.0, 0.0])
    >>> philox_runs(np.uint64(0), np.uint64(0), 0, params, *arrays)
    >>> round(float(arrays[1][0, 0]), 6)
    -0.443392
    """
    for r in range(wiener.shape[0]):
        philox_run(k0, k1, first_run + r, params, noise[r], wiener[r], torque[r], dl_on[r],
                   dl_tau[r], ul_on[r], ul_tau[r])
