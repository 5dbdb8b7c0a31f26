"""Configuration of the paper's experiments: hardware, simulator, people, signals, records.

Every number an experiment uses that is not a definition of the experiment itself (the paper's
b_v, k_v, chirp, gait cycles are in :mod:`kneesea.experiments.registry` and here as defaults)
is a field of :class:`ExperimentConfig`, so a user can change it — the drive's current limit,
the gear's friction, the operator's arm impedance, the record lengths — and see what it does to
the numbers. Nothing is tuned to the paper: where a value is an assumption it says so.

Overrides use dotted paths into the nested frozen dataclasses (validated by each class):

>>> cfg = ExperimentConfig()
>>> cfg2 = apply_overrides(cfg, {"sea.drive.peak_current_a": 20.0, "gait.push_torque_nm": 3})
>>> cfg2.sea.drive.peak_current_a, cfg2.gait.push_torque_nm
(20.0, 3.0)
>>> apply_overrides(cfg, {"sea.drive.peak_amps": 1.0})
Traceback (most recent call last):
...
kneesea.experiments.config.OverrideError: sea.drive.peak_amps: DriveParams has no field 'peak_amps' (fields: name, supply_voltage_v, max_output_voltage_fraction, continuous_current_a, peak_current_a, current_loop_rate_hz)
>>> ExperimentConfig.quick().operator.duration_s
60.0
"""

from __future__ import annotations

import dataclasses
import enum
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from kneesea.experiments.engine import Engine
from kneesea.identification import ChirpSpec, FRFSettings, RandomSpec, Window
from kneesea.identification.gain import check_band
from kneesea.identification.uncertainty import DEFAULT_MIN_COHERENCE
from kneesea.model.params import (
    ControlLoopParams,
    LegParams,
    SEAParams,
    SpringParams,
    paper_control_loop,
    paper_sea,
    paper_spring,
    si,
)
from kneesea.model.validation import (
    NO_VALUE,
    InputError,
    IntRange,
    NonNegative,
    ParameterError,
    Range,
    Validated,
    one_line,
)
from kneesea.safety import SafetyLimits
from kneesea.sim import HumanParams, SimOptions
from kneesea.units import deg_to_rad

__all__ = [
    "CommandClamp",
    "ExperimentConfig",
    "GaitConfig",
    "OperatorConfig",
    "OverrideError",
    "PeopleConfig",
    "SpringTestConfig",
    "apply_overrides",
    "flatten",
]


class OverrideError(InputError):
    """A dotted override names no field, or its value is not allowed (one line: the path,
    the value, what is allowed)."""


class CommandClamp(enum.Enum):
    """What the PC's clamp on the motor-velocity command limits (matters only as built).

    The torque loop clamps its command at the motor's maximum speed (8200 rpm = 858.7 rad/s).
    Read as built, the command's number reaches the drive as rpm, so a clamp on the number
    858.7 would limit the motor to 858.7 rpm — the output to 5.7 rpm (0.6 rad/s), far below
    the knee speeds of Fig. 18's walk, which the paper's orthosis followed. The paper does not
    say whether its software clamped.
    """

    PHYSICAL_SPEED = "physical-speed"
    """The clamp limits the physical motor speed to the motor's maximum in both readings (as
    built its number is 8200, read as 8200 rpm). The default."""
    COMMAND_VALUE = "command-value"
    """The clamp limits the number sent (858.7) whatever the drive reads."""


@dataclass(frozen=True, kw_only=True)
class SpringTestConfig(Validated):
    """Section 3.1: position steps against the torque sensor, and the one-pulse backlash probe.

    Attributes
    ----------
    step_rad
        Worm-wheel position step (rad); paper: 0.14°.
    step_duration_s
        How long each step is held (s); paper: 10 s. The regression uses the last half.
    max_deflection_rad
        Largest commanded wheel angle (rad): the paper does not give the range of Fig. 7;
        0.06 rad (about ±6 N m) is assumed.
    position_gain_per_s
        Gain of the PC's worm-wheel position loop (1/s); the paper's position profile was run
        by the device, its loop is not described.
    probe_speed_rad_s
        Wheel speed of the one-pulse backlash probe (rad/s at the output): "slowly".
    probe_inertia_kg_m2
        Inertia on the free output shaft during the probe (kg m²), the bare output flange;
        an assumption (not published).
    probe_damping_nm_s_per_rad
        Viscous friction of the output's bearings during the probe (N m s/rad), an
        assumption. The procedure relies on the output staying where the first pulse left it
        (just past a count edge) while the wheel crosses the play; on the device friction holds
        it. The simulated flange has viscous friction only, and the simulator couples wheel and
        output across the dead zone by about k_s h/2 (its held nonlinear remainder, h the fine
        step); with 0.05 N m s/rad the output drifts back over the edge early and the estimate
        halves, with 0.2 or more it is within a few percent.
    """

    step_rad: float = si("position step (rad)", default=deg_to_rad(0.14))
    step_duration_s: float = si("duration of each step (s)", default=10.0)
    max_deflection_rad: float = si("largest commanded wheel angle (rad)", default=0.06)
    position_gain_per_s: float = si("position-loop gain (1/s)", default=20.0)
    probe_speed_rad_s: float = si("backlash-probe wheel speed (rad/s)", default=0.002)
    probe_inertia_kg_m2: float = si("output inertia during the probe (kg m^2)", default=2e-3)
    probe_damping_nm_s_per_rad: float = si(
        "output bearing damping during the probe (N m s/rad)", default=0.5
    )


