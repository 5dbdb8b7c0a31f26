"""The safety layer: limits and a pure supervisor that fails closed.

:func:`check` judges each control cycle (feedback + requested command) and returns a
:class:`Decision` — ``OK``, ``CLAMP`` or a latched ``SAFE_STOP`` — with the admissible
command; :func:`check_output` guards the motor-velocity command after the torque loop;
:func:`restart` clears the latch on an explicit command. See ``docs/safety.md`` for every rule,
its default limit, its pass criterion and the test that checks it.

This layer depends on :mod:`kneesea.hal` types only (and the validation helpers and, for the
defaults of :class:`DrivetrainBounds`, the parameter presets of :mod:`kneesea.model.params`).
"""

from kneesea.safety.drivetrain import DrivetrainBounds
from kneesea.safety.limits import SafetyLimits
from kneesea.safety.supervisor import (
    RestartRefusal,
    RestartResult,
    SafetyFeedback,
    Supervisor,
    SupervisorState,
    check,
    check_output,
    initial_state,
    restart,
)
from kneesea.safety.verdict import Command, CommandKind, Decision, Reason, Verdict

__all__ = [
    "Command",
    "CommandKind",
    "Decision",
    "DrivetrainBounds",
    "Reason",
    "RestartRefusal",
    "RestartResult",
    "SafetyFeedback",
    "SafetyLimits",
    "Supervisor",
    "SupervisorState",
    "Verdict",
    "check",
    "check_output",
    "initial_state",
    "restart",
]
