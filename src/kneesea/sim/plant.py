"""A stateful, steppable orthosis plant for real-time co-simulation (the simulated EPOS node).

:class:`OrthosisPlant` is the drive's view of the hardware: it takes the velocity-loop target
(rad/s at the motor, physical), the power-stage state and the human's active torque, advances
at its own fine step, and reads out what the drive would see — quantised encoder counts,
motor velocity and current — plus the true angles and spring torque for logging. It runs the
same compiled step (:func:`kneesea.sim.kernel.plant_step`) as :func:`kneesea.sim.simulate`.

Time is simulated, never read from a clock: ``advance(duration_s)`` integrates exactly that
long (whole fine steps; a remainder is done as a shorter step, discretised on demand).

Examples
--------
>>> from kneesea.model.params import paper_sea
>>> from kneesea.sim.loads import FixedOutput
>>> plant = OrthosisPlant(paper_sea(3), FixedOutput())
>>> plant.set_power_enabled(True)
>>> plant.set_velocity_setpoint(10.0)   # rad/s at the motor, i.e. 1/15 rad/s at the wheel
>>> plant.advance(0.1)
>>> r = plant.readout()
>>> round(r.time_s, 6), r.motor_position_counts > 0
(0.1, True)
>>> wheel = r.motor_angle_rad / 150          # ≈ 0.1 s × 10/150 rad/s
>>> round(r.spring_torque_nm / (wheel - 0.0044), 1)   # compression stiffness beyond the backlash
106.0
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from kneesea.model.params import SEAParams
from kneesea.model.validation import check_finite
from kneesea.sim import kernel as K
from kneesea.sim.errors import SimulationDivergedError
from kneesea.sim.loads import HumanLeg, Load, OperatorDriven
from kneesea.sim.options import SimOptions
from kneesea.sim.physics import PlantModel, build_plant_model, fine_step_s, initial_state
from kneesea.sim.signals import sample_signal

__all__ = ["OrthosisPlant", "PlantReadout"]

_EMPTY = np.zeros(0)
_BLOCK_STEPS = 4096
"""Fine steps of the load's signals sampled at once (a prescribed or human load)."""


class PlantReadout(NamedTuple):
    """What the plant shows at one instant (an immutable named record, made every cycle).

    Attributes
    ----------
    time_s
        Simulated time (s).
    motor_position_counts, output_position_counts
        Encoder counts (quadcounts) of the motor encoder and the output encoder (floor
        counters; always whole counts, whatever ``SimOptions.quantisation`` says).
    motor_velocity_rad_s
        Motor velocity (rad/s at the motor), as the drive's velocity loop sees it.
    current_a
        Motor current (A).
    motor_angle_rad, output_angle_rad
        True motor angle (rad at the motor) and output angle (rad).
    spring_torque_nm
        True spring torque (N m), what a torque sensor on the output would read.
    output_velocity_rad_s
        True output velocity (rad/s).
    """

    time_s: float
    motor_position_counts: int
    output_position_counts: int
    motor_velocity_rad_s: float
    current_a: float
    motor_angle_rad: float
    output_angle_rad: float
    spring_torque_nm: float
    output_velocity_rad_s: float = 0.0


