"""The two engines an experiment runs on: the runtime on the simulated orthosis, or the kernel.

* :attr:`Engine.RUNTIME` (the default of ``kneesea reproduce``) runs a
  :class:`~kneesea.sim.scenario.Scenario` through :class:`kneesea.runtime.Runtime` — the same
  sensor estimator, modes, gait-phase detector, supervisor and torque loop as ``kneesea run``
  — on a :class:`~kneesea.sim.plant_drive.PlantDrive` over the scenario's plant and load, on a
  :class:`~kneesea.runtime.clock.SimulatedClock`. Every cycle's telemetry row (the format of
  ``kneesea run``) is kept, with the plant's true state beside it.
* :attr:`Engine.KERNEL` runs it with the compiled kernel (:func:`kneesea.sim.simulate`): the
  accelerator for sweeps, Monte Carlo and the counterfactual diagnostics (a plant with a limit
  switched off) that have no runtime counterpart.

Both return a :class:`~kneesea.sim.result.SimulationResult` with the kernel's columns, so an
experiment's analysis does not depend on the engine; the runtime's also carries the
supervisor's verdicts (:class:`Supervision`) and the telemetry rows.

How a scenario's program becomes a runtime mode: :class:`~kneesea.sim.programs.TorqueControl`
→ :class:`~kneesea.runtime.modes.TorqueMode` on the sampled reference;
:class:`~kneesea.sim.programs.ImpedanceControl` → :class:`~kneesea.runtime.modes.ImpedanceMode`
on the sampled references, its velocity filter being the runtime's knee-velocity filter (the
same :func:`~kneesea.control.filters.velocity_filter`, checked); or any mode the caller gives
(the variable impedance gives its :class:`~kneesea.runtime.modes.VariableImpedanceMode`, whose
phases come from the runtime's gait-phase detector);
:class:`~kneesea.sim.programs.MotorPositionControl` → :class:`WheelPositionMode`. The runtime
starts with the calibration zeros of the plant's start (the spring relaxed at the backlash
centre, what the calibration of section 3.1 finds) and no blend, as the kernel does.
"""

from __future__ import annotations

import enum
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kneesea.control.filters import velocity_filter
from kneesea.control.torque_estimation import LinearSpring
from kneesea.control.torque_loop import TorqueLoop
from kneesea.control.trajectory import TrajectoryPoint
from kneesea.hal import Drive
from kneesea.model.params import ControlLoopParams
from kneesea.runtime import Runtime, RuntimeConfig, SimulatedClock, Zeros
from kneesea.runtime.modes import (
    ImpedanceMode,
    Mode,
    ModeInput,
    ModeKind,
    ModeOutput,
    TorqueMode,
)
from kneesea.runtime.sensors import SensorModel
from kneesea.safety import Command, CommandKind, SafetyLimits
from kneesea.sim.loads import HumanLeg
from kneesea.sim.physics import fine_step_s
from kneesea.sim.plant_drive import PlantDrive
from kneesea.sim.programs import ImpedanceControl, MotorPositionControl, TorqueControl
from kneesea.sim.result import COLUMNS, SimulationResult
from kneesea.sim.scenario import IMPEDANCE_VELOCITY_FILTER_HZ, Scenario, simulate
from kneesea.sim.signals import sample_signal

__all__ = [
    "Engine",
    "EngineRun",
    "SampledTorque",
    "SampledTrajectory",
    "Supervision",
    "WheelPositionMode",
    "run_on_runtime",
    "run_scenario",
    "supervisor_limits",
]

FloatArray = NDArray[np.float64]


class Engine(enum.Enum):
    """Which loop runs an experiment (the value is its name on the command line)."""

    RUNTIME = "runtime"
    """:class:`kneesea.runtime.Runtime` on :class:`~kneesea.sim.plant_drive.PlantDrive`."""
    KERNEL = "kernel"
    """The compiled kernel, :func:`kneesea.sim.simulate`."""


