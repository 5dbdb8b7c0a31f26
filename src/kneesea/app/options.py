"""The kinds of command-line values, each validated one way by every command that takes it.

A torque is a torque whether ``kneesea run --torque`` or another command asks for it: each
kind of value (:class:`OptionKind`) has one rule, most of them the very rule of the parameter
object the value ends up in (an impedance option is checked by
:class:`~kneesea.control.impedance.ImpedanceLaw`'s rule, a loop rate by
:class:`~kneesea.model.params.ControlLoopParams`'s), so ``--torque nan`` is refused as
``--stiffness nan`` is, before anything starts. Commands attach a kind to an option with
``callback=KIND.callback``; the refusal is an :class:`~kneesea.model.validation.InputError`
naming the option, which :mod:`kneesea.app.errors` prints as one line with exit code 2.

Paths have kinds too: :data:`OUTPUT_FILE` and :data:`OUTPUT_DIR` refuse a directory given for
a file (and the reverse) before any computation, and create missing parent directories.

Examples
--------
>>> TORQUE_NM.check("--torque", 4.995)
4.995
>>> TORQUE_NM.check("--torque", float("nan"))
Traceback (most recent call last):
...
kneesea.model.validation.InputError: --torque = nan is not allowed: torque (N m) must be a number in [-15, 15] (the supervisor's torque limit, SafetyLimits.torque_limit_nm)
>>> check_injection_times((("estop", 99.0),), duration_s=1.5)
Traceback (most recent call last):
...
kneesea.model.validation.InputError: --inject = 'estop@99' is not allowed: the time must lie in [0, 1.5) s, within the run's --duration
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import importlib
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from kneesea.model.validation import (
    NO_VALUE,
    InputError,
    IntRange,
    ParameterError,
    Positive,
    Range,
    Rule,
)

E = TypeVar("E", bound=enum.Enum)

__all__ = [
    "CAN_INTERFACE",
    "COHERENCE",
    "DAMPING_NM_S_PER_RAD",
    "DESIGN_FILE",
    "DURATION_S",
    "FREQUENCY_HZ",
    "GAIN",
    "GAIT_CYCLE_S",
    "HUMAN_STIFFNESS_NM_PER_RAD",
    "LOG_DIR",
    "LOOP_RATE_HZ",
    "MAX_STALL_S",
    "MONTE_CARLO_SAMPLES",
    "NEW_LOG_DIR",
    "OUTPUT_DIR",
    "OUTPUT_FILE",
    "OVERLAP",
    "PAPER_SPRING",
    "RECORDING_FILE",
    "SAFETY_FACTOR",
    "SAMPLING_RATE_HZ",
    "SCHEDULER",
    "SEGMENT_LENGTH",
    "SPRING_ELEMENTS",
    "SPRING_LENGTH_MM",
    "SPRING_STIFFNESS_NM_PER_RAD",
    "SPRING_THICKNESS_MM",
    "STIFFNESS_NM_PER_RAD",
    "TOLERANCE",
    "TORQUE_AMPLITUDE_NM",
    "TORQUE_FREQUENCY_HZ",
    "TORQUE_NM",
    "WORKERS",
    "OptionKind",
    "PathKind",
    "check_injection_times",
    "choose",
    "field_rule",
]


def field_rule(cls: type, name: str) -> Rule:
    """The validation rule of the field ``name`` of the parameter dataclass ``cls``."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            rule = f.metadata.get("rule")
            if isinstance(rule, Rule):
                return rule
    raise LookupError(f"{cls.__name__}.{name} has no validation rule")


@dataclass(frozen=True)
class OptionKind:
    """A kind of command-line value: what it is (with its unit) and its one rule.

    Attributes
    ----------
    quantity
        What the value is, with its unit, e.g. ``"torque (N m)"``.
    rule_of
        Returns the rule (usually that of the parameter object the value is passed to); it is
        called once, at the first check, so that ``kneesea --help`` imports nothing heavy.
    """

    quantity: str
    rule_of: Callable[[], Rule]

    @functools.cached_property
    def rule(self) -> Rule:
        """The rule."""
        return self.rule_of()

    def check(self, option: str, value: Any) -> Any:
        """``value`` validated (and coerced) for the option named ``option``; None passes."""
        if value is None:
            return None
        try:
            return self.rule.check(option, self.quantity, value)
        except ParameterError:
            raise InputError(
                option, value, f"{self.quantity} must be {self.rule.describe()}"
            ) from None

    def callback(self, ctx: Any, param: Any, value: Any) -> Any:
        """A typer/click option callback: ``typer.Option(..., callback=KIND.callback)``."""
        if ctx is not None and getattr(ctx, "resilient_parsing", False):
            return value
        name = max(getattr(param, "opts", None) or [f"--{param.name}"], key=len)
        if isinstance(value, list | tuple):
            return type(value)(self.check(name, v) for v in value)
        return self.check(name, value)


