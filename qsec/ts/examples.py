"""Textbook T-S systems for anchors, tests and the toolbox notebook.

* :func:`tanaka_wang_two_rule`: Tanaka & Wang, *Fuzzy Control Systems Design and Analysis*
  (2001), ch. 3, pp. 58-60, continuous time, as published in CVX form in github.com/S4JJ4D/MATLAB
  (``.Misc/LMI/Stable_Fuzzy_Controller_Design_CFS.m``, p. 58, and
  ``.Misc/LMI/Fuzzy_Controller_Design_Using_Relaxed_Stability_Conditions_CFS.m``, p. 60),
  a = 2.5, b = 25.
* :func:`kim_lee_three_rule`: the three-rule example attributed to Kim & Lee (IEEE TFS 8(5),
  2000); the matrices are those ``tests/test_ts_statefbk.py`` states, not checked against the
  paper (the search: ``docs/notes/ts.md``).
* :func:`feasibility_map`: which relaxations of :func:`~qsec.ts.statefbk.pdc_stabilizing_gains`
  are feasible over an (a, b) grid.
* :func:`pendulum`, :func:`pendulum_ts`, :func:`pdc_controller`, :func:`fly`: an inverted
  pendulum, its exact two-rule sector model, the PDC law and the closed-loop flight.
* :func:`seeded_five_state`: a seeded discrete 5-state, 2-input, 2-output, 4-rule system.
"""

from __future__ import annotations

import control
import numpy as np

from ._lmi import LmiError
from .model import TSModel
from .statefbk import RELAXATIONS, pdc_stabilizing_gains

__all__ = ["tanaka_wang_two_rule", "kim_lee_three_rule", "feasibility_map", "pendulum",
           "pendulum_ts", "pdc_controller", "fly", "seeded_five_state"]

PENDULUM_BOUND = np.deg2rad(88.0)
"""|theta| covered by :func:`pendulum_ts`: above the 80 degrees the flights start from."""


def _polytopic(A, B):
    n, m = np.shape(B[0])
    return TSModel([control.ss(Ai, Bi, np.eye(n), np.zeros((n, m))) for Ai, Bi in zip(A, B)])


def tanaka_wang_two_rule(a: float = 2.5, b: float = 25.0) -> TSModel:
    """Tanaka & Wang's two-rule example (module doc).

    A1 = [2 -10; 1 0], A2 = [a -10; 1 0], B1 = [1; 0], B2 = [b; 0]; continuous, C = I, polytopic.

    Examples
    --------
    >>> m = tanaka_wang_two_rule()
    >>> m.A[1].tolist(), m.B[1].ravel().tolist()
    ([[2.5, -10.0], [1.0, 0.0]], [25.0, 0.0])
    """
    return _polytopic([[[2.0, -10.0], [1.0, 0.0]], [[a, -10.0], [1.0, 0.0]]],
                      [[[1.0], [0.0]], [[b], [0.0]]])


def kim_lee_three_rule(a: float = 0.0, b: float = 0.0) -> TSModel:
    """The three-rule example attributed to Kim & Lee (2000) (matrices unverified, module doc).

    A1 = [1.59 -7.29; 0.01 0], A2 = [0.02 -4.64; 0.35 0.21], A3 = [-a -4.33; 0 0.05],
    B1 = [1; 0], B2 = [8; 0], B3 = [6 - b; -1]; continuous time, C = I, polytopic.

    Examples
    --------
    >>> kim_lee_three_rule(1.0, 2.0).B[2].ravel().tolist()
    [4.0, -1.0]
    """
    return _polytopic([[[1.59, -7.29], [0.01, 0.0]], [[0.02, -4.64], [0.35, 0.21]],
                       [[-a, -4.33], [0.0, 0.05]]],
                      [[[1.0], [0.0]], [[8.0], [0.0]], [[6.0 - b], [-1.0]]])


