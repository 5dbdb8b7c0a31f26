"""The safety supervisor: ``check(feedback, command, state, limits) -> (decision, state)``.

Called once per control cycle, before the torque loop turns the torque set-point into a motor
velocity; :func:`check_output` then guards the velocity that is about to be sent. All memory
(previous set-point, encoder history, counters, the latch) is in :class:`SupervisorState`.
The functions :func:`check`, :func:`check_output` and :func:`restart` are pure: they judge a
copy of the state they are given and return it. The runtime, which keeps one state for the
whole run, uses :class:`Supervisor`, the same rules on its own state in place — scalar rules
on slots, no copy, no per-cycle allocation beyond the decision (the budget is a few µs of a
5 ms cycle, ``bench/bench_runtime.py``). The supervisor fails closed: an exception inside a rule,
a value of a type it does not know, or a non-finite sensor reading ends in a latched
``SAFE_STOP`` — never in a command being sent. A latch is cleared only by :func:`restart`,
which the runtime calls on an explicit operator command.

Examples
--------
A torque request above the limit is clamped in the same cycle:

>>> from kneesea.hal import DriveState
>>> lim = SafetyLimits()
>>> fb = SafetyFeedback(time_s=0.0, sample_time_s=0.0, period_s=0.005,
...                     drive_state=DriveState.ENABLED, motor_angle_rad=0.0,
...                     knee_angle_rad=0.3, deflection_rad=0.0, current_a=0.0)
>>> st = initial_state()
>>> d, st = check(fb, Command(CommandKind.TORQUE, 40.0), st, lim)
>>> d.verdict.value, d.command.value, [r.value for r in d.reasons]
('clamp', 2.5, ['torque-limit', 'slew-limit'])

(the slew limit allows 500 N m/s × 5 ms = 2.5 N m from the previous zero). A knee leaving the
hard range (120°) is stopped in that very cycle, and the stop stays latched:

>>> import math
>>> st = initial_state()
>>> for k, deg in enumerate([119.6, 119.8, 120.0, 120.2]):
...     fb_k = fb._replace(time_s=k * 0.005, sample_time_s=k * 0.005,
...                        knee_angle_rad=math.radians(deg))
...     d, st = check(fb_k, Command(CommandKind.TORQUE, 0.0), st, lim)
...     print(deg, d.verdict.value, d.reason.value)
119.6 ok ok
119.8 ok ok
120.0 ok ok
120.2 safe-stop hard-range
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

from kneesea.hal import DriveFault, DriveState, FaultSeverity
from kneesea.safety.limits import TIME_SLACK_S, SafetyLimits
from kneesea.safety.verdict import Command, CommandKind, Decision, Reason, Verdict

__all__ = [
    "RestartRefusal",
    "RestartResult",
    "SafetyFeedback",
    "Supervisor",
    "SupervisorState",
    "check",
    "check_output",
    "initial_state",
    "restart",
]

_IDLE = Command(CommandKind.IDLE, 0.0)
# The enum members the cycle compares with, as module names (one lookup, not two).
_K_IDLE = CommandKind.IDLE
_K_MOTOR_VELOCITY = CommandKind.MOTOR_VELOCITY
_V_OK = Verdict.OK
# A NamedTuple built from all its fields at once, in C (what its ``_make`` does): the cycle's
# OK decisions without the Python ``__new__`` frame.
_tuple_new = tuple.__new__
_OK = (Reason.OK,)
_ENABLED = DriveState.ENABLED
_WARNING = FaultSeverity.WARNING
_NUMBER_TYPES = frozenset((float, int))
_isfinite = math.isfinite


class SafetyFeedback(NamedTuple):
    """What the supervisor sees each cycle, in SI units (the runtime converts the counts).

    An immutable named record, made every cycle (so a :class:`~typing.NamedTuple`, cheap to
    build; ``fb._replace(...)`` gives a changed copy).

    Attributes
    ----------
    time_s
        Host time of this cycle (s).
    sample_time_s
        Timestamp of the drive feedback used this cycle (s); not advancing means stale.
    period_s
        Nominal loop period (s).
    drive_state
        The drive's power state.
    motor_angle_rad
        Motor shaft angle (rad, any zero before calibration).
    knee_angle_rad
        Output (knee) angle (rad), flexion positive; referred to the knee zero once
        ``referenced``.
    deflection_rad
        θ_m/N − θ_l (rad), meaningful once ``referenced``.
    current_a
        Motor current (A).
    drive_faults
        Faults reported with this sample.
    link_ok
        False when no feedback could be read this cycle (the other values are the last ones).
    referenced
        True once the backlash-centring calibration has set the zeros.
    missed_cycles
        Cycles skipped by the loop just before this one.
    watchdog_tripped
        True when the host watchdog stopped the drive during a stall.
    estop_pressed
        Level of the emergency-stop input.
    motor_velocity_rad_s
        Motor velocity measured by the drive (rad/s), ``None`` when it has none; checked
        against the motor encoder's change (a jump the velocity does not show is a spike) and
        against the velocity commands sent (the drive-not-following rule).
    output_sample_time_s
        When the output-encoder value was sampled (s), if not with ``sample_time_s`` (the
        EPOS reads the second encoder by SDO, possibly a cycle older): the output rules act
        only on fresh output samples.
    measured_torque_nm
        The spring torque the deflection shows (N m), ``None`` when not known; checked
        against ``max_measured_torque_nm`` once referenced.
    """

    time_s: float
    sample_time_s: float
    period_s: float
    drive_state: DriveState
    motor_angle_rad: float
    knee_angle_rad: float
    deflection_rad: float
    current_a: float
    drive_faults: tuple[DriveFault, ...] = ()
    link_ok: bool = True
    referenced: bool = True
    missed_cycles: int = 0
    watchdog_tripped: bool = False
    estop_pressed: bool = False
    motor_velocity_rad_s: float | None = None
    output_sample_time_s: float | None = None
    measured_torque_nm: float | None = None


class SupervisorState:
    """Everything the supervisor remembers between cycles (see :func:`initial_state`).

    Mutable, with slots: :class:`Supervisor` updates it in place; the pure functions work on a
    :meth:`copy`. Read it, do not write it (only the supervisor's rules do).
    """

    __slots__ = (
        "ct_count",
        "ct_prev_accel_rad_s2",
        "ct_prev_speed_rad_s",
        "ct_window",
        "fault_code",
        "follow_cycles",
        "follow_error_rad_s",
        "fresh_time_s",
        "knee_change_time_s",
        "knee_history",
        "knee_speed_at_change_rad_s",
        "knee_speed_rad_s",
        "last_output_time_s",
        "last_sample_time_s",
        "last_time_s",
        "latch_detail",
        "latched",
        "latched_time_s",
        "motor_frozen_cycles",
        "output_fresh_time_s",
        "output_frozen_cycles",
        "output_stale_cycles",
        "overrun_span_s",
        "overrun_sum",
        "overruns",
        "prev_knee_angle_rad",
        "prev_motor_angle_rad",
        "prev_motor_velocity_rad_s",
        "prev_torque_nm",
        "prev_velocity2_rad_s",
        "prev_velocity_rad_s",
        "sent_count",
        "stale_cycles",
    )

    def __init__(self) -> None:
        self.latched: tuple[Reason, ...] = ()
        self.latched_time_s = math.nan
        self.fault_code = 0
        self.latch_detail = ""
        self.prev_torque_nm = 0.0
        self.prev_velocity_rad_s = 0.0
        self.prev_velocity2_rad_s = 0.0
        self.sent_count = 0
        self.last_time_s: float | None = None
        self.last_sample_time_s: float | None = None
        self.stale_cycles = 0
        self.fresh_time_s = math.nan
        self.last_output_time_s: float | None = None
        self.output_stale_cycles = 0
        self.output_fresh_time_s = math.nan
        self.prev_motor_angle_rad: float | None = None
        self.prev_knee_angle_rad: float | None = None
        self.prev_motor_velocity_rad_s: float | None = None
        self.knee_history: deque[tuple[float, float]] = deque()
        self.knee_speed_rad_s = 0.0
        self.motor_frozen_cycles = 0
        self.output_frozen_cycles = 0
        self.knee_speed_at_change_rad_s = 0.0
        self.knee_change_time_s = 0.0
        self.overruns: deque[tuple[float, int]] = deque()
        self.overrun_sum = 0
        self.overrun_span_s = 0.0
        self.ct_prev_speed_rad_s: float | None = None
        self.ct_prev_accel_rad_s2 = 0.0
        self.ct_window: deque[bool] = deque()
        self.ct_count = 0
        self.follow_error_rad_s: float | None = None
        self.follow_cycles = 0

    @property
    def is_latched(self) -> bool:
        """True while in the latched safe state."""
        return bool(self.latched)

    @property
    def ct_short(self) -> tuple[bool, ...]:
        """The current/torque rule's window: which recent samples fell short."""
        return tuple(self.ct_window)

    def copy(self) -> SupervisorState:
        """An independent copy."""
        new = SupervisorState.__new__(SupervisorState)
        for name in self.__slots__:
            setattr(new, name, getattr(self, name))
        new.knee_history = deque(self.knee_history)
        new.overruns = deque(self.overruns)
        new.ct_window = deque(self.ct_window)
        return new

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SupervisorState):
            return NotImplemented
        for n in self.__slots__:
            a, b = getattr(self, n), getattr(other, n)
            if a != b and not (a != a and b != b):  # NaN (no latch time) equals NaN
                return False
        return True

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        latched = ",".join(r.value for r in self.latched) or "-"
        return f"SupervisorState(latched={latched}, last_time_s={self.last_time_s})"


