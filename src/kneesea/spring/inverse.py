"""The spring's unpublished geometry by inverse design (issue 13 item 6).

Table 1 gives ten dimensions; Fig. 4 draws "two rings interconnected by flexible elements" but
not the elements' layout. What the assumed meander needs beyond Table 1 is the number of
elements, the radii of its inner (D1, D3) and outer (D2) connectors and the bore of the inner
ring. :func:`inverse_design` finds them from what the paper does print about the spring:

* its FEM stiffness at E = 6, 7, 8 mm (150, 175, 200 N m/rad) and peak von Mises stress
  (732, 622, 541 MPa) at 15 N m (section 3.1), and
* Table 2's masses (0.292, 0.338, 0.384 kg), i.e. the steel area with ρ = 7850 kg/m³,

by least squares on the logarithms (every residual is a relative error), within admissible
ranges (:data:`LEVEL_RANGE_NOTE`, :data:`BORE_RANGE_M`), and valid over the paper's R4 sweep
(:data:`SWEEP_CORNER_RADII_M`). Plane stress is exact in E, so one
FEM solve at E = 8 mm gives all three thicknesses; the bore changes only the area (the inner
ring is clamped), so it needs no FEM at all. The search runs on a coarse mesh, and the result
is checked on :data:`~kneesea.spring.analysis.CONVERGED_MESH`; FEM results are cached by
geometry.

Fig. 5's trends — k growing linearly with R4, the stress falling with R4 — are not used by the
fit; :func:`fig5_check` computes them on the fitted geometry.

Examples
--------
>>> t = paper_targets()
>>> [round(k) for k in t.stiffness_nm_per_rad], round(t.area_m2 * 1e6)
([150, 175, 200], 6155)
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kneesea.model.params import paper_spring
from kneesea.model.validation import NO_VALUE, InputError, ParameterError
from kneesea.spring.analysis import CONVERGED_MESH, analyse
from kneesea.spring.geometry import SpringGeometry, table1_geometry
from kneesea.spring.material import Material, aisi_6150
from kneesea.spring.mesh import MeshSettings

__all__ = [
    "BORE_RANGE_M",
    "COARSE_MESH",
    "CacheFileError",
    "FemCache",
    "Fig5Check",
    "InverseResult",
    "InverseTargets",
    "Misfit",
    "fig5_check",
    "fitted_geometry",
    "inverse_design",
    "inverse_record",
    "misfit",
    "paper_targets",
]

COARSE_MESH = MeshSettings(size_m=2e-3)
"""The search's mesh: stiffness within 1.5 % and stress within 0.5 % of the converged mesh on
Table 1's spring (docs/spring.md, convergence table)."""

BORE_RANGE_M: tuple[float, float] = (4e-3, 10e-3)
"""Admissible bore radius: at least the 7.7 mm diameter a solid shaft needs to carry the
27 N m continuous output torque at 300 MPa shear (16 T/(π d³)); at most R3 − 5 mm, leaving a
5 mm wall for the key or bolts."""

LEVEL_RANGE_NOTE = (
    "connector radii: anything SpringGeometry accepts over the paper's R4 sweep (2.5-3.5 mm) — "
    "room for the R5 fillet and the first bend at the inner ring, two bends on each radial "
    "leg, no window narrower than 0.5 mm, no element crossing another or a ring"
)


@dataclass(frozen=True)
class InverseTargets:
    """What the fit matches, per thickness.

    Attributes
    ----------
    thickness_m
        E of the three springs (m).
    stiffness_nm_per_rad, stress_pa
        The paper's FEM stiffness and peak von Mises stress at :attr:`torque_nm`.
    area_m2
        Steel area implied by Table 2's masses, mean over the three springs (m²).
    torque_nm
        Torque of the paper's FEM (N m).
    """

    thickness_m: tuple[float, ...]
    stiffness_nm_per_rad: tuple[float, ...]
    stress_pa: tuple[float, ...]
    area_m2: float
    torque_nm: float = 15.0


def paper_targets(material: Material | None = None) -> InverseTargets:
    """The paper's numbers for springs 1–3 (section 3.1, Table 2)."""
    rho = (material or aisi_6150()).density_kg_m3
    springs = [paper_spring(n) for n in (1, 2, 3)]
    areas = [s.mass_kg / (s.thickness_m * rho) for s in springs]
    return InverseTargets(
        thickness_m=tuple(s.thickness_m for s in springs),
        stiffness_nm_per_rad=tuple(s.fem_stiffness_nm_per_rad for s in springs),
        stress_pa=tuple(s.fem_peak_stress_pa for s in springs),
        area_m2=float(np.mean(areas)),
    )


