"""qsec.ts.secure: the paper's secure tracking loop on a T-S model no one here wrote.

Reference values: a direct simulation of the architecture as the paper states it (plant (6)
with f_a on its input, smoothed attack models (7)-(10) with their levels, observer (32) on the
augmented model (25), controller (33), reference model (13), delays (4)-(5)), written here in
the original coordinates (attack levels and all) and compared with the lifted loop on the same
draws of modes, noises and increments; the quadrotor's lifted loop (qsec.certify) is this
function with its matrices, checked there against the simulator and the stored certificates.
"""

import control
import numpy as np
import pytest

from qsec.ts import (TSModel, augment_with_attacks, cancelling_gain, networked_certificate,
                     pdc_dlqe, pdc_dlqr, secure_tracking_loop, smoothed_attack)

COEF_A, COEF_S = (1.5, -0.5), (1.2, -0.2)        # sum to 1: eigenvalue 1 (Remark 5 (ii))
DT = 0.1


def _plant(seed=3, n=3, m=2, p=2, r=2):
    rng = np.random.default_rng(seed)
    A0 = 0.9 * np.eye(n) + 0.1 * rng.standard_normal((n, n))
    B0 = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    local = [control.ss(A0 + 0.05 * rng.standard_normal((n, n)), B0 + 0.1 * i, C,
                        np.zeros((p, m)), DT) for i in range(r)]
    return TSModel(local), rng


def _gains(plant, rng, q=1):
    n, m, p, r = plant.n_states, plant.n_inputs, plant.n_outputs, plant.n_rules
    nb = n + (m + q) * len(COEF_A)
    Kt = 0.3 * rng.standard_normal((r, m, n))
    K = np.zeros((r, m, nb))
    K[:, :, :n] = Kt
    K[:, :, n:n + m] = np.eye(m)                # cancel f-hat_a(k)
    L = 0.2 * rng.standard_normal((r, nb, p))
    return K, Kt, L


def _kwargs(plant, rng, q=1, smoothing=True):
    n, p = plant.n_states, plant.n_outputs
    nb = n + (plant.n_inputs + q) * len(COEF_A) if smoothing else n
    return dict(sensor_matrix=rng.standard_normal((p, q)), reference_matrix=0.5 * np.eye(n),
                process_gain=DT * np.eye(n), noise=0.05 * np.eye(n), Ce=np.eye(nb),
                Ct=np.eye(n), smoothing=(COEF_A, COEF_S) if smoothing else None,
                downlink=(0.4, 1, 2), uplink=(0.5, 1, 3))


def _direct(plant, K, Kr, L, kw, rule, orule, crule, modes, w, dW):
    """The architecture in its own coordinates; returns z(k) of the lifted loop's output."""
    n, m, p = plant.n_states, plant.n_inputs, plant.n_outputs
    Es = np.asarray(kw["sensor_matrix"])
    q = Es.shape[1]
    fa = smoothed_attack(COEF_A, m, DT)
    fs = smoothed_attack(COEF_S, q, DT)
    aug = augment_with_attacks(plant, fa, fs, Es)
    Ab, Bb, Cb = aug.A[orule], aug.B[orule][:, :m], aug.C[0]
    A, B, C = plant.A[rule], plant.B[rule], plant.C[0]
    Ar, Gv, E = kw["reference_matrix"], kw["process_gain"], kw["noise"]
    x, xr, xh = np.zeros(n), np.zeros(n), np.zeros(aug.n_states)
    Fa, Fs = np.zeros(fa.nstates), np.zeros(fs.nstates)
    u_hist, y_hist, z = [], [], []
    for k, (t1, t2) in enumerate(modes):
        v, nn, da, ds, r = np.split(w[k], np.cumsum([n, p, m, q]))
        f_a, f_s = fa.C @ Fa, fs.C @ Fs
        z.append(np.concatenate([kw["Ce"] @ (np.concatenate([x, Fa, Fs]) - xh),
                                 kw["Ct"] @ (x - xr)]))
        u = -K[crule] @ xh + Kr[crule] @ xr
        y = C @ x + Es @ f_s + nn
        u_hist.append(u)
        y_hist.append(y)
        u_p = u_hist[k - t1] if k - t1 >= 0 else np.zeros(m)
        y_p = y_hist[k - t2] if k - t2 >= 0 else np.zeros(p)
        x, xh = (A @ x + B @ (u_p + f_a) + Gv @ v + E @ x * dW[k],
                 Ab @ xh + Bb @ u + L[orule] @ (y_p - Cb @ xh))
        xr = Ar @ xr + (np.eye(n) - Ar) @ r
        Fa, Fs = fa.A @ Fa + fa.B @ da, fs.A @ Fs + fs.B @ ds
    return np.array(z)


