"""The real backend of ``kneesea run`` and the torque loop it runs.

* :func:`open_canopen_drive` — the driver on a real bus.
* :func:`make_torque_loop` — the saved or a fresh sampled H∞ design as a
  :class:`~kneesea.control.torque_loop.TorqueLoop`, refused if its sampled loop is unstable.

The simulated orthosis and person are in :mod:`kneesea.rig` (in this process or their own) and
:mod:`kneesea.sim.walk`.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from kneesea.control.torque_loop import TorqueLoop
from kneesea.hardware.config import CycleMode
from kneesea.model.params import ControlLoopParams, paper_control_loop
from kneesea.rig.session import drive_config
from kneesea.units import VelocityUnitReading

__all__ = [
    "make_torque_loop",
    "open_canopen_drive",
]


def open_canopen_drive(
    *,
    interface: str,
    channel: str,
    loop: ControlLoopParams,
    bitrate: int = 1_000_000,
    cycle_mode: CycleMode = CycleMode.WAIT_FOR_FEEDBACK,
) -> Any:
    """An :class:`~kneesea.hardware.EposDrive` on a real bus, connected (drive disabled).

    A bus that cannot be opened (no such channel on the interface) is refused input
    (:class:`~kneesea.model.validation.InputError`, exit code 2): nothing has moved.
    """
    import can

    from kneesea.hardware import CanBusConfig, EposDrive
    from kneesea.model.validation import InputError, one_line

    try:  # open the bus once before anything else, so a wrong --channel is said as such
        can.Bus(interface=interface, channel=channel, bitrate=bitrate).shutdown()
    except (can.CanError, OSError, ValueError) as exc:
        raise InputError(
            "--channel", channel, f"no CAN bus on interface {interface!r} ({one_line(str(exc))})"
        ) from None

    drive = EposDrive(
        CanBusConfig(interface=interface, channel=channel, bitrate=bitrate),
        drive_config(loop, cycle_mode=cycle_mode),
    )
    drive.connect()
    return drive


def make_torque_loop(
    *,
    spring: int,
    rate_hz: float,
    variant: VelocityUnitReading,
    design_file: Path | None = None,
) -> tuple[TorqueLoop, str]:
    """The torque loop: the saved design (``design_file``) or the controller of ``variant``
    (:func:`kneesea.synthesis.variant_design`: the published design as built, the sampled-data
    design as designed — the loops ``kneesea reproduce`` runs).

    The file holds an error-form design or a four-input controller (DOB, cascade;
    :func:`kneesea.synthesis.io.read_design_file`); a four-input one runs only at its own rate.
    Refuses (``UnstableDesignError``) a design whose sampled loop is unstable for ``variant``.
    The torque estimate is the paper's backlash-compensated one (Fig. 7d) for ``spring``.

    Returns
    -------
    loop, name
        The torque loop and the design's name.
    """
    from kneesea.synthesis import build_torque_loop, read_design_file, variant_design
    from kneesea.synthesis.export import paper_torque_estimator

    lp = dataclasses.replace(paper_control_loop(variant), rate_hz=rate_hz)
    design = (
        read_design_file(design_file)
        if design_file is not None
        else variant_design(spring, variant, loop=lp)
    )
    loop = build_torque_loop(design, lp, estimator=paper_torque_estimator(spring))
    return loop, str(design.name)
