"""Frozen, validated parameters of the paper's example (Section V).

Every printed value carries its equation or page in the field's docstring; every value we had
to choose is a named field whose docstring starts with ``Deviation`` and gives the printed
value (the D-numbers of REPRODUCTION.md's 'Deviations'). :func:`paper_setup` returns the
Section V :class:`Setup`; change fields with :meth:`Setup.with_changes`, e.g.
``paper_setup().with_changes(network__uplink_delay_probability=0.2)``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field, fields
from typing import ClassVar

import numpy as np

from qsec.model._checks import _as_tuple, _check_finite, _check_sign, _fail, _rows

__all__ = [
    "QuadrotorParams",
    "NetworkParams",
    "AttackParams",
    "ReferenceParams",
    "NoiseParams",
    "FuzzyParams",
    "HorizonParams",
    "InitialParams",
    "WeightParams",
    "Setup",
    "paper_setup",
    "PAPER_PREMISE_POINTS",
    "PRE_FLIGHT_HISTORIES",
    "OBSERVER_VELOCITIES",
]


@dataclass(frozen=True)
class QuadrotorParams:
    """Physical parameters of the quadrotor, eq. (1) and Section V ([36])."""

    mass: float = 2.0
    """m in kg, Section V."""
    gravity: float = 9.8
    """g in m/s^2, Section V."""
    inertia: tuple = (1.25, 1.25, 2.2)
    """(J_phi, J_theta, J_psi) in N s^2/rad, Section V (J_x = J_y = 1.25, J_z = 2.2)."""
    translational_damping: tuple = (0.01, 0.01, 0.01)
    """(d_x, d_y, d_z) in N s/m, Section V."""
    rotational_damping: tuple = (0.01, 0.01, 0.01)
    """(d_phi, d_theta, d_psi), Section V."""
    wiener_gain: float = 0.05
    """Deviation (reading, D5): sigma(X) = wiener_gain [0, x2, 0, x4, 0, x6, 0, ..., 0], one
    Wiener process; printed with 11 entries, 0.05[0 x2 0 x4 0 x6 0 0 0 0 0]^T (Section V)."""
    thrust_limits: tuple | None = field(default=None, metadata={"omit_when": None})
    """Deviation (off by default, D20): (F_min, F_max) in N clipping the thrust F_p + f_a,1
    that reaches the plant; the paper's actuators are unlimited (None). A physical choice is
    (0, 2 m g) = (0, 39.2 N) (:meth:`physical_thrust_limits`). Out of Setup.hash() while None."""
    torque_limit: float | None = field(default=None, metadata={"omit_when": None})
    """Deviation (off by default, D20): |tau_phi|, |tau_theta|, |tau_psi| <= torque_limit (N m);
    the paper's actuators are unlimited (None). Out of Setup.hash() while None."""
    euler_step: ClassVar[str] = "X + h (f(X) + g(X) (U_p + f_a) + v) + sigma(X) dW"
    """Deviation (reading, D17): the plant step of (6) as implemented, X((k+1)h) = X(kh) + h (f(X)
    + g(X) (U_p + f_a) + v) + sigma(X) dW, as in (3), (4), (11). The paper prints X(kh) +
    h f(X) + g(X) (U_p + f_a) + v + sigma(X) dW (h on f only), a misplaced bracket. A class
    constant (no other reading is implemented), so it stays out of Setup.hash()."""

    def __post_init__(self):
        o = "QuadrotorParams"
        _check_sign(o, "mass", self.mass, strict=True)
        _check_sign(o, "gravity", self.gravity)
        object.__setattr__(self, "inertia", _as_tuple(self.inertia, o, "inertia", 3))
        if min(self.inertia) <= 0:
            _fail(o, "inertia", f"moments of inertia must be > 0, got {self.inertia}")
        for name in ("translational_damping", "rotational_damping"):
            val = _as_tuple(getattr(self, name), o, name, 3)
            if min(val) < 0:
                _fail(o, name, f"damping coefficients must be >= 0, got {val}")
            object.__setattr__(self, name, val)
        _check_sign(o, "wiener_gain", self.wiener_gain, rule="must be >= 0 (a noise gain)")
        if self.thrust_limits is not None:
            lim = _as_tuple(self.thrust_limits, o, "thrust_limits", 2)
            if not lim[0] < lim[1]:
                _fail(o, "thrust_limits", f"must be (F_min, F_max) with F_min < F_max, got {lim}")
            if lim[1] <= self.mass * self.gravity:
                _fail(o, "thrust_limits", f"F_max must exceed the hover thrust m g = "
                      f"{self.mass * self.gravity:.4g} N, got {lim[1]}")
            object.__setattr__(self, "thrust_limits", lim)
        if self.torque_limit is not None:
            _check_sign(o, "torque_limit", self.torque_limit, strict=True,
                        rule="must be > 0 (or None: unlimited)")
            object.__setattr__(self, "torque_limit", float(self.torque_limit))

    def physical_thrust_limits(self, thrust_to_weight: float = 2.0) -> tuple:
        """(0, thrust_to_weight m g): the thrust range of :attr:`thrust_limits` we suggest.

        Parameters
        ----------
        thrust_to_weight : float
            F_max / (m g); 2 by default (see :attr:`thrust_limits`).

        Returns
        -------
        tuple of float
        """
        if not thrust_to_weight > 1.0:
            _fail("QuadrotorParams", "thrust_to_weight", f"must be > 1, got {thrust_to_weight}")
        return (0.0, float(thrust_to_weight * self.mass * self.gravity))