@dataclass(frozen=True, kw_only=True)
class OperatorConfig(Validated):
    """The simulated operator who moves the output shaft in section 4.4's experiments.

    The paper: "The input signals ... were generated by a human operator by imposing
    oscillating movements to the SEA output shaft." kneesea's operator intends a band-limited
    random angle (:class:`~kneesea.identification.RandomSpec`) and imposes it through the
    impedance of their arm on a handle of small inertia; the angle that results is measured by
    the output encoder, like the torque, and T_b, T_k are estimated from the measured signals.
    All values are assumptions (the paper gives none).

    Attributes
    ----------
    arm
        Stiffness and damping of the operator's grip and arm about the shaft.
    handle_inertia_kg_m2
        Inertia of the handle and hand on the output (kg m²).
    max_deceleration_rad_s2
        Largest deceleration of the handle (rad/s²) [250]: the supervisor's knee-deceleration
        bound in these experiments (``impedance_control.operator_supervisor``; the default,
        100 rad/s², is a leg's in walking). In the damping runs the loop with the operator
        falls into a current-limited oscillation at ≈ 10 Hz; the light handle, pushed by the
        spring and pulled back by the stiff arm (√(60/0.02) = 55 rad/s), turns round within
        20–30 ms: its true deceleration (over each 5 ms sample, kernel engine, no supervisor)
        peaks at 158–180 rad/s² over those records. 250 leaves a factor 1.4
        (``tests/experiments/test_operator_supervisor.py`` asks every damping record for ≥ 1.25).
    angle_rms_rad
        rms of the intended angle (rad).
    corner_frequency_hz, min_frequency_hz
        The intended angle is flat from ``min_frequency_hz`` to ``corner_frequency_hz`` and
        falls as 1/f above (first-order edges): large slow movements and small fast ones, as
        a hand makes them — enough excitation to read T_b, T_k up to about 8 Hz without
        driving the motor into its current limit.
    analysis_max_frequency_hz
        Bandwidths are searched up to this frequency (Hz).
    duration_s
        Length of one record (s).
    seed
        Seed of the random angle (each run adds its index, so runs differ).
    """

    arm: HumanParams = field(
        default_factory=lambda: HumanParams(stiffness_nm_per_rad=60.0, damping_nm_s_per_rad=1.0)
    )
    handle_inertia_kg_m2: float = si("handle and hand inertia (kg m^2)", default=0.02)
    max_deceleration_rad_s2: float = si(
        "largest deceleration of the handle by the operator (rad/s^2)", default=250.0
    )
    angle_rms_rad: float = si("rms of the intended angle (rad)", default=0.05)
    corner_frequency_hz: float = si("corner of the intended angle's spectrum (Hz)", default=1.5)
    min_frequency_hz: float = si(
        "lower band edge of the intended angle (Hz)", NonNegative(), default=0.02
    )
    analysis_max_frequency_hz: float = si(
        "highest frequency at which T_b, T_k are read (Hz)", default=8.0
    )
    duration_s: float = si("record length (s)", default=160.0)
    seed: int = si("random seed (-)", IntRange(0, 2**31), default=2015)

    def angle(self, run: int = 0) -> RandomSpec:
        """The intended-angle spec of run number ``run``."""
        return RandomSpec(
            rms=self.angle_rms_rad,
            max_frequency_hz=self.corner_frequency_hz,
            min_frequency_hz=self.min_frequency_hz,
            duration_s=self.duration_s,
            seed=self.seed + run,
            filter_order=1,
        )


