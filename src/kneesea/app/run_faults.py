"""Every fault ``kneesea run --inject NAME@SECONDS`` takes, and how each is injected.

Three layers inject: the simulated EPOS node (:class:`kneesea.sim.epos_faults.SimFault`), the
host loop (:class:`kneesea.runtime.RuntimeFault`) and this application layer
(:class:`AppFault`: the person's jerks, a dead host, a pulled cable). :data:`FAULTS` lists
them all with a one-line description of what must happen (``kneesea faults`` prints it).

Examples
--------
>>> parse_injection("overspeed@12.5")
('overspeed', 12.5)
>>> FAULTS["estop"].layer
'host loop'
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any

from kneesea.model.validation import InputError
from kneesea.runtime import Runtime, RuntimeFault

__all__ = ["FAULTS", "AppFault", "Fault", "FaultSpec", "fault_named", "inject", "parse_injection"]


class AppFault(enum.Enum):
    """Faults injected by the application layer (the person, the host, the bus)."""

    HOST_KILL = "host-kill"
    BUS_UNPLUG = "bus-unplug"
    OVERSPEED = "overspeed"
    HYPEREXTENSION = "hyperextension"


@dataclass(frozen=True)
class FaultSpec:
    """An injectable fault: its name, one-line description and where it acts."""

    name: str
    description: str
    layer: str


_SIM_DESCRIPTIONS = {
    "drop-frames": "half the node's frames are lost (tolerated; persistent loss: stale-feedback stop)",
    "late-frames": "the node's frames leave 20 ms late (stale feedback beyond 3 cycles: stop)",
    "silent-node": "the node neither sends nor receives (host: stale feedback/link lost: stop; drive: heartbeat time-out)",
    "emcy-overcurrent": "EMCY 0x2310 over-current (safe state, code logged, no automatic reset)",
    "emcy-overtemperature": "EMCY 0x4210 power-stage over-temperature (safe state, code logged, no automatic reset)",
    "emcy-undervoltage": "EMCY 0x3220 under-voltage (safe state, code logged, no automatic reset)",
    "frozen-motor-encoder": "the motor encoder stops counting (fault within two cycles while it is driven)",
    "frozen-output-encoder": "the output encoder stops counting (fault within two cycles while the knee moves faster than 2.6 rad/s; slower, the current/torque consistency stop within 0.2 s)",
    "spike-motor-encoder": "the motor encoder jumps 2000 counts for one sample (fault in that cycle)",
    "spike-output-encoder": "the output encoder jumps 200 counts for one sample (fault in that cycle)",
    "encoder-disagreement": "the output encoder slips 100 counts (spike or disagreement fault)",
    "supply-loss": "the drive's supply fails: under-voltage EMCY, node silent (safe state)",
}
_APP_DESCRIPTIONS = {
    AppFault.HOST_KILL: "the host dies: no SYNC, no heartbeat (the drive stops on its 3 × 50 ms consumer time-out)",
    AppFault.BUS_UNPLUG: "the CAN cable is pulled (host reports link loss; the drive stops on its heartbeat time-out)",
    AppFault.OVERSPEED: "the person jerks the knee 0.8 rad in 0.12 s (above 55 rpm: stop within two cycles)",
    AppFault.HYPEREXTENSION: "the person pushes the knee 0.6 rad into extension in 0.2 s (beyond −10°: stop within one cycle)",
}


def _catalogue() -> dict[str, FaultSpec]:
    from kneesea.sim.epos_faults import SimFault

    out: dict[str, FaultSpec] = {}
    for f in SimFault:
        out[f.value] = FaultSpec(
            f.value, _SIM_DESCRIPTIONS.get(f.value, f.name), "drive (simulated node)"
        )
    for r in RuntimeFault:
        out[r.value] = FaultSpec(r.value, r.description, "host loop")
    for a in AppFault:
        out[a.value] = FaultSpec(a.value, _APP_DESCRIPTIONS[a], "person / host / bus")
    return out


FAULTS: dict[str, FaultSpec] = _catalogue()
"""Every injectable fault by its command-line name."""


def parse_injection(text: str) -> tuple[str, float]:
    """``"NAME@SECONDS"`` → (name, seconds); the name must be in :data:`FAULTS`.

    Raises :class:`~kneesea.model.validation.InputError` (a ``ValueError``) naming ``--inject``.
    """
    name, sep, when = text.partition("@")
    if not sep:
        raise InputError("--inject", text, "expected NAME@SECONDS, e.g. estop@10")
    if name not in FAULTS:
        raise InputError(
            "--inject", text, f"unknown fault {name!r}; `kneesea faults` lists the names"
        )
    try:
        t = float(when)
    except ValueError:
        raise InputError("--inject", text, f"{when!r} is not a time in seconds") from None
    if not (math.isfinite(t) and t >= 0):
        raise InputError("--inject", text, "the time must be a finite number of seconds >= 0")
    return name, t


Fault = Any
"""A member of :class:`~kneesea.runtime.RuntimeFault`, :class:`kneesea.sim.epos_faults.SimFault`
or :class:`AppFault` (the three layers that inject)."""


def fault_named(name: str) -> Fault:
    """The enum member of the fault ``name`` (a key of :data:`FAULTS`).

    Raises
    ------
    ValueError
        For a name no layer injects.
    """
    from kneesea.sim.epos_faults import SimFault

    for kind in (RuntimeFault, SimFault, AppFault):
        try:
            return kind(name)
        except ValueError:
            continue
    raise ValueError(f"unknown fault {name!r}; `kneesea faults` lists the names")


def inject(fault: Fault | str, runtime: Runtime, session: Any) -> str:
    """Inject ``fault`` (a member, or its name) now, from a runtime action; returns what was
    done. Dispatches on the fault's layer (its enum type).

    Raises
    ------
    ValueError
        For a drive, person or bus fault without a simulated session.
    """
    from kneesea.sim.epos_faults import SimFault

    if isinstance(fault, str):
        fault = fault_named(fault)
    if isinstance(fault, RuntimeFault):
        runtime.inject(fault)
        return f"runtime fault {fault.value}"
    if session is None:
        raise ValueError(f"fault {fault.value!r} needs the simulated backend (--backend sim)")
    if isinstance(fault, SimFault):
        session.node.inject(fault)
        return f"node fault {fault.value}"
    assert isinstance(fault, AppFault)
    t = session.plant_time_s
    if fault is AppFault.OVERSPEED:
        session.walk.perturb(t, 0.8, 0.12)
    elif fault is AppFault.HYPEREXTENSION:
        session.walk.perturb(t, -0.6, 0.2)
    elif fault is AppFault.BUS_UNPLUG:
        session.node.inject(SimFault.SILENT_NODE)
    else:  # HOST_KILL: no heartbeat, no SYNC, no stop command — the host is gone
        session.drive.stop_heartbeat()
        runtime.request_stop(safe=False)
    return f"{fault.value}"