PRE_FLIGHT_HISTORIES = ("zero", "first_packet")
"""Values of :attr:`NetworkParams.pre_flight_history`."""


@dataclass(frozen=True)
class NetworkParams:
    """Bernoulli delay channels, eqs. (4)-(5), Assumption 1 and Section V."""

    downlink_delay_probability: float = 0.05
    """delta-bar: probability that the controller-to-actuator packet is delayed (Section V)."""
    uplink_delay_probability: float = 0.05
    """beta-bar: probability that the sensor-to-observer packet is delayed (Section V)."""
    downlink_delay_bounds: tuple = (0, 2)
    """Deviation (reading, D1): (d_1m, d_1M) in samples; printed d_1m = 0, d_1M = 0.02
    (Assumption 1 asks for integers; 0.02 s is 2 samples of h = 0.01 s)."""
    uplink_delay_bounds: tuple = (0, 2)
    """Deviation (reading, D1): (d_2m, d_2M) in samples; printed d_2M = 0.02, read as 2 samples."""
    pre_flight_history: str = field(default="zero", metadata={"hash_neutral_default": True})
    """Switch (default 'zero' = the paper's Assumption 2; 'first_packet' is D19): what a packet
    delayed to before the flight (tau(k) > k) delivers on both channels. 'zero': the zero
    signal; 'first_packet': the channel's first packet (tau(k) clipped to k), so plant and
    observer start from the same command. Out of Setup.hash() at its default."""

    def __post_init__(self):
        o = "NetworkParams"
        for name in ("downlink_delay_probability", "uplink_delay_probability"):
            p = getattr(self, name)
            _check_finite(o, name, p)
            if not 0.0 <= p <= 1.0:
                _fail(o, name, f"probability must lie in [0, 1], got {p}")
        for name in ("downlink_delay_bounds", "uplink_delay_bounds"):
            b = getattr(self, name)
            if (not isinstance(b, (tuple, list)) or len(b) != 2
                    or not all(isinstance(v, (int, np.integer)) or
                               (isinstance(v, (float, np.floating)) and float(v).is_integer())
                               for v in b)):
                _fail(o, name, f"must be two integers (d_m, d_M) in samples, got {b!r}")
            lo, hi = int(b[0]), int(b[1])
            if lo < 0:
                _fail(o, name, f"d_m must be >= 0, got {lo}")
            if lo > hi:
                _fail(o, name, f"d_m must be <= d_M, got d_m={lo} > d_M={hi}")
            object.__setattr__(self, name, (lo, hi))
        if self.pre_flight_history not in PRE_FLIGHT_HISTORIES:
            _fail(o, "pre_flight_history", f"must be one of {PRE_FLIGHT_HISTORIES}, "
                  f"got {self.pre_flight_history!r}")

    @property
    def max_delay(self) -> int:
        """Largest delay in samples over both channels."""
        return max(self.downlink_delay_bounds[1], self.uplink_delay_bounds[1])