@dataclass(frozen=True, kw_only=True)
class PeopleConfig(Validated):
    """The wearer in section 5.

    Attributes
    ----------
    leg
        Shank and foot (Winter's anthropometry for 70 kg, 1.75 m by default).
    body_mass_kg
        Body mass (kg) that scales the gait data.
    walking
        The wearer's knee impedance about their gait trajectory while walking with τ_d = 0
        (Fig. 18) — they drive their own knee; default: the simulator's "resisting" preset.
    resisting
        Fig. 19(a): the subject holds the knee still against the orthosis.
    compliant
        Fig. 19(b), Figs. 20–21: the subject lets the orthosis move the knee.
    """

    leg: LegParams = field(default_factory=lambda: LegParams.from_anthropometry(70.0, 1.75))
    body_mass_kg: float = si("body mass (kg)", default=70.0)
    walking: HumanParams = field(default_factory=HumanParams.resisting)
    resisting: HumanParams = field(default_factory=HumanParams.resisting)
    compliant: HumanParams = field(default_factory=HumanParams.compliant)


@dataclass(frozen=True, kw_only=True)
class GaitConfig(Validated):
    """Section 5's walking experiments.

    Attributes
    ----------
    zero_torque_cycle_s
        Gait cycle of the zero-torque walk (s); paper: 3 s (Fig. 18).
    impedance_cycle_s
        Gait cycle of the impedance experiments (s); paper: 2.2 s (Figs. 20, 21).
    cycles
        Gait cycles simulated; the first is a transient and is left out of the numbers.
    tracking_amplitude_nm, tracking_frequency_hz
        The torque-tracking sine (paper: 6 N m, 0.1 Hz).
    tracking_periods
        Sine periods simulated (the first quarter period is left out).
    stance_stiffness_nm_per_rad, swing_stiffness_nm_per_rad
        K1 and K2 of section 5.2.1 (paper: 100 and 25 N m/rad).
    push_torque_nm
        Fig. 21(b): the subject's active torque against the trajectory (N m, towards
        extension); the paper does not give it — an assumption.
    """

    zero_torque_cycle_s: float = si("gait cycle, zero-torque walk (s)", default=3.0)
    impedance_cycle_s: float = si("gait cycle, impedance experiments (s)", default=2.2)
    cycles: int = si("gait cycles simulated (-)", IntRange(2, 1000), default=6)
    tracking_amplitude_nm: float = si("torque-tracking amplitude (N m)", default=6.0)
    tracking_frequency_hz: float = si("torque-tracking frequency (Hz)", default=0.1)
    tracking_periods: int = si("torque-tracking periods (-)", IntRange(1, 1000), default=3)
    stance_stiffness_nm_per_rad: float = si("K1, stance (N m/rad)", default=100.0)
    swing_stiffness_nm_per_rad: float = si("K2, swing (N m/rad)", default=25.0)
    push_torque_nm: float = si("subject's push against the trajectory (N m)", default=5.0)


