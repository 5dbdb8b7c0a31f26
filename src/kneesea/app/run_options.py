"""What ``kneesea run`` was asked, and the mode it builds from it: :class:`RunOptions`,
the backend and mode choices, the mode parameters by their option names
(:func:`mode_options`) and :func:`build_mode`.

Shared by :mod:`kneesea.app.run_backend` (which executes a run) and the operator console's
command bridge (:mod:`kneesea.app.console.bridge`, a mode switch is validated by the
command's own rules). It imports neither, so the console that ``run_backend`` starts does not
import ``run_backend`` back.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kneesea.hardware.config import CycleMode
from kneesea.runtime import RuntimeFault
from kneesea.units import VelocityUnitReading

__all__ = [
    "MODE_PARAMETERS",
    "OPTION_FIELDS",
    "Backend",
    "ModeChoice",
    "PhaseSource",
    "RunOptions",
    "build_mode",
    "mode_options",
]


class Backend(enum.StrEnum):
    """``--backend``: what the runtime drives."""

    SIM = "sim"
    """The simulated orthosis: a simulated EPOS 24/5 over (virtual or UDP-multicast) CAN."""
    CANOPEN = "canopen"
    """A real EPOS over python-can."""


class ModeChoice(enum.StrEnum):
    """``--mode``."""

    ZERO_TORQUE = "zero-torque"
    TORQUE = "torque"
    IMPEDANCE = "impedance"
    VARIABLE_IMPEDANCE = "variable-impedance"
    TRAJECTORY = "trajectory"


class PhaseSource(enum.StrEnum):
    """Where the variable-impedance mode takes the gait phase from."""

    ANGLE = "angle"
    FOOT_SWITCH = "foot-switch"


@dataclass(frozen=True, kw_only=True)
class RunOptions:
    """Everything ``kneesea run`` was asked (see its ``--help`` for each)."""

    backend: Backend = Backend.SIM
    interface: str = "socketcan"
    channel: str = "can0"
    mode: ModeChoice = ModeChoice.ZERO_TORQUE
    stiffness_nm_per_rad: float | None = None
    damping_nm_s_per_rad: float = 0.0
    stance_stiffness_nm_per_rad: float = 100.0
    swing_stiffness_nm_per_rad: float = 25.0
    phase_source: PhaseSource = PhaseSource.ANGLE
    torque_nm: float | None = None
    torque_amplitude_nm: float = 6.0
    torque_frequency_hz: float = 0.1
    torque_chirp_hz: float | None = None
    """Torque mode: the peak frequency (Hz) of a chirp 0 → f → 0 Hz in 20 s periods of
    ``torque_amplitude_nm`` (section 4.3.1's at 20 Hz) instead of the sine."""
    design: Path | None = None
    spring: int = 3
    variant: VelocityUnitReading = VelocityUnitReading.AS_DESIGNED
    duration_s: float = 10.0
    log: Path | None = None
    rate_hz: float = 200.0
    injections: tuple[tuple[str, float], ...] = ()
    cycle_s: float = 2.2
    human_stiffness_nm_per_rad: float = 10.0
    sim_process: bool = True
    """Real-time sim backend: the simulated node in its own process (UDP-multicast CAN)."""
    max_stall_s: float = 0.015
    """The longest loop stall (s): ``SafetyLimits.max_stall_s``, the same at every rate."""
    cycle_mode: CycleMode = CycleMode.PIPELINED
    """Where the EPOS driver sends the SYNC (canopen and sim backends); pipelined: the same
    one-period sample-to-actuation delay, without the round trip in the cycle
    (docs/canopen.md, "Cycle modes")."""
    fault_reset: bool = False
    """Reset the drive's latched fault before the enable (the operator has removed its cause;
    without it a drive in FAULT is refused, exit 4)."""
    config: Path | None = None
    """TOML of overrides of the experiment configuration (e.g. ``kneesea calibrate --out``):
    the simulated actuator (drive limits, gear; sim backend). A delay other than one period
    and the impedance velocity filter are not applied, and said
    (:func:`kneesea.app.run_backend.unapplied_overrides`)."""

    def __post_init__(self) -> None:
        from kneesea.app import options as K
        from kneesea.model.params import paper_control_loop
        from kneesea.model.validation import InputError

        owner = "kneesea run"
        if not isinstance(self.backend, Backend):
            object.__setattr__(self, "backend", K.choose(Backend, "--backend", self.backend))
        # The same validators as the command's options (kneesea.app.options), one per kind.
        for kind, name in (
            (K.DURATION_S, "duration_s"),
            (K.GAIT_CYCLE_S, "cycle_s"),
            (K.MAX_STALL_S, "max_stall_s"),
            (K.STIFFNESS_NM_PER_RAD, "stiffness_nm_per_rad"),
            (K.DAMPING_NM_S_PER_RAD, "damping_nm_s_per_rad"),
            (K.STIFFNESS_NM_PER_RAD, "stance_stiffness_nm_per_rad"),
            (K.STIFFNESS_NM_PER_RAD, "swing_stiffness_nm_per_rad"),
            (K.HUMAN_STIFFNESS_NM_PER_RAD, "human_stiffness_nm_per_rad"),
            (K.TORQUE_NM, "torque_nm"),
            (K.TORQUE_AMPLITUDE_NM, "torque_amplitude_nm"),
            (K.TORQUE_FREQUENCY_HZ, "torque_frequency_hz"),
            (K.TORQUE_FREQUENCY_HZ, "torque_chirp_hz"),
            (K.PAPER_SPRING, "spring"),
            (K.LOOP_RATE_HZ, "rate_hz"),
        ):
            kind.check(f"{owner}.{name}", getattr(self, name))
        dataclasses.replace(paper_control_loop(), rate_hz=self.rate_hz)  # and Nyquist
        if self.torque_chirp_hz is not None and self.torque_nm is not None:
            raise InputError(
                "--torque-chirp",
                self.torque_chirp_hz,
                "cannot be given with --torque (a constant torque)",
            )
        K.check_injection_times(self.injections, duration_s=self.duration_s)
        if self.backend is Backend.CANOPEN:
            host = {r.value for r in RuntimeFault}
            for name, t in self.injections:
                if name not in host:
                    raise InputError(
                        "--inject",
                        f"{name}@{t:g}",
                        "needs the sim backend: on canopen only the "
                        f"host loop's faults can be injected ({', '.join(sorted(host))})",
                    )

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready view (enums by value, paths as text)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = (
                v.value if isinstance(v, enum.Enum) else str(v) if isinstance(v, Path) else v
            )
        out["injections"] = [list(x) for x in self.injections]
        return out


# --- mode parameters by their `kneesea run` option names (issue 12: the operator console
# validates a mode switch through RunOptions, i.e. by the CLI's own rules) ---------------

MODE_PARAMETERS: dict[ModeChoice, tuple[str, ...]] = {
    ModeChoice.ZERO_TORQUE: (),
    ModeChoice.TORQUE: ("torque", "torque-amplitude", "torque-frequency", "torque-chirp"),
    ModeChoice.IMPEDANCE: ("stiffness", "damping"),
    ModeChoice.VARIABLE_IMPEDANCE: (
        "stance-stiffness",
        "swing-stiffness",
        "damping",
        "phase-source",
    ),
    ModeChoice.TRAJECTORY: ("stiffness", "damping"),
}
"""The options of ``kneesea run`` that set each mode's parameters (without the ``--``)."""

OPTION_FIELDS: dict[str, str] = {
    "stiffness": "stiffness_nm_per_rad",
    "damping": "damping_nm_s_per_rad",
    "stance-stiffness": "stance_stiffness_nm_per_rad",
    "swing-stiffness": "swing_stiffness_nm_per_rad",
    "phase-source": "phase_source",
    "torque": "torque_nm",
    "torque-amplitude": "torque_amplitude_nm",
    "torque-frequency": "torque_frequency_hz",
    "torque-chirp": "torque_chirp_hz",
}
"""``kneesea run`` option name → :class:`RunOptions` field, for the mode parameters."""


def mode_options(base: RunOptions, mode: str, params: Mapping[str, object]) -> RunOptions:
    """``base`` switched to ``mode`` with ``params``, as ``kneesea run --mode MODE --OPT V`` would.

    The parameters of the new mode that are not given take the command's defaults (not the
    values of ``base``); every other option stays as in ``base``. The result is validated by
    :class:`RunOptions` itself.

    Raises
    ------
    ValueError
        One line naming the input, its value and what is allowed.
    """
    allowed = ", ".join(m.value for m in ModeChoice)
    try:
        choice = ModeChoice(mode)
    except ValueError:
        raise ValueError(f"mode = {mode!r} is not allowed: must be one of {allowed}") from None
    names = MODE_PARAMETERS[choice]
    defaults = {f.name: f.default for f in dataclasses.fields(RunOptions)}
    changes: dict[str, Any] = {OPTION_FIELDS[n]: defaults[OPTION_FIELDS[n]] for n in names}
    for name, value in params.items():
        if name not in names:
            ok = ", ".join(names) or "none"
            raise ValueError(
                f"parameter {name!r} does not apply to mode {choice.value}: allowed {ok}"
            )
        field = OPTION_FIELDS[name]
        if name == "phase-source":
            sources = ", ".join(p.value for p in PhaseSource)
            if not isinstance(value, str) or value not in {p.value for p in PhaseSource}:
                raise ValueError(f"{name} = {value!r} is not allowed: must be one of {sources}")
            changes[field] = PhaseSource(value)
        elif value is None and defaults[field] is None:
            changes[field] = None
        elif isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{name} = {value!r} is not allowed: must be a number")
        else:
            changes[field] = float(value)
    return dataclasses.replace(base, mode=choice, **changes)


# --- end of mode parameters (issue 12) ---------------------------------------------------


def build_mode(opts: RunOptions, trajectory: Any) -> Any:
    """The runtime mode for ``opts`` along ``trajectory`` (runtime time)."""
    from kneesea.control.gait_phase import FootSwitchPhaseDetector, KneeAnglePhaseDetector
    from kneesea.control.impedance import ImpedanceLaw
    from kneesea.control.variable_impedance import ImpedanceSchedule
    from kneesea.model.signals import ChirpSpec
    from kneesea.runtime import (
        ChirpTorque,
        ConstantTorque,
        ImpedanceMode,
        SineTorque,
        TorqueMode,
        TrajectoryMode,
        VariableImpedanceMode,
        ZeroTorqueMode,
    )

    m = opts.mode
    if m is ModeChoice.ZERO_TORQUE:
        return ZeroTorqueMode()
    if m is ModeChoice.TORQUE:
        if opts.torque_nm is not None:
            return TorqueMode(ConstantTorque(opts.torque_nm))
        if opts.torque_chirp_hz is not None:
            period = 20.0  # section 4.3.1: up and down in 20 s
            return TorqueMode(
                ChirpTorque(
                    ChirpSpec(
                        amplitude=opts.torque_amplitude_nm,
                        peak_frequency_hz=opts.torque_chirp_hz,
                        period_s=period,
                        repeats=max(1, math.ceil(opts.duration_s / period)),
                    )
                )
            )
        return TorqueMode(SineTorque(opts.torque_amplitude_nm, opts.torque_frequency_hz))
    damping = opts.damping_nm_s_per_rad
    if m is ModeChoice.IMPEDANCE:
        k = 20.0 if opts.stiffness_nm_per_rad is None else opts.stiffness_nm_per_rad
        law = ImpedanceLaw(stiffness_nm_per_rad=k, damping_nm_s_per_rad=damping)
        return ImpedanceMode(law, trajectory)
    if m is ModeChoice.TRAJECTORY:
        k = 200.0 if opts.stiffness_nm_per_rad is None else opts.stiffness_nm_per_rad
        law = ImpedanceLaw(stiffness_nm_per_rad=k, damping_nm_s_per_rad=damping or 2.0)
        return TrajectoryMode(trajectory, law)
    schedule = ImpedanceSchedule(
        stance=ImpedanceLaw(
            stiffness_nm_per_rad=opts.stance_stiffness_nm_per_rad, damping_nm_s_per_rad=damping
        ),
        swing=ImpedanceLaw(
            stiffness_nm_per_rad=opts.swing_stiffness_nm_per_rad, damping_nm_s_per_rad=damping
        ),
    )
    detector: Any = (
        FootSwitchPhaseDetector()
        if opts.phase_source is PhaseSource.FOOT_SWITCH
        else KneeAnglePhaseDetector()
    )
    return VariableImpedanceMode(schedule, trajectory, detector)
