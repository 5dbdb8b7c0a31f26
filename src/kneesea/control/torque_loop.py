"""The PC-side torque loop of Fig. 9 as one object with a pure ``step``.

Each cycle: the deflection δ = θ_m/N − θ_l from the two encoders gives the measured torque
(:mod:`kneesea.control.torque_estimation`), which passes the low-pass filter; the controller
(a :class:`~kneesea.control.lti.DiscreteStateSpace` with the four inputs of
:data:`CONTROLLER_INPUTS` — τ_d, τ_f, θ_l, θ_ww = θ_m/N — and one output) gives a motor
velocity which, clamped to the motor's speed range, is the command ω_m^d (rad/s at the motor).

The classic controller K(e) of the error e = τ_d − τ_f (an H∞ design or a baseline) is the
special case B = [B, −B, 0, 0], D = [D, −D, 0, 0] (:func:`error_form`,
:meth:`TorqueLoop.from_error_controller`); a disturbance observer or a cascade that also uses
the angles is a general four-input system, run the same way.

The loop is written once. :meth:`TorqueLoop.kernel_tables` exports the numbers (flat
matrices, the estimator's segments, the gear ratio, the clamp); :func:`torque_loop_cycle`
runs them. The runtime calls it through :meth:`TorqueLoop.step`; the simulator's compiled
kernel (:mod:`kneesea.sim.kernel`) compiles the same function and runs it on the same numbers.

Examples
--------
A proportional K(e) = 10 rad/s per N m on a 100 N m/rad spring:

>>> import numpy as np
>>> from kneesea.control.torque_estimation import LinearSpring
>>> k = DiscreteStateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[10.0]], 0.005)
>>> loop = TorqueLoop.from_error_controller(k, LinearSpring(stiffness_nm_per_rad=100.0), 150.0, 50.0)
>>> loop.controller.n_inputs
4
>>> _, out = loop.step(loop.initial_state(), 2.0, motor_angle_rad=1.5, output_angle_rad=0.0)
>>> out.torque_measured_nm, out.motor_velocity_command_rad_s
(1.0, 10.0)
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from kneesea.control.lti import (
    DiscreteStateSpace,
    FlatStateSpace,
    MutableVector,
    Rows,
    Vector,
    rest_state_gain,
    step_flat,
)
from kneesea.control.torque_estimation import (
    PiecewiseLinear,
    TorqueEstimator,
    piecewise_linear,
)

__all__ = [
    "CONTROLLER_INPUTS",
    "TorqueLoop",
    "TorqueLoopOutput",
    "TorqueLoopState",
    "TorqueLoopTables",
    "error_form",
    "torque_loop_cycle",
]

CONTROLLER_INPUTS: tuple[str, ...] = (
    "torque_reference_nm",
    "torque_filtered_nm",
    "load_angle_rad",
    "wheel_angle_rad",
)
"""The inputs of :attr:`TorqueLoop.controller`, in order: τ_d (N m), τ_f (N m), θ_l (rad),
θ_ww = θ_m/N (rad). Its one output is ω_m^d (rad/s at the motor)."""


def error_form(k: DiscreteStateSpace) -> DiscreteStateSpace:
    """The four-input controller of a SISO K(e), e = τ_d − τ_f: B=[B,−B,0,0], D=[D,−D,0,0].

    Raises
    ------
    ValueError
        If ``k`` is not SISO.
    """
    if k.n_inputs != 1 or k.n_outputs != 1:
        raise ValueError(
            f"error_form: K(e) must be SISO (torque error -> velocity); it has "
            f"{k.n_inputs} inputs and {k.n_outputs} outputs"
        )
    zb, zd = np.zeros((k.n_states, 2)), np.zeros((1, 2))
    return DiscreteStateSpace(
        k.a, np.hstack([k.b, -k.b, zb]), k.c, np.hstack([k.d, -k.d, zd]), k.dt
    )


class TorqueLoopState(NamedTuple):
    """Internal state of a :class:`TorqueLoop`: controller and filter states."""

    controller: tuple[float, ...]
    torque_filter: tuple[float, ...]


class TorqueLoopOutput(NamedTuple):
    """What one cycle of the torque loop computed (an immutable named record).

    Attributes
    ----------
    motor_velocity_command_rad_s
        ω_m^d sent to the drive (rad/s at the motor), after the clamp.
    unclamped_command_rad_s
        The controller's output before the clamp (rad/s).
    torque_measured_nm
        Torque estimate from the deflection, unfiltered (N m).
    torque_filtered_nm
        After the low-pass filter (N m).
    error_nm
        τ_d − τ_f (N m).
    deflection_rad
        δ = θ_m/N − θ_l (rad).
    """

    motor_velocity_command_rad_s: float
    unclamped_command_rad_s: float
    torque_measured_nm: float
    torque_filtered_nm: float
    error_nm: float
    deflection_rad: float

    @property
    def saturated(self) -> bool:
        """True when the clamp limited the command this cycle."""
        return self.motor_velocity_command_rad_s != self.unclamped_command_rad_s


@dataclass(frozen=True)
class TorqueLoopTables:
    """The numbers both engines run (:func:`torque_loop_cycle`).

    Attributes
    ----------
    controller
        The controller in flat form, its inputs in *error coordinates*
        [e = τ_d − τ_f, τ_f, θ_l, θ_ww]: B' = [B₀, B₀ + B₁, B₂, B₃] (likewise D'), the same
        system as B u with u = [τ_d, τ_f, θ_l, θ_ww]; trailing inputs whose columns are exact
        zeros are left out. For the error form B₀ + B₁ is an exact zero, so only e remains
        and the step is, bit for bit, the SISO step of K(e).
    torque_filter
        The low-pass in flat form (a unit pass-through, D = 1 with no state, when the loop
        has none).
    filter_rest
        g with the filter at rest at a constant torque τ in state g τ: where both engines
        start it, at the first measured torque (a bumpless start,
        :func:`kneesea.control.bumpless.torque_loop_state_at`).
    estimator
        The deflection → torque segments.
    gear_ratio
        N.
    clamp_rad_s
        The symmetric command clamp (rad/s).
    """

    controller: FlatStateSpace
    torque_filter: FlatStateSpace
    filter_rest: tuple[float, ...]
    estimator: PiecewiseLinear
    gear_ratio: float
    clamp_rad_s: float


def torque_loop_cycle(
    ka: Rows,
    kb: Rows,
    kc: Vector,
    kd: Vector,
    fa: Rows,
    fb: Rows,
    fc: Vector,
    fd: Vector,
    lower: Vector,
    slope: Vector,
    offset: Vector,
    gear: float,
    clamp: float,
    xc: Vector,
    xf: Vector,
    xc_next: MutableVector,
    xf_next: MutableVector,
    tau_d: float,
    theta_m: float,
    theta_l: float,
) -> tuple[float, float, float, float, float]:
    """One cycle of the torque loop from its tables (:class:`TorqueLoopTables`, flattened).

    The one implementation of the loop: :meth:`TorqueLoop.step` calls it with tuples, the
    compiled kernel compiles it and calls it with arrays. Writes the next controller and filter
    states into ``xc_next``, ``xf_next``.

    Returns
    -------
    tuple
        (command after the clamp (rad/s), before it (rad/s), measured torque (N m), filtered
        torque (N m), deflection δ (rad)).
    """
    theta_ww = theta_m / gear
    delta = theta_m / gear - theta_l
    tau = piecewise_linear(lower, slope, offset, delta)
    tau_f = step_flat(fa, fb, fc, fd, xf, (tau,), xf_next)
    u = (tau_d - tau_f, tau_f, theta_l, theta_ww)
    raw = step_flat(ka, kb, kc, kd, xc, u, xc_next)
    cmd = min(max(raw, -clamp), clamp)
    return cmd, raw, tau, tau_f, delta


def _error_coordinates(m: np.ndarray) -> np.ndarray:
    """[M₀, M₀ + M₁, M₂, M₃]: the matrix acting on [τ_d − τ_f, τ_f, θ_l, θ_ww]."""
    out = np.array(m, dtype=float)
    out[:, 1] = m[:, 0] + m[:, 1]
    return out


@dataclass(frozen=True)
class TorqueLoop:
    """Torque controller + torque estimate + filter, at the controller's sample time.

    Attributes
    ----------
    controller
        From [τ_d, τ_f, θ_l, θ_ww] (N m, N m, rad, rad; :data:`CONTROLLER_INPUTS`) to the
        motor-velocity command (rad/s). A SISO K(e) enters through
        :meth:`from_error_controller`.
    estimator
        Deflection → torque map: any :class:`~kneesea.control.torque_estimation.TorqueEstimator`
        (its ``table()`` is what both engines run).
    gear_ratio
        N, to infer the worm-wheel angle from the motor angle.
    max_motor_velocity_rad_s
        Symmetric clamp on the command (rad/s), e.g. the motor's 8200 rpm.
    torque_filter
        SISO low-pass on the measured torque, or ``None`` for no filter.
    """

    controller: DiscreteStateSpace
    estimator: TorqueEstimator
    gear_ratio: float
    max_motor_velocity_rad_s: float
    torque_filter: DiscreteStateSpace | None = None

    def __post_init__(self) -> None:
        if self.controller.n_inputs != len(CONTROLLER_INPUTS) or self.controller.n_outputs != 1:
            raise ValueError(
                "TorqueLoop.controller must have the 4 inputs [tau_d, tau_f, theta_l, theta_ww] "
                f"and 1 output (got {self.controller.n_inputs} inputs, "
                f"{self.controller.n_outputs} outputs); a SISO K(e) enters through "
                "TorqueLoop.from_error_controller"
            )
        if self.torque_filter is not None:
            if self.torque_filter.n_inputs != 1 or self.torque_filter.n_outputs != 1:
                raise ValueError("TorqueLoop.torque_filter must be SISO")
            if not np.isclose(self.torque_filter.dt, self.controller.dt):
                raise ValueError(
                    f"TorqueLoop: filter dt {self.torque_filter.dt} s differs from controller "
                    f"dt {self.controller.dt} s"
                )
        for name in ("gear_ratio", "max_motor_velocity_rad_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"TorqueLoop.{name} = {v!r} is not allowed: must be > 0")

    @classmethod
    def from_error_controller(
        cls,
        controller: DiscreteStateSpace,
        estimator: TorqueEstimator,
        gear_ratio: float,
        max_motor_velocity_rad_s: float,
        torque_filter: DiscreteStateSpace | None = None,
    ) -> TorqueLoop:
        """The loop of a SISO controller K(e) of the torque error e = τ_d − τ_f (N m → rad/s)."""
        return cls(
            error_form(controller), estimator, gear_ratio, max_motor_velocity_rad_s, torque_filter
        )

    @property
    def dt(self) -> float:
        """Sample time (s)."""
        return self.controller.dt

    def error_controller(self) -> DiscreteStateSpace | None:
        """K(e) when the controller is in error form (B₁ = −B₀, D₁ = −D₀, no angle inputs),
        else ``None``."""
        b, d = self.controller.b, self.controller.d
        if (
            np.array_equal(b[:, 1], -b[:, 0])
            and np.array_equal(d[:, 1], -d[:, 0])
            and not np.any(b[:, 2:])
            and not np.any(d[:, 2:])
        ):
            k = self.controller
            return DiscreteStateSpace(k.a, b[:, :1], k.c, d[:, :1], k.dt)
        return None

    def kernel_tables(self) -> TorqueLoopTables:
        """The numbers :func:`torque_loop_cycle` runs, in both engines."""
        return self._tables

    @functools.cached_property
    def _tables(self) -> TorqueLoopTables:
        k = self.controller
        b, d = _error_coordinates(k.b), _error_coordinates(k.d)
        # inputs whose columns are all exact zeros at the end are left out (the step's zip
        # stops at the shorter): the error form runs as the SISO K(e) it is
        used = np.flatnonzero(np.any(np.vstack([b, d]) != 0.0, axis=0))
        m = int(used[-1]) + 1 if used.size else 1
        kt = DiscreteStateSpace(k.a, b[:, :m], k.c, d[:, :m], k.dt)
        filt = self.torque_filter
        if filt is None:
            filt = DiscreteStateSpace(
                np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1)), k.dt
            )
        return TorqueLoopTables(
            controller=kt.flat(),
            torque_filter=filt.flat(),
            filter_rest=rest_state_gain(filt) if filt.n_states else (),
            estimator=self.estimator.table(),
            gear_ratio=float(self.gear_ratio),
            clamp_rad_s=float(self.max_motor_velocity_rad_s),
        )

    @functools.cached_property
    def _args(self) -> tuple[Any, ...]:
        t = self._tables
        c, f, e = t.controller, t.torque_filter, t.estimator
        return (
            c.a, c.b, c.c, c.d, f.a, f.b, f.c, f.d,
            e.lower, e.slope, e.offset, t.gear_ratio, t.clamp_rad_s,
        )  # fmt: skip

    def initial_state(self) -> TorqueLoopState:
        """Zero controller and filter states."""
        nf = 0 if self.torque_filter is None else self.torque_filter.n_states
        return TorqueLoopState((0.0,) * self.controller.n_states, (0.0,) * nf)

    def step(
        self,
        state: TorqueLoopState,
        torque_reference_nm: float,
        motor_angle_rad: float,
        output_angle_rad: float,
    ) -> tuple[TorqueLoopState, TorqueLoopOutput]:
        """One cycle. Pure: returns the next state and what was computed."""
        xc = [0.0] * len(state.controller)
        xf = [0.0] * len(state.torque_filter)
        ka, kb, kc, kd, fa, fb, fc, fd, lower, slope, offset, gear, clamp = self._args
        cmd, raw, tau, tau_f, delta = torque_loop_cycle(
            ka, kb, kc, kd, fa, fb, fc, fd, lower, slope, offset, gear, clamp,
            state.controller, state.torque_filter, xc, xf,
            torque_reference_nm, motor_angle_rad, output_angle_rad,
        )  # fmt: skip
        return TorqueLoopState(tuple(xc), tuple(xf)), TorqueLoopOutput(
            motor_velocity_command_rad_s=cmd,
            unclamped_command_rad_s=raw,
            torque_measured_nm=tau,
            torque_filtered_nm=tau_f,
            error_nm=torque_reference_nm - tau_f,
            deflection_rad=delta,
        )