def feasibility_map(family, a_values, b_values, relaxations=("tanaka-wang", "tuan")) -> dict:
    """Feasibility of :func:`~qsec.ts.statefbk.pdc_stabilizing_gains` over an (a, b) grid.

    Parameters
    ----------
    family : callable
        ``family(a, b) -> TSModel``, e.g. :func:`kim_lee_three_rule`.
    a_values, b_values : array_like
        The grid (rows a, columns b).
    relaxations : sequence of str
        Names in :data:`~qsec.ts.statefbk.RELAXATIONS`.

    Returns
    -------
    dict
        ``{relaxation: bool array (len(a), len(b))}``: True where the LMI passed its re-check,
        False where Clarabel proved it infeasible.

    Raises
    ------
    ValueError
        An unknown relaxation or an empty grid.
    LmiError
        A solve neither accepted nor proven infeasible (no verdict is guessed).

    Examples
    --------
    >>> fmap = feasibility_map(tanaka_wang_two_rule, [2.5], [0.0, 25.0], ["tanaka-wang"])
    >>> fmap["tanaka-wang"].tolist()            # b = 0: rule 2 is unstable and uncontrollable
    [[False, True]]
    """
    a_values = np.atleast_1d(np.asarray(a_values, dtype=float))
    b_values = np.atleast_1d(np.asarray(b_values, dtype=float))
    if a_values.size == 0 or b_values.size == 0:
        raise ValueError("a_values, b_values: at least one value each")
    bad = [r for r in relaxations if r not in RELAXATIONS]
    if bad or not relaxations:
        raise ValueError(f"relaxations: names in {RELAXATIONS}, got {list(relaxations)}")
    out = {r: np.zeros((a_values.size, b_values.size), dtype=bool) for r in relaxations}
    for i, a in enumerate(a_values):
        for j, b in enumerate(b_values):
            model = family(float(a), float(b))
            for r in relaxations:
                try:
                    pdc_stabilizing_gains(model, relaxation=r)
                    out[r][i, j] = True
                except LmiError as err:
                    if err.info is None or err.info.status != "infeasible":
                        raise
    return out


def pendulum(g_over_l: float = 9.8, damping: float = 0.1, gain: float = 1.0
             ) -> control.NonlinearIOSystem:
    """Inverted pendulum theta'' = g/l sin(theta) - damping theta' + gain u; outputs both states.

    Examples
    --------
    >>> sys = pendulum()
    >>> [round(float(v), 4) for v in sys.dynamics(0.0, [np.pi / 2, 0.0], [0.0])]
    [0.0, 9.8]
    """
    def update(t, x, u, params):
        return [x[1], g_over_l * np.sin(x[0]) - damping * x[1] + gain * u[0]]

    return control.nlsys(update, lambda t, x, u, params: np.asarray(x, dtype=float),
                         states=["theta", "omega"], inputs=["u"], outputs=["theta", "omega"],
                         name="pendulum")


def pendulum_ts(g_over_l: float = 9.8, damping: float = 0.1, gain: float = 1.0,
                bound: float = PENDULUM_BOUND) -> TSModel:
    """Exact two-rule sector model of :func:`pendulum` on |theta| <= bound (premise 'theta').

    sin(theta) = s theta, s = sin(theta)/theta in [sin(bound)/bound, 1].

    Examples
    --------
    >>> m = pendulum_ts()
    >>> x = np.array([1.2, -0.3])
    >>> f = m.blend([x[0]]).A @ x
    >>> bool(np.allclose(f, pendulum().dynamics(0.0, x, [0.0])))
    True
    """
    if not 0 < bound < np.pi:
        raise ValueError(f"bound: must be in (0, pi), got {bound}")
    return TSModel.from_sector(lambda s: [[0.0, 1.0], [g_over_l * s[0], -damping]],
                               lambda s: [[0.0], [gain]], np.eye(2), np.zeros((2, 1)),
                               [(np.sin(bound) / bound, 1.0)], ["theta"],
                               [lambda z: np.sinc(z[0] / np.pi)])