@dataclass(frozen=True)
class Supervision:
    """What the supervisor decided over one run.

    Attributes
    ----------
    cycles
        Cycles run.
    clamped_cycles
        Cycles with verdict CLAMP (the command was limited).
    clamp_reasons
        Reason → cycles it limited the command in.
    stopped_at_s
        Time of the latched safe stop (s), ``None`` when the run was not stopped.
    stop_reasons
        The safe stop's reasons (empty when none).
    stop_detail
        The supervisor's own words on the stop.
    """

    cycles: int
    clamped_cycles: int = 0
    clamp_reasons: dict[str, int] = field(default_factory=dict)
    stopped_at_s: float | None = None
    stop_reasons: tuple[str, ...] = ()
    stop_detail: str = ""

    @property
    def stopped(self) -> bool:
        """True when the supervisor latched a safe stop."""
        return self.stopped_at_s is not None

    def sentence(self, run: str) -> str:
        """One sentence for the report ("" when the supervisor never intervened)."""
        parts = []
        if self.stopped:
            why = ", ".join(self.stop_reasons) or "unknown"
            detail = f" ({self.stop_detail})" if self.stop_detail else ""
            parts.append(
                f"The supervisor stopped run {run} at t = {self.stopped_at_s:.3f} s: {why}"
                f"{detail}; the numbers of this run cover only what came before."
            )
        if self.clamped_cycles:
            reasons = ", ".join(f"{k} {v}" for k, v in sorted(self.clamp_reasons.items()))
            parts.append(
                f"The supervisor limited the command of run {run} in {self.clamped_cycles} of "
                f"{self.cycles} cycles ({100 * self.clamped_cycles / self.cycles:.1f} %; {reasons})."
            )
        return " ".join(parts)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable view."""
        return {
            "cycles": self.cycles,
            "clamped_cycles": self.clamped_cycles,
            "clamp_reasons": dict(self.clamp_reasons),
            "stopped_at_s": self.stopped_at_s,
            "stop_reasons": list(self.stop_reasons),
            "stop_detail": self.stop_detail,
        }


@dataclass(frozen=True, eq=False)
class EngineRun:
    """One run of a scenario.

    Attributes
    ----------
    result
        The kernel's columns (:data:`~kneesea.sim.result.COLUMNS`), one row per cycle.
    engine
        Which engine ran it.
    supervision
        The supervisor's verdicts (runtime engine), ``None`` for the kernel.
    telemetry
        The runtime's telemetry rows as columns (the format of ``kneesea run``), ``None``
        for the kernel.
    """

    result: SimulationResult
    engine: Engine
    supervision: Supervision | None = None
    telemetry: dict[str, Any] | None = None


# ---- sampled references as runtime profiles and trajectories --------------------------------
@dataclass(frozen=True, eq=False)
class SampledTorque:
    """τ_d at the loop's samples: ``values[k]`` at t = k/rate_hz (held after the last)."""

    values: FloatArray
    rate_hz: float

    def torque_at(self, time_s: float) -> float:
        """The sample of ``time_s`` (s since the mode began)."""
        k = min(max(round(time_s * self.rate_hz), 0), self.values.size - 1)
        return float(self.values[k])


@dataclass(frozen=True, eq=False)
class SampledTrajectory:
    """θ_d, θ̇_d at the loop's samples (held after the last)."""

    angle_rad: FloatArray
    velocity_rad_s: FloatArray
    rate_hz: float

    def at(self, time_s: float) -> TrajectoryPoint:
        """The sample of ``time_s`` (s, runtime time)."""
        k = min(max(round(time_s * self.rate_hz), 0), self.angle_rad.size - 1)
        return TrajectoryPoint(float(self.angle_rad[k]), float(self.velocity_rad_s[k]))


