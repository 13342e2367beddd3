"""The threaded loops of the certificate give bitwise the numbers of the serial loops.

qsec.ts.parallel runs independent pieces (modes of the second-moment operator, vertices
and modes of the common-P search, vertices of the proof) on threads and combines them in the
serial order. Each test compares against the serial loop as it was written before the
threads (copied here) with ``np.array_equal``, at one and at two threads.
"""

import numpy as np
import pytest

from qsec.certify.lifted import LiftedLoop
from qsec.certify.search import _ScaledFamily, _eigh, _hinge_weights, first_order_common_P
from qsec.ts import parallel
from qsec.ts.lyapunov import SecondMomentOperator
from qsec.ts.proof import verify_certificate


def _loop(seed=0, V=6, T=9, N=40, nw=10, nz=8):
    """A random lifted loop whose last N // 4 rows do not vary between vertices."""
    rng = np.random.default_rng(seed)
    A0 = 0.5 * rng.standard_normal((N, N)) / np.sqrt(N)
    A = A0 + 0.05 * rng.standard_normal((V, T, N, N)) / np.sqrt(N)
    A[:, :, -(N // 4):] = A0[-(N // 4):]
    B = 0.3 * rng.standard_normal((V, T, N, nw))
    W = np.zeros((N, N))
    W[:3] = 0.1 * rng.standard_normal((3, N))
    p = rng.random(T)
    return LiftedLoop(A=A, B=B, W=W, Cz=rng.standard_normal((nz, N)), probabilities=p / p.sum(),
                      modes=[(t, 0) for t in range(T)], vertices=np.arange(V), h=0.01,
                      slices={}, input_names=tuple(f"w{j}" for j in range(nw)),
                      attack_states=False)


def _spd(rng, n):
    X = rng.standard_normal((n, n))
    return X @ X.T + n * np.eye(n)


def _serial_positive_part(op, P):
    out = np.zeros((op.N, op.N))
    Pr = P[np.ix_(op.rows, op.rows)]
    for p, G in op.Gs:
        out += p * G.T @ Pr @ G
    for wr, Wm in op.Wr:
        out += Wm.T @ P[np.ix_(wr, wr)] @ Wm
    return out


def _serial_matrices(fam, S):
    N = fam.N
    SU = S @ fam.U
    out = np.empty((fam.V, N + fam.nw, N + fam.nw))
    base = fam.const.copy()
    base[:N, :N] += fam.W.T @ S @ fam.W - S
    cross = []
    for t, p in enumerate(fam.p):
        Mc = fam.Mc[t]
        base += p * Mc.T @ S @ Mc
        cross.append((p, Mc.T @ SU))
    USU = fam.U.T @ SU
    for v in range(fam.V):
        Phi = base.copy()
        for t, (p, McSU) in enumerate(cross):
            Gm = fam.G[v, t]
            X = McSU @ Gm
            Phi += p * (X + X.T + Gm.T @ USU @ Gm)
        out[v] = 0.5 * (Phi + Phi.T)
    return out


def _serial_adjoint(fam, Gs):
    N = fam.N
    Gsum = Gs.sum(axis=0)
    grad = fam.W @ Gsum[:N, :N] @ fam.W.T - Gsum[:N, :N]
    for t, p in enumerate(fam.p):
        Mc = fam.Mc[t]
        grad += p * Mc @ Gsum @ Mc.T
        A1 = np.zeros((N + fam.nw, fam.U.shape[1]))
        A2 = np.zeros((fam.U.shape[1], fam.U.shape[1]))
        for v in range(fam.V):
            Gm = fam.G[v, t]
            A1 += Gs[v] @ Gm.T
            A2 += Gm @ Gs[v] @ Gm.T
        X = Mc @ A1 @ fam.U.T
        grad += p * (X + X.T + fam.U @ A2 @ fam.U.T)
    return 0.5 * (grad + grad.T)


@pytest.mark.parametrize("threads", [1, 2])
def test_positive_part_is_the_serial_sum(threads):
    loop = _loop()
    V, T, N = loop.A.shape[:3]
    As = loop.A.reshape(V * T, N, N)
    probs = np.tile(loop.probabilities, V) / V
    op = SecondMomentOperator(As, probs, (np.sqrt(loop.h) * loop.W,))
    P = _spd(np.random.default_rng(1), N)
    with parallel.using_threads(threads):
        assert np.array_equal(op.positive_part(P), _serial_positive_part(op, P))


@pytest.mark.parametrize("threads", [1, 2])
def test_search_family_is_the_serial_loop(threads):
    loop = _loop()
    rng = np.random.default_rng(2)
    fam = _ScaledFamily(loop, 3.0, _spd(rng, loop.n_states))
    S = _spd(rng, loop.n_states) / loop.n_states
    ref = _serial_matrices(fam, S)
    lam_ref, vec_ref = np.linalg.eigh(ref)
    h1 = np.maximum(lam_ref + 0.5, 0.0)
    Gs_ref = (vec_ref * (2 * h1)[:, None, :]) @ np.swapaxes(vec_ref, 1, 2)
    with parallel.using_threads(threads):
        assert np.array_equal(fam.matrices(S), ref)
        lam, vec = _eigh(ref)
        assert np.array_equal(lam, lam_ref) and np.array_equal(vec, vec_ref)
        Gs = _hinge_weights(vec, h1)
        assert np.array_equal(Gs, Gs_ref)
        assert np.array_equal(fam.adjoint(Gs), _serial_adjoint(fam, Gs_ref))


def test_search_and_proof_do_not_depend_on_the_threads():
    loop = _loop(seed=3, V=4, N=24, nw=6)
    P0 = np.eye(loop.n_states)
    runs = []
    for threads in (1, 2):
        with parallel.using_threads(threads):
            res = first_order_common_P(loop, 50.0, P0, max_eval=15)
            chk = verify_certificate(loop, _spd(np.random.default_rng(4), loop.n_states), 50.0,
                                     congruence="P", precision="extended")
        runs.append((res["S"], res["evaluations"], chk.equilibrated_relative,
                     chk.error_bound_relative, chk.verified))
    for a, b in zip(*runs):
        assert np.array_equal(a, b, equal_nan=True)


def test_threads_setting():
    with parallel.using_threads(2):
        assert parallel.threads() == 2
        with parallel.using_threads(1):
            assert parallel.threads() == 1
        assert parallel.threads() == 2
    for bad in (0, -1, 1.5, "2", [2]):
        with pytest.raises(ValueError, match="threads"):
            parallel.set_threads(bad)


def test_run_chunks_covers_the_range_and_raises():
    seen = []
    with parallel.using_threads(2):
        parallel.run_chunks(lambda lo, hi: seen.extend(range(lo, hi)), 7)
        assert sorted(seen) == list(range(7))

        def bad(lo, hi):
            if lo > 0:
                raise RuntimeError("chunk failed")

        with pytest.raises(RuntimeError, match="chunk failed"):
            parallel.run_chunks(bad, 4)

        # nested loops run serially inside a chunk (no deadlock), still covering their range
        inner = np.zeros((4, 5), dtype=int)

        def outer(lo, hi):
            for i in range(lo, hi):
                parallel.run_chunks(lambda a, b, i=i: inner[i, a:b].__iadd__(1), 5)

        parallel.run_chunks(outer, 4)
        assert np.all(inner == 1)


def test_verify_blends_does_not_depend_on_the_threads():
    import pathlib

    from qsec.certify import BlendedLoops, mismatch_grade_vertices, verify_blends
    from qsec.design.weights import LMI_GRADE_MISMATCH
    from qsec.gains import load_certificate, load_design
    from qsec.model.params import paper_setup

    stem = pathlib.Path(__file__).resolve().parents[1] / "data" / "gains" / "ours_lmi"
    setup = paper_setup()
    design = load_design(stem, setup)
    P, rho = load_certificate(stem)
    blend = BlendedLoops(setup, design)
    g, gh = mismatch_grade_vertices(LMI_GRADE_MISMATCH, blend.relevant)
    pick = np.r_[0:3, 600:603, 1290:1293]           # 9 vertices in 3 chunks of 3
    runs = []
    for threads in (1, 2):
        with parallel.using_threads(threads):
            chk = verify_blends(blend, g[pick], gh[pick], P, rho, chunk=3, precision="double")
        runs.append((chk.verified, chk.equilibrated_relative, chk.error_bound_relative))
    for a, b in zip(*runs):
        assert np.array_equal(a, b, equal_nan=True)