@dataclass(frozen=True)
class AttackParams:
    """Attack signals of Section V and their smoothed models, eqs. (7)-(10)."""

    actuator_coefficients: tuple = (0.9, 0.06, 0.03, 0.01)
    """Deviation (reading, D2-D4): (a_0, ..., a_d) of (7)-(8); Section V prints a_1..a_4 = 0.9,
    0.06, 0.03, 0.01 (d = 3). They sum to 1 (Remark 5 (ii)) and decrease, against Remark 5
    (i)'s 'a_i >= a_(i-1)'; the printed (8) ends its first row in 0, we use a_d I as in (10)."""
    sensor_coefficients: tuple = (0.96, 0.02, 0.01, 0.01)
    """Deviation (reading, D2): (b_0, ..., b_d) of (9)-(10); printed as b_1..b_4 in Section V."""
    allow_unnormalized: bool = False
    """Allow coefficients that do not sum to 1 (Remark 5 (ii) asks for sum = 1)."""
    sensor_attack_gain: tuple = (5.0, 5.0, 5.0, 0.5, 0.5, 0.5)
    """D(X) = [5 5 5 0.5 0.5 0.5]^T of (6), Section V (f_s is scalar)."""
    thrust_attack_pulses: tuple = ((13.0, 18.0, 15.0), (30.0, 35.0, 22.5))
    """f_a,1: (t_start, t_end, value) with f_a,1 = value for t in (t_start, t_end], Section V."""
    torque_attack_std: tuple = (1e-4, 1e-4, 1e-5)
    """Deviation (reading, D16): std of f_a,2, f_a,3, f_a,4; Section V prints 10^-3 N(0, 0.01)
    and 10^-4 N(0, 0.01), and N(0, 0.01) has std 0.1."""
    sensor_attack_frequency: float = 5.0
    """f_s = A sin(5 t) + offset, Section V."""
    sensor_attack_segments: tuple = (
        (0.0, 10.0, 0.1, 0.0),
        (10.0, 20.0, 0.1, 0.07),
        (20.0, 25.0, 0.1, -0.07),
        (25.0, 30.0, 0.1, 0.0),
        (30.0, 60.0, 0.2, 0.0),
    )
    """f_s segments (t_start, t_end, amplitude, offset) on [t_start, t_end), Section V
    (the last segment [30, 60] is closed; beyond 60 s it continues)."""
    actuator_attack_enabled: bool = True
    """Switch f_a off (False) to study the loop without actuator attack."""
    sensor_attack_enabled: bool = True
    """Switch f_s off (False) to study the loop without sensor attack."""

    def __post_init__(self):
        o = "AttackParams"
        a = _as_tuple(self.actuator_coefficients, o, "actuator_coefficients")
        b = _as_tuple(self.sensor_coefficients, o, "sensor_coefficients")
        if len(a) < 1:
            _fail(o, "actuator_coefficients", "needs at least one coefficient")
        if len(a) != len(b):
            _fail(o, "sensor_coefficients",
                  f"must have as many entries as actuator_coefficients (one lag order d), "
                  f"got {len(b)} vs {len(a)}")
        if not self.allow_unnormalized:
            for name, c in (("actuator_coefficients", a), ("sensor_coefficients", b)):
                if abs(sum(c) - 1.0) > 1e-9:
                    _fail(o, name, "coefficients must sum to 1 (Remark 5 (ii)), sum is "
                          f"{sum(c):.6g}; pass allow_unnormalized=True to override")
        object.__setattr__(self, "actuator_coefficients", a)
        object.__setattr__(self, "sensor_coefficients", b)
        object.__setattr__(self, "sensor_attack_gain",
                           _as_tuple(self.sensor_attack_gain, o, "sensor_attack_gain", 6))
        std = _as_tuple(self.torque_attack_std, o, "torque_attack_std", 3)
        if min(std) < 0:
            _fail(o, "torque_attack_std", f"standard deviations must be >= 0, got {std}")
        object.__setattr__(self, "torque_attack_std", std)
        for name, width, what in (("thrust_attack_pulses", 3, "pulse"),
                                  ("sensor_attack_segments", 4, "segment")):
            rows = tuple(_as_tuple(r, o, name, width) for r in _rows(getattr(self, name), o, name))
            for r in rows:
                if r[1] < r[0]:
                    _fail(o, name, f"each {what} needs t_start <= t_end, got {r}")
            object.__setattr__(self, name, rows)
        _check_finite(o, "sensor_attack_frequency", self.sensor_attack_frequency)

    @property
    def lag(self) -> int:
        """The lag order d of the smoothed models (number of coefficients minus one)."""
        return len(self.actuator_coefficients) - 1