@dataclass(frozen=True, eq=False)
class WheelPositionMode:
    """Worm-wheel position control, ω_m^d = N k_pos (θ_ww^d − θ_m/N), clamped: the position
    profile of section 3.1 (the output held by the torque sensor), a direct motor-velocity
    request that the supervisor bounds by ``max_direct_motor_velocity_rad_s``.

    Attributes
    ----------
    reference
        θ_ww^d (rad at the wheel) as the trajectory's angle.
    gain_per_s
        k_pos (1/s).
    gear_ratio
        N.
    max_motor_velocity_rad_s
        Clamp on the command (rad/s at the motor).
    """

    reference: SampledTrajectory
    gain_per_s: float
    gear_ratio: float
    max_motor_velocity_rad_s: float

    @property
    def kind(self) -> ModeKind:
        """:attr:`ModeKind.WHEEL_POSITION`."""
        return ModeKind.WHEEL_POSITION

    def initial_state(self, inp: ModeInput) -> None:
        """No state."""
        return None

    def step(self, state: None, inp: ModeInput) -> tuple[None, ModeOutput]:
        """The P law on the wheel angle from the motor encoder."""
        p = self.reference.at(inp.time_s)
        n = self.gear_ratio
        v = n * self.gain_per_s * (p.angle_rad - inp.motor_angle_rad / n)
        lim = self.max_motor_velocity_rad_s
        v = min(max(v, -lim), lim)
        return None, ModeOutput(Command(CommandKind.MOTOR_VELOCITY, v), p.angle_rad)


# ---- the runtime engine ---------------------------------------------------------------------
class _Recorder:
    """The runtime's telemetry sink: keeps every row and the plant's true state with it."""

    def __init__(self, drive: PlantDrive) -> None:
        self.drive = drive
        self.rows: list[dict[str, Any]] = []
        self.truth: list[tuple[float, ...]] = []
        self.setpoints: list[float] = []
        self.limited: list[float] = []

    def append(self, row: dict[str, Any]) -> None:
        self.rows.append(row)
        r = self.drive.readout
        self.truth.append(
            (
                r.spring_torque_nm,
                r.motor_velocity_rad_s,
                r.current_a,
                r.motor_angle_rad,
                r.output_angle_rad,
                r.output_velocity_rad_s,
            )
        )
        self.setpoints.append(self.drive.setpoint_rad_s)
        self.limited.append(self.drive.plant.current_limited_s)


def _check_velocity_filter(program: ImpedanceControl, cutoff_hz: float, rate_hz: float) -> None:
    vf = program.velocity_filter
    if vf is None:
        if cutoff_hz != IMPEDANCE_VELOCITY_FILTER_HZ:
            raise ValueError("ImpedanceControl without a velocity filter runs at 20 Hz")
        return
    ref = velocity_filter(min(cutoff_hz, 0.45 * rate_hz), rate_hz)
    same = all(
        np.array_equal(np.asarray(getattr(vf, m)), np.asarray(getattr(ref, m)))
        for m in ("a", "b", "c", "d")
    )
    if not same:
        raise ValueError(
            "the impedance program's velocity filter is not velocity_filter("
            f"{cutoff_hz:g} Hz, {rate_hz:g} Hz), the runtime's knee-velocity filter: pass "
            "the same cut-off as velocity_cutoff_hz"
        )


def _mode_of(sc: Scenario, n: int) -> tuple[Mode, TorqueLoop]:
    p = sc.program
    rate = sc.loop.rate_hz
    t = sc.sample_times()[:n]  # the kernel's instants: the same reference samples

    def ref(sig: Any, name: str) -> FloatArray:
        return sample_signal(sig, t, f"program.{name}", array_rate_hz=rate)

    if isinstance(p, TorqueControl):
        return TorqueMode(SampledTorque(ref(p.torque_reference, "torque_reference"), rate)), (
            p.torque_loop
        )
    if isinstance(p, ImpedanceControl):
        if p.stiffness_schedule is not None:
            raise ValueError(
                "a stiffness schedule of time has no runtime mode: give the variable-impedance "
                "mode (its phases come from the runtime's gait-phase detector)"
            )
        traj = SampledTrajectory(
            ref(p.angle_reference, "angle_reference"),
            ref(p.velocity_reference, "velocity_reference"),
            rate,
        )
        return ImpedanceMode(p.law, traj), p.torque_loop
    if isinstance(p, MotorPositionControl):
        wheel = ref(p.wheel_angle_reference, "wheel_angle_reference")
        mode = WheelPositionMode(
            SampledTrajectory(wheel, np.zeros(n), rate),
            p.gain_per_s,
            sc.sea.gear.ratio,
            p.max_motor_velocity_rad_s,
        )
        return mode, _position_loop(sc, p)
    raise ValueError(
        f"program {type(p).__name__} has no runtime mode (torque, impedance and position do)"
    )


