"""The simulated person of ``kneesea run``: a walk the leg follows, and the jerks of the
fault injections.

:class:`Walk` gives the person's intended knee angle θ_h(t) and active torque τ_h(t) for the
simulator's :class:`~kneesea.sim.loads.HumanLeg`: relaxed and still at the calibration pose
until :meth:`Walk.begin`, then the normal gait (:func:`kneesea.control.trajectory.normal_gait`)
after a smooth ramp, with the leg's inverse dynamics as active torque so that a compliant joint
impedance carries it. The orthosis's impedance modes follow the same walk
(:meth:`Walk.orthosis_trajectory`, in runtime time): the paper's subject follows the orthosis.
Over-speed and hyper-extension are injected as jerks (:meth:`Walk.perturb`).

Examples
--------
>>> import numpy as np
>>> from kneesea.model.params import LegParams
>>> w = Walk(LegParams.from_anthropometry(70.0, 1.75))
>>> float(w.angle(np.array([5.0]))[0])          # still standing: not begun
0.0
>>> w.begin(plant_time_s=0.0, runtime_time_s=0.0)
>>> round(float(np.degrees(w.angle(np.array([1.0 + 0.72 * 2.2]))[0])), 1)   # swing peak
59.3
"""

from __future__ import annotations

import functools
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kneesea.control.trajectory import FourierTrajectory, TrajectoryPoint, normal_gait
from kneesea.model.params import LegParams

__all__ = ["Walk"]

FloatArray = NDArray[np.float64]


