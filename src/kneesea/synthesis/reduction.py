"""Controller order reduction by balanced truncation, with its error bound checked.

For a stable K of order n with Hankel singular values σ_1 ≥ … ≥ σ_n, balanced truncation
(or its singular-perturbation variant, which keeps the DC gain) to order r satisfies
‖K − K_r‖∞ ≤ 2 (σ_{r+1} + … + σ_n). Both are computed by python-control's ``balred``
(SLICOT AB09AD/AB09ND) on the continuous controller — for a discrete controller, on its
bilinear w-plane image, which has the same Hankel singular values and H∞ norms — and every
reduction measures ‖K − K_r‖∞ and checks it against the bound (to within 1e-6 σ_1, the
accuracy of the computed singular values).

Examples
--------
K = 1/(s + 1) + 0.5/(s + 10), reduced to one state:

>>> import control
>>> k = control.ss(control.tf([1.5, 10.5], [1.0, 11.0, 10.0]))
>>> kr, rep = reduce_controller(k, 1)
>>> rep.order, round(rep.error_bound, 4), round(rep.measured_error, 4)
(1, 0.0329, 0.0329)
"""

from __future__ import annotations

import dataclasses

import numpy as np

import control
from kneesea.model.params import ControlLoopParams
from kneesea.synthesis.analysis import MarginTargets, analyse_sampled
from kneesea.synthesis.hinf import NumericalSynthesisError
from kneesea.synthesis.norms import bilinear_to_continuous, bilinear_to_discrete, hinf_norm
from kneesea.synthesis.results import ControllerDesign, ReductionMethod, ReductionReport

__all__ = ["ReductionMethod", "reduce_controller", "reduce_design"]


def _continuous_stable(k: control.StateSpace) -> control.StateSpace:
    kc = bilinear_to_continuous(k) if k.isdtime(strict=True) else k
    if kc.nstates and np.max(np.linalg.eigvals(np.asarray(kc.A)).real) >= 0.0:
        raise ValueError(
            "reduce_controller: the controller has poles on or right of the imaginary axis; "
            "balanced truncation applies to stable controllers only"
        )
    return kc


def hankel_singular_values(k: control.StateSpace) -> np.ndarray:
    """Hankel singular values of a stable controller (continuous, or its w-plane image)."""
    return np.asarray(control.hankel_singular_values(_continuous_stable(k)), dtype=float)


def reduce_controller(
    k: control.StateSpace, order: int, method: ReductionMethod = ReductionMethod.TRUNCATE
) -> tuple[control.StateSpace, ReductionReport]:
    """K_r of ``order`` states and the report with its bound and measured error.

    Raises
    ------
    ValueError
        For an unstable controller or an order outside [1, n − 1].
    kneesea.synthesis.hinf.NumericalSynthesisError
        If the measured error exceeds the theoretical bound (a numerical failure).
    """
    kc = _continuous_stable(k)
    n = kc.nstates
    if isinstance(order, bool) or not isinstance(order, int) or not 1 <= order < n:
        raise ValueError(f"reduce_controller: order = {order!r} must lie in [1, {n - 1}]")
    hsv = np.asarray(control.hankel_singular_values(kc), dtype=float)
    kr_c = control.balred(kc, order, method=method.value)
    bound = float(2.0 * np.sum(hsv[order:]))
    err = hinf_norm(kc - kr_c)
    # The Hankel singular values are accurate to about 1e-6 σ_1 for these stiff controllers.
    if err > bound + 1e-6 * float(hsv[0]):
        raise NumericalSynthesisError(
            f"balanced truncation to order {order}: ||K - K_r|| = {err:.6g} exceeds the bound "
            f"{bound:.6g}"
        )
    kr = bilinear_to_discrete(kr_c, float(k.dt)) if k.isdtime(strict=True) else kr_c
    report = ReductionReport(
        method=method,
        original_order=n,
        order=order,
        hankel_singular_values=tuple(float(x) for x in hsv),
        error_bound=bound,
        measured_error=float(err),
    )
    return kr, report


def _with_controller(
    design: ControllerDesign, kr: control.StateSpace, report: ReductionReport
) -> ControllerDesign:
    """The design with K_r; an H∞ design's γ becomes the level K_r actually achieves."""
    reduced = dataclasses.replace(design, controller=kr, reduction=report)
    ms = design.mixed_sensitivity
    if ms is None:
        return reduced
    cl = ms.generalized_plant.closed_loop(reduced.w_plane_controller())
    if np.max(np.linalg.eigvals(np.asarray(cl.A)).real) >= 0.0:
        raise NumericalSynthesisError("the reduced controller does not stabilise the plant")
    norm = hinf_norm(cl)
    new_ms = dataclasses.replace(
        ms, gamma=max(ms.gamma, norm * (1.0 + 1e-9)), closed_loop_norm=norm
    )
    return dataclasses.replace(
        reduced,
        mixed_sensitivity=new_ms,
        reduction=dataclasses.replace(report, full_order_gamma=ms.gamma),
    )


def reduce_design(
    design: ControllerDesign,
    tolerance: float = 0.01,
    *,
    order: int | None = None,
    method: ReductionMethod = ReductionMethod.TRUNCATE,
    targets: MarginTargets | None = None,
    loop: ControlLoopParams | None = None,
) -> ControllerDesign:
    """The design with a reduced controller, or the design itself if nothing qualifies.

    An H∞ design's ``gamma`` becomes max(γ, ‖T_zw‖∞ of K_r); the full-order γ is kept in
    the report. With ``order`` given, reduce to that order. Otherwise take the smallest order
    that costs at most ``tolerance`` of performance — ‖T_zw‖∞ ≤ (1 + tolerance)·γ for an H∞
    design, 2Σσ_i ≤ tolerance·‖K‖∞ otherwise — and, when ``targets`` is given, whose sampled
    loop (``loop``, default the design's) still meets the targets.
    """
    if order is not None:
        kr, rep = reduce_controller(design.controller, order, method)
        return _with_controller(design, kr, rep)
    try:
        hankel_singular_values(design.controller)
    except ValueError:
        return design
    gamma = design.gamma
    for r in range(1, design.order):
        try:
            kr, rep = reduce_controller(design.controller, r, method)
            candidate = _with_controller(design, kr, rep)
        except NumericalSynthesisError:
            continue
        if gamma is not None and candidate.mixed_sensitivity is not None:
            if candidate.mixed_sensitivity.closed_loop_norm > (1.0 + tolerance) * gamma:
                continue
        elif rep.error_bound > tolerance * hinf_norm(_continuous_stable(design.controller)):
            continue
        if targets is None or targets.met_by(analyse_sampled(candidate, loop)):
            return candidate
    return design