@dataclass(frozen=True, kw_only=True)
class ExperimentConfig(Validated):
    """Everything the paper's experiments are run with.

    Attributes
    ----------
    sea
        The actuator common to the three springs (motor, gear, drive, encoders, EPOS gains);
        its spring is replaced by ``spring1``…``spring3``.
    spring1, spring2, spring3
        The springs of Table 2.
    loop
        The PC loop (200 Hz, 50 Hz Butterworth, one sample of delay); its velocity-unit
        reading is set by each experiment's loop variant.
    sim
        Simulator options (nonlinearities, integration step).
    operator
        Section 4.4's operator.
    people
        Section 5's wearer.
    gait
        Section 5's walking experiments.
    spring_test
        Section 3.1's spring characterisation.
    torque_chirp
        Section 4.3.1's torque reference.
    torque_frf, impedance_frf
        Welch settings of the torque FRF (Fig. 14) and of T_b, T_k (Figs. 16–17).
    torque_reference_band_hz, impedance_reference_band_hz
        Low-frequency bands (Hz) over which the reference gain of a bandwidth is taken.
    damping_fit_band_hz
        Band (Hz) of the low-frequency |T_b| that gives the rendered damping, also the
        reference of T_b's bandwidth: below it the operator's velocity is too small against
        the encoder's quantisation for a usable coherence.
    min_coherence
        Coherence threshold of the FRF numbers: bins below it are not used, and a bandwidth
        whose crossing lies where the coherence is below it is *not determined*
        (:data:`~kneesea.identification.uncertainty.DEFAULT_MIN_COHERENCE`, justified in
        ``docs/identification.md``). With the Welch settings and bands above it makes the
        identification settings of :func:`kneesea.experiments.common.torque_identification`,
        which ``kneesea identify`` uses as its defaults.
    impedance_velocity_filter_hz
        Cut-off of the filtered differentiator that gives θ̇_l for eq. (17)'s damping term
        (Hz). Not published. The encoder's 2π/2000 rad steps make the estimate's noise about
        Δ ω_c/√12; keeping b_v times it below the torque estimate's own resolution
        (k_s 2π/2000 ≈ 0.33 N m) for the largest b_v = 15 gives ω_c ≈ 24 rad/s, 4 Hz. At
        20 Hz the damping loop injects 1.5 N m rms of noise and chatters at the current limit.
    command_clamp
        What the torque loop's command clamp limits, see :class:`CommandClamp`.
    engine
        Which loop runs the experiments (:class:`~kneesea.experiments.engine.Engine`): the
        runtime on the simulated orthosis (default) or the compiled kernel.
    supervisor
        The runtime's safety limits in the experiments (those of ``kneesea run`` by default;
        the runtime engine only). Its motor-velocity limit is physical: with the as-built
        reading it is divided by the unit gain for the command.
    """

    sea: SEAParams = field(default_factory=lambda: paper_sea(3))
    spring1: SpringParams = field(default_factory=lambda: paper_spring(1))
    spring2: SpringParams = field(default_factory=lambda: paper_spring(2))
    spring3: SpringParams = field(default_factory=lambda: paper_spring(3))
    loop: ControlLoopParams = field(default_factory=paper_control_loop)
    sim: SimOptions = field(default_factory=SimOptions)
    operator: OperatorConfig = field(default_factory=OperatorConfig)
    people: PeopleConfig = field(default_factory=PeopleConfig)
    gait: GaitConfig = field(default_factory=GaitConfig)
    spring_test: SpringTestConfig = field(default_factory=SpringTestConfig)
    torque_chirp: ChirpSpec = field(default_factory=ChirpSpec.paper)
    torque_frf: FRFSettings = field(
        default_factory=lambda: FRFSettings(segment_length=1024, window=Window.HANN)
    )
    impedance_frf: FRFSettings = field(
        default_factory=lambda: FRFSettings(segment_length=4096, window=Window.HANN)
    )
    torque_reference_band_hz: tuple[float, float] = field(
        default=(0.2, 1.0), metadata={"doc": "reference band of the torque bandwidth (Hz)"}
    )
    impedance_reference_band_hz: tuple[float, float] = field(
        default=(0.05, 0.15), metadata={"doc": "reference band of the impedance bandwidths (Hz)"}
    )
    damping_fit_band_hz: tuple[float, float] = field(
        default=(0.2, 1.0), metadata={"doc": "band of the rendered damping (Hz)"}
    )
    min_coherence: float = si(
        "coherence threshold for bandwidths (-)", Range(0.0, 1.0), default=DEFAULT_MIN_COHERENCE
    )
    impedance_velocity_filter_hz: float = si(
        "cut-off of the impedance loop's velocity filter (Hz)", default=4.0
    )
    command_clamp: CommandClamp = field(
        default=CommandClamp.PHYSICAL_SPEED,
        metadata={"enum": CommandClamp, "doc": "what the command clamp limits"},
    )
    engine: Engine = field(
        default=Engine.RUNTIME,
        metadata={"enum": Engine, "doc": "runtime on the simulated orthosis, or the kernel"},
    )
    supervisor: SafetyLimits = field(default_factory=SafetyLimits)

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in (
            "torque_reference_band_hz",
            "impedance_reference_band_hz",
            "damping_fit_band_hz",
        ):
            band = check_band(type(self).__name__, name, getattr(self, name))
            if band is None:
                raise ParameterError(type(self).__name__, name, None, "must be (low, high) Hz")
            object.__setattr__(self, name, band)

    def spring(self, n: int) -> SpringParams:
        """Spring 1, 2 or 3."""
        if n not in (1, 2, 3):
            raise ParameterError(type(self).__name__, "spring", n, "must be 1, 2 or 3")
        sp: SpringParams = getattr(self, f"spring{n}")
        return sp

    def sea_with(self, n: int) -> SEAParams:
        """The actuator with spring ``n``."""
        return dataclasses.replace(self.sea, spring=self.spring(n))

    @classmethod
    def of_records(cls, quick: bool) -> ExperimentConfig:
        """The quick records (:meth:`quick`) when ``quick``, else the default full ones."""
        return cls.quick() if quick else cls()

    @classmethod
    def quick(cls) -> ExperimentConfig:
        """Shorter records for CI (``kneesea reproduce --quick``): coarser FRFs, fewer cycles.

        60 s operator records with 2048-sample segments (0.1 Hz bins) instead of 160 s; 2 s
        position steps to ±0.03 rad; three gait cycles; one tracking period. The torque chirp
        keeps the paper's 80 s: it is cheap to simulate, and one 20 s period leaves too few
        averages below 1 Hz for an unbiased reference gain.
        """
        base = cls()
        return apply_overrides(
            base,
            {
                "operator.duration_s": 60.0,
                "impedance_frf.segment_length": 2048,
                "impedance_reference_band_hz": (0.09, 0.2),
                "spring_test.step_duration_s": 2.0,
                "spring_test.max_deflection_rad": 0.03,
                "spring_test.probe_speed_rad_s": 0.01,
                "gait.cycles": 3,
                "gait.tracking_periods": 1,
            },
        )


