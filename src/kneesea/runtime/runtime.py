"""The runtime: the fixed-rate control loop that runs the orthosis through a :class:`Drive`.

Each cycle (:meth:`Runtime.run`):

1. read the drive's feedback (a :class:`~kneesea.hal.DriveUnavailableError` — bus down,
   node silent — becomes ``link_ok = False``, never an exception out of the loop);
2. convert counts to angles with the calibration zeros, filter the knee velocity;
3. step the active mode (or the bumpless blend of two) → a torque or, while calibrating, a
   slow motor-velocity request;
4. ask the pure supervisor (:func:`kneesea.safety.check`): OK, CLAMP (the admissible
   command) or a latched SAFE_STOP;
5. torque requests go through the torque loop of Fig. 9 → a motor velocity, guarded by
   :func:`kneesea.safety.check_output`;
6. send it — or, in the cycle a safe stop is decided, a zero set-point and the drive's quick
   stop; afterwards nothing is sent until an explicit restart;
7. log the cycle (:class:`~kneesea.runtime.telemetry.TelemetryWriter`), kick the watchdog,
   sleep to the next deadline (skipping missed ones; see :mod:`kneesea.runtime.timing`).

The runtime depends on :mod:`kneesea.control`, :mod:`kneesea.safety` and :mod:`kneesea.hal`
only: the drive (CANopen EPOS or simulated node), the clock, the telemetry sink and the
watchdog are injected. Operator requests (:meth:`Runtime.request_mode`,
:meth:`Runtime.set_estop`, :meth:`Runtime.request_restart`, :meth:`Runtime.request_stop`)
may come from other threads (e.g. a SIGINT handler in the CLI) and take effect at the next
cycle.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NoReturn

from kneesea.control.bumpless import torque_loop_state_at
from kneesea.control.compiled import TorqueLoopRunner
from kneesea.control.torque_loop import TorqueLoop
from kneesea.hal import (
    Drive,
    DriveCommandError,
    DriveEnableError,
    DriveFeedback,
    DriveState,
    DriveUnavailableError,
    FaultSeverity,
)
from kneesea.model.validation import InputError, one_line
from kneesea.runtime.calibration import (
    BacklashCalibration,
    CalibrationPhase,
    CalibrationRequiredError,
    CalibrationResult,
    CalibrationState,
)
from kneesea.runtime.clock import Clock
from kneesea.runtime.config import FootSwitch, RunResult, RuntimeConfig, StopCause, TelemetrySink
from kneesea.runtime.injection import RuntimeFault
from kneesea.runtime.modes import IdleMode, Mode, ModeInput, ModeKind, ModeOutput, ZeroTorqueMode
from kneesea.runtime.requests import RequestQueue, Ticket
from kneesea.runtime.sensors import EstimatorState, SensorEstimator, Zeros
from kneesea.runtime.switching import Active, Running, active_kind, enter, step, switch
from kneesea.runtime.timing import TimingStats, next_deadline
from kneesea.runtime.watchdog import HostWatchdog
from kneesea.safety import (
    Command,
    CommandKind,
    Decision,
    Reason,
    SafetyFeedback,
    Supervisor,
    Verdict,
    initial_state,
)

__all__ = ["FootSwitch", "RunResult", "Runtime", "RuntimeConfig", "StopCause", "TelemetrySink"]

_IDLE = Command(CommandKind.IDLE)
_TORQUE = CommandKind.TORQUE
_SAFE_STOP = Verdict.SAFE_STOP
_CALIBRATION_OVER = (CalibrationPhase.DONE, CalibrationPhase.FAILED)
_DONE = CalibrationPhase.DONE.value

_STOP_POLL_LIMIT_S = 0.25
"""Longest wait for the drive to come to rest in :meth:`Runtime.stop` (s): the quick-stop
ramp (0x6085, 100 000 rpm/s) stops the motor from full speed in 82 ms."""
_DISABLE_CONFIRM_LIMIT_S = 0.1
"""How long :meth:`Runtime.stop` reads the drive after the disable for it to report disabled
(s); a drive that does not is recorded as such (its own heartbeat consumer is the back-up)."""


@dataclass
class _Injection:
    fault: RuntimeFault
    until_s: float


class Runtime:
    """The control loop (see the module docstring).

    Parameters
    ----------
    drive
        The actuator.
    clock
        Time source.
    torque_loop
        The torque loop all torque modes run through (e.g. the saved H∞ design).
    config
        Runtime configuration.
    telemetry
        Row sink, or ``None`` for no log.
    watchdog
        Host watchdog (its ``on_trip`` stops the drive), polled by someone else, or ``None``.
    foot_switch
        Foot-contact input for the variable-impedance mode, or ``None``.
    zeros
        Calibration zeros known from an earlier calibration of this power cycle (tests, or a
        second run in the same session); ``None`` requires the calibration.
    """

    def __init__(
        self,
        drive: Drive,
        clock: Clock,
        torque_loop: TorqueLoop,
        config: RuntimeConfig | None = None,
        telemetry: TelemetrySink | None = None,
        watchdog: HostWatchdog | None = None,
        foot_switch: FootSwitch | None = None,
        zeros: Zeros | None = None,
    ) -> None:
        self.drive = drive
        self.clock = clock
        self.torque_loop = torque_loop
        self.config = config or RuntimeConfig()
        self.telemetry = telemetry
        self.watchdog = watchdog
        self.foot_switch = foot_switch
        if not math.isclose(torque_loop.dt, 1.0 / self.config.rate_hz, rel_tol=1e-6):
            raise ValueError(
                f"Runtime: torque loop sample time {torque_loop.dt} s does not match "
                f"rate_hz = {self.config.rate_hz} Hz"
            )
        self._estimator = SensorEstimator(self.config.sensors, self.config.rate_hz)
        s = self.config.sensors
        self._calibration = BacklashCalibration(
            self.config.calibration, s.motor_counts_per_rev, s.output_counts_per_rev, s.gear_ratio
        )
        # Operator requests (issue 12): the one bounded, validated entry point into the loop.
        self._requests = RequestQueue()
        self._scheduled: list[tuple[float, int, Callable[[Runtime], object]]] = []
        self._seq = 0
        self._zeros_given = zeros
        self.calibration_result: CalibrationResult | None = None
        self._events: list[tuple[float, str]] = []
        self._t0_ns: int | None = None
        self._started = False
        self._estop = False
        self._stop_requested = False
        self._stop_safe = True
        self._stop_cause = StopCause.OPERATOR
        self._stop_detail = ""
        self._notes: list[str] = []
        self._link_down: str | None = None
        self._index = 0
        self._telemetry_failed = False
        self._skipped_after_last = 0
        self._on_calibrated: list[Callable[[Runtime, CalibrationResult], None]] = []
        self._send_failed = False
        self._injections: list[_Injection] = []
        self._supervisor = Supervisor(self.config.limits)
        self._running: Running = Active(IdleMode(), None)
        self._restart_request: tuple[Mode | None] | None = None
        self._pending_mode: Mode | None = None
        self._cal_state: CalibrationState | None = None
        # the torque loop, stepped in place by its compiled cycle; off until a torque cycle
        # starts it (bumplessly, at the measured torque)
        self._loop_runner = TorqueLoopRunner(torque_loop)
        self._loop_on = False
        self._est_state: EstimatorState | None = None
        self._last_fb: DriveFeedback | None = None
        self._last_stamp: float | None = None
        self._sample_t = 0.0
        self._tau_f = 0.0
        self._estimate = torque_loop.estimator.table()
        self._reasons_seen: tuple[Reason, ...] | None = None
        self._reasons_text = ""
        self.last_decision: Decision | None = None
        self.stats = TimingStats(self.config.period_ns)
        self._period_s = self.config.period_ns * 1e-9

    # ---------------------------------------------------------------- operator API (threads)

    # --- operator requests (issue 12): each returns the ticket of the bounded queue
    # (kneesea.runtime.requests); RequestQueueFull when too many wait (never an e-stop press).

    def request_mode(self, mode: Mode) -> Ticket:
        """Switch (bumpless) to ``mode`` at the next cycle.

        Raises
        ------
        CalibrationRequiredError
            If ``mode`` closes the torque loop and the calibration has not been done.
        """
        self._require_calibration(mode)
        return self._requests.put(("mode", mode))

    def set_estop(self, pressed: bool) -> Ticket:
        """Emergency-stop input level (pressing latches a safe stop)."""
        return self._requests.put(("estop", bool(pressed)))

    def request_restart(self, mode: Mode | None = None) -> Ticket:
        """Explicit restart after a safe stop; resumes in ``mode`` (default zero torque)."""
        return self._requests.put(("restart", mode))

    def request_calibration(self) -> Ticket:
        """Run the backlash-centring calibration again from the next cycle; idle after it.

        Ignored (an event says so) while a safe stop is latched.
        """
        return self._requests.put(("calibrate", None))

    @property
    def requests(self) -> RequestQueue:
        """The bounded request queue (its pass count places each ticket in a cycle)."""
        return self._requests

    # --- end of operator requests (issue 12)

    def request_stop(
        self, *, safe: bool = True, cause: StopCause = StopCause.OPERATOR, detail: str = ""
    ) -> None:
        """End :meth:`run` at the next cycle (e.g. from a signal handler).

        With ``safe`` (always, but to emulate a dead host) the run ends with a zero
        set-point; ``safe=False`` ends it without another frame to the drive. ``cause``
        :attr:`StopCause.HOST_FAILURE` (SIGTERM, SIGHUP; ``detail`` says which) latches a
        ``host-failure`` safe stop and stops the drive at once.
        """
        if cause is StopCause.HOST_FAILURE or not self._stop_requested:
            self._stop_cause = cause
            self._stop_detail = detail
        self._stop_safe = self._stop_safe and safe
        self._stop_requested = True

    def note_event(self, text: str) -> None:
        """Record ``text`` in the events of the next logged row (e.g. an injection made by
        the application layer from a :meth:`at` action)."""
        self._notes.append(text)

    def on_calibrated(self, callback: Callable[[Runtime, CalibrationResult], None]) -> None:
        """Call ``callback(runtime, result)`` in the loop when the calibration completes."""
        self._on_calibrated.append(callback)

    def inject(self, fault: RuntimeFault) -> None:
        """Inject a runtime fault at the next cycle."""
        self._requests.put(("inject", fault))

    def at(self, time_s: float, action: Callable[[Runtime], object]) -> None:
        """Run ``action(runtime)`` in the loop at the first cycle at or after ``time_s``."""
        self._scheduled.append((float(time_s), self._seq, action))
        self._seq += 1
        self._scheduled.sort(key=lambda x: (x[0], x[1]))

    @property
    def calibrated(self) -> bool:
        """True when the zeros come from a calibration."""
        return self._est_state is not None and self._est_state.zeros.referenced

    @property
    def time_s(self) -> float:
        """Runtime time (s) since the first cycle."""
        return 0.0 if self._t0_ns is None else (self.clock.now_ns() - self._t0_ns) * 1e-9

    @property
    def mode_kind(self) -> ModeKind:
        """The active (or incoming) mode."""
        return active_kind(self._running)

    @property
    def supervisor_state(self) -> Any:
        """The supervisor's state (for inspection)."""
        return self._supervisor.state

    @property
    def _sstate(self) -> Any:
        return self._supervisor.state

    # ------------------------------------------------------------------------------ running

    def _require_calibration(self, mode: Mode) -> None:
        known = self.calibrated or (self._zeros_given is not None and self._zeros_given.referenced)
        if mode.kind.requires_calibration and not known:
            raise CalibrationRequiredError(
                f"mode {mode.kind.value!r} closes the torque loop on the deflection estimate: "
                "run the backlash-centring calibration (section 3.1) first"
            )

    def start(self, timeout_s: float = 1.0, *, fault_reset: bool = False) -> None:
        """Enable the drive (zero set-point) and wait for a clean first sample.

        The loop begins only once the drive reports operation enabled without a fault
        (polled once per period for at most ``timeout_s``): a drive that is still leaving its
        boot states, or reports a fault, is not started. With ``fault_reset`` (the operator
        says the cause of a latched fault is removed: ``kneesea run --fault-reset``) the
        drive's fault is reset first (:meth:`Drive.fault_reset`; the first row's events say
        so); a drive that keeps its fault then refuses as below.

        Raises
        ------
        DriveEnableError
            If the drive refused the enable (e.g. it is in FAULT with an active EMCY), did not
            answer, or no clean sample came within ``timeout_s``. The disable was sent first
            and nothing else was commanded; the log holds one row with the drive's state and
            the events; the error names the reason, the state and the faults.
        """
        try:
            if fault_reset:
                self.drive.fault_reset()
                self._event(self.time_s, "start: drive fault reset")
                self.note_event("start: drive fault reset")  # in the first row too
        except (DriveCommandError, DriveUnavailableError) as exc:
            self._refuse_start(f"fault reset refused: {one_line(str(exc))}", None)
        try:
            self.drive.enable()
        except (DriveCommandError, DriveUnavailableError) as exc:
            self._refuse_start(one_line(str(exc)), None)
        period = self.config.period_ns
        deadline = self.clock.now_ns() + round(timeout_s * 1e9)
        while True:
            fb = self.drive.read_feedback()
            bad = [f for f in fb.faults if f.severity is not FaultSeverity.WARNING]
            if fb.state is DriveState.ENABLED and not bad:
                break
            if self.clock.now_ns() >= deadline:
                self._refuse_start(f"no clean enabled state within {timeout_s:g} s", fb)
            self.clock.sleep_until_ns(self.clock.now_ns() + period)
        self._last_fb = fb
        zeros = self._zeros_given
        self._est_state = self._estimator.initial_state(fb, zeros)
        self._started = True

    def _refuse_start(self, reason: str, fb: DriveFeedback | None) -> NoReturn:
        """The drive did not enable: send the disable, log the drive's word, raise.

        A ``host-failure`` stop is latched; one stop row records it, the refusal, the disable
        and the state the drive reports after it (nothing but the zero set-point is in the
        row); when the drive cannot be read, the events of the runtime say so instead.
        """
        events = [f"start refused: {reason}"]
        # a host-failure stop, as any failure of the host or the drive: the row says so, and
        # a later start needs an explicit restart
        self._supervisor.latch(Reason.HOST_FAILURE, self.time_s, events[0])
        try:
            self.drive.disable()
            events.append("stop: disable sent")
        except Exception as exc:  # the link may be gone; the drive's heartbeat consumer stops it
            events.append(f"disable failed: {one_line(repr(exc))}")
        link_ok = True
        try:
            fb = self.drive.read_feedback()
            events.append(f"stop: drive reports {fb.state.value}")
        except Exception as exc:  # fail closed: what could be read before stands
            link_ok = False
            events.append(f"feedback read failed: {one_line(repr(exc))}")
        if fb is None:
            for e in events:
                self._event(self.time_s, e)
        else:
            self._record_stop_row(fb, link_ok, events)
        state = DriveState.UNKNOWN if fb is None else fb.state
        faults = () if fb is None else fb.faults
        bad = tuple(f for f in faults if f.severity is not FaultSeverity.WARNING)
        raise DriveEnableError(reason, state, bad)

    def run(
        self,
        duration_s: float | None,
        *,
        mode: Mode | None = None,
        calibrate: bool = False,
        fault_reset: bool = False,
    ) -> RunResult:
        """Run cycles for ``duration_s`` (``None``: until :meth:`request_stop`).

        Parameters
        ----------
        duration_s
            Run time (s) of this call.
        mode
            Mode to run (after the calibration when ``calibrate``).
        calibrate
            Begin with the backlash-centring calibration.
        fault_reset
            When this call starts the drive: reset its latched fault first (:meth:`start`).

        Raises
        ------
        CalibrationRequiredError
            ``mode`` needs the calibration, ``calibrate`` is False and none was done.
        """
        if mode is not None and not calibrate:
            self._require_calibration(mode)
        if not self._started:
            self.start(fault_reset=fault_reset)
        period = self.config.period_ns
        now = self.clock.now_ns()
        if self._t0_ns is None:
            self._t0_ns = now
        t_end = None if duration_s is None else now + round(duration_s * 1e9)
        if calibrate:
            self._begin_calibration(mode)
        elif mode is not None:
            self._requests.put(("mode", mode))
        deadline = now
        index = round((now - self._t0_ns) / period)
        skipped_before = 0
        cycles = 0
        stopped_by = StopCause.DURATION
        failure = ""
        try:
            while True:
                self.clock.sleep_until_ns(deadline)
                start = self.clock.now_ns()
                if t_end is not None and start >= t_end:
                    break
                if self._stop_requested:
                    stopped_by = self._stop_cause
                    failure = self._stop_detail
                    self._stop_requested = False
                    break
                row = self._cycle(deadline, start, skipped_before)
                end = self.clock.now_ns()
                nxt = next_deadline(deadline, end, period)
                self.stats.record(deadline, start, end, nxt.skipped)
                row["cycle"] = index
                row["lateness_s"] = (start - deadline) * 1e-9  # as CycleTiming.lateness_s
                row["compute_s"] = (end - start) * 1e-9  # as CycleTiming.compute_s
                row["skipped_before"] = skipped_before
                self._index = index + 1
                if self.telemetry is not None:
                    self.telemetry.append(row)
                cycles += 1
                if self._cal_state is not None and self._cal_state.phase is CalibrationPhase.FAILED:
                    stopped_by = StopCause.CALIBRATION
                    break
                index += 1 + nxt.skipped
                skipped_before = nxt.skipped
                self._skipped_after_last = nxt.skipped
                deadline = nxt.deadline_ns
                if self._restart_request is not None:
                    # A restart blocks on the drive (fault reset, enable): a fresh schedule.
                    self._do_restart()
                    deadline = self.clock.now_ns()
                    index = round((deadline - self._t0_ns) / period)
                    skipped_before = 0
        except InputError:
            self._host_failure("refused input inside the loop")
            raise
        except BaseException as exc:
            # A failure of the host (the log cannot be written, a defect): the drive is
            # stopped before anything else; the caller reports it (exit code 4).
            stopped_by = StopCause.HOST_FAILURE
            failure = one_line(f"{type(exc).__name__}: {exc}")
            self._host_failure(failure)
            if not isinstance(exc, Exception):
                raise
        else:
            if stopped_by is StopCause.HOST_FAILURE:
                self._host_failure(failure or "host failure")
            elif self._stop_safe:
                self._hold(stopped_by.value)
            else:
                self._event(self.time_s, "run abandoned: nothing more sent to the drive")
        st = self._supervisor.state
        return RunResult(
            cycles=cycles,
            timing=self.stats.summary(),
            latched=st.latched,
            stopped_by=stopped_by,
            calibration=self.calibration_result,
            fault_code=st.fault_code,
            events=tuple(self._events),
            latched_time_s=st.latched_time_s,
            latch_detail=st.latch_detail,
            host_failure=failure if stopped_by is StopCause.HOST_FAILURE else "",
        )

    def _host_failure(self, what: str) -> None:
        """Latch a ``host-failure`` stop and send the zero set-point and the quick stop now."""
        if self.watchdog is not None:
            self.watchdog.suspend()
        decision = self._supervisor.latch(Reason.HOST_FAILURE, self.time_s, what)
        events: list[str] = []
        self._stop_drive(events)
        if decision.newly_latched:
            self._event(self.time_s, f"safe stop: host-failure ({what})")
        for e in events:
            self._event(self.time_s, e)
        self._notes.append(f"host failure: {what}")

    def stop(self) -> None:
        """End the session: zero set-point and quick stop first, then — once the drive is at
        rest, or after 0.25 s — disable; the log's last rows record each step (idempotent,
        never raises).

        Between the quick stop and the disable the drive's feedback is read once per period
        and logged (zero command), so the log shows the motor coming to rest; after the
        disable it is read until the drive reports disabled (at most 0.1 s), so the last row
        is the drive's own word that it is off ("stop: drive reports disabled"), or says that
        it did not come.
        """
        if not self._started:
            return
        self._started = False
        if self.watchdog is not None:
            self.watchdog.suspend()
        events: list[str] = []
        self._stop_drive(events)
        events.append("stop: zero set-point and quick stop sent")
        period = self.config.period_ns
        deadline = self.clock.now_ns() + round(_STOP_POLL_LIMIT_S * 1e9)
        while True:
            fb, link_ok = self._read(events)
            self._record_stop_row(fb, link_ok, events)
            events = []
            at_rest = fb.motor_velocity_rad_s is None or abs(fb.motor_velocity_rad_s) < 1.0
            if not link_ok or (fb.state is not DriveState.ENABLED and at_rest):
                break
            if self.clock.now_ns() >= deadline:
                events.append("stop: drive not at rest after the quick stop; disabling")
                break
            self.clock.sleep_until_ns(self.clock.now_ns() + period)
        try:
            self.drive.disable()
            events.append("stop: disable sent")
        except Exception as exc:  # the link may be gone; the drive stops on its own then
            events.append(f"disable failed: {exc!r}")
        # The drive's state after the disable, read until the drive reports it (a sample
        # taken before the drive acted on the frame still shows the quick stop).
        deadline = self.clock.now_ns() + round(_DISABLE_CONFIRM_LIMIT_S * 1e9)
        while True:
            fb, link_ok = self._read(events)
            if not link_ok:
                break
            if fb.state in (DriveState.DISABLED, DriveState.FAULT):
                events.append(f"stop: drive reports {fb.state.value}")
                break
            if self.clock.now_ns() >= deadline:
                events.append(
                    f"stop: drive still reports {fb.state.value} "
                    f"{_DISABLE_CONFIRM_LIMIT_S:g} s after the disable"
                )
                break
            self._record_stop_row(fb, link_ok, events)
            events = []
            self.clock.sleep_until_ns(self.clock.now_ns() + period)
        self._record_stop_row(fb, link_ok, events)

    def _record_stop_row(self, fb: DriveFeedback, link_ok: bool, events: list[str]) -> None:
        """Log one row of the stop sequence (nothing but a zero set-point is commanded)."""
        t = self.time_s
        for e in events:
            self._event(t, e)
        if self.telemetry is None or self._telemetry_failed:
            return
        st = self._supervisor.state
        reasons = st.latched or (Reason.OPERATOR_STOP,)
        notes, self._notes = self._notes, []
        angles: dict[str, Any] = {}
        if self._est_state is not None:
            try:  # what the sensors show while the drive comes to rest
                self._est_state, meas = self._estimator.step(self._est_state, fb)
                angles = {
                    "motor_angle_rad": meas.motor_angle_rad,
                    "knee_angle_rad": meas.knee_angle_rad,
                    "knee_velocity_rad_s": meas.knee_velocity_rad_s,
                    "deflection_rad": meas.deflection_rad,
                    "torque_measured_nm": float(
                        self.torque_loop.estimator.torque(meas.deflection_rad)
                    ),
                }
            except Exception:  # the stop rows are a record, never a new failure
                angles = {}
        row: dict[str, Any] = {
            **angles,
            "t_s": t,
            "cycle": self._index,
            "mode": ModeKind.IDLE.value,
            "blend_weight": 1.0,
            "calibrated": self.calibrated,
            "motor_velocity_cmd_rad_s": 0.0,
            "motor_counts": fb.motor_position_counts,
            "output_counts": fb.output_position_counts,
            "motor_velocity_rad_s": fb.motor_velocity_rad_s,
            "current_a": fb.current_a,
            "statusword": fb.statusword,
            "drive_state": fb.state.value,
            "sample_time_s": fb.timestamp_s,
            "link_ok": link_ok,
            "verdict": (Verdict.SAFE_STOP if st.latched else Verdict.OK).value,
            "reasons": "|".join(r.value for r in reasons),
            "fault_code": st.fault_code,
            "faults": "|".join(f"{f.name}(0x{f.code:04X})" for f in fb.faults),
            "events": "|".join([*notes, *events]),
            "estop": self._estop,
            # deadlines skipped after the loop's last cycle (Runtime.stats counts them)
            "skipped_before": self._skipped_after_last,
        }
        self._skipped_after_last = 0
        self._index += 1
        try:
            self.telemetry.append(row)
        except Exception as exc:  # the log is what failed: the stop itself stands
            self._telemetry_failed = True
            self._event(t, f"stop rows not logged: {one_line(repr(exc))}")

    def _event(self, t: float, text: str) -> None:
        self._events.append((t, text))

    # -------------------------------------------------------------------------------- cycle

    def _begin_calibration(self, then: Mode | None) -> None:
        self._cal_state = None
        self._pending_mode = then
        self._requests.put(("calibrate", None))

    def _drain_requests(self, t: float, inp: ModeInput, events: list[str]) -> None:
        while self._scheduled and self._scheduled[0][0] <= t:
            _, _, action = self._scheduled.pop(0)
            action(self)
        take = self._requests.take
        while (item := take()) is not None:
            kind, value = item
            if kind == "mode":
                if self._sstate.is_latched:
                    events.append(f"mode {value.kind.value} ignored: safe stop latched")
                    continue
                self._running = switch(self._running, value, inp, self.config.blend_s)
                events.append(f"switch {value.kind.value}")
            elif kind == "calibrate":
                if self._sstate.is_latched:  # issue 12: as a mode request is
                    events.append("calibration ignored: safe stop latched")
                    continue
                self._cal_state = self._calibration.initial_state(t)
                self._running = enter(_CalibrationMode(), inp)
                events.append("calibration start")
            elif kind == "estop":
                if value != self._estop:
                    events.append("estop pressed" if value else "estop released")
                self._estop = value
            elif kind == "restart":
                self._restart_request = (value,)
                events.append("restart requested")
            elif kind == "inject":
                fault: RuntimeFault = value
                events.append(f"inject {fault.value}")
                self._start_injection(fault, t)

    def _start_injection(self, fault: RuntimeFault, t: float) -> None:
        c = self.config
        if fault is RuntimeFault.ESTOP:
            self._requests.put(("estop", True))
            self.at(t + c.estop_injection_hold_s, lambda rt: rt.set_estop(False))
            return
        length = {
            RuntimeFault.LOOP_STALL: 0.0,
            RuntimeFault.NAN_SETPOINT: 0.0,
            RuntimeFault.TORQUE_SPIKE: c.spike_injection_s,
            RuntimeFault.OVERRUNS: c.overrun_injection_s,
        }[fault]
        self._injections.append(_Injection(fault, t + length))

    def _active(self, fault: RuntimeFault, t: float) -> bool:
        return any(i.fault is fault and t <= i.until_s for i in self._injections)

    def _read(self, events: list[str]) -> tuple[DriveFeedback, bool]:
        assert self._last_fb is not None
        if self._send_failed:
            self._send_failed = False
            return self._last_fb, False
        try:
            fb = self.drive.read_feedback()
        except DriveUnavailableError as exc:
            self._link_lost(f"link lost: {exc}", events)
            return self._last_fb, False
        except Exception as exc:  # fail closed: any read failure is a lost link
            self._link_lost(f"feedback read failed: {exc!r}", events)
            return self._last_fb, False
        if self._link_down is not None:
            self._link_down = None
            events.append("link restored")
        self._last_fb = fb
        return fb, True

    def _link_lost(self, what: str, events: list[str]) -> None:
        """Log a lost link when it is lost (or fails differently), not every cycle."""
        kind = what.split(":", 1)[0]
        if self._link_down != kind:
            self._link_down = kind
            events.append(what)

    def _cycle(self, due_ns: int, start_ns: int, skipped_before: int) -> dict[str, Any]:
        # The hot path (bench/bench_runtime.py): per-cycle records are named tuples built
        # positionally, enum values read as ``_value_``, no property or helper where a plain
        # attribute does.
        t0_ns = self._t0_ns
        assert t0_ns is not None and self._est_state is not None
        t = (due_ns - t0_ns) * 1e-9
        dt = self._period_s * (1 + skipped_before)
        if self.watchdog is not None:
            self.watchdog.kick(start_ns)
        events: list[str] = []
        fb, link_ok = self._read(events)
        self._est_state, meas = self._estimator.step(self._est_state, fb)
        contact = self.foot_switch.read_contact() if self.foot_switch is not None else None
        inp = ModeInput(
            t,
            dt,
            meas.knee_angle_rad,
            meas.knee_velocity_rad_s,
            self._tau_f,
            contact,
            meas.motor_angle_rad,
        )
        self._drain_requests(t, inp, events)
        if self._notes:
            notes, self._notes = self._notes, []
            events[:0] = notes

        cal_phase = ""
        out = None
        weight = 1.0
        command = _IDLE
        if not self._supervisor.state.latched:
            if self._cal_state is not None and self._cal_state.phase not in _CALIBRATION_OVER:
                command, cal_phase = self._calibration_step(t, fb, inp, events)
                if self.calibrated and cal_phase == _DONE:
                    # New zeros: this cycle's measurement is re-expressed in them, so the
                    # supervisor (started afresh) sees no jump.
                    self._est_state, meas = self._estimator.step(self._est_state, fb)
            else:
                self._running, out, weight = step(self._running, inp)
                command = out.command
            if self._injections and command.kind is _TORQUE:
                if self._active(RuntimeFault.NAN_SETPOINT, t):
                    command = Command(_TORQUE, math.nan)
                elif self._active(RuntimeFault.TORQUE_SPIKE, t):
                    command = Command(_TORQUE, command.value + self.config.spike_injection_nm)
        wd_tripped = self.watchdog is not None and self.watchdog.tripped
        # Date each fresh sample at its SYNC, counted back from this cycle's start by the
        # sample's age at the read: 0 when the SYNC is the first frame the cycle sends; about
        # a period when it went out at the end of the previous cycle (a pipelined driver).
        # The driver's own timestamp (when the answer was complete) carries the bus and
        # thread jitter instead.
        if self._last_stamp is None or fb.timestamp_s != self._last_stamp:
            self._last_stamp = fb.timestamp_s
            self._sample_t = (start_ns - t0_ns) * 1e-9 - fb.sample_age_s
        tau_meas = self._estimate.torque(meas.deflection_rad)
        referenced = self._est_state.zeros.referenced
        sfb = SafetyFeedback(
            t,  # time_s
            self._sample_t,  # sample_time_s
            self._period_s,  # period_s
            fb.state,  # drive_state
            meas.motor_angle_rad,
            meas.knee_angle_rad,
            meas.deflection_rad,
            fb.current_a,
            fb.faults,  # drive_faults
            link_ok,
            referenced,
            skipped_before,  # missed_cycles
            wd_tripped,  # watchdog_tripped
            self._estop,  # estop_pressed
            fb.motor_velocity_rad_s,
            self._sample_t - fb.output_position_age_s,  # output_sample_time_s
            tau_meas,  # measured_torque_nm
        )
        supervisor = self._supervisor
        decision = supervisor.check(sfb, command)
        velocity = math.nan
        tau_f = math.nan
        if decision.verdict is not _SAFE_STOP:
            adm = decision.command
            if adm.kind is _TORQUE:
                runner = self._loop_runner
                if not self._loop_on:
                    runner.reset(
                        torque_loop_state_at(
                            self.torque_loop, meas.motor_angle_rad, meas.knee_angle_rad
                        )
                    )
                    self._loop_on = True
                v, _, _, tau_f, _ = runner.step(
                    adm.value, meas.motor_angle_rad, meas.knee_angle_rad
                )
                self._tau_f = tau_f
            else:
                self._loop_on = False
                v = adm.value if adm.kind is CommandKind.MOTOR_VELOCITY else 0.0
            out_dec = supervisor.check_output(v, t)
            if out_dec.verdict is _SAFE_STOP:
                decision = out_dec
            else:
                velocity = out_dec.command.value
                if out_dec.verdict is Verdict.CLAMP:
                    decision = decision._replace(
                        verdict=Verdict.CLAMP,
                        reasons=tuple(r for r in decision.reasons if r is not Reason.OK)
                        + out_dec.reasons,
                    )
        if decision.verdict is _SAFE_STOP:
            self._loop_on = False
            if decision.newly_latched:
                events.append(
                    "safe stop: "
                    + ", ".join(r.value for r in decision.reasons)
                    + (f" ({decision.detail})" if decision.detail else "")
                )
                self._stop_drive(events)
        else:
            try:
                self.drive.send_velocity(velocity)
            except Exception as exc:  # next cycle sees a lost link and stops
                self._send_failed = True
                events.append(f"send failed: {exc!r}")
        if self._injections:
            c = self.config
            if self._active(RuntimeFault.LOOP_STALL, t):
                self._injections = [
                    i for i in self._injections if i.fault is not RuntimeFault.LOOP_STALL
                ]
                self.clock.sleep_until_ns(self.clock.now_ns() + round(c.stall_injection_s * 1e9))
            if self._active(RuntimeFault.OVERRUNS, t):
                self.clock.sleep_until_ns(start_ns + round(1.2 * c.period_ns))
            self._injections = [i for i in self._injections if t <= i.until_s]
        self.last_decision = decision
        for e in events:
            self._events.append((t, e))

        # The telemetry row; the reasons' text reused while the tuple is the same.
        kind = active_kind(self._running) if not cal_phase else ModeKind.CALIBRATION
        reasons = decision.reasons
        if reasons is not self._reasons_seen:
            self._reasons_seen = reasons
            self._reasons_text = "|".join(r._value_ for r in reasons)
        torque_cmd = decision.command
        nan = math.nan
        return {
            "t_s": t,
            "mode": kind._value_,
            "blend_weight": weight,
            "phase": "" if out is None or out.phase is None else out.phase._value_,
            "calibrated": referenced,
            "calibration_phase": cal_phase,
            "torque_request_nm": command.value if command.kind is _TORQUE else nan,
            "torque_setpoint_nm": torque_cmd.value if torque_cmd.kind is _TORQUE else nan,
            "torque_measured_nm": tau_meas,
            "torque_filtered_nm": tau_f,
            "motor_velocity_cmd_rad_s": velocity,
            "desired_angle_rad": nan if out is None else out.desired_angle_rad,
            "desired_velocity_rad_s": nan if out is None else out.desired_velocity_rad_s,
            "stiffness_nm_per_rad": nan if out is None else out.stiffness_nm_per_rad,
            "damping_nm_s_per_rad": nan if out is None else out.damping_nm_s_per_rad,
            "motor_counts": fb.motor_position_counts,
            "output_counts": fb.output_position_counts,
            "motor_velocity_rad_s": fb.motor_velocity_rad_s,
            "current_a": fb.current_a,
            "statusword": fb.statusword,
            "drive_state": fb.state._value_,
            "sample_time_s": fb.timestamp_s,
            "link_ok": link_ok,
            "motor_angle_rad": meas.motor_angle_rad,
            "knee_angle_rad": meas.knee_angle_rad,
            "knee_velocity_rad_s": meas.knee_velocity_rad_s,
            "knee_speed_rad_s": supervisor.state.knee_speed_rad_s,
            "deflection_rad": meas.deflection_rad,
            "torque_lower_nm": decision.torque_lower_nm,
            "torque_upper_nm": decision.torque_upper_nm,
            "verdict": decision.verdict._value_,
            "reasons": self._reasons_text,
            "fault_code": decision.fault_code,
            "faults": "|".join(f"{f.name}(0x{f.code:04X})" for f in fb.faults) if fb.faults else "",
            "events": "|".join(events) if events else "",
            "estop": self._estop,
        }

    def _calibration_step(
        self, t: float, fb: DriveFeedback, inp: ModeInput, events: list[str]
    ) -> tuple[Command, str]:
        assert self._cal_state is not None and self._est_state is not None
        self._cal_state, co = self._calibration.step(
            self._cal_state,
            time_s=t,
            motor_counts=fb.motor_position_counts,
            output_counts=fb.output_position_counts,
        )
        if co.phase is CalibrationPhase.FAILED:
            events.append(f"calibration failed: {co.error}")
            return Command(CommandKind.IDLE), co.phase.value
        if co.phase is CalibrationPhase.DONE:
            assert co.result is not None
            r = co.result
            self.calibration_result = r
            zeros = Zeros(
                motor_counts=r.motor_zero_counts,
                output_counts=r.output_zero_counts,
                knee_angle_at_zero_rad=self.config.knee_angle_at_calibration_rad,
                referenced=True,
            )
            self._est_state = self._estimator.initial_state(fb, zeros)
            # The supervisor's memory holds unreferenced angles: start it afresh.
            fresh = initial_state()
            fresh.last_time_s = self._sstate.last_time_s
            self._supervisor.state = fresh
            events.append(
                f"calibration done: backlash ±{r.backlash_half_width_rad:.5f} rad "
                f"in {r.duration_s:.2f} s"
            )
            for callback in self._on_calibrated:
                callback(self, r)
            nxt = self._pending_mode
            self._pending_mode = None
            self._running = enter(IdleMode(), inp)
            if nxt is not None:
                self._running = switch(self._running, nxt, inp, self.config.blend_s)
                events.append(f"switch {nxt.kind.value}")
            return Command(CommandKind.IDLE), co.phase.value
        return Command(CommandKind.MOTOR_VELOCITY, co.motor_velocity_rad_s), co.phase.value

    def _stop_drive(self, events: list[str]) -> None:
        for name, action in (
            ("zero set-point", lambda: self.drive.send_velocity(0.0)),
            ("quick stop", self.drive.quick_stop),
        ):
            try:
                action()
            except Exception as exc:  # link gone: the drive's heartbeat time-out stops it
                events.append(f"{name} failed: {exc!r}")

    def _do_restart(self) -> None:
        assert self._restart_request is not None
        (mode,) = self._restart_request
        self._restart_request = None
        t = self.time_s
        if not self._sstate.is_latched:
            self._event(t, "restart: nothing latched")
            return
        if self._estop:
            self._restart_event(t, "restart refused: emergency stop still pressed")
            return
        if self.watchdog is not None:
            self.watchdog.suspend()
        try:
            self.drive.fault_reset()
            self.drive.enable()
            fb = self.drive.read_feedback()
        except Exception as exc:
            self._restart_event(t, f"restart refused: drive did not enable ({one_line(repr(exc))})")
            self._stop_drive([])  # it may have come half way: zero set-point, quick stop
            return
        assert self._est_state is not None
        try:  # a sample the estimator cannot read refuses the restart (fail closed)
            _, meas = self._estimator.step(self._est_state, fb)
        except Exception as exc:
            why = f"feedback not understood ({one_line(repr(exc))})"
            self._restart_event(t, f"restart refused: {why}")
            self._stop_drive([])
            return
        self._last_fb = fb
        sfb = SafetyFeedback(
            time_s=t,
            sample_time_s=fb.timestamp_s,
            period_s=self.config.period_ns * 1e-9,
            drive_state=fb.state,
            motor_angle_rad=meas.motor_angle_rad,
            knee_angle_rad=meas.knee_angle_rad,
            deflection_rad=meas.deflection_rad,
            current_a=fb.current_a,
            drive_faults=fb.faults,
            estop_pressed=self._estop,
        )
        result = self._supervisor.restart(sfb)  # refuses what it does not understand
        if not result.accepted:
            self._restart_event(t, f"restart refused: {result.detail}")
            self._stop_drive([])
            return
        if self.watchdog is not None:
            self.watchdog.reset()
        self._est_state = self._estimator.initial_state(fb, self._est_state.zeros)
        self._loop_on = False
        self._injections = []
        inp = ModeInput(t, 0.0, meas.knee_angle_rad, 0.0)
        nxt = mode or ZeroTorqueMode()
        self._running = enter(IdleMode(), inp)
        if nxt.kind.requires_calibration and not self.calibrated:
            self._event(t, "restart accepted; idle (not calibrated)")
            return
        self._running = switch(self._running, nxt, inp, self.config.blend_s)
        self._event(t, f"restart accepted: {nxt.kind.value}")

    def _restart_event(self, t: float, text: str) -> None:
        """A restart's answer: in the run's events and in the next logged row (where the
        operator console reads why a restart was refused)."""
        self._event(t, text)
        self._notes.append(text)

    def _hold(self, why: str) -> None:
        """End of :meth:`run`: zero set-point (the loop no longer runs), watchdog disarmed."""
        if self.watchdog is not None:
            self.watchdog.suspend()
        if not self._sstate.is_latched:
            try:
                self.drive.send_velocity(0.0)
            except Exception as exc:
                self._event(self.time_s, f"zero set-point failed: {exc!r}")
        self._event(self.time_s, f"run ended: {why}")


@dataclass(frozen=True)
class _CalibrationMode:
    """Placeholder mode shown while the calibration runs (its requests come from the procedure)."""

    @property
    def kind(self) -> ModeKind:
        return ModeKind.CALIBRATION

    def initial_state(self, inp: ModeInput) -> None:
        return None

    def step(self, state: None, inp: ModeInput) -> tuple[None, ModeOutput]:
        return None, ModeOutput(Command(CommandKind.IDLE))