@dataclass(frozen=True)
class ReferenceParams:
    """Spiral reference (40), attitude references and reference model (13)."""

    radius: float = 5.0
    """x_d = 5 sin(0.3 t), y_d = 5 cos(0.3 t), eq. (40)."""
    angular_rate: float = 0.3
    """0.3 rad/s in (40)."""
    climb_rate: float = 0.5
    """z_d = 0.5 t + 1, eq. (40)."""
    initial_altitude: float = 1.0
    """z_d(0) = 1 m, eq. (40)."""
    yaw: float = math.pi / 2
    """psi_d = 0.5 pi, Section V."""
    reference_model_matrix: np.ndarray = field(default_factory=lambda: 0.05 * np.eye(12))
    """A_r = 0.05 I_12 of (13), Section V. Must be Schur stable (Remark 10)."""
    use_reference_thrust: bool = True
    """Deviation (D8): phi_d uses the reference thrust F_d = m sqrt(xdd^2 + ydd^2 + (zdd + g)^2),
    not the printed controller's F(kh) (an algebraic loop). Must stay True."""

    def __post_init__(self):
        o = "ReferenceParams"
        for name in ("radius", "angular_rate", "climb_rate", "initial_altitude", "yaw"):
            _check_finite(o, name, getattr(self, name))
        _check_sign(o, "radius", self.radius, rule="must be >= 0 (the spiral's radius in m)")
        Ar = np.array(self.reference_model_matrix, dtype=float)
        if Ar.shape != (12, 12):
            _fail(o, "reference_model_matrix", f"must be 12x12, got shape {Ar.shape}")
        if not np.all(np.isfinite(Ar)):
            _fail(o, "reference_model_matrix", "entries must be finite")
        rho = max(abs(np.linalg.eigvals(Ar)))
        if rho >= 1.0:
            _fail(o, "reference_model_matrix", "A_r must be Schur stable (all |eig| < 1, "
                  f"Remark 10), spectral radius is {rho:.4g}")
        Ar.setflags(write=False)
        object.__setattr__(self, "reference_model_matrix", Ar)
        if not self.use_reference_thrust:
            _fail(o, "use_reference_thrust", "only the reference thrust F_d is implemented (True)")


@dataclass(frozen=True)
class NoiseParams:
    """External disturbance v(kh) and measurement noise n(kh), Section V."""

    measurement_noise_std: float = 0.01
    """Deviation (D7): std of the white measurement noise n(kh) on every output; the paper
    prints 'zero mean white noise with unit variance' (std 1.0)."""
    disturbance_amplitude: float = 0.01
    """v(kh) = 0.01[0, sin, 0, sin, 0, sin, 0, 0.01 cos, 0, 0.01 cos, 0, 0.01 cos], Section V."""
    angular_disturbance_factor: float = 0.01
    """Deviation (reading, D6): the factor 0.01 on the angular-rate entries of v(kh); the paper
    prints a 13-entry v with an extra 0."""
    disturbance_frequency: float = 1.0
    """sin(kh), cos(kh): 1 rad/s, Section V."""

    def __post_init__(self):
        o = "NoiseParams"
        for name in ("measurement_noise_std", "disturbance_amplitude",
                     "angular_disturbance_factor", "disturbance_frequency"):
            _check_finite(o, name, getattr(self, name))
        _check_sign(o, "measurement_noise_std", self.measurement_noise_std)


PAPER_PREMISE_POINTS = ((0.499, 9.8), (-0.05, 0.05), (-0.015, 0.015), (-0.05, 0.05),
                        (-0.015, 0.015))
