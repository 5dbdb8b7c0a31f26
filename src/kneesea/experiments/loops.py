"""The torque loops the experiments run: one per spring and loop variant, with what is known of
them from the linear analysis (for the explanations of the report).

A :class:`LoopDesign` carries the :class:`~kneesea.control.torque_loop.TorqueLoop` — the same
object the runtime runs — and the numbers of its sampled-loop analysis;
:mod:`kneesea.experiments.designs` builds them from :mod:`kneesea.synthesis`.

Two low-frequency facts follow from eq. (13) and explain the impedance experiments. With the
torque loop closed (ω_m^d = −K τ_l at τ_d = 0) and the load moved, τ_l = −Z θ_l/(1 + G K) and,
below the loop's bandwidth, Z/G → N s, so

    τ_l ≈ −(N / (g_u K(s))) θ̇_l,

an **intrinsic damping** b_int = Re N/(g_u K(jω)) where K is nearly real (the published design
between 0.1 and 5 Hz), g_u the drive's velocity-unit gain (1, or 2π/60 as built). The stiffness
loop then renders T_k ≈ k_v + jω b_int, which departs by 3 dB from k_v near
f ≈ k_v / (2π b_int) — a first estimate; :func:`linear_impedance_response` gives the whole
linear loop (torque loop lag, delay, filter, velocity filter) for the report.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

import control
from kneesea.control.lti import DiscreteStateSpace
from kneesea.control.torque_loop import TorqueLoop
from kneesea.experiments.registry import LoopVariant
from kneesea.model.params import ControlLoopParams, SEALinearParams

__all__ = [
    "LoopDesign",
    "linear_impedance_response",
    "predicted_intrinsic_damping",
    "predicted_stiffness_departure_hz",
]


@dataclass(frozen=True, eq=False)
class LoopDesign:
    """A torque loop and its linear analysis.

    Attributes
    ----------
    spring, variant
        Which spring and loop variant it is for.
    torque_loop
        Controller, estimator, filter and clamp, at the loop's sample time.
    description
        What the controller is (e.g. "published H∞ design, Tustin at 200 Hz").
    gamma
        γ of its synthesis (NaN if not an H∞ design).
    order
        Controller states.
    stable
        Whether its sampled loop (delay, filter, drive unit) is stable.
    predicted_bandwidth_hz
        −3 dB bandwidth of τ_l/τ_d of the linear sampled loop (NaN if unstable).
    gain_margin_db, phase_margin_deg
        Margins of the sampled loop.
    velocity_unit_gain
        g_u of the variant (1 or 2π/60).
    """

    spring: int
    variant: LoopVariant
    torque_loop: TorqueLoop
    description: str
    gamma: float
    order: int
    stable: bool
    predicted_bandwidth_hz: float
    gain_margin_db: float
    phase_margin_deg: float
    velocity_unit_gain: float

    @property
    def intrinsic_damping_nm_s_per_rad(self) -> float:
        """Re N/(g_u K(e^{jωT})) at 1 Hz (N m s/rad): see :func:`predicted_intrinsic_damping`.

        NaN for a controller that also reads the angles (DOB, cascade): its port impedance
        is :func:`kneesea.synthesis.general_loop.port_impedance`.
        """
        if self.torque_loop.error_controller() is None:
            return math.nan
        return predicted_intrinsic_damping(self.torque_loop, self.velocity_unit_gain)


def _error_controller(loop: TorqueLoop) -> DiscreteStateSpace:
    k = loop.error_controller()
    if k is None:
        raise ValueError(
            "this linear analysis is of an error-form controller K(e); the torque loop's "
            "controller also uses the angles or weighs τ_d and τ_f differently"
        )
    return k


def predicted_intrinsic_damping(
    loop: TorqueLoop, velocity_unit_gain: float, f_hz: float = 1.0
) -> float:
    """b_int(f) = Re N/(g_u K(e^{jωT})) (N m s/rad): the damping part of τ_l ≈ −N θ̇_l/(g_u K).

    Evaluated at ``f_hz`` (1 Hz by default: the band of the paper's impedance experiments;
    the published design's K is nearly real there, so b_int is flat from 0.1 to 5 Hz).
    """
    k = _error_controller(loop)
    h = complex(k.frequency_response([f_hz])[0, 0, 0])
    if h == 0:
        return math.inf
    return float((loop.gear_ratio / (velocity_unit_gain * h)).real)


def predicted_stiffness_departure_hz(
    stiffness_nm_per_rad: float, intrinsic_damping_nm_s_per_rad: float, threshold_db: float = 3.0
) -> float:
    """Where |k_v + jω b| exceeds k_v by ``threshold_db``: ω b = k_v sqrt(r² − 1) (Hz)."""
    if intrinsic_damping_nm_s_per_rad <= 0:
        return math.inf
    r = 10 ** (threshold_db / 20)
    return (
        stiffness_nm_per_rad * math.sqrt(r**2 - 1) / (2 * math.pi * intrinsic_damping_nm_s_per_rad)
    )


def linear_impedance_response(
    design: LoopDesign,
    params: SEALinearParams,
    loop: ControlLoopParams,
    f_hz: NDArray[np.float64],
    *,
    stiffness_nm_per_rad: float = 0.0,
    damping_nm_s_per_rad: float = 0.0,
    velocity_filter: DiscreteStateSpace | None = None,
) -> NDArray[np.complex128]:
    """T_k = τ_l/θ_l (``damping = 0``) or T_b = τ_l/θ̇_l (``stiffness = 0``) of the linear loop.

    τ_l = −Z θ_l + L (τ_d − F τ_l) with L = G_zoh g_u z^(−d) K, τ_d = −k_v θ_l − b_v V θ_l
    (V the impedance loop's velocity filter), θ_l slow against the loop rate
    (Z(e^{jωT}) ≈ Z(jω)); T_b = (τ_l/θ_l)/(jω).
    """
    from kneesea.control.filters import velocity_filter as make_velocity_filter
    from kneesea.model.sea import sea_model
    from kneesea.synthesis.loop import sampled_plant_blocks
    from kneesea.synthesis.norms import response_function

    f = np.asarray(f_hz, dtype=float)
    w = 2 * np.pi * f
    blocks = sampled_plant_blocks(params, loop)
    k = _error_controller(design.torque_loop).frequency_response(f)[:, 0, 0]
    g = response_function(blocks.plant)(w)[:, 0, 0]
    dl = response_function(blocks.delay)(w)[:, 0, 0]
    flt = response_function(blocks.torque_filter)(w)[:, 0, 0]
    minus_z = sea_model(params).load_angle_to_torque
    num, den = (np.asarray(c, dtype=float) for c in control.tfdata(minus_z)[:2])
    mz = np.polyval(num.ravel(), 1j * w) / np.polyval(den.ravel(), 1j * w)
    vf = velocity_filter or make_velocity_filter(20.0, loop.rate_hz)
    v = vf.frequency_response(f)[:, 0, 0]
    lg = g * blocks.drive_unit.gain * dl * k
    tau_per_theta = (mz - lg * (stiffness_nm_per_rad + damping_nm_s_per_rad * v)) / (1 + lg * flt)
    if damping_nm_s_per_rad > 0 and stiffness_nm_per_rad == 0:
        return np.asarray(tau_per_theta / (1j * w))
    return np.asarray(tau_per_theta)