class RestartRefusal(enum.Enum):
    """Why a restart was refused (:attr:`RestartResult.refusals`); values are the log's words."""

    ESTOP_PRESSED = "estop-pressed"
    """The emergency stop is still pressed."""
    NO_LINK = "no-link"
    """No feedback could be read from the drive."""
    DRIVE_NOT_ENABLED = "drive-not-enabled"
    """The drive is not in operation enabled (disabled, quick stop, fault or unknown)."""
    DRIVE_FAULT = "drive-fault"
    """The drive still reports a fault (not a warning)."""
    FEEDBACK_NOT_UNDERSTOOD = "feedback-not-understood"
    """The feedback, or one of the values the restart reads, is of a type the supervisor does
    not know (a drive state that is no :class:`~kneesea.hal.DriveState`, a fault that is no
    :class:`~kneesea.hal.DriveFault`): refused, never an exception (fail closed)."""


@dataclass(frozen=True)
class RestartResult:
    """Answer to an explicit restart request.

    Attributes
    ----------
    accepted
        True when the latch was cleared.
    detail
        Why not, when refused (the refusals' texts joined by ``"; "``).
    refusals
        Each reason of a refusal, in the order checked; empty when accepted.
    """

    accepted: bool
    detail: str = ""
    refusals: tuple[RestartRefusal, ...] = ()