def _position_loop(sc: Scenario, p: MotorPositionControl) -> TorqueLoop:
    """The torque loop the runtime holds while the wheel-position mode runs: only its estimator
    is used (for the measured-torque column)."""
    from kneesea.sim.baseline import pi_torque_loop

    est = p.estimator or LinearSpring(stiffness_nm_per_rad=sc.sea.spring.model_stiffness_nm_per_rad)
    return pi_torque_loop(sc.sea, sc.loop, estimator=est)


def run_on_runtime(
    sc: Scenario,
    *,
    limits: SafetyLimits | None = None,
    velocity_cutoff_hz: float = IMPEDANCE_VELOCITY_FILTER_HZ,
    mode: Mode | None = None,
    drive_wrapper: Callable[[PlantDrive], Drive] | None = None,
) -> EngineRun:
    """Run ``sc`` through :class:`kneesea.runtime.Runtime` on a :class:`PlantDrive`.

    Parameters
    ----------
    sc
        The scenario (its program's torque loop is the runtime's).
    limits
        The supervisor's limits (default :class:`~kneesea.safety.SafetyLimits`, those of
        ``kneesea run``).
    velocity_cutoff_hz
        Corner of the runtime's knee-velocity filter (Hz); an impedance program's velocity
        filter must be this one.
    mode
        The mode to run instead of the program's own (its torque loop still comes from the
        program).
    drive_wrapper
        What the runtime drives instead of the plant's drive, made from it (a fault injected
        between the two, e.g. a frozen encoder); the record keeps the plant's true state.

    Raises
    ------
    ValueError
        For a program the runtime has no mode for, or a velocity filter that differs.
    """
    n = sc.n_samples
    rate = sc.loop.rate_hz
    program_mode, torque_loop = _mode_of(sc, n) if mode is None else (None, None)
    if mode is None:
        assert program_mode is not None
        mode = program_mode
    else:
        torque_loop = getattr(sc.program, "torque_loop", None)
        if torque_loop is None:
            raise ValueError("a given mode needs a program with a torque loop")
    assert torque_loop is not None
    if isinstance(sc.program, ImpedanceControl):
        _check_velocity_filter(sc.program, velocity_cutoff_hz, rate)
    clock = SimulatedClock()
    drive = PlantDrive.build(sc.sea, sc.load, sc.loop, clock, options=sc.options, seed=sc.seed)
    cfg = RuntimeConfig(
        rate_hz=rate,
        limits=limits or SafetyLimits(),
        sensors=SensorModel.from_sea(sc.sea, velocity_cutoff_hz=velocity_cutoff_hz),
        blend_s=0.0,
    )
    rec = _Recorder(drive)
    zeros = _start_zeros()
    driven = drive if drive_wrapper is None else drive_wrapper(drive)
    rt = Runtime(driven, clock, torque_loop, cfg, telemetry=rec, zeros=zeros)
    result = rt.run(n / rate, mode=mode)
    drive.sync()
    m = len(rec.rows)  # the run's cycles; the stop sequence's rows follow in the telemetry
    rec.limited.append(drive.plant.current_limited_s)  # to the end of the last period
    cycles = _columns(sc, rec, m)
    rt.stop()
    return EngineRun(
        result=cycles,
        engine=Engine.RUNTIME,
        supervision=_supervision(rec.rows[:m], result.events),
        telemetry=_telemetry_columns(rec.rows),
    )