@dataclass(frozen=True)
class Misfit:
    """Relative misfits of one geometry against :class:`InverseTargets`.

    Attributes
    ----------
    stiffness, stress
        ln(model/paper) at each thickness (plane stress: the model at E scaled from one solve).
    area
        ln(model/paper) of the steel area.
    stiffness_nm_per_rad, stress_pa
        The model's values at E = 8 mm (the third spring).
    area_m2
        The model's area.
    """

    stiffness: tuple[float, ...]
    stress: tuple[float, ...]
    area: float
    stiffness_nm_per_rad: float
    stress_pa: float
    area_m2: float

    @property
    def cost(self) -> float:
        """Sum of squares of every log residual (the fit's objective)."""
        return float(sum(x * x for x in (*self.stiffness, *self.stress, self.area)))


class CacheFileError(InputError):
    """A ``--cache`` file that is not a FEM cache."""


@dataclass
class FemCache:
    """FEM results (stiffness, peak stress at E_ref) by geometry, optionally kept in a JSON file.

    The key is the geometry's fields (E excluded: plane stress) and the mesh; a result is
    computed once per process and, with ``path``, once per machine.
    """

    path: Path | None = None
    entries: dict[str, tuple[float, float]] = field(default_factory=dict)
    solves: int = 0

    def __post_init__(self) -> None:
        if self.path is not None and self.path.exists():
            try:
                data = json.loads(self.path.read_text(encoding="utf-8"))
                self.entries = {k: (float(v[0]), float(v[1])) for k, v in data.items()}
            except (OSError, UnicodeDecodeError, ValueError, TypeError, AttributeError, IndexError):
                raise CacheFileError(
                    str(self.path), NO_VALUE, "is not a FEM cache written by kneesea spring inverse"
                ) from None
            bad = next(
                (
                    k
                    for k, v in self.entries.items()
                    if not all(math.isfinite(x) and x > 0 for x in v)
                ),
                None,
            )
            if bad is not None:  # a stiffness and a stress are finite and positive
                raise CacheFileError(
                    str(self.path),
                    list(self.entries[bad]),
                    "is not a FEM result (stiffness and stress must be finite and > 0)",
                )

    @staticmethod
    def key(geometry: SpringGeometry, mesh: MeshSettings, torque_nm: float) -> str:
        g = {
            f.name: (
                getattr(geometry, f.name).value if f.name == "shape" else getattr(geometry, f.name)
            )
            for f in dataclasses.fields(geometry)
            if f.name not in ("thickness_m", "bore_radius_m")
        }
        return json.dumps(
            {"g": g, "mesh": dataclasses.asdict(mesh), "T": torque_nm}, sort_keys=True
        )

    def solve(
        self, geometry: SpringGeometry, mesh: MeshSettings, material: Material, torque_nm: float
    ) -> tuple[float, float]:
        """(stiffness N m/rad, peak von Mises Pa) of ``geometry`` at its own thickness."""
        k = self.key(geometry, mesh, torque_nm)
        if k in self.entries:
            ks, sp = self.entries[k]
            return ks * geometry.thickness_m, sp / geometry.thickness_m
        a = analyse(geometry, material, torque_nm=torque_nm, mesh=mesh)
        self.solves += 1
        # stored per unit thickness: k/E and σ·E are exact invariants of plane stress
        self.entries[k] = (
            a.stiffness_nm_per_rad / geometry.thickness_m,
            a.peak_von_mises_pa * geometry.thickness_m,
        )
        if self.path is not None:
            from kneesea.model.files import write_text_atomic

            write_text_atomic(self.path, json.dumps(self.entries), what="FEM cache")
        return a.stiffness_nm_per_rad, a.peak_von_mises_pa