def _restart_refusals(fb: object) -> list[tuple[RestartRefusal, str]]:
    """What stands against a restart on feedback ``fb`` (empty: nothing); never raises."""
    if not isinstance(fb, SafetyFeedback):
        return [(RestartRefusal.FEEDBACK_NOT_UNDERSTOOD, f"feedback {fb!r:.80}")]
    found: list[tuple[RestartRefusal, str]] = []
    odd = RestartRefusal.FEEDBACK_NOT_UNDERSTOOD
    estop, link, state, faults = fb.estop_pressed, fb.link_ok, fb.drive_state, fb.drive_faults
    if type(estop) is not bool:
        found.append((odd, f"emergency-stop level {estop!r:.40}"))
    elif estop:
        found.append((RestartRefusal.ESTOP_PRESSED, "emergency stop still pressed"))
    if type(link) is not bool:
        found.append((odd, f"link level {link!r:.40}"))
    elif not link:
        found.append((RestartRefusal.NO_LINK, "no link to the drive"))
    if type(state) is not DriveState:
        found.append((odd, f"drive state {state!r:.40} is no known state"))
    elif state is not DriveState.ENABLED:
        found.append((RestartRefusal.DRIVE_NOT_ENABLED, f"drive is {state.value}"))
    if type(faults) is not tuple:
        found.append((odd, f"drive faults {faults!r:.40}"))
    else:
        if any(not isinstance(f, DriveFault) for f in faults):
            found.append((odd, "unknown fault object"))
        if any(isinstance(f, DriveFault) and f.severity is not _WARNING for f in faults):
            found.append((RestartRefusal.DRIVE_FAULT, "drive still reports a fault"))
    return found


def initial_state() -> SupervisorState:
    """The state before the first cycle: not latched, zero previous set-point."""
    return SupervisorState()


def _finite(*values: object) -> bool:
    """True when each value is a finite ``float`` or ``int`` (not a bool, not a numpy scalar):
    the types checked first, in one pass in C, then finiteness (which cannot raise then)."""
    return _NUMBER_TYPES.issuperset(map(type, values)) and all(map(_isfinite, values))  # type: ignore[arg-type]


def _finite_or_none(*values: object) -> bool:
    """True when each value is ``None`` or a finite number (the optional sensor values)."""
    return _finite(*[v for v in values if v is not None])