@dataclass(frozen=True)
class PathKind:
    """A kind of path option: an output file, an output directory, or a new telemetry log."""

    what: str
    directory: bool
    new_log: bool = False
    """A directory that must not hold a telemetry log already (``kneesea run --log``)."""
    existing: bool = False
    """An input: the file (or directory) must exist (its reader checks its content)."""

    def check(self, option: str, value: Any) -> Any:
        """``value`` (a path) if it can be written as this kind; nothing is created yet."""
        from kneesea.model.files import output_dir, output_file

        if value is None:
            return None
        if self.existing:
            from kneesea.model.files import existing_dir, existing_file

            find = existing_dir if self.directory else existing_file
            try:
                find(Path(value), what=self.what)
            except InputError as err:
                raise InputError(option, str(value), err.allowed) from None
            return value
        if self.new_log:
            from kneesea.runtime.telemetry import holds_log

            if holds_log(value):
                raise InputError(option, str(value), "holds a log already; choose a new path")
        try:
            make = output_dir if self.directory else output_file
            make(Path(value), what=self.what, create=False)  # checked; written later
            return value
        except InputError as err:
            raise InputError(option, str(value), err.allowed) from None

    def callback(self, ctx: Any, param: Any, value: Any) -> Any:
        """A typer/click option (or argument) callback."""
        if ctx is not None and getattr(ctx, "resilient_parsing", False):
            return value
        if getattr(param, "param_type_name", "") == "argument":
            try:  # an argument is named by its value: "FILE: no such file"
                return self.check("", value)
            except InputError as err:
                raise InputError(str(value), NO_VALUE, err.allowed) from None
        name = max(getattr(param, "opts", None) or [f"--{param.name}"], key=len)
        return self.check(name, value)


def _rule(module: str, cls: str, name: str) -> Callable[[], Rule]:
    def get() -> Rule:
        return field_rule(getattr(importlib.import_module(module), cls), name)

    return get


def _torque_limit() -> float:
    from kneesea.safety.limits import SafetyLimits

    return float(SafetyLimits().torque_limit_nm)


_WHY_TORQUE = "the supervisor's torque limit, SafetyLimits.torque_limit_nm"

TORQUE_NM = OptionKind(
    "torque (N m)", lambda: Range(-_torque_limit(), _torque_limit(), why=_WHY_TORQUE)
)
"""A torque set-point (N m): within the supervisor's torque limit."""
TORQUE_AMPLITUDE_NM = OptionKind(
    "torque amplitude (N m)", lambda: Range(0.0, _torque_limit(), why=_WHY_TORQUE)
)
"""The amplitude of a torque sine (N m)."""
TORQUE_FREQUENCY_HZ = OptionKind(
    "frequency (Hz)",
    lambda: Range(0.0, 20.0, low_open=True, why="the paper's torque chirp spans 0-20 Hz"),
)
"""The frequency of a torque reference (Hz)."""
STIFFNESS_NM_PER_RAD = OptionKind(
    "stiffness (N m/rad)",
    _rule("kneesea.control.impedance", "ImpedanceLaw", "stiffness_nm_per_rad"),
)
"""A rendered (virtual) stiffness k_v (N m/rad): the rule of ImpedanceLaw."""
DAMPING_NM_S_PER_RAD = OptionKind(
    "damping (N m s/rad)",
    _rule("kneesea.control.impedance", "ImpedanceLaw", "damping_nm_s_per_rad"),
)
"""A rendered (virtual) damping b_v (N m s/rad): the rule of ImpedanceLaw."""
HUMAN_STIFFNESS_NM_PER_RAD = OptionKind(
    "knee stiffness (N m/rad)", _rule("kneesea.sim.loads", "HumanParams", "stiffness_nm_per_rad")
)
"""The simulated person's knee stiffness (N m/rad): the rule of HumanParams."""
DURATION_S = OptionKind(
    "duration (s)", lambda: Range(0.0, 86_400.0, low_open=True, why="at most a day")
)
"""A run time (s)."""
GAIT_CYCLE_S = OptionKind(
    "gait cycle (s)", _rule("kneesea.model.requirements", "RequirementParams", "cycle_duration_s")
)
"""A gait-cycle duration (s): the rule of RequirementParams.cycle_duration_s."""