def misfit(
    geometry: SpringGeometry,
    targets: InverseTargets,
    *,
    mesh: MeshSettings = COARSE_MESH,
    material: Material | None = None,
    cache: FemCache | None = None,
) -> Misfit:
    """:class:`Misfit` of ``geometry`` (its thickness is replaced by the targets')."""
    mat = material or aisi_6150()
    c = cache if cache is not None else FemCache()
    e_ref = targets.thickness_m[-1]
    g = dataclasses.replace(geometry, thickness_m=e_ref)
    k_ref, s_ref = c.solve(g, mesh, mat, targets.torque_nm)
    ks = tuple(
        math.log(k_ref * e / e_ref / kt)
        for e, kt in zip(targets.thickness_m, targets.stiffness_nm_per_rad, strict=True)
    )
    ss = tuple(
        math.log(s_ref * e_ref / e / st)
        for e, st in zip(targets.thickness_m, targets.stress_pa, strict=True)
    )
    return Misfit(ks, ss, math.log(g.area_m2 / targets.area_m2), k_ref, s_ref, g.area_m2)


@dataclass(frozen=True)
class InverseResult:
    """The fitted geometry beside the default one.

    Attributes
    ----------
    default, fitted
        Table 1 with the default rules, and with the fitted unpublished dimensions (E = 8 mm).
    default_misfit, fitted_misfit
        Their misfits on the search mesh.
    fitted_check
        The fitted geometry's misfit on :data:`CONVERGED_MESH`.
    evaluations
        Geometries tried (valid or not); ``solves``: FEM solves done (the rest were cached or
        invalid).
    """

    default: SpringGeometry
    fitted: SpringGeometry
    default_misfit: Misfit
    fitted_misfit: Misfit
    fitted_check: Misfit
    evaluations: int
    solves: int

    def to_json_dict(self) -> dict[str, Any]:
        """A JSON-ready record (lengths in mm, stresses in MPa)."""

        def geo(g: SpringGeometry) -> dict[str, Any]:
            r_in, r_out = g.meander_levels_m
            return {
                "n_elements": g.n_elements,
                "inner_level_mm": r_in * 1e3,
                "outer_level_mm": r_out * 1e3,
                "inner_level_offset_mm": g.inner_level_offset_m * 1e3,
                "outer_level_offset_mm": g.outer_level_offset_m * 1e3,
                "bore_radius_mm": g.bore_radius_m * 1e3,
                "area_mm2": g.area_m2 * 1e6,
            }

        mis = _misfit_dict
        return {
            "default": {"geometry": geo(self.default), "coarse": mis(self.default_misfit)},
            "fitted": {
                "geometry": geo(self.fitted),
                "coarse": mis(self.fitted_misfit),
                "converged": mis(self.fitted_check),
            },
            "evaluations": self.evaluations,
            "solves": self.solves,
        }


def _misfit_dict(m: Misfit) -> dict[str, Any]:
    return {
        "stiffness_at_8mm_nm_per_rad": m.stiffness_nm_per_rad,
        "stress_at_8mm_mpa": m.stress_pa / 1e6,
        "area_mm2": m.area_m2 * 1e6,
        "log_residuals": {"stiffness": list(m.stiffness), "stress": list(m.stress), "area": m.area},
        "cost": m.cost,
    }


SWEEP_CORNER_RADII_M: tuple[float, float] = (2.5e-3, 3.5e-3)
"""Section 3.1 swept R4 over 2.5–3.5 mm "in order to not change the proposed topology": a
fitted geometry must stay valid over that range."""


def _candidate(
    base: SpringGeometry, n: int, d_in: float, d_out: float, bore: float
) -> SpringGeometry | None:
    try:
        g = dataclasses.replace(
            base,
            n_elements=n,
            inner_level_offset_m=d_in,
            outer_level_offset_m=d_out,
            bore_radius_m=bore,
        )
        for r4 in SWEEP_CORNER_RADII_M:
            g.with_corner_radius(r4)
    except ParameterError:
        return None
    return g


def _best_bore(g: SpringGeometry, targets: InverseTargets) -> float:
    """The bore in :data:`BORE_RANGE_M` whose area is nearest the target (no FEM: hub clamped)."""
    lo, hi = BORE_RANGE_M
    # area(bore) = area(b0) + π(b0² − bore²): solve for the target, then clip
    a0, b0 = g.area_m2, g.bore_radius_m
    want_sq = b0**2 + (a0 - targets.area_m2) / math.pi
    b = math.sqrt(want_sq) if want_sq > 0 else lo
    return min(max(b, lo), hi)