def _start_zeros() -> Zeros:
    """The calibration's zeros for the plant at its start: the counts of the absolute zero
    angle (a floor counter with a phase in [0, 1) reads 0 there), so the runtime's angles are
    the plant's, as the kernel's are."""
    return Zeros(motor_counts=0, output_counts=0, knee_angle_at_zero_rad=0.0, referenced=True)


def _supervision(rows: list[dict[str, Any]], events: tuple[tuple[float, str], ...]) -> Supervision:
    clamps: Counter[str] = Counter()
    n_clamp = 0
    stopped_at = None
    stop_reasons: tuple[str, ...] = ()
    for row in rows:
        v = row["verdict"]
        if v == "clamp":
            n_clamp += 1
            clamps.update(r for r in row["reasons"].split("|") if r and r != "ok")
        elif v == "safe-stop" and stopped_at is None:
            stopped_at = float(row["t_s"])
            stop_reasons = tuple(r for r in row["reasons"].split("|") if r)
    detail = ""
    for _, text in events:
        if text.startswith("safe stop"):
            detail = text
            break
    return Supervision(
        cycles=len(rows),
        clamped_cycles=n_clamp,
        clamp_reasons=dict(clamps),
        stopped_at_s=stopped_at,
        stop_reasons=stop_reasons,
        stop_detail=detail,
    )