"""Operating points of (z2, phi1, phi2, theta1, theta2) as printed in Section V."""


@dataclass(frozen=True)
class FuzzyParams:
    """T-S fuzzy model, eqs. (23)-(24) and the Section V operating points."""

    z_dot_points: tuple = (-2.5, 9.8)
    """Deviation (widened box, D18): z_op,2^1, z_op,2^2. Section V prints (0.499, 9.8), below
    which half of every flight (climbing at 0.5 m/s) lies; z2 enters f only through the drag,
    so only the grades change."""
    phi_points: tuple = (-0.25, 0.25)
    """Deviation (widened box, D18): phi_op,1^1, phi_op,1^2. Section V prints (-0.05, 0.05),
    which every flight leaves at once; the shipped design's flown envelope, rounded up."""
    phi_dot_points: tuple = (-0.6, 0.6)
    """Deviation (widened box, D18): phi_op,2^1, phi_op,2^2. Section V prints (-0.015, 0.015)."""
    theta_points: tuple = (-0.25, 0.25)
    """Deviation (widened box, D18): theta_op,1^1, theta_op,1^2. Section V prints (-0.05, 0.05)."""
    theta_dot_points: tuple = (-0.6, 0.6)
    """Deviation (widened box, D18): theta_op,2^1, theta_op,2^2. Section V prints
    (-0.015, 0.015)."""
    membership: str = "linear"
    """Deviation (choice, D10): memberships are not printed. 'linear': G^2(z) = (z - z^1_op) /
    (z^2_op - z^1_op) clipped to [0, 1], G^1 = 1 - G^2."""
    linearization: str = "trim"
    """Deviation (choice, D11): 'trim' (default) A_i = d(f + g U0)/dX about the hover thrust
    U0 = [m g, 0, 0, 0], B_i = g(X_i), the controller sending U = U0 + u; 'paper' A_i = df/dX
    as (24) suggests (tilt reaches x'', y'' only through B_i)."""
    local_model_yaw: float = math.pi / 2
    """Deviation (choice, D12): the yaw of the local models (not printed; psi_d = pi/2). Yaw is
    frozen (its Jacobian column unused): a linear model cannot carry the yaw offset."""
    yaw_points: tuple | None = field(default=None, metadata={"hash_neutral_default": True})
    """Switch (default None = the paper's five premises; a pair is D21, ours): two increasing
    yaw angles (psi^1, psi^2), e.g. ``(0, pi/2)``, make psi = x[10] a sixth premise (least
    significant bit): 64 rules, each built at its own yaw point, so that the model covers the
    flight from psi(0) = 0 to psi_d = pi/2. Out of Setup.hash() at its default."""
    error_region_yaw_halfwidth: float = 0.1
    """Half-width (rad) of the yaw interval around local_model_yaw over which the fuzzy
    approximation errors of Assumption 5 are measured (our choice)."""
    error_region_velocity: float = 2.0
    """Bound on |x2|, |y2| (m/s) and on |psi2| (x 0.05, rad/s) of the sampled region for the
    measured fuzzy approximation errors (our choice)."""

    def __post_init__(self):
        o = "FuzzyParams"
        for name in ("z_dot_points", "phi_points", "phi_dot_points", "theta_points",
                     "theta_dot_points"):
            val = _as_tuple(getattr(self, name), o, name, 2)
            if not val[0] < val[1]:
                _fail(o, name, f"operating points must be increasing (z^1 < z^2), got {val}")
            object.__setattr__(self, name, val)
        if self.membership not in ("linear",):
            _fail(o, "membership", f"must be 'linear', got {self.membership!r}")
        if self.linearization not in ("trim", "paper"):
            _fail(o, "linearization", f"must be 'trim' or 'paper', got {self.linearization!r}")
        _check_finite(o, "local_model_yaw", self.local_model_yaw)
        if self.yaw_points is not None:
            val = _as_tuple(self.yaw_points, o, "yaw_points", 2)
            if not val[0] < val[1]:
                _fail(o, "yaw_points", f"must be None or increasing (psi^1 < psi^2), got {val}")
            object.__setattr__(self, "yaw_points", val)
        for name in ("error_region_yaw_halfwidth", "error_region_velocity"):
            _check_sign(o, name, getattr(self, name), strict=True,
                        rule="must be > 0 (a half-width of the sampled region)")

    @classmethod
    def printed(cls, **changes) -> "FuzzyParams":
        """The operating points exactly as Section V prints them (:data:`PAPER_PREMISE_POINTS`)."""
        names = ("z_dot_points", "phi_points", "phi_dot_points", "theta_points",
                 "theta_dot_points")
        return cls(**dict(zip(names, PAPER_PREMISE_POINTS)), **changes)

    @property
    def premise_points(self) -> tuple:
        """Operating points of the premise variables (z2, phi1, phi2, theta1, theta2), then
        psi when :attr:`yaw_points` is set."""
        points = (self.z_dot_points, self.phi_points, self.phi_dot_points,
                  self.theta_points, self.theta_dot_points)
        return points if self.yaw_points is None else points + (self.yaw_points,)