class Supervisor:
    """The supervisor of one run: the rules applied to its own :class:`SupervisorState`.

    Parameters
    ----------
    limits
        The limits to enforce.
    state
        The state to start from (default :func:`initial_state`); updated in place.
    """

    __slots__ = ("_knee_keep_s", "_knee_window_s", "_limits", "_stale_s", "_stall_s", "state")

    def __init__(self, limits: SafetyLimits, state: SupervisorState | None = None) -> None:
        if not isinstance(limits, SafetyLimits):
            raise TypeError(f"limits of type {type(limits).__name__}")
        self._limits = limits
        # The time limits with their slack, once (SafetyLimits.is_stale / is_stall per cycle).
        self._stale_s = limits.max_stale_s + TIME_SLACK_S
        self._stall_s = limits.max_stall_s + TIME_SLACK_S
        self._knee_window_s = limits.knee_speed_window_s - TIME_SLACK_S
        self._knee_keep_s = limits.knee_speed_window_s * 2
        self.state = state if state is not None else initial_state()

    @property
    def limits(self) -> SafetyLimits:
        """The limits enforced (fixed for the supervisor's life)."""
        return self._limits

    # ------------------------------------------------------------------ the three calls

    def check(self, feedback: SafetyFeedback, command: Command) -> Decision:
        """Judge one cycle's feedback and requested command (see :func:`check`)."""
        try:
            if type(feedback) is not SafetyFeedback:
                raise TypeError(f"feedback of type {type(feedback).__name__}")
            fb, cmd = feedback, command
            s = self.state
            lim = self._limits
            dt = fb.period_s if s.last_time_s is None else fb.time_s - s.last_time_s
            if s.latched:
                # Keep watching (so the log shows what the sensors do) but send nothing.
                self._monitor(fb)
                s.last_time_s = fb.time_s
                s.prev_velocity_rad_s = 0.0
                return Decision(
                    Verdict.SAFE_STOP,
                    s.latched,
                    _IDLE,
                    fault_code=s.fault_code,
                    detail=s.latch_detail,
                )

            found = self._monitor(fb)
            s.last_time_s = fb.time_s
            kind = cmd.kind if type(cmd) is Command else None
            if found is None and kind is not _K_IDLE:
                if type(kind) is not CommandKind:
                    found = ([Reason.COMMAND_NOT_UNDERSTOOD], [f"command {cmd!r}"], 0)
                elif not (((tc := type(cmd.value)) is float or tc is int) and _isfinite(cmd.value)):
                    found = (
                        [Reason.SETPOINT_NOT_FINITE],
                        [f"{kind.value} set-point {cmd.value!r} rejected"],
                        0,
                    )
                elif fb.drive_state is not _ENABLED:
                    found = (
                        [Reason.DRIVE_STATE],
                        [f"drive is {fb.drive_state.value}, not enabled"],
                        0,
                    )
            elif found is not None:
                reasons, details, code = found
                if type(kind) is not CommandKind:
                    reasons.append(Reason.COMMAND_NOT_UNDERSTOOD)
                    details.append(f"command {cmd!r}")
                elif kind is not _K_IDLE and not _finite(cmd.value):
                    reasons.append(Reason.SETPOINT_NOT_FINITE)
                    details.append(f"{kind.value} set-point {cmd.value!r} rejected")
                elif (
                    kind is not _K_IDLE
                    and fb.drive_state is not _ENABLED
                    and Reason.DRIVE_FAULT not in reasons
                ):
                    reasons.append(Reason.DRIVE_STATE)
                    details.append(f"drive is {fb.drive_state.value}, not enabled")
            if found is not None:
                reasons, details, code = found
                return self._latch(reasons, fb.time_s, code=code, detail="; ".join(details))

            limit = lim.torque_limit_nm
            lo, hi = -limit, limit
            if kind is _K_IDLE:
                s.prev_torque_nm = 0.0
                return Decision(Verdict.OK, _OK, _IDLE, lo, hi)

            if kind is _K_MOTOR_VELOCITY:
                vmax = lim.max_direct_motor_velocity_rad_s
                v = min(max(cmd.value, -vmax), vmax)
                s.prev_torque_nm = 0.0
                if v != cmd.value:
                    return Decision(
                        Verdict.CLAMP,
                        (Reason.VELOCITY_LIMIT,),
                        Command(CommandKind.MOTOR_VELOCITY, v),
                        lo,
                        hi,
                    )
                return _tuple_new(Decision, (_V_OK, _OK, cmd, lo, hi, False, 0, ""))

            tau = cmd.value
            if abs(tau) > lim.max_plausible_torque_request_nm:
                return self._latch(
                    [Reason.SETPOINT_IMPLAUSIBLE],
                    fb.time_s,
                    detail=f"torque request {tau:g} N m beyond any mode's "
                    f"(±{lim.max_plausible_torque_request_nm:g} N m)",
                )
            # min(x, y) and max(x, y) written out as the builtins compute them (``y if y < x else
            # x``, ``y if y > x else x``): the same values, signed zeros included, without the calls.
            if fb.referenced:
                if fb.knee_angle_rad > lim.soft_max_knee_rad:
                    hi = 0.0 if hi > 0.0 else hi  # min(hi, 0.0)
                if fb.knee_angle_rad < lim.soft_min_knee_rad:
                    lo = 0.0 if lo < 0.0 else lo  # max(lo, 0.0)
            mag = lo_lim if (lo_lim := -limit) > tau else tau
            mag = limit if limit < mag else mag  # min(max(tau, -limit), limit)
            step = lim.torque_slew_nm_per_s * (0.0 if dt < 0.0 else dt)  # ... * max(dt, 0.0)
            prev = s.prev_torque_nm
            slewed = down if (down := prev - step) > mag else mag
            slewed = up if (up := prev + step) < slewed else slewed  # min(max(mag, down), up)
            # The previous set-point lies within ±limit, so only the soft range can act here;
            # it wins over the slew limit (no torque pushing further out, at once).
            bounded = lo if lo > slewed else slewed
            bounded = hi if hi < bounded else bounded  # min(max(slewed, lo), hi)
            s.prev_torque_nm = bounded
            if bounded == tau:
                return _tuple_new(Decision, (_V_OK, _OK, cmd, lo, hi, False, 0, ""))
            clamps: list[Reason] = []
            if mag != tau:
                clamps.append(Reason.TORQUE_LIMIT)
            if slewed != mag:
                clamps.append(Reason.SLEW_LIMIT)
            if bounded != slewed:
                clamps.append(Reason.SOFT_RANGE)
            return Decision(
                Verdict.CLAMP, tuple(clamps), Command(CommandKind.TORQUE, bounded), lo, hi
            )
        except Exception as exc:  # fail closed: whatever went wrong, stop
            t = getattr(feedback, "time_s", math.nan)
            return self._latch(
                [Reason.COMMAND_NOT_UNDERSTOOD],
                t if _finite(t) else math.nan,
                detail=f"supervisor could not judge the cycle: {exc!r}",
            )

    def check_output(self, motor_velocity_rad_s: float, time_s: float) -> Decision:
        """Guard the motor-velocity command about to be sent (see :func:`check_output`)."""
        s = self.state
        if s.latched:
            self._remember_sent(0.0)
            return Decision(Verdict.SAFE_STOP, s.latched, _IDLE, fault_code=s.fault_code)
        tv = type(motor_velocity_rad_s)
        if not ((tv is float or tv is int) and _isfinite(motor_velocity_rad_s)):
            return self._latch(
                [Reason.SETPOINT_NOT_FINITE],
                time_s,
                detail=f"motor-velocity command {motor_velocity_rad_s!r} rejected",
            )
        vmax = self._limits.max_motor_velocity_rad_s
        v = float(motor_velocity_rad_s)
        if v > vmax:
            v = vmax
        elif v < -vmax:
            v = -vmax
        s.prev_velocity2_rad_s = s.prev_velocity_rad_s  # remembered for the motor rules
        s.prev_velocity_rad_s = v
        s.sent_count += 1
        if v != motor_velocity_rad_s:
            return Decision(
                Verdict.CLAMP, (Reason.VELOCITY_LIMIT,), Command(CommandKind.MOTOR_VELOCITY, v)
            )
        return _tuple_new(
            Decision,
            (_V_OK, _OK, _tuple_new(Command, (_K_MOTOR_VELOCITY, v)), 0.0, 0.0, False, 0, ""),
        )

    def restart(self, feedback: SafetyFeedback) -> RestartResult:
        """Clear the latch on an explicit restart command (see :func:`restart`)."""
        s = self.state
        if not s.latched:
            return RestartResult(True, "not latched")
        refused = _restart_refusals(feedback)
        if refused:
            why, texts = zip(*refused, strict=True)
            return RestartResult(False, "; ".join(texts), why)
        self.state = initial_state()
        return RestartResult(True)

    def latch(self, reason: Reason, time_s: float, detail: str = "") -> Decision:
        """Latch a safe stop decided outside the rules (a host failure); no-op when latched."""
        if self.state.latched:
            s = self.state
            return Decision(
                Verdict.SAFE_STOP, s.latched, _IDLE, fault_code=s.fault_code, detail=s.latch_detail
            )
        return self._latch([reason], time_s, detail=detail)

    # ------------------------------------------------------------------ internals

    def _remember_sent(self, v: float) -> None:
        s = self.state
        s.prev_velocity2_rad_s = s.prev_velocity_rad_s
        s.prev_velocity_rad_s = v
        s.sent_count += 1

    def _latch(
        self,
        reasons: list[Reason],
        time_s: float,
        *,
        code: int = 0,
        detail: str = "",
        lower: float = 0.0,
        upper: float = 0.0,
    ) -> Decision:
        s = self.state
        s.latched = tuple(reasons)
        s.latched_time_s = time_s
        s.fault_code = code
        s.latch_detail = detail
        s.prev_torque_nm = 0.0
        s.prev_velocity_rad_s = 0.0
        s.prev_velocity2_rad_s = 0.0
        s.sent_count = 0
        s.follow_cycles = 0
        s.follow_error_rad_s = None
        return Decision(
            Verdict.SAFE_STOP,
            tuple(reasons),
            _IDLE,
            lower,
            upper,
            newly_latched=True,
            fault_code=code,
            detail=detail,
        )

    def _monitor(self, fb: SafetyFeedback) -> tuple[list[Reason], list[str], int] | None:
        """Every stop rule; updates the memory. ``None`` when no rule trips, else
        (reasons, details, EMCY code)."""
        s = self.state
        lim = self._limits
        reasons: list[Reason] = []
        details: list[str] = []
        code = 0
        t = fb.time_s
        link_ok = fb.link_ok

        if fb.estop_pressed:
            reasons.append(Reason.ESTOP)
        if not link_ok:
            reasons.append(Reason.LINK_LOST)
            details.append("no feedback from the drive")
        missed = fb.missed_cycles
        period = fb.period_s
        overruns = s.overruns
        if missed == 0 and not overruns and not fb.watchdog_tripped:
            # The common case: no cycle missed now nor within the window, no watchdog: the
            # rules below find no stall and no overrun and only reset the span.
            s.overrun_span_s = 0.0
        else:
            # A stall is a time (SafetyLimits.max_stall_s), the same at every rate: this cycle
            # began (missed + 1) periods after the previous one.
            gap = (missed + 1) * period if missed > 0 and _finite(period) else 0.0
            if fb.watchdog_tripped:
                reasons.append(Reason.LOOP_STALL)
                details.append("host watchdog tripped")
            elif gap > self._stall_s:  # lim.is_stall(gap)
                reasons.append(Reason.LOOP_STALL)
                details.append(
                    f"{missed} cycles missed in one stall: {gap * 1e3:.1f} ms since the previous "
                    f"cycle, beyond {lim.max_stall_s * 1e3:g} ms"
                )
            if missed > 0:
                overruns.append((t, missed))
                s.overrun_sum += missed
            window = lim.overrun_window_s
            while overruns and t - overruns[0][0] >= window:
                s.overrun_sum -= overruns.popleft()[1]
            span = s.overrun_span_s + gap if missed > 0 else 0.0  # overrunning cycles in a row
            s.overrun_span_s = span
            if s.overrun_sum:
                due = window / period if _finite(period) and period > 0 else 1.0
                if s.overrun_sum > lim.max_skipped_fraction * due:
                    reasons.append(Reason.OVERRUNS)
                    details.append(
                        f"{s.overrun_sum} of {due:.0f} deadlines skipped within {window:g} s"
                    )
                elif span >= lim.max_overrun_span_s - TIME_SLACK_S:
                    reasons.append(Reason.OVERRUNS)
                    details.append(
                        f"overrunning cycles in a row for {span * 1e3:.1f} ms "
                        f"(≥ {lim.max_overrun_span_s * 1e3:g} ms)"
                    )

        for fault in fb.drive_faults:
            if not isinstance(fault, DriveFault) or fault.severity is not _WARNING:
                if Reason.DRIVE_FAULT not in reasons:
                    reasons.append(Reason.DRIVE_FAULT)
                if isinstance(fault, DriveFault):
                    code = code or fault.code
                    details.append(f"drive fault {fault.name} (0x{fault.code:04X})")
                else:
                    details.append(f"unknown fault object {fault!r}")
        state = fb.drive_state
        if state is DriveState.FAULT:
            if Reason.DRIVE_FAULT not in reasons:
                reasons.append(Reason.DRIVE_FAULT)
            details.append("drive in fault state")
        elif type(state) is not DriveState:
            reasons.append(Reason.COMMAND_NOT_UNDERSTOOD)
            details.append(f"drive state {state!r}")

        if not link_ok:
            return reasons, details, code
        w1 = fb.motor_velocity_rad_s
        tau = fb.measured_torque_nm
        t_out_given = fb.output_sample_time_s
        # All ten given and finite numbers (the common case) in one pass in C; else the
        # required seven finite numbers and the optional three None or finite.
        values = (
            t,
            fb.sample_time_s,
            period,
            fb.motor_angle_rad,
            fb.knee_angle_rad,
            fb.deflection_rad,
            fb.current_a,
            w1,
            t_out_given,
            tau,
        )
        if (
            not (
                _NUMBER_TYPES.issuperset(map(type, values)) and all(map(_isfinite, values))  # type: ignore[arg-type]
            )
            and not (_finite(*values[:7]) and _finite_or_none(*values[7:]))
        ):
            reasons.append(Reason.SENSOR_NOT_FINITE)
            details.append("non-finite sensor value")
            return reasons, details, code

        # ---- freshness: the motor sample (PDO) and the output sample (SDO) age separately
        last = s.last_sample_time_s
        fresh = last is None or fb.sample_time_s > last
        t_out = fb.sample_time_s if t_out_given is None else t_out_given
        last_out = s.last_output_time_s
        fresh_out = last_out is None or t_out > last_out
        # How long the loop has gone on without: a time (SafetyLimits.max_stale_s), the same at
        # every rate, from the last cycle that had a fresh sample.
        stale = 0 if fresh else s.stale_cycles + 1
        stale_out = 0 if fresh_out else s.output_stale_cycles + 1
        s.stale_cycles = stale
        s.output_stale_cycles = stale_out
        if fresh or not _finite(s.fresh_time_s):
            s.fresh_time_s = t
        if fresh_out or not _finite(s.output_fresh_time_s):
            s.output_fresh_time_s = t
        age, age_out = t - s.fresh_time_s, t - s.output_fresh_time_s
        stale_s = self._stale_s
        if age > stale_s or age_out > stale_s:  # lim.is_stale(age) or lim.is_stale(age_out)
            reasons.append(Reason.FEEDBACK_STALE)
            which = "feedback" if age >= age_out else "output-encoder samples"
            n = stale if age >= age_out else stale_out
            details.append(
                f"{max(age, age_out) * 1e3:.1f} ms ({n} cycles) without fresh {which}, "
                f"beyond {lim.max_stale_s * 1e3:g} ms"
            )

        if fresh:
            prev_motor = s.prev_motor_angle_rad
            self._motor_rules(fb, last, reasons, details)
            self._current_torque_rule(fb, last, prev_motor, reasons, details)
        if fresh_out:
            self._output_rules(fb, t_out, last_out, reasons, details)

        if fb.referenced:
            if abs(fb.deflection_rad) > lim.max_deflection_rad:
                reasons.append(Reason.ENCODER_DISAGREEMENT)
                details.append(
                    f"deflection {fb.deflection_rad:+.3f} rad beyond ±{lim.max_deflection_rad:g}"
                )
            if tau is not None and abs(tau) > lim.max_measured_torque_nm:
                reasons.append(Reason.MEASURED_TORQUE)
                details.append(
                    f"measured torque {tau:+.2f} N m beyond ±{lim.max_measured_torque_nm:g}"
                )
            if not lim.hard_min_knee_rad <= fb.knee_angle_rad <= lim.hard_max_knee_rad:
                reasons.append(Reason.HARD_RANGE)
                details.append(f"knee at {math.degrees(fb.knee_angle_rad):.1f} deg")
        return (reasons, details, code) if reasons else None

    def _motor_rules(
        self, fb: SafetyFeedback, last: float | None, reasons: list[Reason], details: list[str]
    ) -> None:
        """Spike, consistency, frozen and following rules of the motor on a fresh sample."""
        s = self.state
        lim = self._limits
        ts, tm = fb.sample_time_s, fb.motor_angle_rad
        w1 = fb.motor_velocity_rad_s
        w0 = s.prev_motor_velocity_rad_s
        mf = 0
        if s.prev_motor_angle_rad is not None and last is not None:
            dt = ts - last
            dm = tm - s.prev_motor_angle_rad
            if abs(dm) > lim.max_plausible_motor_speed_rad_s * dt:
                reasons.append(Reason.MOTOR_ENCODER_SPIKE)
                details.append(f"motor angle jumped {dm:+.3f} rad in {dt * 1e3:.1f} ms")
            elif w0 is not None and w1 is not None:
                # The travel over the sample lies between the velocities at its ends times its
                # length, within a margin and the uncertainty of the sampling instants.
                # (min and max of two numbers written out: the same values, no calls)
                a0, a1 = abs(w0), abs(w1)
                margin = lim.motor_velocity_consistency_rad_s * dt + lim.sample_jitter_s * (
                    a1 if a1 > a0 else a0
                )
                w_lo, w_hi = (w1, w0) if w1 < w0 else (w0, w1)
                if not w_lo * dt - margin <= dm <= w_hi * dt + margin:
                    reasons.append(Reason.MOTOR_ENCODER_SPIKE)
                    details.append(
                        f"motor angle changed {dm:+.3f} rad in {dt * 1e3:.1f} ms while the "
                        f"drive measured {w0:+.1f} … {w1:+.1f} rad/s"
                    )
            # Frozen: no count while the drive drives the motor (commanded velocity, current)
            # — unless the drive's velocity changed sign over the sample: a reversing motor may
            # end the sample on the count it left (the reversals of a current-limited limit
            # cycle). A frozen encoder freezes the drive's velocity too (0x606C comes from the
            # same encoder: it reads 0), so it never shows such a sign change.
            if (
                dm == 0.0
                and not (w0 is not None and w1 is not None and w0 * w1 < 0.0)
                and abs(s.prev_velocity_rad_s) * dt >= lim.frozen_min_expected_motor_travel_rad
                and abs(fb.current_a) >= lim.frozen_min_current_a
            ):
                mf = s.motor_frozen_cycles + 1
            if mf >= lim.frozen_cycles:
                reasons.append(Reason.MOTOR_ENCODER_FROZEN)
                details.append(
                    f"motor encoder still for {mf} samples at {s.prev_velocity_rad_s:+.1f} rad/s"
                )
        if w1 is not None and fb.drive_state is _ENABLED and s.sent_count >= 2:
            # The drive follows the command: the measured velocity lies near the range of the
            # last two commands sent (a sample reflects the set-point of one or the other), or
            # the motor is on its way there (its velocity changed towards that range since the
            # previous sample).
            g = lim.velocity_command_gain
            c1 = s.prev_velocity_rad_s * g
            c2 = s.prev_velocity2_rad_s * g
            lo, hi = (c1, c2) if c1 <= c2 else (c2, c1)
            if w1 > hi:
                err = w1 - hi
                away = w0 is None or w1 >= w0
            elif w1 < lo:
                err = lo - w1
                away = w0 is None or w1 <= w0
            else:
                err = 0.0
                away = False
            s.follow_error_rad_s = err
            if away and err > lim.following_margin_rad_s:
                s.follow_cycles += 1
            else:
                s.follow_cycles = 0
            if s.follow_cycles >= lim.following_cycles:
                reasons.append(Reason.DRIVE_NOT_FOLLOWING)
                details.append(
                    f"motor at {w1:+.1f} rad/s, {err:.1f} rad/s off the commanded "
                    f"{lo:+.1f} … {hi:+.1f} rad/s for {s.follow_cycles} samples"
                )
        else:
            s.follow_cycles = 0
            s.follow_error_rad_s = None
        s.last_sample_time_s = ts
        s.prev_motor_angle_rad = tm
        s.prev_motor_velocity_rad_s = w1
        s.motor_frozen_cycles = mf

    def _current_torque_rule(
        self,
        fb: SafetyFeedback,
        last: float | None,
        prev_motor_angle_rad: float | None,
        reasons: list[Reason],
        details: list[str],
    ) -> None:
        """The current/torque consistency rule on a fresh motor sample (``safety.drivetrain``).

        The motor's speed is the drive's measured velocity (or, without one, the motor encoder's
        change over the sample); its acceleration, the change of that speed over the sample, is
        bounded by the larger of the last two such changes (a current transient may lead the
        velocity by a sample). Counts only while referenced and enabled.
        """
        s = self.state
        b = self._limits.drivetrain
        if last is None or prev_motor_angle_rad is None or not fb.sample_time_s > last:
            s.ct_prev_speed_rad_s = None
            s.ct_prev_accel_rad_s2 = 0.0
            return
        dt = fb.sample_time_s - last
        if fb.motor_velocity_rad_s is not None:
            speed = fb.motor_velocity_rad_s
        else:
            speed = (fb.motor_angle_rad - prev_motor_angle_rad) / dt
        w0 = s.ct_prev_speed_rad_s
        accel = 0.0 if w0 is None else (speed - w0) / dt
        prev_accel = s.ct_prev_accel_rad_s2
        s.ct_prev_speed_rad_s = speed
        s.ct_prev_accel_rad_s2 = accel
        window = s.ct_window
        if w0 is None or not (fb.referenced and fb.drive_state is _ENABLED):
            window.clear()
            s.ct_count = 0
            return
        a = abs(accel)
        pa = abs(prev_accel)
        shortfall = b.shortfall_of(fb.current_a, speed, a if a > pa else pa, fb.deflection_rad)
        short = shortfall > b.margin_nm
        window.append(short)
        s.ct_count += short
        if len(window) > b.window_cycles:
            s.ct_count -= window.popleft()
        if s.ct_count >= b.min_cycles:
            reasons.append(Reason.CURRENT_TORQUE_MISMATCH)
            details.append(
                f"current {fb.current_a:+.2f} A implies {shortfall:.1f} N m more spring torque "
                f"than the deflection {fb.deflection_rad:+.4f} rad shows, in {s.ct_count} of "
                f"the last {len(window)} samples (margin {b.margin_nm:.2f} N m)"
            )

    def _output_rules(
        self,
        fb: SafetyFeedback,
        t_out: float,
        last_out: float | None,
        reasons: list[Reason],
        details: list[str],
    ) -> None:
        """Spike, speed and frozen rules of the output (knee) encoder on a fresh sample."""
        s = self.state
        lim = self._limits
        th = fb.knee_angle_rad
        hist = s.knee_history
        if s.prev_knee_angle_rad is None or last_out is None:
            s.last_output_time_s = t_out
            s.prev_knee_angle_rad = th
            hist.clear()
            hist.append((t_out, th))
            s.knee_change_time_s = t_out
            return
        dt = t_out - last_out
        dk = th - s.prev_knee_angle_rad
        # Either sample may be dated up to sample_jitter_s wrong: a time, so one count between
        # two samples dated 0.1 ms apart (at 1 kHz) is not 31 rad/s of knee speed.
        bound = lim.max_plausible_knee_speed_rad_s * (dt + lim.sample_jitter_s)
        spike = abs(dk) > bound
        if spike:
            reasons.append(Reason.OUTPUT_ENCODER_SPIKE)
            details.append(
                f"output angle jumped {dk:+.4f} rad in {dt * 1e3:.1f} ms (beyond {bound:.3f} rad)"
            )

        # Knee speed: finite difference over a window of at least knee_speed_window_s (with
        # the time slack: two samples 10 ms apart in floating point are 10 ms apart).
        window = self._knee_window_s  # lim.knee_speed_window_s - TIME_SLACK_S
        ref = hist[0]
        for sample in reversed(hist):
            if t_out - sample[0] >= window:
                ref = sample
                break
        hist.append((t_out, th))
        keep = self._knee_keep_s + dt  # lim.knee_speed_window_s * 2 + dt
        while t_out - hist[0][0] > keep:
            hist.popleft()
        speed = abs(th - ref[1]) / (t_out - ref[0]) if t_out > ref[0] else 0.0
        if not spike and speed > lim.max_knee_speed_rad_s:
            reasons.append(Reason.OVERSPEED)
            details.append(f"knee speed {speed:.2f} rad/s > {lim.max_knee_speed_rad_s:.2f}")

        # Frozen: since the last count change the knee, decelerating at most at
        # max_knee_deceleration from (its speed then − the estimate's uncertainty), must have
        # travelled far enough to cross an encoder edge.
        if dk == 0.0:
            a = lim.max_knee_deceleration_rad_s2
            v_low = max(0.0, s.knee_speed_at_change_rad_s - lim.knee_speed_uncertainty_rad_s)
            tau = t_out - s.knee_change_time_s
            travel = v_low * tau - 0.5 * a * tau**2 if v_low > a * tau else v_low**2 / (2 * a)
            s.output_frozen_cycles = (
                s.output_frozen_cycles + 1 if travel >= lim.frozen_min_knee_travel_rad else 0
            )
        else:
            s.output_frozen_cycles = 0
            s.knee_speed_at_change_rad_s = speed
            s.knee_change_time_s = t_out
        if s.output_frozen_cycles >= lim.frozen_cycles:
            reasons.append(Reason.OUTPUT_ENCODER_FROZEN)
            details.append(
                f"output encoder still for {s.output_frozen_cycles} samples after "
                f"{s.knee_speed_at_change_rad_s:.2f} rad/s"
            )
        s.last_output_time_s = t_out
        s.prev_knee_angle_rad = th
        s.knee_speed_rad_s = speed