def pdc_controller(model: TSModel, K, premise=None, name: str = "pdc"
                   ) -> control.NonlinearIOSystem:
    """The PDC law u = -sum_j h_j(z) K_j x as a static ``control.NonlinearIOSystem``.

    Parameters
    ----------
    model : TSModel
        Its :meth:`~TSModel.weights` give h_j(z).
    K : array_like (r, m, n) or (1, m, n)
        Gains, python-control's sign.
    premise : callable, optional
        ``premise(x) -> z``; default the first state (``x[:1]``).
    name : str

    Examples
    --------
    >>> m = pendulum_ts()
    >>> ctrl = pdc_controller(m, [[[20.0, 5.0]], [[10.0, 5.0]]])
    >>> float(ctrl.output(0.0, [], [0.0, 1.0])[0])
    -5.0
    """
    K = np.asarray(K, dtype=float)
    if K.ndim != 3 or K.shape[0] not in (1, model.n_rules) or K.shape[1:] != (
            model.n_inputs, model.n_states) or not np.all(np.isfinite(K)):
        raise ValueError(f"K: finite, shape ({model.n_rules} or 1, {model.n_inputs}, "
                         f"{model.n_states}), got {K.shape}")
    premise = (lambda x: x[:1]) if premise is None else premise

    def output(t, x, u, params):
        h = model.weights(premise(u)) if K.shape[0] > 1 else np.ones(1)
        return -np.tensordot(h, K, axes=1) @ u

    return control.nlsys(None, output, inputs=model.n_states, outputs=model.n_inputs,
                         name=name)


def fly(plant: control.NonlinearIOSystem, controller: control.NonlinearIOSystem, x0, T
        ) -> control.TimeResponseData:
    """Closed-loop flight of ``plant`` under a static state-feedback ``controller`` from x0 on T.

    Joins plant output k to controller input k and back (``control.interconnect``); solve_ivp
    rtol 1e-9, atol 1e-12. Returns the ``TimeResponseData`` (``states``: the plant's).

    Examples
    --------
    >>> m = pendulum_ts()
    >>> resp = fly(pendulum(), pdc_controller(m, [[[20.0, 5.0]], [[20.0, 5.0]]]), [0.5, 0.0],
    ...            np.linspace(0, 5, 6))
    >>> bool(abs(resp.states[0, -1]) < abs(resp.states[0, 0]))
    True
    """
    if controller.ninputs != plant.noutputs or controller.noutputs != plant.ninputs:
        raise ValueError("controller: needs the plant's outputs (its state) as inputs and "
                         "the plant's inputs as outputs")
    connections = ([[(controller.name, k), (plant.name, k)] for k in range(plant.noutputs)]
                   + [[(plant.name, k), (controller.name, k)] for k in range(plant.ninputs)])
    loop = control.interconnect([plant, controller], connections=connections, inplist=[],
                                outlist=[(plant.name, k) for k in range(plant.noutputs)],
                                name="closed loop")
    return control.input_output_response(loop, np.asarray(T, dtype=float), 0, X0=x0,
                                         solve_ivp_kwargs={"rtol": 1e-9, "atol": 1e-12})


def seeded_five_state(seed: int = 2026, dt: float = 0.1, spread: float = 0.05) -> TSModel:
    """A seeded discrete T-S system: 5 states, 2 inputs, 2 outputs, 4 rules, one output matrix.

    Rules A0 + spread E_i, B0 + spread F_i around an unstable A0 (spectral radius 1.02), all from
    ``numpy.random.default_rng(seed)``; C common, D = 0; premises 'z0', 'z1' in [-1, 1] with
    grades [(1 - z)/2, (1 + z)/2].

    Examples
    --------
    >>> m = seeded_five_state()
    >>> m.n_states, m.n_inputs, m.n_outputs, m.n_rules, m.dt
    (5, 2, 2, 4, 0.1)
    """
    rng = np.random.default_rng(seed)
    n, m, p, r = 5, 2, 2, 4
    A0 = rng.standard_normal((n, n))
    A0 *= 1.02 / max(abs(np.linalg.eigvals(A0)))
    B0, C = rng.standard_normal((n, m)), rng.standard_normal((p, n))
    local = [control.ss(A0 + spread * rng.standard_normal((n, n)),
                        B0 + spread * rng.standard_normal((n, m)), C, np.zeros((p, m)), dt)
             for _ in range(r)]

    def grades(z):
        z = np.asarray(z, dtype=float)
        return np.column_stack([(1 - z) / 2, (1 + z) / 2])

    return TSModel(local, ["z0", "z1"], grades)
