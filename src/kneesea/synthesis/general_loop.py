"""The sampled torque loop for any controller of contract 1: inputs [τ_d, τ_f, θ_l, θ_ww].

:mod:`kneesea.synthesis.loop` is the error-form loop (K acts on e = τ_d − τ_f only). A
controller that also reads the two encoders — a disturbance observer on the raw deflection, a
cascade with load-velocity feed-forward — is analysed here, on the same blocks:

* eq. (12)'s actuator with the drive's PI velocity loop, as the continuous state
  x = [θ_ww, ω_ww, q, θ_l] (worm-wheel angle and velocity, velocity-loop integral
  q = ∫(ω_m^d − N ω_ww) dt, load angle), inputs the drive's set-point ω_m^d (rad/s) and the
  load velocity v_l (rad/s), discretised with a zero-order hold (the drive holds its set-point;
  the load velocity is held over a period — exact for a locked output, an approximation of
  order (ωT)² for a moving one);
* the PC → drive delay z^(−d) and the drive's velocity-unit gain g;
* the Butterworth on the measured torque τ = k_s(θ_ww − θ_l);
* the controller K(z), 4 inputs, 1 output, as a :class:`~kneesea.control.lti.DiscreteStateSpace`.

With the output locked (v_l = 0) and an error-form controller this is the loop of
:func:`~kneesea.synthesis.analysis.analyse_sampled_controller` (a test checks the two agree).
The loop is broken at the one actuation point, the controller's output, for the margins:
L(z) = −u_K/u_in. Stability, margins and bandwidth are assembled by the same code as for the
error-form loop.

The port impedance Z(jω) = −τ_l/(jω θ_l) (N m s/rad) is what the wearer feels: with the
impedance law τ_d = −k_v θ_l (rendered stiffness k_v, no rendered damping), Z = Z_0 + k_v X,
Z_0 the impedance at τ_d = 0 and X = −(τ_l/τ_d)/(jω). The port is passive when
Re Z ≥ 0 up to the Nyquist frequency (:func:`port_impedance` says how the sampled part enters);
Re Z is affine in k_v, so the largest passive k_v (the Z-width) is a minimum over frequency in
closed form (:func:`z_width`).

Examples
--------
>>> from kneesea.model.params import paper_control_loop, table3
>>> from kneesea.synthesis.general_loop import actuator_model
>>> act = actuator_model(table3(3), paper_control_loop())
>>> act.plant.a.shape, act.plant.b.shape, act.plant.c.shape
((4, 4), (4, 2), (3, 4))
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from kneesea.control.filters import butterworth_lowpass
from kneesea.control.lti import DiscreteStateSpace
from kneesea.control.torque_loop import error_form
from kneesea.model.params import ControlLoopParams, SEALinearParams
from kneesea.synthesis.analysis import LoopAnalysis, _assemble
from kneesea.units import VelocityUnitReading

__all__ = [
    "ActuatorModel",
    "ClosedLoopMatrices",
    "PortImpedance",
    "actuator_model",
    "analyse_general",
    "closed_loop",
    "error_form",
    "is_stable",
    "port_impedance",
    "z_width",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

# controller inputs (contract 1)
IN_TAU_D, IN_TAU_F, IN_THETA_L, IN_THETA_WW = 0, 1, 2, 3
N_CONTROLLER_INPUTS = 4
_X_THETA_L = 3
"""Index of θ_l in the plant's (and the interconnection's) state."""
# plant outputs
Y_TAU, Y_THETA_WW, Y_THETA_L = 0, 1, 2


@dataclass(frozen=True, eq=False)
class ActuatorModel:
    """Everything of the sampled loop except the controller.

    Attributes
    ----------
    params, loop
        Eq. (14)'s parameters and the PC loop.
    drive_gain
        g, the drive's velocity-unit gain (1 or 2π/60).
    plant
        ZOH discretisation, inputs [ω_m^d at the drive (rad/s), v_l (rad/s)], outputs
        [τ_l (N m), θ_ww (rad), θ_l (rad)], states [θ_ww, ω_ww, q, θ_l].
    delay
        z^(−d) on the controller's output.
    torque_filter
        The Butterworth on τ_l.
    """

    params: SEALinearParams
    loop: ControlLoopParams
    drive_gain: float
    plant: DiscreteStateSpace
    delay: DiscreteStateSpace
    torque_filter: DiscreteStateSpace

    @property
    def dt(self) -> float:
        """Sample time (s)."""
        return self.loop.sample_time_s


def _continuous_actuator(p: SEALinearParams) -> tuple[FloatArray, FloatArray, FloatArray]:
    n, kt, ks = p.gear_ratio, p.torque_constant_nm_per_a, p.spring_stiffness_nm_per_rad
    j, b, kp, ki = (
        p.equivalent_inertia_kg_m2,
        p.equivalent_damping_nm_s_per_rad,
        p.kp_a_s_per_rad,
        p.ki_a_per_rad,
    )
    # J ω' = −B ω − k_s (θ − θ_l) + N k_t (k_p (w − N ω) + k_i q),  q' = w − N ω
    a = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-ks / j, -(b + n * kt * kp * n) / j, n * kt * ki / j, ks / j],
            [0.0, -n, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0],
        ]
    )
    bm = np.array([[0.0, 0.0], [n * kt * kp / j, 0.0], [1.0, 0.0], [0.0, 1.0]])
    c = np.array([[ks, 0.0, 0.0, -ks], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    return a, bm, c


def _zoh(a: FloatArray, b: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    n, m = b.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = a * dt, b * dt
    e = scipy.linalg.expm(big)
    return e[:n, :n], e[:n, n:]


def _delay(samples: int, dt: float) -> DiscreteStateSpace:
    n = samples
    a = np.eye(n, k=-1)
    b = np.zeros((n, 1))
    c = np.zeros((1, n))
    if n:
        b[0, 0] = 1.0
        c[0, n - 1] = 1.0
    return DiscreteStateSpace(a, b, c, np.array([[0.0 if n else 1.0]]), dt)


def actuator_model(
    params: SEALinearParams, loop: ControlLoopParams, variant: VelocityUnitReading | None = None
) -> ActuatorModel:
    """The sampled actuator for one spring, loop and drive reading (default the loop's)."""
    dt = loop.sample_time_s
    a, b, c = _continuous_actuator(params)
    ad, bd = _zoh(a, b, dt)
    reading = loop.velocity_unit if variant is None else variant
    return ActuatorModel(
        params=params,
        loop=loop,
        drive_gain=reading.loop_gain,
        plant=DiscreteStateSpace(ad, bd, c, np.zeros((3, 2)), dt),
        delay=_delay(loop.delay_samples, dt),
        torque_filter=butterworth_lowpass(
            loop.torque_filter_cutoff_hz, loop.rate_hz, loop.torque_filter_order
        ),
    )


@dataclass(frozen=True, eq=False)
class ClosedLoopMatrices:
    """The interconnection as one discrete system (open at the controller's output or closed).

    Inputs [u_in, τ_d, v_l] (open) or [τ_d, v_l] (closed); outputs [τ_l, u_K, θ_l].
    """

    system: DiscreteStateSpace
    open_at_input: bool


def closed_loop(
    act: ActuatorModel, controller: DiscreteStateSpace, *, open_loop: bool = False
) -> ClosedLoopMatrices:
    """Connect ``controller`` (4 inputs) to the actuator; ``open_loop`` breaks it at u_K.

    Raises
    ------
    ValueError
        If the controller is not 4-input, 1-output at the loop's sample time.
    """
    k = controller
    if k.n_inputs != N_CONTROLLER_INPUTS or k.n_outputs != 1:
        raise ValueError("the controller must have inputs [tau_d, tau_f, theta_l, theta_ww]")
    if not np.isclose(k.dt, act.dt):
        raise ValueError(f"controller dt {k.dt:g} s differs from the loop's {act.dt:g} s")
    p, dl, f = act.plant, act.delay, act.torque_filter
    g = act.drive_gain
    n_p, n_d, n_f, n_k = p.n_states, dl.n_states, f.n_states, k.n_states
    n = n_p + n_d + n_f + n_k
    sp, sd = slice(0, n_p), slice(n_p, n_p + n_d)
    sf, sk = slice(n_p + n_d, n_p + n_d + n_f), slice(n_p + n_d + n_f, n)
    c_tau = p.c[Y_TAU]
    # measurements [τ_f, θ_l, θ_ww] as rows over the state
    meas = np.zeros((3, n))
    meas[0, sp] = f.d[0, 0] * c_tau
    meas[0, sf] = f.c[0]
    meas[1, sp] = p.c[Y_THETA_L]
    meas[2, sp] = p.c[Y_THETA_WW]
    # u_K = ku X + dk_ref τ_d
    ku = np.zeros((1, n))
    ku[0, sk] = k.c[0]
    ku += k.d[:, 1:] @ meas
    dk_ref = k.d[0, IN_TAU_D]
    # open dynamics, inputs [u_in, τ_d, v_l]
    a = np.zeros((n, n))
    b = np.zeros((n, 3))
    bw = p.b[:, [0]] * g
    a[sp, sp] = p.a
    a[sp, sd] = bw @ dl.c
    b[sp, 0:1] = bw * dl.d[0, 0]
    b[sp, 2] = p.b[:, 1]
    a[sd, sd] = dl.a
    b[sd, 0:1] = dl.b
    a[sf, sp] = f.b @ c_tau[None, :]
    a[sf, sf] = f.a
    a[sk, :] += k.b[:, 1:] @ meas
    a[sk, sk] += k.a
    b[sk, 1] = k.b[:, IN_TAU_D]
    c = np.zeros((3, n))
    c[0, sp] = c_tau
    c[1] = ku[0]
    c[2, sp] = p.c[Y_THETA_L]
    d = np.zeros((3, 3))
    d[1, 1] = dk_ref
    if open_loop:
        return ClosedLoopMatrices(DiscreteStateSpace(a, b, c, d, act.dt), True)
    # close: u_in = ku X + dk_ref τ_d
    acl = a + b[:, [0]] @ ku
    bcl = b[:, 1:] + b[:, [0]] * np.array([[dk_ref, 0.0]])
    dcl = d[:, 1:] + d[:, [0]] * np.array([[dk_ref, 0.0]])
    return ClosedLoopMatrices(DiscreteStateSpace(acl, bcl, c, dcl, act.dt), False)


def _response(sys: DiscreteStateSpace, out: int, inp: int) -> Callable[[FloatArray], ComplexArray]:
    a, b, c, d = sys.a, sys.b[:, [inp]], sys.c[[out]], sys.d[out, inp]
    mu, v = np.linalg.eig(a) if a.shape[0] else (np.zeros(0, complex), np.eye(0))
    modal = bool(a.shape[0] and np.linalg.cond(v) < 1e8)
    cv = c @ v if modal else None
    vib = np.linalg.solve(v, b) if modal else None
    dt = sys.dt

    def fn(f_hz: FloatArray) -> ComplexArray:
        z = np.exp(2j * np.pi * np.atleast_1d(np.asarray(f_hz, dtype=float)) * dt)
        if a.shape[0] == 0:
            return np.full(z.shape, complex(d))
        if modal:
            assert cv is not None and vib is not None
            return np.asarray(
                d + ((cv[0] * vib[:, 0])[None, :] / (z[:, None] - mu[None, :])).sum(1)
            )
        lam = z[:, None, None] * np.eye(a.shape[0])[None] - a[None]
        x = np.linalg.solve(lam, np.broadcast_to(b.astype(complex), (z.size, *b.shape)))
        return np.asarray((c[None] @ x)[:, 0, 0] + d)

    return fn


def _loop_poles(closed: DiscreteStateSpace) -> ComplexArray:
    """Closed-loop poles without θ_l's integrator (the imposed load motion, outside the loop)."""
    keep = [i for i in range(closed.n_states) if i != _X_THETA_L]
    return np.asarray(np.linalg.eigvals(closed.a[np.ix_(keep, keep)]), dtype=complex)


def is_stable(
    controller: DiscreteStateSpace,
    params: SEALinearParams,
    loop: ControlLoopParams,
    variant: VelocityUnitReading | None = None,
) -> bool:
    """Only the poles of the sampled loop, output locked: all strictly inside |z| = 1."""
    poles = _loop_poles(closed_loop(actuator_model(params, loop, variant), controller).system)
    return bool(poles.size == 0 or np.max(np.abs(poles)) < 1.0 - 1e-9)


def analyse_general(
    controller: DiscreteStateSpace,
    params: SEALinearParams,
    loop: ControlLoopParams,
    variant: VelocityUnitReading | None = None,
    *,
    name: str = "controller",
) -> LoopAnalysis:
    """Stability, margins (at the controller's output) and bandwidth, output locked."""
    act = actuator_model(params, loop, variant)
    closed = closed_loop(act, controller).system
    opened = closed_loop(act, controller, open_loop=True).system
    poles = _loop_poles(closed)
    u_fn = _response(opened, 1, 0)
    tr_fn = _response(closed, 0, 0)

    def loop_fn(f: FloatArray) -> ComplexArray:
        return -u_fn(f)

    return _assemble(
        name=name,
        variant=loop.velocity_unit if variant is None else variant,
        sampled=True,
        rate_hz=loop.rate_hz,
        method=None,
        poles=poles,
        loop_fn=loop_fn,
        tracking_fn=tr_fn,
        f_max=0.5 * loop.rate_hz,
    )


@dataclass(frozen=True)
class PortImpedance:
    """The sampled port impedance of a torque loop with the impedance law τ_d = −k_v θ_l.

    Attributes
    ----------
    frequency_hz
        Grid, up to the Nyquist frequency (Hz).
    z0
        Z_0 = −τ_l/(jω θ_l) at τ_d = 0 (N m s/rad).
    tz
        X = (τ_l/τ_d)/(jω) (N m s/rad per N m/rad): Z = z0 + k_v · tz.
    stable
        The loop (output velocity imposed) is stable.
    """

    frequency_hz: FloatArray
    z0: ComplexArray
    tz: ComplexArray
    stable: bool

    def real_part(self, stiffness_nm_per_rad: float) -> FloatArray:
        """Re Z(e^{jωT}) with k_v = ``stiffness_nm_per_rad`` (N m s/rad)."""
        return np.asarray((self.z0 + stiffness_nm_per_rad * self.tz).real)

    def damping_at(self, frequency_hz: float, stiffness_nm_per_rad: float = 0.0) -> float:
        """Re Z at one frequency (N m s/rad): the damping the wearer feels there."""
        return float(
            np.interp(frequency_hz, self.frequency_hz, self.real_part(stiffness_nm_per_rad))
        )


def port_impedance(
    controller: DiscreteStateSpace,
    params: SEALinearParams,
    loop: ControlLoopParams,
    variant: VelocityUnitReading | None = None,
    *,
    points: int = 2000,
) -> PortImpedance:
    """Z_0 and T·Θ of the port on a log grid from 0.01 Hz to the Nyquist frequency.

    The physical actuator and the port act in continuous time (the spring is lossless there);
    the PC's sampler, controller, delay and zero-order hold enter through their fundamental
    harmonic: K(e^{jωT}), F(e^{jωT}), z^(−d) and (1 − e^{−jωT})/(jωT). This is the frequency
    condition of Colgate & Schenkel for a sampled virtual spring (it gives their k_v T/2 for a
    pure spring behind a hold) with aliased components neglected; stability is decided by the
    exact sampled loop's poles.
    """
    act = actuator_model(params, loop, variant)
    closed = closed_loop(act, controller).system
    stable = _loop_poles(closed)
    nyq = 0.5 * loop.rate_hz
    f = np.append(np.logspace(-2, math.log10(nyq * (1 - 1e-6)), points - 1), nyq * (1 - 1e-9))
    w = 2.0 * np.pi * f
    dt = act.dt
    a, b, c = _continuous_actuator(params)
    keep = [0, 1, 2]  # θ_l is the port's input here, not a state
    ar, bw = a[np.ix_(keep, keep)], b[keep, 0]
    bl = a[keep, 3]  # how θ_l enters the dynamics
    c_tau, c_ww = c[Y_TAU, keep], c[Y_THETA_WW, keep]
    d_tau_l = c[Y_TAU, 3]
    lam = 1j * w[:, None, None] * np.eye(3)[None] - ar[None]
    rhs = np.broadcast_to(np.stack([bw, bl], 1).astype(complex), (w.size, 3, 2))
    res = np.linalg.solve(lam, rhs)
    res_w, res_l = res[:, :, 0], res[:, :, 1]
    pw_tau, pw_ww = res_w @ c_tau, res_w @ c_ww
    pl_tau, pl_ww = res_l @ c_tau + d_tau_l, res_l @ c_ww
    k = controller.frequency_response(f)[:, 0, :]
    filt = act.torque_filter.frequency_response(f)[:, 0, 0]
    dly = act.delay.frequency_response(f)[:, 0, 0]
    hold = np.where(w * dt > 0, (1.0 - np.exp(-1j * w * dt)) / (1j * w * dt), 1.0)
    g_u = act.drive_gain * dly * hold
    kd, kf, kl, kw = k[:, IN_TAU_D], k[:, IN_TAU_F], k[:, IN_THETA_L], k[:, IN_THETA_WW]
    ell = -(kf * filt * pw_tau + kw * pw_ww) * g_u
    m = kf * filt * pl_tau + kl + kw * pl_ww
    # τ = P_wτ g_u u + P_lτ θ_l,  u = (K_d τ_d + M θ_l)/(1 + L),  τ_d = −k_v θ_l
    tau_per_theta = pw_tau * g_u * m / (1.0 + ell) + pl_tau
    tau_per_ref = pw_tau * g_u * kd / (1.0 + ell)
    jw = 1j * w
    return PortImpedance(
        frequency_hz=f,
        z0=np.asarray(-tau_per_theta / jw),
        tz=np.asarray(tau_per_ref / jw),
        stable=bool(stable.size == 0 or np.max(np.abs(stable)) < 1.0 - 1e-9),
    )


def z_width(port: PortImpedance, allowance_nm_s_per_rad: float = 0.0) -> float:
    """Largest k_v ≥ 0 (N m/rad) with Re Z ≥ −allowance at every frequency of the grid.

    With ``allowance_nm_s_per_rad = 0`` the port itself is passive; with the wearer's own
    joint damping b_h as the allowance, the port in parallel with that damping is (the
    wearer's knee is a passive impedance with at least that damping). 0 when not even k_v = 0
    qualifies (or the loop is unstable); ``inf`` when no frequency bounds it.
    """
    if not port.stable:
        return 0.0
    a, b = port.z0.real + allowance_nm_s_per_rad, port.tz.real
    tol = 1e-9 * max(1.0, float(np.max(np.abs(a))))
    if np.any(a < -tol):
        return 0.0
    neg = b < 0.0
    if not np.any(neg):
        return math.inf
    return float(np.min(np.maximum(a[neg], 0.0) / -b[neg]))