def _telemetry_columns(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The rows as columns: numbers as numpy arrays (NaN where a row has no value; cheap to
    send back from a worker process), text and flags with gaps as lists."""
    import pyarrow as pa

    from kneesea.runtime.telemetry import COLUMNS as TCOLS

    names = {k for row in rows for k in row}
    out: dict[str, Any] = {}
    for c in TCOLS:
        if c.name not in names:
            continue
        values = [row.get(c.name) for row in rows]
        if pa.types.is_floating(c.type):
            out[c.name] = np.array([np.nan if v is None else v for v in values], dtype=float)
        elif pa.types.is_integer(c.type) and None not in values:
            out[c.name] = np.asarray(values, dtype=np.int64)
        else:
            out[c.name] = values
    return out


def _columns(sc: Scenario, rec: _Recorder, m: int) -> SimulationResult:
    rows = rec.rows[:m]
    truth = np.asarray(rec.truth[:m], dtype=np.float64).reshape(m, 6)
    sea = sc.sea
    nn = sea.gear.ratio

    def col(name: str) -> FloatArray:
        return np.fromiter((r[name] for r in rows), dtype=np.float64, count=m)

    counts_m = np.fromiter((r["motor_counts"] for r in rows), dtype=np.int64, count=m)
    counts_l = np.fromiter((r["output_counts"] for r in rows), dtype=np.int64, count=m)
    cmd = col("motor_velocity_cmd_rad_s")
    prog = sc.program
    torque_ref = col("torque_setpoint_nm")
    desired = col("desired_angle_rad")
    knee_vel = col("knee_velocity_rad_s")
    is_impedance = isinstance(prog, ImpedanceControl) or rows[0]["mode"] in (
        ModeKind.IMPEDANCE.value,
        ModeKind.VARIABLE_IMPEDANCE.value,
    )
    cols: dict[str, NDArray[Any]] = {
        "time_s": col("t_s"),
        "torque_reference_nm": torque_ref,
        "torque_spring_nm": truth[:, 0],
        "torque_measured_nm": col("torque_measured_nm"),
        "torque_filtered_nm": col("torque_filtered_nm"),
        "motor_velocity_command_rad_s": np.nan_to_num(cmd, nan=0.0),
        "motor_velocity_setpoint_rad_s": np.asarray(rec.setpoints[:m], dtype=np.float64),
        "motor_velocity_rad_s": truth[:, 1],
        "current_a": truth[:, 2],
        "motor_angle_rad": truth[:, 3],
        "output_angle_rad": truth[:, 4],
        "output_velocity_rad_s": truth[:, 5],
        "output_velocity_filtered_rad_s": knee_vel if is_impedance else np.full(m, np.nan),
        "angle_reference_rad": desired,
        "deflection_rad": truth[:, 3] / nn - truth[:, 4],
        "deflection_measured_rad": col("deflection_rad"),
        "motor_counts": counts_m,
        "output_counts": counts_l,
    }
    human_torque, human_angle = _human(sc, truth, m)
    cols["human_torque_nm"] = human_torque
    cols["human_angle_rad"] = human_angle
    # the fraction of each cycle's following period at a current limit, as the kernel records it
    cols["current_limited_fraction"] = np.diff(np.asarray(rec.limited[: m + 1])) * sc.loop.rate_hz
    cols["power_enabled"] = np.array(
        [1.0 if r["drive_state"] in ("enabled", "quick-stop") else 0.0 for r in rows]
    )
    ordered = {name: cols[name] for name, _, _ in COLUMNS}
    return SimulationResult.from_columns(
        ordered,
        rate_hz=sc.loop.rate_hz,
        step_s=fine_step_s(1.0 / sc.loop.rate_hz, sea, sc.options),
        metadata={
            "scenario": sc.name,
            "program": type(prog).__name__,
            "load": type(sc.load).__name__,
            "options": repr(sc.options),
            "velocity_unit": sc.loop.velocity_unit.value,
            "engine": Engine.RUNTIME.value,
        },
    )


def _human(sc: Scenario, truth: FloatArray, m: int) -> tuple[FloatArray, FloatArray]:
    """The person's torque and intended angle at each cycle, as the kernel records them
    (the load's signals at the first fine step's mid-point)."""
    load = sc.load
    if not isinstance(load, HumanLeg):
        return np.zeros(m), np.full(m, np.nan)
    rate = sc.loop.rate_hz
    h = fine_step_s(1.0 / rate, sc.sea, sc.options)
    n_sub = round(1.0 / rate / h)
    tb = h * (np.arange(m, dtype=np.float64) * n_sub)
    tb2 = np.stack([tb, tb + h])
    th = sample_signal(load.trajectory, tb2.ravel(), "load.trajectory", rate).reshape(2, m)
    tau = sample_signal(load.active_torque, tb2.ravel(), "load.active_torque", rate).reshape(2, m)
    th_mid = 0.5 * (th[0] + th[1])
    thd = (th[1] - th[0]) / h
    tau_mid = 0.5 * (tau[0] + tau[1])
    hp = load.human
    torque = (
        hp.stiffness_nm_per_rad * (th_mid - truth[:, 4])
        + hp.damping_nm_s_per_rad * (thd - truth[:, 5])
        + tau_mid
    )
    return torque, th_mid


def supervisor_limits(limits: SafetyLimits, loop: ControlLoopParams) -> SafetyLimits:
    """``limits`` for a loop with ``loop``'s velocity-unit reading
    (:meth:`~kneesea.safety.SafetyLimits.for_command_gain`, the rule ``kneesea run`` uses)."""
    return limits.for_command_gain(loop.velocity_unit.loop_gain)


def run_scenario(
    sc: Scenario,
    engine: Engine,
    *,
    limits: SafetyLimits | None = None,
    velocity_cutoff_hz: float = IMPEDANCE_VELOCITY_FILTER_HZ,
    mode: Mode | None = None,
) -> EngineRun:
    """Run ``sc`` on ``engine`` (see :func:`run_on_runtime` for the runtime's options; the
    kernel ignores ``limits``, ``velocity_cutoff_hz`` and ``mode``)."""
    if engine is Engine.RUNTIME:
        return run_on_runtime(sc, limits=limits, velocity_cutoff_hz=velocity_cutoff_hz, mode=mode)
    return EngineRun(result=simulate(sc), engine=Engine.KERNEL)