# ---------------------------------------------------------------------- the pure functions


def _working_copy(state: object) -> SupervisorState:
    return state.copy() if isinstance(state, SupervisorState) else initial_state()


def check(
    feedback: SafetyFeedback,
    command: Command,
    state: SupervisorState,
    limits: SafetyLimits,
) -> tuple[Decision, SupervisorState]:
    """Judge one cycle's feedback and requested command.

    Parameters
    ----------
    feedback
        This cycle's observation.
    command
        What the active mode requests.
    state
        The state returned by the previous call (or :func:`initial_state`); not changed.
    limits
        The limits to enforce.

    Returns
    -------
    decision, state
        The verdict with the admissible command, and the new state.
    """
    work = _working_copy(state)
    if not isinstance(limits, SafetyLimits):
        t = getattr(feedback, "time_s", math.nan)
        sup = Supervisor(SafetyLimits(), work)
        decision = sup._latch(
            [Reason.COMMAND_NOT_UNDERSTOOD],
            t if _finite(t) else math.nan,
            detail=f"supervisor could not judge the cycle: limits of type {type(limits).__name__}",
        )
        return decision, sup.state
    sup = Supervisor(limits, work)
    return sup.check(feedback, command), sup.state


def check_output(
    motor_velocity_rad_s: float, state: SupervisorState, limits: SafetyLimits, time_s: float
) -> tuple[Decision, SupervisorState]:
    """Guard the motor-velocity command about to be sent (after the torque loop).

    Non-finite → latched safe stop (never sent); beyond ``max_motor_velocity_rad_s`` →
    clamped. The sent value is remembered for the frozen-encoder and following rules.
    """
    sup = Supervisor(limits, _working_copy(state))
    return sup.check_output(motor_velocity_rad_s, time_s), sup.state


def restart(
    feedback: SafetyFeedback, state: SupervisorState, limits: SafetyLimits
) -> tuple[RestartResult, SupervisorState]:
    """Clear the latch on an explicit restart command, if the cause is gone.

    Refused while the emergency stop is pressed, the link is down, the drive is not enabled
    (the runtime resets and enables it first) or the drive still reports a fault; a feedback
    the supervisor does not understand (a drive state that is no ``DriveState``, an unknown
    fault object) is refused too (:attr:`RestartRefusal.FEEDBACK_NOT_UNDERSTOOD`), never
    raised. The answer names each reason (:attr:`RestartResult.refusals`). The memory
    of previous samples is cleared, so the next cycle starts afresh from a zero set-point.
    """
    sup = Supervisor(limits, _working_copy(state))
    return sup.restart(feedback), sup.state
