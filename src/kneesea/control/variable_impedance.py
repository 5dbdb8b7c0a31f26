"""The variable-impedance schedule of section 5.2.1: one impedance per gait phase.

The paper uses K1 = 100 N m/rad in stance and K2 = 25 N m/rad in swing, no damping. Switching
the stiffness in one sample would step the desired torque by ΔK·(θ_d − θ); the schedule
instead moves the stiffness and damping linearly to the new phase's values over
``transition_s``, so the desired torque stays continuous (the step per sample is at most
|ΔK| |θ_d − θ| T / transition_s plus the law's own change). ``transition_s = 0`` reproduces
the hard switch.

Examples
--------
>>> sched = ImpedanceSchedule()
>>> st = sched.initial_state(GaitPhase.STANCE)
>>> for _ in range(10):                          # 10 samples of 5 ms into swing
...     st, law = sched.step(st, GaitPhase.SWING, dt_s=0.005)
>>> law.stiffness_nm_per_rad                     # halfway from 100 to 25 after 50 of 100 ms
62.5
"""

from __future__ import annotations

from dataclasses import dataclass, field

from kneesea.control.gait_phase import GaitPhase
from kneesea.control.impedance import ImpedanceLaw
from kneesea.model.params import si
from kneesea.model.validation import NonNegative, Validated

__all__ = ["ImpedanceSchedule", "ScheduleState"]


def _paper_stance() -> ImpedanceLaw:
    return ImpedanceLaw(stiffness_nm_per_rad=100.0, damping_nm_s_per_rad=0.0)


def _paper_swing() -> ImpedanceLaw:
    return ImpedanceLaw(stiffness_nm_per_rad=25.0, damping_nm_s_per_rad=0.0)


@dataclass(frozen=True)
class ScheduleState:
    """Current stiffness (N m/rad) and damping (N m s/rad) of the schedule."""

    stiffness_nm_per_rad: float
    damping_nm_s_per_rad: float


@dataclass(frozen=True, kw_only=True)
class ImpedanceSchedule(Validated):
    """Impedance per gait phase, with a linear transition.

    Attributes
    ----------
    stance, swing
        The laws of each phase [paper: K1 = 100, K2 = 25 N m/rad, no damping].
    transition_s
        Time to move from one law to the other (s) [0.1].
    """

    stance: ImpedanceLaw = field(default_factory=_paper_stance)
    swing: ImpedanceLaw = field(default_factory=_paper_swing)
    transition_s: float = si("stiffness transition time (s)", NonNegative(), default=0.1)

    def target(self, phase: GaitPhase) -> ImpedanceLaw:
        """The law of ``phase``."""
        return self.stance if phase is GaitPhase.STANCE else self.swing

    def initial_state(self, phase: GaitPhase) -> ScheduleState:
        """Start on the law of ``phase``."""
        law = self.target(phase)
        return ScheduleState(law.stiffness_nm_per_rad, law.damping_nm_s_per_rad)

    def step(
        self, state: ScheduleState, phase: GaitPhase, *, dt_s: float
    ) -> tuple[ScheduleState, ImpedanceLaw]:
        """Move towards the law of ``phase`` by one sample of ``dt_s`` (s)."""
        new, k, b = self.gains(state, phase, dt_s=dt_s)
        if new is state:
            return state, self.target(phase)
        return new, ImpedanceLaw(stiffness_nm_per_rad=k, damping_nm_s_per_rad=b)

    def gains(
        self, state: ScheduleState, phase: GaitPhase, *, dt_s: float
    ) -> tuple[ScheduleState, float, float]:
        """:meth:`step` as the new state and the stiffness (N m/rad) and damping
        (N m s/rad) in use, without a law object (a validated parameter set) per sample: the
        runtime's cycle. The state is returned unchanged (the same object) on the phase's law.
        """
        goal = self.stance if phase is GaitPhase.STANCE else self.swing
        gk, gb = goal.stiffness_nm_per_rad, goal.damping_nm_s_per_rad
        if state.stiffness_nm_per_rad == gk and state.damping_nm_s_per_rad == gb:
            return state, gk, gb  # on the phase's law: nothing moves (the common case)
        if self.transition_s <= 0.0:
            k, b = gk, gb
        else:
            span_k = abs(self.stance.stiffness_nm_per_rad - self.swing.stiffness_nm_per_rad)
            span_b = abs(self.stance.damping_nm_s_per_rad - self.swing.damping_nm_s_per_rad)
            frac = dt_s / self.transition_s
            k = _toward(state.stiffness_nm_per_rad, gk, span_k * frac)
            b = _toward(state.damping_nm_s_per_rad, gb, span_b * frac)
        return ScheduleState(k, b), k, b


def _toward(value: float, goal: float, step: float) -> float:
    if value < goal:
        return min(value + step, goal)
    return max(value - step, goal)