@dataclass(frozen=True)
class HorizonParams:
    """Sampling period and horizon, eq. (40) and Section V."""

    sampling_period: float = 0.01
    """h = 0.01 s, Section V (below (40))."""
    final_time: float = 60.0
    """T = 60 s, Section V (MISE definition)."""

    def __post_init__(self):
        o = "HorizonParams"
        _check_sign(o, "sampling_period", self.sampling_period, strict=True,
                    rule="h must be > 0")
        _check_finite(o, "final_time", self.final_time)
        if self.final_time < self.sampling_period:
            _fail(o, "final_time", f"must be >= h, got {self.final_time}")
        # steps = round(T / h) would silently fly another horizon (0.007 s: 59.997 s)
        ratio = self.final_time / self.sampling_period
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            name = ("sampling_period" if self.sampling_period != HorizonParams.sampling_period
                    else "final_time")
            _fail(o, name, f"T = {self.final_time:g} s is not a whole number of samples of "
                  f"h = {self.sampling_period:g} s (T/h = {ratio:.6g})")

    @property
    def steps(self) -> int:
        """Number of steps T/h (samples k = 0..steps)."""
        return int(round(self.final_time / self.sampling_period))


OBSERVER_VELOCITIES = ("printed", "reference")
"""Values of :attr:`InitialParams.observer_velocity`."""


@dataclass(frozen=True)
class InitialParams:
    """Initial states of the plant and the observer, Section V."""

    plant_state: tuple = (0.5, 1.44, 4.9, 0.025, 2.0, 0.5, 0, 0, 0, 0, 0, 0)
    """X(0): the first 12 entries of the printed X-bar(0) (16 entries), Section V."""
    observer_state: tuple = (0.5, 0, 4.9, 0, 2.0, 0, 0, 0, 0, 0, 0, 0)
    """X-hat(0) plant part: the first 12 entries of the printed X-hat(0) (17 entries)."""
    pad_attack_states_with_zero: bool = True
    """Deviation (D13): the printed X-bar(0) (16) and X-hat(0) (17) fit no dimension; attack
    states start at zero (Assumption 2), the rest is padded with zeros."""
    reference_state: str = "reference_input"
    """Deviation (choice, D14): X_r(0) is not printed. 'reference_input': X_r(0) = r(0);
    'zero': X_r(0) = 0."""
    observer_velocity: str = field(default="reference", metadata={"hash_neutral_default": True})
    """Deviation D22 (ours; the paper prints 'printed'): the velocities (x2, y2, z2) of X-hat(0).
    'printed': those of the printed X-hat(0), (0, 0, 0) m/s, while the plant starts at
    (1.44, 0.025, 0.5); 'reference' (default): those of r(0) of (40), (1.5, 0, 0.5) m/s, which
    the controller knows. The rest of X-hat(0) stays as printed. Out of Setup.hash() at its
    default."""

    def __post_init__(self):
        o = "InitialParams"
        object.__setattr__(self, "plant_state", _as_tuple(self.plant_state, o, "plant_state", 12))
        object.__setattr__(self, "observer_state",
                           _as_tuple(self.observer_state, o, "observer_state", 12))
        if not self.pad_attack_states_with_zero:
            _fail(o, "pad_attack_states_with_zero", "only zero padding is implemented (True)")
        if self.reference_state not in ("reference_input", "zero"):
            _fail(o, "reference_state",
                  f"must be 'reference_input' or 'zero', got {self.reference_state!r}")
        if self.observer_velocity not in OBSERVER_VELOCITIES:
            _fail(o, "observer_velocity", f"must be one of {OBSERVER_VELOCITIES}, "
                  f"got {self.observer_velocity!r}")