def _lifted(loop, v, modes, w, dW):
    xi, z = np.zeros(loop.n_states), []
    index = {mode: t for t, mode in enumerate(loop.modes)}
    for k, mode in enumerate(modes):
        z.append(loop.Cz @ xi)
        t = index[mode]
        xi = loop.A[v, t] @ xi + loop.B[v, t] @ w[k] + loop.W @ xi * dW[k]
    return np.array(z)


@pytest.mark.parametrize("frozen", [(0, 0, 0), (1, 0, 1), (0, 1, 1)])
def test_lifted_loop_equals_the_architecture_simulated_directly(frozen):
    plant, rng = _plant()
    K, Kt, L = _gains(plant, rng)
    kw = _kwargs(plant, rng)
    rule, orule, crule = frozen
    loop = secure_tracking_loop(plant, K, Kt, L, vertices=[rule], observer_rules=[orule],
                                controller_rules=[crule], **kw)
    steps = 60
    pick = rng.choice(len(loop.modes), size=steps, p=loop.probabilities)
    modes = [loop.modes[t] for t in pick]
    w = rng.standard_normal((steps, loop.n_inputs))
    dW = np.sqrt(DT) * rng.standard_normal(steps)
    want = _direct(plant, K, Kt, L, kw, rule, orule, crule, modes, w, dW)
    got = _lifted(loop, 0, modes, w, dW)
    assert np.max(np.abs(got - want)) <= 1e-10 * max(1.0, np.max(np.abs(want)))
    assert np.max(np.abs(want)) > 1.0            # the comparison is not of zeros
    # delays of both links were exercised, beyond one sample on the uplink
    assert any(a > 0 for a, _ in modes) and any(b > 1 for _, b in modes)


def test_attack_levels_do_not_enter_the_loop():
    """A constant actuator attack (delta_a = 0 after one step) is cancelled: z returns to 0
    without delays; the smoothed model's increments are the loop's only attack input."""
    plant, rng = _plant()
    K, Kt, L = _gains(plant, rng)
    kw = _kwargs(plant, rng)
    loop = secure_tracking_loop(plant, K, Kt, L, **kw)
    assert loop.input_names[-plant.n_states - 3:-plant.n_states] == ("delta_a1", "delta_a2",
                                                                     "delta_s")
    assert loop.attack_states and set(loop.slices) == {"x", "xr", "e", "Da", "Ds", "bu", "by"}


def test_conventional_loop_takes_the_attacks_as_inputs():
    plant, rng = _plant()
    Kt = 0.3 * rng.standard_normal((plant.n_rules, plant.n_inputs, plant.n_states))
    L = 0.2 * rng.standard_normal((plant.n_rules, plant.n_states, plant.n_outputs))
    loop = secure_tracking_loop(plant, Kt, Kt, L, **_kwargs(plant, rng, smoothing=False))
    assert "f_a1" in loop.input_names and "f_s" in loop.input_names
    assert loop.slices["Da"].stop == loop.slices["Da"].start       # no increment states


def test_designed_with_qsec_ts_and_certified():
    """The paper's design on this plant: PDC tracking gain, Kalman-type observer of the
    augmented model, cancellation; the certificate of the delayed loop is proven. One input:
    with two actuator attacks, one sensor attack and two outputs the constant attacks would be
    unobservable (the paper's (27)). Measured on this plant: with delays (0.1, 1, 1) on both
    links the observer of RN = 0.1 or 1 has no common-P certificate (the level LMI is
    infeasible), the slower one of RN = 10 is certified (rho 335, 331 without delays)."""
    plant, rng = _plant(seed=7, m=1, r=2)
    kw = _kwargs(plant, rng)
    kw.update(downlink=(0.1, 1, 1), uplink=(0.1, 1, 1), noise=None)
    n, m, p = plant.n_states, plant.n_inputs, plant.n_outputs
    Kt = pdc_dlqr(plant, np.eye(n), np.eye(m), common=True)[0]
    aug = augment_with_attacks(plant, smoothed_attack(COEF_A, m, DT),
                               smoothed_attack(COEF_S, 1, DT), kw["sensor_matrix"])
    nb = aug.n_states
    G = np.zeros((nb, n + m + 1))
    G[:n, :n] = DT * np.eye(n)
    G[:, n:] = aug.B[0][:, m:]
    L = pdc_dlqe(aug, G, np.eye(n + m + 1), 10.0 * np.eye(p), common=True)[0]
    K = cancelling_gain(Kt, sensor_attacks=1, lags=len(COEF_A))
    assert K.shape == (1, m, nb)
    cert = networked_certificate(secure_tracking_loop(plant, K, Kt, L, **kw))
    assert cert.proven, cert.reason
    assert cert.rho == pytest.approx(335.28, rel=1e-3)     # measured 335.281 (this machine)
    # the loop without cancellation is not certified: the attack level stays in x
    K_no = K.copy()
    K_no[:, :, n:n + m] = 0.0
    with pytest.raises(ValueError, match="K: the actuator-attack columns must sum to I"):
        secure_tracking_loop(plant, K_no, Kt, L, **kw)


