"""The simulated person's walk (kneesea.sim.walk): the gait's sums, bit for bit, and its truth.

``Walk`` evaluates the gait's harmonics as one (harmonic × time) array (it is called every
loop cycle); that must give the very numbers of the plain sum harmonic by harmonic (below),
and the gait it walks is the Fourier trajectory's, with its exact derivatives.
"""

from __future__ import annotations

import math

import numpy as np

from kneesea.model.params import LegParams
from kneesea.sim.walk import Walk

LEG = LegParams.from_anthropometry(70.0, 1.75)


def harmonic_by_harmonic(walk: Walk, s: np.ndarray) -> tuple[np.ndarray, ...]:
    """θ, θ̇, θ̈ of the gait at ``s`` from its start, one harmonic after the other."""
    w = 2.0 * math.pi / walk.gait.cycle_s
    th = np.full(s.shape, walk.gait.coefficients_rad[0][0])
    dth, ddth = np.zeros(s.shape), np.zeros(s.shape)
    for k, (a, b) in enumerate(walk.gait.coefficients_rad[1:], start=1):
        c, sn = np.cos(k * w * s), np.sin(k * w * s)
        th += a * c + b * sn
        dth += k * w * (-a * sn + b * c)
        ddth += (k * w) ** 2 * (-a * c - b * sn)
    return th, dth, ddth


def test_the_gait_is_the_sum_harmonic_by_harmonic_bit_for_bit() -> None:
    rng = np.random.default_rng(7)
    for cycle_s in (2.2, 1.3):
        walk = Walk(LEG, cycle_s)
        walk.begin(plant_time_s=2.0, runtime_time_s=0.5)
        start = 2.0 + walk.ramp_s
        for s in [rng.uniform(0.0, 30.0, n) for n in (1, 3, 4097)] + [np.array([0.0, 1e-9])]:
            got = walk._base(start + s)
            want = harmonic_by_harmonic(walk, (start + s) - start)
            for g, e in zip(got, want, strict=True):
                assert np.array_equal(g.view(np.uint64), e.view(np.uint64))


def test_walks_the_fourier_gait_after_a_smooth_ramp() -> None:
    walk = Walk(LEG, 2.2)
    assert np.all(walk.angle(np.array([0.0, 5.0])) == 0.0)  # not begun: standing
    walk.begin(plant_time_s=1.0, runtime_time_s=0.0)
    t = np.linspace(0.0, 8.0, 3201)
    th, dth, ddth = walk._base(t)
    for ti, x, v in zip(t[t >= 2.0], th[t >= 2.0], dth[t >= 2.0], strict=True):
        point = walk.gait.at(float(ti) - 2.0)
        assert math.isclose(x, point.angle_rad, abs_tol=1e-12)
        assert math.isclose(v, point.velocity_rad_s, abs_tol=1e-10)
    assert np.all(th[t < 1.0] == 0.0)
    h = t[1] - t[0]  # the derivatives are those of the angle (central differences, O(h²)),
    for lo, hi in ((1.01, 1.99), (2.01, 8.0)):  # inside the ramp and in the gait
        inside = (t > lo) & (t < hi)
        assert np.max(np.abs(np.gradient(th, h) - dth)[inside]) < 2e-3
        assert np.max(np.abs(np.gradient(dth, h) - ddth)[inside]) < 2e-2
    trajectory = walk.orthosis_trajectory()  # in runtime time: the same walk
    assert trajectory.at(4.0) == (th[t == 5.0][0], dth[t == 5.0][0])