@dataclass(frozen=True)
class WeightParams:
    """H-infinity criterion (14)/(18): Q1, Q2 and the prescribed rho."""

    estimation_weights: tuple = (3e-4,) * 6 + (10e-4,) * 6
    """Diagonal of Q1 on the 12 plant states: 1e-4 diag{3 I_6, 10 I_6, ...}, Section V."""
    attack_estimation_weight: float = 6e-4
    """Deviation (D15): the printed Q1 = 1e-4 diag{3I_6, 10I_6, 6I_8} is 20x20; its last block,
    6e-4, extended to all 4(d+1) + (d+1) attack states."""
    tracking_weights: tuple = (1e-4,) * 12
    """Diagonal of Q2 on the 12 plant states: 1e-4 I_12, Section V."""
    tracking_attack_weight: float = 0.0
    """Deviation (D15): printed Q2 = 1e-4 diag{I_12, 0_8x8}; zeros on all attack states."""
    prescribed_attenuation: float = 10.0
    """rho = 10, Section V ('By solving the LMIs in Theorem 3 with ... rho = 10')."""

    def __post_init__(self):
        o = "WeightParams"
        for name in ("estimation_weights", "tracking_weights"):
            val = _as_tuple(getattr(self, name), o, name, 12)
            if min(val) < 0:
                _fail(o, name, f"weights must be >= 0 (Q >= 0), got {val}")
            object.__setattr__(self, name, val)
        for name in ("attack_estimation_weight", "tracking_attack_weight"):
            _check_finite(o, name, getattr(self, name))
            if getattr(self, name) < 0:
                _fail(o, name, "weight must be >= 0")
        if not self.prescribed_attenuation > 0:
            _fail(o, "prescribed_attenuation",
                  f"rho must be > 0, got {self.prescribed_attenuation}")

    def estimation_diagonal(self, n: int) -> np.ndarray:
        """Diagonal of Q1 extended to an n-state X-bar (12 plant states, then attack states)."""
        return _extended(self.estimation_weights, self.attack_estimation_weight, n)

    def tracking_diagonal(self, n: int = 12) -> np.ndarray:
        """Diagonal of Q2 extended to n states (zero weight on attack states as printed)."""
        return _extended(self.tracking_weights, self.tracking_attack_weight, n)


def _extended(plant_weights, attack_weight, n: int) -> np.ndarray:
    q = np.full(n, attack_weight)
    q[:12] = plant_weights
    return q


def _jsonable(obj, hashing: bool = False, nonfinite: str = "str"):
    """``obj`` in plain JSON values: the one converter of setups, design manifests and Theorem 3
    records (the stored bytes and setup hashes depend on it).

    A dataclass becomes the dict of its fields, less a field whose value is its metadata's
    ``omit_when`` (and, with ``hashing``, a ``hash_neutral_default`` field at its default);
    dict keys become str, tuples and arrays lists, numpy scalars the Python bool, int or float
    they equal, a complex number [real, imag]. A non-finite float becomes its str ('inf',
    'nan'), or None with ``nonfinite='null'`` (strict JSON). Anything else is returned as is.

    Examples
    --------
    >>> _jsonable({1: (np.float64(0.5), np.inf)}), _jsonable([np.nan], nonfinite="null")
    ({'1': [0.5, 'inf']}, [None])
    """
    if nonfinite not in ("str", "null"):
        raise ValueError(f"nonfinite: 'str' or 'null', got {nonfinite!r}")
    if dataclasses.is_dataclass(obj):
        # fields added after data was stored stay out at their "off" value (hash unchanged)
        return {f.name: _jsonable(getattr(obj, f.name), hashing, nonfinite) for f in fields(obj)
                if not (("omit_when" in f.metadata
                         and getattr(obj, f.name) == f.metadata["omit_when"])
                        or (hashing and f.metadata.get("hash_neutral_default")
                            and getattr(obj, f.name) == f.default))}
    if isinstance(obj, dict):
        return {str(k): _jsonable(v, hashing, nonfinite) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist(), hashing, nonfinite)
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v, hashing, nonfinite) for v in obj]
    # bool before int: bool is an int
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        # numpy scalars (a sweep's np.linspace values) as the Python float they equal
        value = float(obj)
        if math.isfinite(value):
            return value
        return str(value) if nonfinite == "str" else None
    if isinstance(obj, complex):
        return [_jsonable(obj.real, hashing, nonfinite), _jsonable(obj.imag, hashing, nonfinite)]
    return obj