class OrthosisPlant:
    """The SEA with its load, stepped by a driver (for example a simulated CANopen node).

    Parameters
    ----------
    sea
        The actuator.
    load
        What the output drives (:mod:`kneesea.sim.loads`). Array signals of the load must be
        :class:`~kneesea.sim.signals.SampledSignal`.
    options
        Nonlinearities and numerics; default :class:`~kneesea.sim.options.SimOptions`.
    seed
        Seeds the encoders' count phases (uniform in [0, 1) count); ``None``: half a count,
        i.e. the counters round to nearest at the zero angle.
    period_s
        The driver's period (s), if it has one: the fine step is then a whole fraction of it
        (:func:`~kneesea.sim.physics.fine_step_s`, as :func:`kneesea.sim.simulate` chooses it),
        and plain arrays in the load's signals are sampled at ``1/period_s``; ``None``: the
        fine step is ``options.max_step_s`` and plain arrays are refused.

    Times at which the load's signals are sampled are ``h × j`` for the fine step ``h`` and
    the whole step index ``j`` (as in :func:`kneesea.sim.simulate`) as long as every advance
    was a whole number of fine steps.
    """

    def __init__(
        self,
        sea: SEAParams,
        load: Load,
        *,
        options: SimOptions | None = None,
        seed: int | None = None,
        period_s: float | None = None,
    ) -> None:
        self._sea = sea
        self._load = load
        self._options = options if options is not None else SimOptions()
        h = fine_step_s(period_s, sea, self._options)
        self._array_rate_hz = None if period_s is None else 1.0 / period_s
        self._model = build_plant_model(sea, load, self._options, h)
        self._params, self._flags = self._model.params, self._model.flags
        self._models: dict[int, PlantModel] = {}
        self._steps = 0
        self._aligned = True
        self._held = _EMPTY
        self._limited_s = 0.0
        self._cache: tuple[int, tuple[Any, ...]] = (0, (_EMPTY, _EMPTY, _EMPTY, _EMPTY, 0))
        self._x, self._aux = initial_state(load)
        self._time_s = 0.0
        self._setpoint = 0.0
        self._power = False
        self._external = 0.0
        if seed is None:
            self._phase = (0.5, 0.5)
        else:
            rng = np.random.default_rng(seed)
            ph = rng.uniform(0.0, 1.0, size=2)
            self._phase = (float(ph[0]), float(ph[1]))
        if isinstance(load, (HumanLeg, OperatorDriven)):
            th0 = float(
                sample_signal(
                    load.trajectory,
                    np.zeros(1, dtype=np.float64),
                    "load.trajectory",
                    array_rate_hz=self._array_rate_hz,
                )[0]
            )
            self._x[K.X_LOAD] = th0
            self._x[K.X_WHEEL] = th0

    # ---- properties ----------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        """Simulated time (s)."""
        return self._time_s

    @property
    def current_limited_s(self) -> float:
        """Simulated time the current has spent at a limit since the start (s)."""
        return self._limited_s

    @property
    def step_s(self) -> float:
        """The plant's fine integration step (s)."""
        return self._model.step_s

    @property
    def sea(self) -> SEAParams:
        """The actuator's parameters."""
        return self._sea

    @property
    def options(self) -> SimOptions:
        """The simulator options."""
        return self._options

    @property
    def power_enabled(self) -> bool:
        """Whether the power stage is on."""
        return self._power

    # ---- inputs --------------------------------------------------------------------------
    def set_velocity_setpoint(self, motor_velocity_rad_s: float) -> None:
        """The drive's velocity-loop target (rad/s at the motor, physical), held until changed."""
        v = motor_velocity_rad_s
        if type(v) is not float or not math.isfinite(v):
            v = check_finite("OrthosisPlant", "motor_velocity_rad_s", v)
        self._setpoint = v

    def set_power_enabled(self, enabled: bool) -> None:
        """Power stage on or off; off: zero current (the motor coasts), velocity loop reset."""
        if not isinstance(enabled, (bool, np.bool_)):
            raise ValueError(f"OrthosisPlant.enabled = {enabled!r} must be True or False")
        self._power = bool(enabled)

    def set_external_torque(self, torque_nm: float) -> None:
        """Active human torque at the knee (N m), added to the load's own; held until changed.

        Raises
        ------
        ValueError
            If the load has no human (a fixed or operator-driven output cannot take a torque).
        """
        value = check_finite("OrthosisPlant", "torque_nm", torque_nm)
        if not self._model.dynamic_load:
            raise ValueError(
                f"OrthosisPlant.set_external_torque: the load {type(self._load).__name__} "
                "has a prescribed angle and takes no torque; use FreeLeg or HumanLeg"
            )
        self._external = value

    # ---- integration ---------------------------------------------------------------------
    def _model_for(self, step_s: float) -> PlantModel:
        key = round(step_s * 1e12)
        model = self._models.get(key)
        if model is None:
            model = build_plant_model(self._sea, self._load, self._options, step_s)
            if len(self._models) > 16:
                self._models.clear()
            self._models[key] = model
        return model

    def advance(self, duration_s: float) -> None:
        """Integrate the plant over ``duration_s`` (s) with the current inputs.

        Raises
        ------
        SimulationDivergedError
            If a state became non-finite or implausibly large.
        """
        d = check_finite("OrthosisPlant", "duration_s", duration_s)
        if d < 0:
            raise ValueError(f"OrthosisPlant.duration_s = {d!r} must be >= 0")
        h = self._model.step_s
        n_full = math.floor(d / h + 1e-9)
        rest = d - n_full * h
        if n_full:
            self._run(self._model, n_full)
            self._steps += n_full
        if rest > 1e-12 * max(1.0, d):
            if self._model.pi[K.F_SAMPLED]:
                raise ValueError(
                    f"OrthosisPlant.advance: with the sampled velocity loop the duration must "
                    f"be a whole number of fine steps ({h:g} s); got {d:g} s"
                )
            self._run(self._model_for(rest), 1)
            self._aligned = False

    def advance_steps(self, n: int) -> None:
        """Integrate ``n`` whole fine steps (:attr:`step_s` each) with the current inputs.

        Raises
        ------
        SimulationDivergedError
            If a state became non-finite or implausibly large.
        """
        if n < 0:
            raise ValueError(f"OrthosisPlant.advance_steps: n = {n!r} must be >= 0")
        if n:
            self._run(self._model, n)
            self._steps += n

    def warm_up(self) -> None:
        """Compile the plant's kernels now (a zero-step run and a readout); state unchanged.

        numba compiles on first use, which takes seconds with a cold cache; the simulated EPOS
        node calls this in ``start()`` so that no compile happens inside a SYNC or SDO answer.
        """
        self._run(self._model, 0)
        self.readout()

    def _sample_load(
        self, tb: NDArray[np.float64], h: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(prescribed angle at the step boundaries ``tb``; θ_h, θ̇_h, τ_h at the mid-points)."""
        load = self._load
        rate = self._array_rate_hz
        if isinstance(load, OperatorDriven):
            return (
                sample_signal(load.trajectory, tb, "load.trajectory", rate),
                _EMPTY,
                _EMPTY,
                _EMPTY,
            )
        assert isinstance(load, HumanLeg)
        thb = sample_signal(load.trajectory, tb, "load.trajectory", rate)
        tau_b = sample_signal(load.active_torque, tb, "load.active_torque", rate)
        return (
            _EMPTY,
            0.5 * (thb[1:] + thb[:-1]),
            np.diff(thb) / h,
            0.5 * (tau_b[1:] + tau_b[:-1]),
        )

    def invalidate_load(self) -> None:
        """Forget the block of the load's signals sampled ahead: they changed (a person's
        perturbation, the start of the walk) and are sampled afresh at the next step."""
        self._cache = (0, (_EMPTY, _EMPTY, _EMPTY, _EMPTY, 0))

    def _block(
        self, start: int, n: int
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """The load's signals for fine steps [start, start + n), sampled a block at a time
        (times h × j, as :func:`kneesea.sim.simulate` samples them)."""
        b0, cached = self._cache
        if not (b0 <= start and start + n <= b0 + cached[4]):
            size = max(n, _BLOCK_STEPS)
            h = self._model.step_s
            tb = h * np.arange(start, start + size + 1, dtype=np.float64)
            self._cache = (start, (*self._sample_load(tb, h), size))
            b0, cached = self._cache
        i = start - b0
        pres, th, thd, tau, _ = cached
        return (
            pres[i : i + n + 1] if pres.size else pres,
            th[i : i + n] if th.size else th,
            thd[i : i + n] if thd.size else thd,
            tau[i : i + n] if tau.size else tau,
        )

    def _run(self, model: PlantModel, n: int) -> None:
        h = model.step_s
        empty = _EMPTY
        prescribed = th = thd = tau = empty
        t0 = self._time_s
        load = self._load
        if isinstance(load, (OperatorDriven, HumanLeg)):
            if self._aligned and model is self._model:
                prescribed, th, thd, tau = self._block(self._steps, n)
            else:
                tb = t0 + h * np.arange(n + 1, dtype=np.float64)
                prescribed, th, thd, tau = self._sample_load(tb, h)
        elif not model.dynamic_load:
            prescribed = self._held
            if prescribed.size != n + 1 or prescribed[0] != self._x[K.X_LOAD]:
                prescribed = self._held = np.full(n + 1, self._x[K.X_LOAD])
        params, flags = (
            (self._params, self._flags) if model is self._model else (model.params, model.flags)
        )
        bad, done, limited = K.plant_advance(
            self._x,
            self._aux,
            params,
            flags,
            model.mats,
            n,
            self._setpoint,
            self._power,
            self._external,
            prescribed,
            th,
            thd,
            tau,
        )
        self._limited_s += limited
        self._time_s = (
            h * (self._steps + done) if self._aligned and model is self._model else t0 + done * h
        )
        if bad >= 0:
            raise SimulationDivergedError(
                time_s=self._time_s, state=K.STATE_NAMES[bad], value=float(self._x[bad])
            )

    # ---- output --------------------------------------------------------------------------
    def readout(self) -> PlantReadout:
        """The plant's sensors and true state now."""
        x = self._x
        n = self._sea.gear.ratio
        theta_m = n * float(x[K.X_WHEEL])
        theta_l = float(x[K.X_LOAD])
        cpr_m = self._sea.motor_encoder.counts_per_rev
        cpr_l = self._sea.output_encoder.counts_per_rev
        cm = math.floor(theta_m * cpr_m / (2.0 * math.pi) + self._phase[0])
        cl = math.floor(theta_l * cpr_l / (2.0 * math.pi) + self._phase[1])
        tau = float(K.spring_torque(float(x[K.X_WHEEL] - x[K.X_LOAD]), self._params, self._flags))
        return PlantReadout(
            time_s=self._time_s,
            motor_position_counts=int(cm),
            output_position_counts=int(cl),
            motor_velocity_rad_s=n * float(x[K.X_WHEEL_VEL]),
            current_a=float(self._aux[K.A_CURRENT]) if self._power else 0.0,
            motor_angle_rad=theta_m,
            output_angle_rad=theta_l,
            spring_torque_nm=tau,
            output_velocity_rad_s=float(x[K.X_LOAD_VEL]),
        )
