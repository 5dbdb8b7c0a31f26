"""Scenarios: plant, load, PC program, references and human inputs → a simulated experiment.

A :class:`Scenario` is frozen and picklable (with picklable signals: arrays, numbers, the
callables of :mod:`kneesea.sim.signals` or module-level functions), so many can run in a
:class:`concurrent.futures.ProcessPoolExecutor`. :func:`simulate` runs one with the compiled
kernel and returns a :class:`~kneesea.sim.result.SimulationResult`.

Timing of one controller period [t_k, t_k+1): the PC reads both encoders at t_k, runs its
program and sends the command; with ``delay_samples = d`` the drive applies the command of
t_{k−d} (scaled by the velocity-unit reading) over the period; the plant integrates at its fine
step in between.

Examples
--------
Zero-torque mode against the torque sensor for 0.1 s:

>>> from kneesea.model.params import paper_control_loop, paper_sea
>>> from kneesea.sim.baseline import pi_torque_loop
>>> from kneesea.sim.loads import FixedOutput
>>> from kneesea.sim.programs import TorqueControl
>>> sea, loop = paper_sea(3), paper_control_loop()
>>> sc = Scenario(sea=sea, loop=loop, load=FixedOutput(),
...               program=TorqueControl(torque_loop=pi_torque_loop(sea, loop)), duration_s=0.1)
>>> r = simulate(sc)
>>> len(r), r.units["torque_spring_nm"]
(20, 'N m')
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from kneesea.control.filters import velocity_filter as make_velocity_filter
from kneesea.control.lti import DiscreteStateSpace, rest_state_gain
from kneesea.control.torque_estimation import LinearSpring, PiecewiseLinear
from kneesea.control.torque_loop import TorqueLoop
from kneesea.model.params import ControlLoopParams, SEAParams
from kneesea.model.validation import ParameterError, check_positive
from kneesea.sim import kernel as K
from kneesea.sim.errors import SimulationDivergedError
from kneesea.sim.loads import FixedOutput, FreeLeg, HumanLeg, Load, OperatorDriven
from kneesea.sim.options import SimOptions
from kneesea.sim.physics import build_plant_model, fine_step_s, initial_state
from kneesea.sim.programs import (
    ImpedanceControl,
    MotorPositionControl,
    PowerOff,
    Program,
    TorqueControl,
    VelocityCommand,
)
from kneesea.sim.result import FINE_COLUMNS, SimulationResult, columns_from_kernel
from kneesea.sim.signals import Signal, sample_signal

__all__ = ["Scenario", "SimulationResult", "simulate"]

FloatArray = NDArray[np.float64]

IMPEDANCE_VELOCITY_FILTER_HZ = 20.0
"""Cut-off of the default velocity filter of :class:`~kneesea.sim.programs.ImpedanceControl`."""


@dataclass(frozen=True, kw_only=True, eq=False)
class Scenario:
    """One simulated experiment.

    Attributes
    ----------
    sea
        The actuator.
    loop
        The PC loop's rate, filter, delay and velocity-unit reading.
    load
        What the output drives (:mod:`kneesea.sim.loads`); plain arrays in its signals are
        sampled at ``loop.rate_hz``.
    program
        What the PC runs (:mod:`kneesea.sim.programs`).
    duration_s
        Simulated time (s); the result has ceil(duration × rate) samples.
    options
        Nonlinearities and numerics.
    seed
        Seeds the encoders' count phases; ``None``: half a count.
    name
        Free text, saved in the result's metadata.
    """

    sea: SEAParams
    loop: ControlLoopParams
    load: Load
    program: Program
    duration_s: float
    options: SimOptions = field(default_factory=SimOptions)
    seed: int | None = None
    name: str = "scenario"

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for name, kind in (
            ("sea", SEAParams),
            ("loop", ControlLoopParams),
            ("options", SimOptions),
        ):
            if not isinstance(getattr(self, name), kind):
                raise ParameterError(owner, name, getattr(self, name), f"must be a {kind.__name__}")
        if not isinstance(self.load, (FixedOutput, FreeLeg, HumanLeg, OperatorDriven)):
            raise ParameterError(owner, "load", self.load, "must be a load of kneesea.sim.loads")
        if not isinstance(
            self.program,
            (TorqueControl, ImpedanceControl, MotorPositionControl, VelocityCommand, PowerOff),
        ):
            raise ParameterError(
                owner, "program", self.program, "must be a program of kneesea.sim.programs"
            )
        d = check_positive(owner, "duration_s", self.duration_s)
        if d > 24 * 3600:
            raise ParameterError(owner, "duration_s", d, "must be at most one day")
        object.__setattr__(self, "duration_s", d)
        if self.seed is not None and (
            isinstance(self.seed, bool) or not isinstance(self.seed, int)
        ):
            raise ParameterError(owner, "seed", self.seed, "must be an int or None")
        loop_ = getattr(self.program, "torque_loop", None)
        if loop_ is not None:
            dt = 1.0 / self.loop.rate_hz
            if not math.isclose(loop_.dt, dt, rel_tol=1e-9):
                raise ParameterError(
                    owner,
                    "program.torque_loop",
                    f"dt = {loop_.dt:g} s",
                    f"must equal the loop period 1/loop.rate_hz = {dt:g} s",
                )

    @property
    def n_samples(self) -> int:
        """Number of controller samples."""
        return max(1, math.ceil(self.duration_s * self.loop.rate_hz - 1e-9))

    def sample_times(self) -> FloatArray:
        """t_k = k × (1/rate) (s), the instants at which both engines sample the program's
        references (the same floats, so the same reference values)."""
        return np.arange(self.n_samples, dtype=np.float64) * (1.0 / self.loop.rate_hz)


def _flat(sys: DiscreteStateSpace | None) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The flat arrays of ``sys`` (a system with no state and no input when ``None``)."""
    if sys is None:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros(0), np.zeros(1)
    return sys.flat().arrays()