class _LoopRate(Rule):
    """The rule of ControlLoopParams.rate_hz, and the paper loop's Nyquist rule with it."""

    def __init__(self) -> None:
        from kneesea.model.params import ControlLoopParams, paper_control_loop

        self.range = field_rule(ControlLoopParams, "rate_hz")
        self.cutoff_hz = paper_control_loop().torque_filter_cutoff_hz

    def check(self, owner: str, field: str, value: object) -> float:
        rate = float(self.range.check(owner, field, value))  # type: ignore[arg-type]
        if rate <= 2.0 * self.cutoff_hz:
            raise ParameterError(owner, field, value, f"must be {self.describe()}")
        return rate

    def describe(self) -> str:
        return (
            f"{self.range.describe()} and above {2 * self.cutoff_hz:g} Hz (the Nyquist rate of "
            f"the {self.cutoff_hz:g} Hz torque filter)"
        )


LOOP_RATE_HZ = OptionKind("loop rate (Hz)", _LoopRate)
"""The PC loop rate (Hz): the rule of ControlLoopParams.rate_hz with the paper's filter."""


def _paper_springs() -> Rule:
    from kneesea.model.params import PAPER_SPRING_IDS

    return IntRange(min(PAPER_SPRING_IDS), max(PAPER_SPRING_IDS))


PAPER_SPRING = OptionKind("paper spring", _paper_springs)
"""Spring 1, 2 or 3 of the paper (kneesea.model.params.PAPER_SPRING_IDS)."""
MAX_STALL_S = OptionKind(
    "longest loop stall (s)", _rule("kneesea.safety.limits", "SafetyLimits", "max_stall_s")
)
"""The longest loop stall (s) before the host watchdog stops the drive: the rule of
SafetyLimits.max_stall_s."""


def _workers() -> Rule:
    from kneesea.cluster import MAX_WORKERS

    return IntRange(1, MAX_WORKERS)


def _scheduler() -> Rule:
    from kneesea.cluster import SchedulerAddress

    return SchedulerAddress()


WORKERS = OptionKind("worker processes", _workers)
"""A number of local Dask worker processes (``--workers N``): 1 to kneesea.cluster.MAX_WORKERS."""
SCHEDULER = OptionKind("Dask scheduler address", _scheduler)
"""A running Dask scheduler (``--scheduler ADDRESS``): the rule of kneesea.cluster.SchedulerAddress."""
MONTE_CARLO_SAMPLES = OptionKind("Monte Carlo samples", lambda: IntRange(1, 1_000_000))
"""A number of Monte Carlo samples (``kneesea robustness --samples``)."""
SAMPLING_RATE_HZ = OptionKind(
    "sampling rate (Hz)", lambda: Range(1e-3, 1e7, why="a sample per 1000 s to 10 MHz")
)
"""The sampling rate of a recording (Hz)."""
FREQUENCY_HZ = OptionKind(
    "frequency (Hz)", lambda: Range(0.0, 1e7, low_open=True, why="up to 10 MHz")
)
"""A frequency of analysis (Hz)."""
COHERENCE = OptionKind("coherence (-)", lambda: Range(0.0, 1.0))
"""A coherence threshold (-)."""
GAIN = OptionKind("gain (-)", Positive)
"""A gain (-), finite and > 0."""
OVERLAP = OptionKind(
    "overlap (-)", _rule("kneesea.identification.frf", "FRFSettings", "overlap_fraction")
)
"""A Welch segment overlap (-): the rule of FRFSettings."""
SEGMENT_LENGTH = OptionKind(
    "samples per segment", _rule("kneesea.identification.frf", "FRFSettings", "segment_length")
)
"""Samples per Welch segment: the rule of FRFSettings."""


class _Millimetres(Rule):
    """A length rule in metres, applied to (and described in) millimetres."""

    def __init__(self, inner: Rule) -> None:
        self.inner = inner

    def check(self, owner: str, field: str, value: object) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ParameterError(owner, field, value, "must be a number")
        self.inner.check(owner, field, float(value) * 1e-3)
        return float(value)

    def describe(self) -> str:
        if isinstance(self.inner, Range):
            r = self.inner
            return "a number in " + _interval_mm(r.low, r.high, r.low_open, r.high_open)
        return self.inner.describe() + " (in metres)"


