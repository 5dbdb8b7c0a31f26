"""The supervisor tests' feedback of one cycle (shared by test_supervisor and test_stop_rules)."""

from __future__ import annotations

import math

from kneesea.hal import DriveState
from kneesea.safety import SafetyFeedback

DT = 0.005
"""The loop period of these tests (s)."""


def fb(k: int, **kw: object) -> SafetyFeedback:
    """Feedback of cycle k (fresh sample at k·DT), knee at 30° unless given."""
    base: dict[str, object] = dict(
        time_s=k * DT,
        sample_time_s=k * DT,
        period_s=DT,
        drive_state=DriveState.ENABLED,
        motor_angle_rad=0.0,
        knee_angle_rad=math.radians(30.0),
        deflection_rad=0.0,
        current_a=0.0,
    )
    base.update(kw)
    return SafetyFeedback(**base)  # type: ignore[arg-type]