def inverse_design(
    targets: InverseTargets | None = None,
    *,
    base: SpringGeometry | None = None,
    n_elements: Sequence[int] = (3, 4),
    inner_offsets_m: Sequence[float] | None = None,
    outer_offsets_m: Sequence[float] | None = None,
    mesh: MeshSettings = COARSE_MESH,
    check_mesh: MeshSettings = CONVERGED_MESH,
    cache: FemCache | None = None,
    refine: bool = True,
    progress: Callable[[str], None] | None = None,
) -> InverseResult:
    """Fit the unpublished dimensions (elements, connector levels, bore) to the paper's FEM
    stiffness, stress and Table 2's mass.

    A grid over ``n_elements`` × ``inner_offsets_m`` × ``outer_offsets_m`` (offsets of the
    connector levels from the default rule; the bore solved in closed form for the area at
    each point), then Nelder–Mead on the two offsets from the best valid point of each element
    count, all on ``mesh``; the winner is re-solved on ``check_mesh``.
    """
    from scipy.optimize import minimize

    t = targets or paper_targets()
    b = base or table1_geometry(t.thickness_m[-1])
    c = cache if cache is not None else FemCache()
    inner = inner_offsets_m or tuple(np.arange(0.0, 12.1e-3, 3e-3))
    outer = outer_offsets_m or tuple(np.arange(-2e-3, 8.1e-3, 2e-3))
    evaluations = 0

    def cost_of(n: int, d_in: float, d_out: float) -> tuple[float, SpringGeometry | None]:
        nonlocal evaluations
        evaluations += 1
        g = _candidate(b, n, d_in, d_out, b.bore_radius_m)
        if g is None:
            return math.inf, None
        g2 = _candidate(b, n, d_in, d_out, _best_bore(g, t))
        if g2 is None:
            return math.inf, None
        m = misfit(g2, t, mesh=mesh, cache=c)
        if progress is not None:
            progress(f"n={n} offsets {d_in * 1e3:+.2f} / {d_out * 1e3:+.2f} mm: cost {m.cost:.4f}")
        return m.cost, g2

    best: tuple[float, SpringGeometry] | None = None
    for n in n_elements:
        grid = [(cost_of(n, di, do), di, do) for di in inner for do in outer]
        valid = [(cg[0], di, do) for cg, di, do in grid if cg[1] is not None]
        if not valid:
            continue
        c0, di0, do0 = min(valid)
        x_best = (di0, do0)
        if refine:
            res = minimize(
                lambda x, n=n: cost_of(n, float(x[0]), float(x[1]))[0],
                np.array([di0, do0]),
                method="Nelder-Mead",
                options={
                    "initial_simplex": np.array(
                        [[di0, do0], [di0 + 1.5e-3, do0], [di0, do0 - 1e-3]]
                    ),
                    "xatol": 5e-5,
                    "fatol": 1e-4,
                    "maxiter": 40,
                },
            )
            if math.isfinite(float(res.fun)) and float(res.fun) < c0:
                x_best = (float(res.x[0]), float(res.x[1]))
        cost, g = cost_of(n, *x_best)
        if g is not None and (best is None or cost < best[0]):
            best = (cost, g)
    if best is None:
        raise ValueError("inverse_design: no valid geometry in the search ranges")
    fitted = best[1]
    return InverseResult(
        default=b,
        fitted=fitted,
        default_misfit=misfit(b, t, mesh=mesh, cache=c),
        fitted_misfit=misfit(fitted, t, mesh=mesh, cache=c),
        fitted_check=misfit(fitted, t, mesh=check_mesh, cache=c),
        evaluations=evaluations,
        solves=c.solves,
    )


@dataclass(frozen=True)
class Fig5Check:
    """Fig. 5's trends on a geometry, R4 varied with D1–D3 following it (not used by the fit).

    Attributes
    ----------
    corner_radii_m
        R4 values (m).
    stiffness_nm_per_rad, stress_pa
        At E = 8 mm, per R4.
    """

    corner_radii_m: tuple[float, ...]
    stiffness_nm_per_rad: tuple[float, ...]
    stress_pa: tuple[float, ...]

    @property
    def stiffness_rises(self) -> bool:
        """Fig. 5(a): k grows with R4."""
        return bool(np.all(np.diff(self.stiffness_nm_per_rad) > 0))

    @property
    def stiffness_linearity(self) -> float:
        """R² of a line through k(R4) (Fig. 5(a): 'a linear approximation can be used')."""
        x, y = np.asarray(self.corner_radii_m), np.asarray(self.stiffness_nm_per_rad)
        fit = np.polyval(np.polyfit(x, y, 1), x)
        return float(1.0 - np.sum((y - fit) ** 2) / np.sum((y - y.mean()) ** 2))

    @property
    def stress_falls(self) -> bool:
        """Fig. 5(b): the stress falls as R4 grows."""
        return bool(self.stress_pa[-1] < self.stress_pa[0])