def _interval_mm(low: float, high: float, low_open: bool, high_open: bool) -> str:
    return f"{'(' if low_open else '['}{low * 1e3:g}, {high * 1e3:g}{')' if high_open else ']'} mm"


SPRING_THICKNESS_MM = OptionKind(
    "spring thickness E (mm)",
    lambda: _Millimetres(
        field_rule(importlib.import_module("kneesea.spring.geometry").SpringGeometry, "thickness_m")
    ),
)
"""The thickness of a torsion spring (mm): the rule of SpringGeometry.thickness_m."""
SPRING_LENGTH_MM = OptionKind(
    "spring dimension (mm)",
    lambda: _Millimetres(
        field_rule(
            importlib.import_module("kneesea.spring.geometry").SpringGeometry, "corner_radius_m"
        )
    ),
)
"""A dimension of a torsion spring (mm): the rule of SpringGeometry's lengths."""
SPRING_ELEMENTS = OptionKind(
    "flexible elements", _rule("kneesea.spring.geometry", "SpringGeometry", "n_elements")
)
"""The number of flexible elements of a torsion spring: the rule of SpringGeometry."""
SPRING_STIFFNESS_NM_PER_RAD = OptionKind(
    "spring stiffness (N m/rad)",
    _rule("kneesea.model.params", "SpringParams", "model_stiffness_nm_per_rad"),
)
"""A torsion spring's stiffness (N m/rad): the rule of SpringParams."""
TOLERANCE = OptionKind("relative tolerance (-)", lambda: Range(0.0, 1.0, low_open=True))
"""A relative tolerance (-), in (0, 1]."""
SAFETY_FACTOR = OptionKind(
    "safety factor (-)", lambda: Range(0.0, 100.0, low_open=True, why="the paper's is 1.8")
)
"""A required safety factor against yield (-)."""


class _OneOf(Rule):
    """One of a set of names (e.g. python-can's interfaces)."""

    def __init__(self, names: Iterable[str]) -> None:
        self.names = tuple(sorted(names))

    def check(self, owner: str, field: str, value: object) -> str:
        if not isinstance(value, str) or value not in self.names:
            raise ParameterError(owner, field, value, f"must be {self.describe()}")
        return value

    def describe(self) -> str:
        return "one of " + ", ".join(self.names)


def _can_interfaces() -> Rule:
    import can

    return _OneOf(can.interfaces.VALID_INTERFACES)


CAN_INTERFACE = OptionKind("python-can interface", _can_interfaces)
"""A python-can interface name (``socketcan``, ``pcan``, ``virtual``…)."""

OUTPUT_FILE = PathKind("output file", directory=False)
"""An output file: not a directory, and its directory can be made."""
OUTPUT_DIR = PathKind("output directory", directory=True)
"""An output directory: not a file, writable or creatable."""
DESIGN_FILE = PathKind("kneesea design file (JSON)", directory=False, existing=True)
"""A controller design saved by ``kneesea synth --out``."""
RECORDING_FILE = PathKind("CSV or Parquet recording", directory=False, existing=True)
"""A recording to identify."""
LOG_DIR = PathKind("telemetry log directory", directory=True, existing=True)
"""An existing telemetry log."""
NEW_LOG_DIR = PathKind("telemetry log directory", directory=True, new_log=True)
"""The directory of a new telemetry log: not a file, and not holding a log already."""


def choose(enum_type: type[E], option: str, value: Any) -> E:
    """The member of ``enum_type`` whose value is ``value``, or an error listing the values."""
    if isinstance(value, enum_type):
        return value
    try:
        return enum_type(value)
    except ValueError:
        allowed = ", ".join(str(m.value) for m in enum_type)
        raise InputError(option, value, f"must be one of {allowed}") from None


def check_injection_times(
    injections: Iterable[tuple[str, float]], *, duration_s: float, option: str = "--inject"
) -> None:
    """Refuse an injection time outside the run, [0, duration): it would never happen."""
    for name, t in injections:
        if not (math.isfinite(t) and 0.0 <= t < duration_s):
            raise InputError(
                option,
                f"{name}@{t:g}",
                f"the time must lie in [0, {duration_s:g}) s, within the run's --duration",
            )
