"""Impedance control, eq. (17): the desired torque from position and velocity errors.

τ_l^d = k_v (θ_l^d − θ_l) + b_v (θ̇_l^d − θ̇_l). The law is memoryless; the torque loop
beneath it is the H∞ (or baseline) controller.

Examples
--------
>>> law = ImpedanceLaw(stiffness_nm_per_rad=30.0, damping_nm_s_per_rad=0.0)
>>> law.desired_torque(theta_d=0.1, omega_d=0.0, theta=0.0, omega=1.0)
3.0
"""

from __future__ import annotations

from dataclasses import dataclass

from kneesea.model import ranges
from kneesea.model.params import si
from kneesea.model.validation import Validated

__all__ = ["ImpedanceLaw", "impedance_torque"]


@dataclass(frozen=True, kw_only=True)
class ImpedanceLaw(Validated):
    """Virtual stiffness k_v (N m/rad) and damping b_v (N m s/rad) of eq. (17)."""

    stiffness_nm_per_rad: float = si(
        "virtual stiffness k_v (N m/rad)", ranges.KNEE_STIFFNESS_NM_PER_RAD
    )
    damping_nm_s_per_rad: float = si(
        "virtual damping b_v (N m s/rad)", ranges.KNEE_DAMPING_NM_S_PER_RAD
    )

    def desired_torque(
        self, *, theta_d: float, omega_d: float, theta: float, omega: float
    ) -> float:
        """τ_l^d (N m) for desired/actual angle (rad) and velocity (rad/s) of the output."""
        return impedance_torque(
            self.stiffness_nm_per_rad, self.damping_nm_s_per_rad, theta_d, omega_d, theta, omega
        )


def impedance_torque(
    stiffness: float, damping: float, theta_d: float, omega_d: float, theta: float, omega: float
) -> float:
    """Eq. (17), k_v (θ_d − θ) + b_v (θ̇_d − θ̇) (N m): the one implementation of the law.

    The runtime's modes and :meth:`ImpedanceLaw.desired_torque` call it; the compiled kernel
    compiles it (its stiffness and damping per sample being the modes' exported tables).
    """
    return stiffness * (theta_d - theta) + damping * (omega_d - omega)