@dataclass(frozen=True, eq=False)
class Setup:
    """The whole configuration: plant, network, attacks, reference, noise, T-S model, horizon,
    initial states and H-infinity weights."""

    quadrotor: QuadrotorParams = field(default_factory=QuadrotorParams)
    network: NetworkParams = field(default_factory=NetworkParams)
    attacks: AttackParams = field(default_factory=AttackParams)
    reference: ReferenceParams = field(default_factory=ReferenceParams)
    noise: NoiseParams = field(default_factory=NoiseParams)
    fuzzy: FuzzyParams = field(default_factory=FuzzyParams)
    horizon: HorizonParams = field(default_factory=HorizonParams)
    initial: InitialParams = field(default_factory=InitialParams)
    weights: WeightParams = field(default_factory=WeightParams)

    def __post_init__(self):
        for f in fields(self):
            cls = f.default_factory
            if not isinstance(getattr(self, f.name), cls):
                _fail("Setup", f.name, f"must be a {cls.__name__}")
        # a delay longer than the flight is no delay law of it (and would ask for gigabytes)
        steps = self.horizon.steps
        for name in ("downlink_delay_bounds", "uplink_delay_bounds"):
            d_max = getattr(self.network, name)[1]
            if d_max > steps:
                _fail("NetworkParams", name, f"d_M = {d_max} samples exceeds the horizon of "
                      f"{steps} samples (T/h); delays must lie within the flight")

    @property
    def h(self) -> float:
        """Sampling period h."""
        return self.horizon.sampling_period

    @property
    def lag(self) -> int:
        """Lag order d of the smoothed attack models."""
        return self.attacks.lag

    def to_dict(self) -> dict:
        """All parameters as plain JSON-able Python values."""
        return _jsonable(self)

    def hash(self) -> str:
        """SHA-256 of the canonical JSON of all parameters (``hash_neutral_default`` fields
        enter only off their default)."""
        text = json.dumps(_jsonable(self, hashing=True), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def with_changes(self, **changes) -> "Setup":
        """Return a copy with fields replaced; nested fields use ``group__field``.

        Examples
        --------
        >>> s = paper_setup().with_changes(network__uplink_delay_probability=0.2)
        >>> s.network.uplink_delay_probability
        0.2
        """
        groups: dict[str, dict] = {}
        top: dict = {}
        known = {f.name for f in fields(self)}
        for key, value in changes.items():
            if "__" in key:
                group, name = key.split("__", 1)
                if group not in known:
                    raise ValueError(f"Setup.{group}: no such parameter group")
                groups.setdefault(group, {})[name] = value
            elif key in known:
                top[key] = value
            else:
                raise ValueError(f"Setup.{key}: no such parameter group; name a field as "
                                 "group__field, e.g. quadrotor__mass")
        for group, vals in groups.items():
            sub = getattr(self, group)
            unknown = [n for n in vals if n not in {f.name for f in fields(sub)}]
            if unknown:
                raise ValueError(f"{type(sub).__name__}.{unknown[0]}: no such parameter")
            top[group] = dataclasses.replace(sub, **vals)
        return dataclasses.replace(self, **top)


def paper_setup() -> Setup:
    """The configuration of the paper's Section V, with our documented readings.

    Returns
    -------
    Setup
        Printed values where the paper gives them; named deviations elsewhere
        (see REPRODUCTION.md, 'Deviations').

    Examples
    --------
    >>> setup = paper_setup()
    >>> setup.h, setup.lag, setup.horizon.steps
    (0.01, 3, 6000)
    """
    return Setup()