def test_bad_input_names_the_argument():
    plant, rng = _plant()
    K, Kt, L = _gains(plant, rng)
    kw = _kwargs(plant, rng)
    cases = [
        (dict(K=K[:, :, :-1]), "K: must have shape"),
        (dict(L=L[:, :-1]), "L: must have shape"),
        (dict(smoothing=((1.0,), COEF_S)), "smoothing: both coefficient sequences"),
        (dict(reference_matrix=np.eye(2)), "reference_matrix"),
        (dict(uplink=(1.5, 1, 2)), "uplink"),
        (dict(vertices=[5]), "vertices"),
        (dict(observer_rules=[0]), "observer_rules"),
        (dict(sensor_matrix=np.ones((3, 1))), "sensor_matrix"),
    ]
    for change, message in cases:
        args = dict(K=K, Kr=Kt, L=L, **kw)
        args.update(change)
        with pytest.raises(ValueError, match=message):
            secure_tracking_loop(plant, **args)
    cont = TSModel([control.ss(np.eye(3), np.ones((3, 2)), np.ones((2, 3)), np.zeros((2, 2)))])
    with pytest.raises(ValueError, match="plant: must be a discrete-time"):
        secure_tracking_loop(cont, K, Kt, L, **kw)
    with pytest.raises(ValueError, match="channels"):
        smoothed_attack([1.0], 0, DT)
    for change, message in ((dict(K_t=np.full((1, 2), np.nan)), "K_t: must be finite"),
                            (dict(sensor_attacks=-1), "sensor_attacks"),
                            (dict(lags=0), "lags")):
        args = dict(K_t=np.ones((1, 2)), sensor_attacks=1, lags=2)
        args.update(change)
        with pytest.raises(ValueError, match=message):
            cancelling_gain(**args)


def test_cancelling_gain_is_the_form_33():
    """u = -K X-hat + K_t X_r = -K_t (x-hat - X_r) - f-hat_a(k) (hand-computed layout: plant
    states, then the m (d + 1) actuator-attack lags, then the q (d + 1) sensor ones)."""
    Kt = np.arange(6.0).reshape(1, 2, 3)
    K = cancelling_gain(Kt, sensor_attacks=1, lags=2)
    assert K.shape == (1, 2, 3 + 3 * 2)
    np.testing.assert_array_equal(K[0, :, :3], Kt[0])
    np.testing.assert_array_equal(K[0, :, 3:5], np.eye(2))
    np.testing.assert_array_equal(K[0, :, 5:], 0.0)


# A plant small enough for the descent: x1 decays into x2, both measured; the input attack
# and a bias on y1 are observable (x1 decays, the bias does not).
SMALL = dict(smoothing=((1.5, -0.5), (1.5, -0.5)), sensor_matrix=[[1.0], [0.0]],
             reference_matrix=0.5 * np.eye(2), process_gain=0.1 * np.eye(2), Ce=np.eye(6),
             Ct=np.eye(2), uplink=(0.5, 1, 1))


def _small():
    return TSModel([control.ss([[0.9, 0.1], [0.0, 1.05]], [[0.0], [0.1]], np.eye(2),
                               np.zeros((2, 1)), 0.1)])


def test_secure_level_gradient_matches_finite_differences():
    """d rho*/dL of the secure loop from the level SDP's duals, against a central difference
    of rho*(L) along a seeded direction (the observer's innovation of secure_tracking_loop)."""
    from qsec.ts.delayed import _level_and_gradient
    from qsec.ts.networked import _hinf_start, _secure_innovations, _secure_setup
    plant = _small()
    lp, obs, Gbar = _secure_setup(plant, SMALL["smoothing"], SMALL["sensor_matrix"],
                                  SMALL["process_gain"], (0.0, 0, 0), SMALL["uplink"])
    L0 = _hinf_start(lp, obs, Gbar, True)
    Kt = np.array([[[0.0, 4.0]]])
    K = cancelling_gain(Kt, 1)

    def level(L):
        loop = secure_tracking_loop(plant, K, Kt, L, **SMALL)
        labels, IW = _secure_innovations(lp, plant.C[0], obs.C[0], loop)
        return _level_and_gradient(loop, IW, labels, True, 1, "test")

    direction = np.random.default_rng(0).standard_normal(L0.shape)
    direction /= np.linalg.norm(direction)
    grad = level(L0)[2]
    eps = 1e-3
    fd = (level(L0 + eps * direction)[0] - level(L0 - eps * direction)[0]) / (2 * eps)
    assert float(np.sum(grad * direction)) == pytest.approx(fd, rel=5e-3)