@dataclass
class _Perturbation:
    start_s: float
    amplitude_rad: float
    duration_s: float

    def derivatives(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Offset, its velocity and acceleration (a half-cosine step)."""
        x = np.clip((t - self.start_s) / self.duration_s, 0.0, 1.0)
        a, d = self.amplitude_rad, self.duration_s
        inside = (x > 0.0) & (x < 1.0)
        return (
            a * 0.5 * (1.0 - np.cos(np.pi * x)),
            np.where(inside, a * 0.5 * np.pi * np.sin(np.pi * x) / d, 0.0),
            np.where(inside, a * 0.5 * np.pi**2 * np.cos(np.pi * x) / d**2, 0.0),
        )


class Walk:
    """The simulated person's intended knee angle θ_h(t) and active torque τ_h(t).

    Times given to :meth:`angle` and :meth:`torque` are plant times; the orthosis's trajectory
    (:meth:`orthosis_trajectory`) is in runtime time, the two related by the offset recorded
    at :meth:`begin`. Before :meth:`begin` the person holds the knee at 0 (the shank hanging,
    the calibration pose) and exerts no torque.

    Parameters
    ----------
    leg
        The shank and foot (for the inverse dynamics).
    cycle_s
        Gait-cycle duration (s) [2.2, the paper's treadmill].
    ramp_s
        Smooth ramp from standing to the gait's first point (s).
    """

    def __init__(self, leg: LegParams, cycle_s: float = 2.2, ramp_s: float = 1.0) -> None:
        self.leg = leg
        self.gait: FourierTrajectory = normal_gait(cycle_s)
        self.ramp_s = float(ramp_s)
        self.start_plant_s: float | None = None
        self.offset_s = 0.0  # plant time − runtime time
        self._perturbations: list[_Perturbation] = []
        self._lock = threading.Lock()
        self._listeners: list[Callable[[], None]] = []

    def on_change(self, callback: Callable[[], None]) -> None:
        """Call ``callback()`` whenever the walk changes (its start, a perturbation): e.g. the
        plant's :meth:`~kneesea.sim.plant.OrthosisPlant.invalidate_load`, which samples the
        load's signals a block ahead."""
        self._listeners.append(callback)

    def _changed(self) -> None:
        for callback in self._listeners:
            callback()

    def begin(self, plant_time_s: float, runtime_time_s: float) -> None:
        """Start walking: the ramp begins now, the gait ``ramp_s`` later."""
        self.offset_s = plant_time_s - runtime_time_s
        self.start_plant_s = plant_time_s + self.ramp_s
        self._changed()

    def perturb(self, plant_time_s: float, amplitude_rad: float, duration_s: float) -> None:
        """Add a smooth jerk of ``amplitude_rad`` over ``duration_s`` from ``plant_time_s``."""
        with self._lock:
            self._perturbations.append(_Perturbation(plant_time_s, amplitude_rad, duration_s))
        self._changed()

    @functools.cached_property
    def _harmonics(
        self,
    ) -> tuple[float, float, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """The gait's constants: θ at its first point, a_0, and columns of k w, (k w)², a_k,
        −a_k, b_k (k ≥ 1, w = 2π/T), each the number a sum harmonic by harmonic computes."""
        w = 2.0 * math.pi / self.gait.cycle_s
        rest = self.gait.coefficients_rad[1:]
        kw = [k * w for k in range(1, len(rest) + 1)]
        column = [np.array(v, dtype=np.float64).reshape(-1, 1) for v in zip(*rest, strict=True)]
        return (
            self.gait.at(0.0).angle_rad,
            self.gait.coefficients_rad[0][0],
            np.array(kw).reshape(-1, 1),
            np.array([v**2 for v in kw]).reshape(-1, 1),
            column[0],
            -column[0],
            column[1],
        )

    def _base(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """θ, θ̇, θ̈ of the intended walk without perturbations.

        Called every loop cycle with one time (the orthosis's trajectory), and by the plant
        with a block of 4097 fine steps every 2 s.
        """
        out = np.zeros((3, t.size))
        if self.start_plant_s is None:
            return out[0], out[1], out[2]
        t0 = self.start_plant_s
        first = self._harmonics[0]
        ramp = (t >= t0 - self.ramp_s) & (t < t0)
        if ramp.any():
            x = (t[ramp] - (t0 - self.ramp_s)) / self.ramp_s
            r = self.ramp_s
            out[0, ramp] = first * 0.5 * (1.0 - np.cos(np.pi * x))
            out[1, ramp] = first * 0.5 * np.pi * np.sin(np.pi * x) / r
            out[2, ramp] = first * 0.5 * np.pi**2 * np.cos(np.pi * x) / r**2
        on = t >= t0
        if on.any():
            out[:, on] = self._gait_sums(t[on] - t0)
        return out[0], out[1], out[2]

    def _gait_sums(self, s: FloatArray) -> FloatArray:
        """θ, θ̇, θ̈ of the gait at ``s`` (s) from its start, rows of a (3, len(s)) array.

        The harmonics are evaluated as one (harmonic × time) array, then summed in order of k:
        the same operations on the same numbers as a sum harmonic by harmonic (θ = a_0 + …,
        θ̇ = 0 + …; bit for bit), in a dozen array operations whatever the number of harmonics
        (with one time, a quarter of the cost of a loop of array operations per harmonic).
        """
        _, a0, kw, kw2, a, minus_a, b = self._harmonics
        arg = kw * s
        c, sn = np.cos(arg), np.sin(arg)
        terms = np.empty((3, kw.shape[0], s.size))  # per harmonic: θ, θ̇, θ̈ terms
        th, dth, ddth = terms
        np.multiply(a, c, out=th)
        th += b * sn  # a c + b s
        np.multiply(minus_a, sn, out=dth)
        dth += b * c
        dth *= kw  # k w (−a s + b c)
        np.multiply(minus_a, c, out=ddth)
        ddth -= b * sn
        ddth *= kw2  # (k w)² (−a c − b s)
        total = np.empty((3, s.size))
        total[0], total[1:] = a0, 0.0
        for k in range(kw.shape[0]):
            total += terms[:, k]
        return total

    def angle(self, t_s: FloatArray) -> FloatArray:
        """θ_h at plant times ``t_s`` (rad), perturbations included."""
        t = np.asarray(t_s, dtype=float).reshape(-1)
        th, _, _ = self._base(t)
        with self._lock:
            for p in self._perturbations:
                th = th + p.derivatives(t)[0]
        return th

    def torque(self, t_s: FloatArray) -> FloatArray:
        """τ_h at plant times (N m): the leg's inverse dynamics along the intended motion
        (the walk and any jerk), so that the relaxed joint impedance need not drag it."""
        t = np.asarray(t_s, dtype=float).reshape(-1)
        th, dth, ddth = self._base(t)
        with self._lock:
            for p in self._perturbations:
                dp, vp, ap = p.derivatives(t)
                th, dth, ddth = th + dp, dth + vp, ddth + ap
        leg = self.leg
        gravity = leg.mass_kg * 9.80665 * leg.com_distance_m * np.sin(th)
        passive = leg.joint_damping_nm_s_per_rad * dth + leg.joint_stiffness_nm_per_rad * (
            th - leg.rest_angle_rad
        )
        return leg.inertia_about_knee_kg_m2 * ddth + passive + gravity

    def contact(self, plant_time_s: float) -> bool:
        """Foot loaded (stance: the first 60 % of the cycle, and while standing)."""
        if self.start_plant_s is None or plant_time_s < self.start_plant_s:
            return True
        return self.gait.phase(plant_time_s - self.start_plant_s) < 0.6

    def orthosis_trajectory(self) -> _OrthosisTrajectory:
        """The walk as the orthosis's desired trajectory, in runtime time."""
        return _OrthosisTrajectory(self)


@dataclass(frozen=True)
class _OrthosisTrajectory:
    walk: Walk

    def at(self, time_s: float) -> TrajectoryPoint:
        t = np.array([time_s + self.walk.offset_s])
        th, dth, _ = self.walk._base(t)
        return TrajectoryPoint(float(th[0]), float(dth[0]))