def fig5_check(
    geometry: SpringGeometry,
    corner_radii_m: Sequence[float] = (2.5e-3, 2.8e-3, 3.1e-3, 3.5e-3),
    *,
    mesh: MeshSettings = CONVERGED_MESH,
    cache: FemCache | None = None,
) -> Fig5Check:
    """:class:`Fig5Check` of ``geometry`` at E = 8 mm."""
    c = cache if cache is not None else FemCache()
    mat = aisi_6150()
    g8 = dataclasses.replace(geometry, thickness_m=8e-3)
    ks, ss = [], []
    for r4 in corner_radii_m:
        k, s = c.solve(g8.with_corner_radius(r4), mesh, mat, 15.0)
        ks.append(k)
        ss.append(s)
    return Fig5Check(tuple(corner_radii_m), tuple(ks), tuple(ss))


def _fig5_dict(f: Fig5Check) -> dict[str, Any]:
    return {
        "corner_radius_mm": [r * 1e3 for r in f.corner_radii_m],
        "stiffness_nm_per_rad": list(f.stiffness_nm_per_rad),
        "stress_mpa": [s / 1e6 for s in f.stress_pa],
        "stiffness_rises": f.stiffness_rises,
        "stiffness_r2": f.stiffness_linearity,
        "stress_falls": f.stress_falls,
    }


def inverse_record(
    cache: FemCache | None = None, *, progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Fit (:func:`inverse_design`), check both geometries on the converged mesh and against
    Fig. 5 (:func:`fig5_check`): the record ``kneesea spring inverse`` writes."""
    c = cache if cache is not None else FemCache()
    t = paper_targets()
    r = inverse_design(t, cache=c, progress=progress)
    d = r.to_json_dict()
    d["default"]["converged"] = _misfit_dict(misfit(r.default, t, mesh=CONVERGED_MESH, cache=c))
    d["default"]["fig5"] = _fig5_dict(fig5_check(r.default, cache=c))
    d["fitted"]["fig5"] = _fig5_dict(fig5_check(r.fitted, cache=c))
    d["targets"] = {
        "thickness_mm": [e * 1e3 for e in t.thickness_m],
        "stiffness_nm_per_rad": list(t.stiffness_nm_per_rad),
        "stress_mpa": [s / 1e6 for s in t.stress_pa],
        "area_mm2": t.area_m2 * 1e6,
        "torque_nm": t.torque_nm,
    }
    d["search"] = {
        "mesh_size_mm": COARSE_MESH.size_m * 1e3,
        "check_mesh_size_mm": CONVERGED_MESH.size_m * 1e3,
        "bore_range_mm": [b * 1e3 for b in BORE_RANGE_M],
        "levels": LEVEL_RANGE_NOTE,
    }
    d["solves"] = c.solves
    return d


FITTED_N_ELEMENTS = 3
FITTED_INNER_LEVEL_OFFSET_M = 3.3828e-3
FITTED_OUTER_LEVEL_OFFSET_M = 6.6590e-3
FITTED_BORE_RADIUS_M = 4.0e-3
"""The result of :func:`inverse_design` (``kneesea spring inverse``, recorded in
``docs/figures/spring_inverse.json``; ``tests/spring/test_inverse.py`` checks the two agree):
a named preset beside Table 1's default rules, so the report can show both without a search."""


def fitted_geometry(thickness_m: float = 8e-3) -> SpringGeometry:
    """Table 1 with the fitted unpublished dimensions (:data:`FITTED_INNER_LEVEL_OFFSET_M` …)."""
    return dataclasses.replace(
        table1_geometry(thickness_m),
        n_elements=FITTED_N_ELEMENTS,
        inner_level_offset_m=FITTED_INNER_LEVEL_OFFSET_M,
        outer_level_offset_m=FITTED_OUTER_LEVEL_OFFSET_M,
        bore_radius_m=FITTED_BORE_RADIUS_M,
    )