# --------------------------------------------------------------------------------------------
# Dotted overrides
# --------------------------------------------------------------------------------------------


def _coerce(owner: type, name: str, hint: Any, value: Any) -> Any:
    if isinstance(hint, type) and issubclass(hint, enum.Enum) and not isinstance(value, hint):
        return hint(value)
    if typing.get_origin(hint) is tuple and isinstance(value, list):
        return tuple(value)
    return value


def _set(obj: Any, path: list[str], value: Any, full: str) -> Any:
    if not dataclasses.is_dataclass(obj) or isinstance(obj, type):
        raise OverrideError(full, value, f"{type(obj).__name__} has no fields to set")
    names = [f.name for f in dataclasses.fields(obj)]
    head = path[0]
    if head not in names:
        raise OverrideError(
            full,
            NO_VALUE,
            f"{type(obj).__name__} has no field {head!r} (fields: {', '.join(names)})",
        )
    current = getattr(obj, head)
    if len(path) > 1:
        new = _set(current, path[1:], value, full)
    elif isinstance(value, Mapping):
        new = current
        for k, v in value.items():
            new = _set(new, str(k).split("."), v, f"{full}.{k}")
    elif dataclasses.is_dataclass(current):
        fields = ", ".join(f.name for f in dataclasses.fields(current))
        raise OverrideError(full, value, f"is a table of {fields}: set one of its keys")
    else:
        hint = typing.get_type_hints(type(obj)).get(head)
        try:
            new = _coerce(type(obj), head, hint, value)
        except ValueError:
            raise OverrideError(full, value, f"must be one of {_choices(hint)}") from None
        if not _same_kind(current, new):
            raise OverrideError(full, value, f"must be {_kind_of(current)}")
    try:
        return dataclasses.replace(obj, **{head: new})
    except ParameterError as exc:
        where = full if exc.field == head else f"{full} ({exc.field})"
        raise OverrideError(where, exc.value, exc.rule) from None
    except (ValueError, TypeError) as exc:
        raise OverrideError(full, value, one_line(str(exc))) from None


def _choices(hint: Any) -> str:
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return ", ".join(repr(m.value) for m in hint)
    return str(hint)


def _kind_of(value: Any) -> str:
    if isinstance(value, bool):
        return "true or false"
    if isinstance(value, int | float):
        return "a number"
    if isinstance(value, str):
        return "text"
    if isinstance(value, tuple):
        return f"a list of {len(value)} numbers" if value else "a list"
    return type(value).__name__


def _same_kind(current: Any, new: Any) -> bool:
    """Whether ``new`` may replace ``current`` (rules of the fields check the ranges)."""
    if isinstance(current, bool) or isinstance(new, bool):
        return isinstance(current, bool) == isinstance(new, bool)
    if isinstance(current, int | float):
        return isinstance(new, int | float)
    if isinstance(current, str):
        return isinstance(new, str)
    if isinstance(current, tuple):
        return isinstance(new, tuple) and len(new) == len(current)
    return True


def apply_overrides(config: ExperimentConfig, overrides: Mapping[str, Any]) -> ExperimentConfig:
    """``config`` with each ``"dotted.path": value`` replaced (nested tables also accepted).

    Raises
    ------
    OverrideError
        Naming the path, when a field does not exist or the new value is not allowed.
    """
    out = config
    for key, value in overrides.items():
        out = _set(out, key.split("."), value, key)
    return out


def flatten(obj: object, prefix: str = "") -> dict[str, Any]:
    """Every leaf of a nested dataclass as ``{"dotted.path": value}`` (enums by value)."""
    out: dict[str, Any] = {}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            out.update(flatten(getattr(obj, f.name), f"{prefix}{f.name}."))
        return out
    key = prefix[:-1]
    if isinstance(obj, enum.Enum):
        out[key] = obj.value
    else:
        out[key] = obj
    return out