def _program_arrays(
    sc: Scenario, t: FloatArray
) -> tuple[int, TorqueLoop | None, DiscreteStateSpace | None, FloatArray, FloatArray, FloatArray, PiecewiseLinear, float, float, float]:  # fmt: skip
    """(kind, torque loop, velocity filter, ref0, ref1, stiffness, estimator table, clamp,
    damping, gain)."""
    p = sc.program
    rate = sc.loop.rate_hz
    zeros = np.zeros(t.size)
    model_spring = LinearSpring(stiffness_nm_per_rad=sc.sea.spring.model_stiffness_nm_per_rad)

    def ref(sig: Signal, name: str) -> FloatArray:
        return sample_signal(sig, t, f"program.{name}", array_rate_hz=rate)

    if isinstance(p, TorqueControl):
        tl = p.torque_loop
        return (
            K.PROG_TORQUE, tl, None, ref(p.torque_reference, "torque_reference"), zeros, zeros,
            tl.estimator.table(), tl.max_motor_velocity_rad_s, 0.0, 0.0,
        )  # fmt: skip
    if isinstance(p, ImpedanceControl):
        tl = p.torque_loop
        vf = p.velocity_filter
        if vf is None:
            vf = make_velocity_filter(IMPEDANCE_VELOCITY_FILTER_HZ, rate)
        if vf.n_inputs != 1 or vf.n_outputs != 1 or not math.isclose(vf.dt, 1.0 / rate):
            raise ValueError(
                "program.velocity_filter must be SISO with dt = 1/loop.rate_hz "
                f"({1.0 / rate:g} s); got dt = {vf.dt:g} s"
            )
        if p.stiffness_schedule is None:
            stiff = np.full(t.size, p.law.stiffness_nm_per_rad)
        else:
            stiff = ref(p.stiffness_schedule, "stiffness_schedule")
            if np.any(stiff < 0):
                k = int(np.argmax(stiff < 0))
                raise ValueError(
                    f"program.stiffness_schedule[{k}] = {stiff[k]!r} must be >= 0 N m/rad"
                )
        return (
            K.PROG_IMPEDANCE, tl, vf, ref(p.angle_reference, "angle_reference"),
            ref(p.velocity_reference, "velocity_reference"), stiff,
            tl.estimator.table(), tl.max_motor_velocity_rad_s,
            p.law.damping_nm_s_per_rad, 0.0,
        )  # fmt: skip
    est = getattr(p, "estimator", None) or model_spring
    if isinstance(p, MotorPositionControl):
        return (
            K.PROG_POSITION, None, None, ref(p.wheel_angle_reference, "wheel_angle_reference"),
            zeros, zeros, est.table(), p.max_motor_velocity_rad_s, 0.0,
            p.gain_per_s,
        )  # fmt: skip
    if isinstance(p, VelocityCommand):
        return (
            K.PROG_VELOCITY, None, None,
            ref(p.motor_velocity_reference, "motor_velocity_reference"), zeros, zeros,
            est.table(), math.inf, 0.0, 0.0,
        )  # fmt: skip
    return (K.PROG_POWER_OFF, None, None, zeros, zeros, zeros, est.table(),
            math.inf, 0.0, 0.0)  # fmt: skip


