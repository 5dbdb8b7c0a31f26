"""Bumpless mode switching: the outgoing and incoming modes' torques blended over a ramp.

On a switch, the incoming mode starts from its own initial state and both modes keep
stepping; their desired torques are blended with a linear weight that goes from 0 to 1 over
``duration_s`` (:func:`kneesea.control.bumpless.blend_weight`). The step of the blended
reference per cycle is therefore at most

    max(|Δτ_old|, |Δτ_new|) + |τ_new − τ_old| · T / duration_s,

instead of |τ_new − τ_old| for a hard switch. A switch during a blend blends from the
running blend (the structure is a small tree, stepped recursively). A mode whose request is
not a torque (idle, calibration) counts as zero torque on the outgoing side; switching *to*
such a mode is immediate (those modes do not close the torque loop).

Examples
--------
>>> from kneesea.runtime.modes import ConstantTorque, ModeInput, TorqueMode, ZeroTorqueMode
>>> inp = ModeInput(time_s=0.0, dt_s=0.005, knee_angle_rad=0.0, knee_velocity_rad_s=0.0)
>>> run = enter(ZeroTorqueMode(), inp)
>>> run = switch(run, TorqueMode(ConstantTorque(4.0)), inp, duration_s=0.02)
>>> torques = []
>>> for k in range(6):
...     inp = ModeInput(time_s=k * 0.005, dt_s=0.005, knee_angle_rad=0.0, knee_velocity_rad_s=0.0)
...     run, out, _ = step(run, inp)
...     torques.append(out.command.value)
>>> torques
[0.0, 1.0, 2.0, 3.0, 4.0, 4.0]
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

from kneesea.control.bumpless import blend, blend_weight
from kneesea.runtime.modes import Mode, ModeInput, ModeKind, ModeOutput
from kneesea.safety import Command, CommandKind

__all__ = ["Active", "Blending", "Running", "active_kind", "enter", "step", "switch"]


class Active(NamedTuple):
    """One mode and its state."""

    mode: Mode
    state: Any


@dataclass(frozen=True)
class Blending:
    """A blend from ``old`` to ``new`` that began at ``started_s`` and lasts ``duration_s``."""

    old: Active | Blending
    new: Active
    started_s: float
    duration_s: float


Running = Active | Blending


def enter(mode: Mode, inp: ModeInput) -> Active:
    """Start ``mode`` at once."""
    return Active(mode, mode.initial_state(inp))


def active_kind(running: Running) -> ModeKind:
    """The mode being switched to (or running)."""
    return running.new.mode.kind if isinstance(running, Blending) else running.mode.kind


def switch(running: Running, mode: Mode, inp: ModeInput, duration_s: float) -> Running:
    """Begin a bumpless switch from ``running`` to ``mode`` at ``inp.time_s``."""
    incoming = enter(mode, inp)
    if mode.kind in (ModeKind.IDLE, ModeKind.CALIBRATION) or duration_s <= 0.0:
        return incoming
    return Blending(running, incoming, inp.time_s, duration_s)


def _torque_of(out: ModeOutput) -> float:
    return out.command.value if out.command.kind is CommandKind.TORQUE else 0.0


def step(running: Running, inp: ModeInput) -> tuple[Running, ModeOutput, float]:
    """One cycle: the new tree, the (blended) output and the incoming weight (1 when none)."""
    if isinstance(running, Active):
        state, out = running.mode.step(running.state, inp)
        if state is running.state:  # a mode without state, or one that did not move
            return running, out, 1.0
        return Active(running.mode, state), out, 1.0
    old, old_out, _ = step(running.old, inp)
    new_state, new_out = running.new.mode.step(running.new.state, inp)
    new = Active(running.new.mode, new_state)
    w = blend_weight(inp.time_s - running.started_s, running.duration_s)
    if new_out.command.kind is not CommandKind.TORQUE:
        return new, new_out, 1.0
    tau = blend(_torque_of(old_out), new_out.command.value, w)
    out = new_out._replace(command=Command(CommandKind.TORQUE, tau))
    if w >= 1.0:
        return new, out, 1.0
    return Blending(old, new, running.started_s, running.duration_s), out, w