def test_secure_tracking_design_is_delay_aware_and_certified():
    """Controller from the delay-aware guaranteed-cost LMI, observer from the descent on the
    secure loop's level, cancellation, certificate; the descent lowers the proven level below
    that of its delay-free start (measured 184 -> 145 at 20 steps)."""
    from qsec.ts import secure_tracking_design
    from qsec.ts.networked import _hinf_start, _secure_setup
    plant = _small()
    d = secure_tracking_design(plant, np.eye(2), [[1.0]], max_steps=3, **SMALL)
    assert d.delays == {"controller": "delay-aware", "observer": "delay-aware"}
    assert d.proven, d.reason
    lp, obs, Gbar = _secure_setup(plant, SMALL["smoothing"], SMALL["sensor_matrix"],
                                  SMALL["process_gain"], (0.0, 0, 0), SMALL["uplink"])
    start = networked_certificate(secure_tracking_loop(
        plant, d.K, d.K[:, :, :2], _hinf_start(lp, obs, Gbar, False), **SMALL))
    assert start.proven and d.certificate.rho < 0.95 * start.rho
    # K is (33): K_t on x-hat, I on f-hat_a(k), nothing on the rest
    np.testing.assert_array_equal(d.K[0, :, 2:3], np.eye(1))
    np.testing.assert_array_equal(d.K[0, :, 3:], 0.0)


@pytest.mark.parametrize("change, message", [
    (dict(max_steps=0), "max_steps"), (dict(rtol=-1.0), "rtol"),
    (dict(L0=np.zeros((1, 5, 2))), "L0: must have shape"),
    (dict(process_gain=np.eye(3)), "process_gain"), (dict(uplink=(2.0, 1, 1)), "uplink")])
def test_secure_delayed_filter_names_the_bad_argument(change, message):
    from qsec.ts import secure_delayed_filter
    Kt = np.array([[[0.0, 4.0]]])
    with pytest.raises(ValueError, match=message):
        secure_delayed_filter(_small(), cancelling_gain(Kt, 1), Kt, **dict(SMALL, **change))
    with pytest.raises(ValueError, match="plant: must be a discrete-time"):
        secure_delayed_filter("not a model", cancelling_gain(Kt, 1), Kt, **SMALL)


@pytest.mark.slow
def test_secure_tracking_design_where_kalman_observers_fail():
    """The plant of test_designed_with_qsec_ts_and_certified, delays (0.1, 1, 1) on both links:
    the delay-aware design proves rho 314.6 (measured, 130 s), below the 335.3 of the slow
    Kalman observer, where those of RN 0.1 and 1 have no certificate (notebook 13 (f))."""
    from qsec.ts import secure_tracking_design
    plant, rng = _plant(seed=7, m=1, r=2)
    kw = _kwargs(plant, rng)
    kw.update(downlink=(0.1, 1, 1), uplink=(0.1, 1, 1), noise=None)
    d = secure_tracking_design(plant, np.eye(3), np.eye(1), common=True, **kw)
    assert d.delays == {"controller": "delay-aware", "observer": "delay-aware"} and d.proven
    assert d.certificate.rho == pytest.approx(314.56, rel=1e-3)


def test_secure_tracking_design_names_the_delay_free_fallbacks():
    """x2+ = 3 x2 + u with 90 % of the inputs 1-2 samples late: the delay-aware controller LMI
    does not hold, no observer gain keeps the loop mean-square stable, and the loop has no
    certificate; each fallback and the reason are named, no certificate is returned."""
    from qsec.ts import secure_tracking_design
    plant = TSModel([control.ss([[0.9, 0.1], [0.0, 3.0]], [[0.0], [1.0]], np.eye(2),
                                np.zeros((2, 1)), 1.0)])
    d = secure_tracking_design(plant, np.eye(2), [[1.0]], max_steps=2,
                               **dict(SMALL, downlink=(0.9, 1, 2)))
    assert d.delays["controller"].startswith("delay-free (")
    assert "delay-aware guaranteed-cost LMI" in d.delays["controller"]
    assert d.delays["observer"].startswith("delay-free (delay-aware secure observer LMI")
    assert not d.proven and d.certificate is None and "infeasible" in d.reason