def _load_arrays(
    load: Load, n_fine: int, h: float, rate: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """(prescribed angle at fine boundaries, θ_h, θ̇_h, τ_h at fine mid-points)."""
    empty = np.zeros(0)
    tb = h * np.arange(n_fine + 1, dtype=np.float64)
    if isinstance(load, OperatorDriven):
        pres = sample_signal(load.trajectory, tb, "load.trajectory", array_rate_hz=rate)
        return pres, empty, empty, empty
    if isinstance(load, FixedOutput):
        return np.full(n_fine + 1, load.angle_rad), empty, empty, empty
    if isinstance(load, HumanLeg):
        thb = sample_signal(load.trajectory, tb, "load.trajectory", array_rate_hz=rate)
        taub = sample_signal(load.active_torque, tb, "load.active_torque", array_rate_hz=rate)
        return (
            empty,
            0.5 * (thb[1:] + thb[:-1]),
            np.diff(thb) / h,
            0.5 * (taub[1:] + taub[:-1]),
        )
    return empty, empty, empty, empty


def simulate(scenario: Scenario) -> SimulationResult:
    """Run ``scenario`` with the compiled kernel.

    Raises
    ------
    ValueError
        For NaN or infinite references or human inputs (naming the field and the time), a
        controller whose sample time differs from the loop's, or a bad option combination.
    SimulationDivergedError
        When a state leaves the plausible range (naming the time and the state).
    """
    sc = scenario
    sea, loop, opts = sc.sea, sc.loop, sc.options
    rate = loop.rate_hz
    period = 1.0 / rate
    n = sc.n_samples
    h = fine_step_s(period, sea, opts)
    n_sub = round(period / h)
    model = build_plant_model(sea, sc.load, opts, h)
    t = sc.sample_times()
    kind, tl, vf, ref0, ref1, stiff, est, clamp, damping, gain = _program_arrays(sc, t)
    pres, th_h, thd_h, tau_h = _load_arrays(sc.load, n * n_sub, h, rate)

    x, aux = initial_state(sc.load)
    if isinstance(sc.load, OperatorDriven):
        x[K.X_LOAD] = x[K.X_WHEEL] = pres[0]
    elif isinstance(sc.load, HumanLeg):
        th0 = sample_signal(sc.load.trajectory, np.zeros(1), "load.trajectory", rate)[0]
        x[K.X_LOAD] = x[K.X_WHEEL] = th0

    if sc.seed is None:
        phase = (0.5, 0.5)
    else:
        ph = np.random.default_rng(sc.seed).uniform(0.0, 1.0, size=2)
        phase = (float(ph[0]), float(ph[1]))
    cf = np.zeros(K.N_CF)
    cf[K.C_GEAR] = tl.gear_ratio if tl is not None else sea.gear.ratio
    cf[K.C_CLAMP] = clamp
    cf[K.C_UNIT_GAIN] = loop.velocity_unit.loop_gain
    cf[K.C_CPR_M] = sea.motor_encoder.counts_per_rev
    cf[K.C_CPR_L] = sea.output_encoder.counts_per_rev
    cf[K.C_PHASE_M], cf[K.C_PHASE_L] = phase
    cf[K.C_QUANT] = 1.0 if opts.quantisation else 0.0
    cf[K.C_DAMPING] = damping
    cf[K.C_POS_GAIN] = gain
    cf[K.C_DELAY] = loop.delay_samples
    cf[K.C_HAS_VFILTER] = 1.0 if vf is not None else 0.0
    cf[K.C_N_SUB] = n_sub
    cf[K.C_DT] = period
    if tl is not None:
        tables = tl.kernel_tables()
        ka, kb, kc, kd = tables.controller.arrays()
        fa, fb, fc, fd = tables.torque_filter.arrays()
        frest = np.array(tables.filter_rest, dtype=np.float64)
    else:
        ka, kb, kc, kd = _flat(None)
        fa, fb, fc, fd = _flat(None)
        frest = np.zeros(0)
    va, vb, vc, vd = _flat(vf)
    vrest = np.array(rest_state_gain(vf) if vf is not None else (), dtype=np.float64)
    est_lower, est_slope, est_offset = (
        np.array(v, dtype=np.float64) for v in (est.lower, est.slope, est.offset)
    )
    out = np.empty((n, K.N_OUT))
    fine = np.empty((n * n_sub if opts.record_fine else 0, K.N_FINE_OUT))
    status, k_bad, state = K.run_closed_loop(
        x, aux, model.params, model.flags, model.mats, kind, cf,
        ka, kb, kc, kd, fa, fb, fc, fd, frest, va, vb, vc, vd, vrest, est_lower, est_slope, est_offset,
        ref0, ref1, stiff, pres, th_h, thd_h, tau_h, out, fine,
    )  # fmt: skip
    if status != 0:
        raise SimulationDivergedError(
            time_s=(k_bad + 1) * period,
            state=K.STATE_NAMES[state],
            value=float(x[state]),
            hint=f"scenario {sc.name!r}",
        )
    fine_cols = None
    if opts.record_fine:
        fine_cols = {
            name: np.ascontiguousarray(fine[:, j]) for j, (name, _) in enumerate(FINE_COLUMNS)
        }
    return SimulationResult.from_columns(
        columns_from_kernel(out),
        rate_hz=rate,
        fine=fine_cols,
        step_s=h,
        metadata={
            "scenario": sc.name,
            "program": type(sc.program).__name__,
            "load": type(sc.load).__name__,
            "options": repr(opts),
            "velocity_unit": loop.velocity_unit.value,
        },
    )
