"""Fault injection for the simulated EPOS node: the catalogue and the bookkeeping.

:class:`SimFault` names every fault the simulated node can produce; its values are the names
used on the command line (``kneesea run --inject drop-frames@5``). :class:`FaultInjector`
holds the active faults and answers, without doing any I/O, the questions the node asks:
may this frame go out now, later or never; what does the motor or output encoder read.
The node (:mod:`kneesea.sim.epos_node`) applies the answers and performs the state changes
(EMCY, fault reaction, power off, reboot) that the faults imply.

Examples
--------
>>> injector = FaultInjector(seed=1)
>>> injector.inject(SimFault.SPIKE_OUTPUT_ENCODER, now_s=0.0, amplitude_counts=500, samples=1)
>>> injector.output_counts(100, now_s=0.0), injector.output_counts(100, now_s=0.0)
(600, 100)
>>> injector.inject(SimFault.DROP_FRAMES, now_s=0.0, probability=2.0)
Traceback (most recent call last):
...
ValueError: SimFault.DROP_FRAMES probability = 2.0 is not allowed: must lie in [0, 1]
"""

from __future__ import annotations

import enum
import math
import random
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

__all__ = [
    "FAULT_PARAMETERS",
    "ActiveFault",
    "FaultInjector",
    "FrameDecision",
    "FrameKind",
    "SimFault",
]


class SimFault(enum.Enum):
    """Faults of the simulated EPOS; values are the command-line names."""

    DROP_FRAMES = "drop-frames"
    """Frames the node transmits are lost with a probability (a marginal transceiver)."""
    LATE_FRAMES = "late-frames"
    """Frames the node transmits leave ``delay_s`` late (an overloaded drive or gateway)."""
    SILENT_NODE = "silent-node"
    """The node neither sends nor receives (cable unplugged); its heartbeat consumer trips."""
    EMCY_OVERCURRENT = "emcy-overcurrent"
    """Over-current 0x2310: EMCY, power stage off at once; fault reset refused while injected."""
    EMCY_OVERTEMPERATURE = "emcy-overtemperature"
    """Power-stage over-temperature 0x4210, handled like over-current."""
    EMCY_UNDERVOLTAGE = "emcy-undervoltage"
    """Under-voltage 0x3220, handled like over-current."""
    FROZEN_MOTOR_ENCODER = "frozen-motor-encoder"
    """0x6064 keeps its value and 0x606C reads 0 (encoder signal lost)."""
    FROZEN_OUTPUT_ENCODER = "frozen-output-encoder"
    """0x2300:01 keeps its value."""
    SPIKE_MOTOR_ENCODER = "spike-motor-encoder"
    """0x6064 reads ``amplitude_counts`` too high for ``samples`` samples."""
    SPIKE_OUTPUT_ENCODER = "spike-output-encoder"
    """0x2300:01 reads ``amplitude_counts`` too high for ``samples`` samples."""
    ENCODER_DISAGREEMENT = "encoder-disagreement"
    """0x2300:01 is offset by ``offset_counts`` plus ``drift_counts_per_s`` × time (slipping
    coupling): motor and output encoders no longer agree with the spring deflection."""
    SUPPLY_LOSS = "supply-loss"
    """Power supply lost: optional under-voltage EMCY first, power stage off, node silent.
    Clearing it reboots the node (boot-up message, unsaved configuration lost)."""

    @property
    def emcy_code(self) -> int | None:
        """The EMCY code an ``emcy-*`` fault raises (None for the others)."""
        return _EMCY_OF.get(self)


_EMCY_OF = {
    SimFault.EMCY_OVERCURRENT: 0x2310,
    SimFault.EMCY_OVERTEMPERATURE: 0x4210,
    SimFault.EMCY_UNDERVOLTAGE: 0x3220,
}


class FrameKind(enum.Enum):
    """Classes of frames the node transmits (for drop and late faults)."""

    HEARTBEAT = "heartbeat"
    EMCY = "emcy"
    TPDO = "tpdo"
    SDO = "sdo"


_ALL_KINDS = frozenset(FrameKind)

