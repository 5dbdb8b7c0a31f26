"""Bumpless-transfer helpers: blend weights and torque-loop states that start without a jump.

A mode switch must not step the torque reference; the runtime blends the outgoing and the
incoming mode's references with :func:`blend_weight` (a linear ramp, so the reference's step
per sample across a switch is bounded by |τ_new − τ_old| T/T_blend plus the modes' own
steps). When the torque loop (re)starts — after the calibration or a restart — its filter is
put in equilibrium at the measured torque with :func:`torque_loop_state_at`, so the filtered
torque does not start from zero while the spring is loaded.

Examples
--------
>>> [blend_weight(t, 0.2) for t in (0.0, 0.05, 0.2, 1.0)]
[0.0, 0.25, 1.0, 1.0]
"""

from __future__ import annotations

from kneesea.control.torque_loop import TorqueLoop, TorqueLoopState

__all__ = ["blend", "blend_weight", "torque_loop_state_at"]


def blend_weight(elapsed_s: float, duration_s: float) -> float:
    """Weight of the incoming signal, ``elapsed_s`` into a linear blend of ``duration_s`` (s)."""
    if duration_s <= 0.0:
        return 1.0
    return min(max(elapsed_s / duration_s, 0.0), 1.0)


def blend(old: float, new: float, weight: float) -> float:
    """(1 − w) old + w new."""
    return (1.0 - weight) * old + weight * new


def torque_loop_state_at(
    loop: TorqueLoop, motor_angle_rad: float, output_angle_rad: float
) -> TorqueLoopState:
    """A state with zero controller memory and the filter settled at the measured torque.

    Parameters
    ----------
    loop
        The torque loop.
    motor_angle_rad, output_angle_rad
        Current motor (shaft) and output angles (rad), calibrated.
    """
    state = loop.initial_state()
    if loop.torque_filter is None:
        return state
    delta = motor_angle_rad / loop.gear_ratio - output_angle_rad
    tau = float(loop.estimator.torque(delta))
    rest = loop.kernel_tables().filter_rest  # the compiled kernel starts it the same way
    return TorqueLoopState(state.controller, tuple(g * tau for g in rest))