FAULT_PARAMETERS: Mapping[SimFault, Mapping[str, float]] = MappingProxyType(
    {
        SimFault.DROP_FRAMES: {"probability": 0.5},
        SimFault.LATE_FRAMES: {"delay_s": 0.02},
        SimFault.SILENT_NODE: {},
        SimFault.EMCY_OVERCURRENT: {},
        SimFault.EMCY_OVERTEMPERATURE: {},
        SimFault.EMCY_UNDERVOLTAGE: {},
        SimFault.FROZEN_MOTOR_ENCODER: {},
        SimFault.FROZEN_OUTPUT_ENCODER: {},
        SimFault.SPIKE_MOTOR_ENCODER: {"amplitude_counts": 2000.0, "samples": 1.0},
        SimFault.SPIKE_OUTPUT_ENCODER: {"amplitude_counts": 200.0, "samples": 1.0},
        SimFault.ENCODER_DISAGREEMENT: {"offset_counts": 100.0, "drift_counts_per_s": 0.0},
        SimFault.SUPPLY_LOSS: {"emcy_first": 1.0},
    }
)
"""Numeric parameters of each fault and their defaults (``kinds`` is extra, see inject)."""


def _check(fault: SimFault, name: str, value: float) -> float:
    if isinstance(value, bool) and name != "emcy_first":
        raise ValueError(
            f"SimFault.{fault.name} {name} = {value!r} is not allowed: must be a number"
        )
    v = float(value)
    rules = {
        "probability": (0.0 <= v <= 1.0, "must lie in [0, 1]"),
        "delay_s": (0.0 < v <= 10.0, "must lie in (0, 10] s"),
        "samples": (v >= 1 and v == int(v), "must be a whole number >= 1"),
        "amplitude_counts": (math.isfinite(v) and v == int(v), "must be a whole number"),
        "offset_counts": (math.isfinite(v) and v == int(v), "must be a whole number"),
        "drift_counts_per_s": (math.isfinite(v), "must be finite"),
        "emcy_first": (v in (0.0, 1.0), "must be True or False"),
    }
    ok, rule = rules[name]
    if not ok:
        raise ValueError(f"SimFault.{fault.name} {name} = {value!r} is not allowed: {rule}")
    return v


@dataclass(frozen=True)
class ActiveFault:
    """A fault being injected: its parameters, when it started and when it ends (node time)."""

    fault: SimFault
    params: Mapping[str, float]
    started_s: float
    until_s: float | None
    kinds: frozenset[FrameKind] = _ALL_KINDS


@dataclass(frozen=True)
class FrameDecision:
    """What happens to a frame the node transmits: sent now, after a delay, or dropped."""

    drop: bool = False
    delay_s: float = 0.0


_SEND_NOW = FrameDecision()
_DROP = FrameDecision(drop=True)


@dataclass
class _EncoderState:
    frozen_value: int | None = None
    spike_left: int = 0


class FaultInjector:
    """Active faults of one simulated node and their effect on frames and encoders.

    Parameters
    ----------
    seed
        Seed of the random generator for ``drop-frames`` (reproducible runs).
    """

    def __init__(self, seed: int | None = None) -> None:
        self._rng = random.Random(seed)
        self._active: dict[SimFault, ActiveFault] = {}
        self._motor = _EncoderState()
        self._output = _EncoderState()

    @property
    def active(self) -> Mapping[SimFault, ActiveFault]:
        """The faults being injected."""
        return MappingProxyType(dict(self._active))

    def is_active(self, fault: SimFault) -> bool:
        """Whether ``fault`` is being injected."""
        return fault in self._active

    def inject(
        self,
        fault: SimFault,
        *,
        now_s: float,
        duration_s: float | None = None,
        kinds: frozenset[FrameKind] | None = None,
        **params: float,
    ) -> None:
        """Start injecting ``fault`` (replacing an earlier injection of it).

        Parameters
        ----------
        fault
            Which fault.
        now_s
            Node time (s).
        duration_s
            Clear it automatically after this long (node time); None = until :meth:`clear`.
        kinds
            For ``drop-frames`` and ``late-frames``: which transmitted frames are affected
            (all by default).
        **params
            The fault's parameters, see :data:`FAULT_PARAMETERS`.
        """
        resolved = self.validate(fault, duration_s=duration_s, kinds=kinds, **params)
        until = None if duration_s is None else now_s + duration_s
        self._active[fault] = ActiveFault(
            fault, MappingProxyType(resolved), now_s, until, frozenset(kinds or _ALL_KINDS)
        )
        if fault is SimFault.FROZEN_MOTOR_ENCODER:
            self._motor.frozen_value = None
        elif fault is SimFault.FROZEN_OUTPUT_ENCODER:
            self._output.frozen_value = None
        elif fault is SimFault.SPIKE_MOTOR_ENCODER:
            self._motor.spike_left = int(resolved["samples"])
        elif fault is SimFault.SPIKE_OUTPUT_ENCODER:
            self._output.spike_left = int(resolved["samples"])

    @staticmethod
    def validate(
        fault: SimFault,
        *,
        duration_s: float | None = None,
        kinds: frozenset[FrameKind] | None = None,
        **params: float,
    ) -> dict[str, float]:
        """Check an injection's arguments; return the parameters with defaults filled in."""
        if not isinstance(fault, SimFault):
            raise TypeError(f"fault = {fault!r} is not allowed: must be a SimFault")
        defaults = FAULT_PARAMETERS[fault]
        unknown = set(params) - set(defaults)
        if unknown:
            raise ValueError(
                f"SimFault.{fault.name} has no parameter {sorted(unknown)[0]!r}; "
                f"allowed: {sorted(defaults) or 'none'}"
            )
        if kinds is not None:
            if fault not in (SimFault.DROP_FRAMES, SimFault.LATE_FRAMES):
                raise ValueError(f"SimFault.{fault.name} has no parameter 'kinds'")
            if not kinds or not all(isinstance(k, FrameKind) for k in kinds):
                raise ValueError(f"kinds = {kinds!r} is not allowed: must be FrameKind members")
        if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0):
            raise ValueError(f"duration_s = {duration_s!r} is not allowed: must be > 0 or None")
        return {k: _check(fault, k, params.get(k, v)) for k, v in defaults.items()}

    def clear(self, fault: SimFault) -> bool:
        """Stop injecting ``fault``; returns whether it was active."""
        return self._active.pop(fault, None) is not None

    def expire(self, now_s: float) -> list[SimFault]:
        """Clear and return the faults whose duration has elapsed at ``now_s``."""
        done = [f for f, a in self._active.items() if a.until_s is not None and now_s >= a.until_s]
        for f in done:
            del self._active[f]
        return done

    # -- frames -------------------------------------------------------------------------------

    # Each frame asks these: with no fault active they answer before any look-up (the
    # look-ups hash the SimFault, a Python-level Enum.__hash__).

    @property
    def isolated(self) -> bool:
        """The node neither sends nor receives (silent node or supply lost)."""
        active = self._active
        return bool(active) and (SimFault.SILENT_NODE in active or SimFault.SUPPLY_LOSS in active)

    def transmit(self, kind: FrameKind) -> FrameDecision:
        """Decide the fate of a frame of ``kind`` the node is about to transmit."""
        if not self._active:
            return _SEND_NOW
        if self.isolated:
            return _DROP
        drop = self._active.get(SimFault.DROP_FRAMES)
        if (
            drop is not None
            and kind in drop.kinds
            and self._rng.random() < drop.params["probability"]
        ):
            return _DROP
        late = self._active.get(SimFault.LATE_FRAMES)
        if late is not None and kind in late.kinds:
            return FrameDecision(delay_s=late.params["delay_s"])
        return _SEND_NOW

    # -- encoders -----------------------------------------------------------------------------

    def motor_counts(self, true_counts: int) -> int:
        """What 0x6064 reads for a true motor position (consumes one spike sample)."""
        return self._encoder(
            self._motor, true_counts, SimFault.FROZEN_MOTOR_ENCODER, SimFault.SPIKE_MOTOR_ENCODER
        )

    @property
    def motor_encoder_frozen(self) -> bool:
        """The motor encoder is frozen (the drive's velocity measurement reads 0)."""
        return bool(self._active) and SimFault.FROZEN_MOTOR_ENCODER in self._active

    def output_counts(self, true_counts: int, *, now_s: float) -> int:
        """What 0x2300:01 reads for a true output position (consumes one spike sample)."""
        if not self._active:
            return true_counts
        value = self._encoder(
            self._output, true_counts, SimFault.FROZEN_OUTPUT_ENCODER, SimFault.SPIKE_OUTPUT_ENCODER
        )
        slip = self._active.get(SimFault.ENCODER_DISAGREEMENT)
        if slip is not None:
            elapsed = now_s - slip.started_s
            value += int(slip.params["offset_counts"] + slip.params["drift_counts_per_s"] * elapsed)
        return value

    def _encoder(
        self, state: _EncoderState, true_counts: int, frozen: SimFault, spike: SimFault
    ) -> int:
        if not self._active:
            return true_counts
        value = true_counts
        if frozen in self._active:
            if state.frozen_value is None:
                state.frozen_value = true_counts
            value = state.frozen_value
        active_spike = self._active.get(spike)
        if active_spike is not None and state.spike_left > 0:
            state.spike_left -= 1
            value += int(active_spike.params["amplitude_counts"])
            if state.spike_left == 0:
                del self._active[spike]
        return value
