"""Parametric plane geometry of the paper's custom torsion spring (Fig. 4, Table 1).

The paper shows the spring only in perspective (Fig. 4a) and lists ten dimensions (Table 1):
thickness E, L, D1–D3 and R1–R5. It does not draw the flexible elements, so the topology here
is an *assumption*, chosen to be consistent with Table 1 and the text; ``docs/spring.md``
gives the reasons and the alternatives that were rejected.

* R1 and R2 are the outer and inner **radii** of the outer ring, R3 the outer radius of the
  inner ring (radii, not diameters: with diameters the whole disc would have 3.1e-3 m² of
  area, half of what Table 2's masses require).
* The rings are joined by ``n_elements`` equally spaced flexible elements, each a strip of
  constant in-plane width **L** (E = *espessura*, thickness, and L = *largura*, width, in the
  authors' Portuguese).
* The default shape, :attr:`FlexureShape.MEANDER`, is a square wave: a radial stub from the
  inner ring, tangential connectors **D1** (inner), **D2** (outer), **D3** (inner) joined by
  radial legs, and a last radial leg into the outer ring. The radial legs bend under the
  torque; the connectors' chord lengths are D1–D3. Three elements is the most that fit.
* **R4**, the "inner corner radius" where the paper finds the stress concentration, is the
  concave corner radius of the element: the fillets where it meets the inner ring and the
  inside of every bend (the outside of a bend has radius R4 + L). **R5** is the fillet where
  it meets the outer ring.
* The inner ring has a bore of radius ``bore_radius_m`` (not in Table 1; 8 mm by default). It
  changes only the mass: the whole inner ring is clamped in the analysis.

The sweep of section 3.1 changes R4 with D1–D3 following it, keeping R1, R2, R3, R5 and L
(:meth:`SpringGeometry.with_corner_radius`, rules in :class:`DimensionScaling`).

A :class:`SpringGeometry` validates itself when built — sizes positive, radii ordered, bends
and fillets fitting on their segments, no element crossing itself or a neighbour, no window
narrower than ``min_gap_m`` — and raises :class:`~kneesea.model.validation.ParameterError`
before anything is meshed.

Examples
--------
>>> g = table1_geometry(thickness_m=8e-3)
>>> g.n_elements, g.shape.name
(3, 'MEANDER')
>>> round(g.area_m2 * 1e6)  # mm²; Table 2's masses imply about 6.1e3 mm²
4888
>>> round(g.with_corner_radius(3.5e-3).d1_m * 1e3, 2)  # D1 follows R4
19.0
>>> import dataclasses
>>> dataclasses.replace(g, n_elements=4)
Traceback (most recent call last):
...
kneesea.model.validation.ParameterError: SpringGeometry.n_elements = 4 is not allowed: window 0 crosses itself at ...
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass, field

import numpy as np

from kneesea.model import ranges
from kneesea.model.params import si
from kneesea.model.validation import Finite, IntRange, ParameterError, Validated
from kneesea.spring.outline import (
    Arc,
    Feature,
    Line,
    Loop,
    Outline,
    Point,
    Segment,
    circle_arc,
    circle_line_fillet,
    fillet_arc,
    first_defect,
    offset_chain,
    polyline_fit_defect,
    round_polyline,
)

__all__ = [
    "TABLE1_MM",
    "DimensionScaling",
    "FlexureShape",
    "SpringGeometry",
    "table1_geometry",
]

TABLE1_MM: dict[str, float] = {
    "L": 2.0,
    "D1": 17.6,
    "D2": 17.0,
    "D3": 17.1,
    "R1": 62.5,
    "R2": 52.5,
    "R3": 15.0,
    "R4": 2.8,
    "R5": 5.3,
}
"""Table 1 of the paper (mm); E is 6, 7 or 8 mm."""


class FlexureShape(enum.Enum):
    """Shape of one flexible element."""

    MEANDER = "meander"
    """Square wave: radial legs joined by tangential connectors D1, D2, D3 (default)."""
    Z = "z"
    """Radial leg D1, tangential leg D2, parallel leg D3 ending on the outer ring."""
    SPOKE = "spoke"
    """A straight radial strip (D1, D2 unused): a reference."""


class DimensionScaling(enum.Enum):
    """How D1–D3 follow R4 when R4 is changed (section 3.1: "varied proportionally")."""

    PROPORTIONAL = "proportional"
    """D1, D2 ∝ R4 (the paper's wording); D3 follows from the closure on the outer ring."""
    STRAIGHT_LENGTH = "straight-length"
    """D_i = D_i,0 + 2 (R4 − R4,0): the straight parts between the corners keep their length."""
    FIXED = "fixed"
    """D1–D3 unchanged: only the corner radius changes."""


@dataclass(frozen=True, kw_only=True)
class SpringGeometry(Validated):
    """Plane geometry of the torsion spring, in metres (Table 1 names in brackets).

    Attributes
    ----------
    thickness_m
        E, the plate thickness (m); the plane-stress model is exact in it.
    flexure_width_m
        L, in-plane width of a flexible element (m).
    d1_m, d2_m, d3_m
        D1, D2, D3 (m). For the meander: the centre-line lengths (chords, corner to corner) of
        the three tangential connectors. For the Z: D1 is the radial leg from the inner ring
        to the first bend, D2 the tangential leg; D3 is not used (the last leg runs to the
        outer ring, see :attr:`z_outer_leg_m`).
    outer_radius_m, ring_inner_radius_m
        R1, R2: outer ring (m).
    hub_radius_m
        R3: outer radius of the inner ring (m).
    corner_radius_m
        R4: inner corner radius of the bends of a flexible element (m).
    root_fillet_radius_m
        R5: fillet where a flexible element meets a ring (m).
    bore_radius_m
        Bore of the inner ring (m); an assumption (8 mm), it only changes the mass.
    n_elements
        Number of flexible elements (equally spaced).
    shape
        :class:`FlexureShape` of each element.
    min_gap_m
        Narrowest window (gap between material) accepted (m); 0.5 mm by default.
    inner_level_offset_m, outer_level_offset_m
        Meander: radial offsets of the inner (D1, D3) and outer (D2) connectors' centre lines
        from the rule of :attr:`meander_levels_m` (m; 0 by default). Not in Table 1 or Fig. 4;
        :mod:`kneesea.spring.inverse` finds them from the paper's FEM numbers. As offsets the
        levels follow R4 the way the rule does, so the R4 sweep keeps the topology.
    """

    thickness_m: float = si("thickness E (m)", ranges.SPRING_THICKNESS_M)
    flexure_width_m: float = si("flexible element width L (m)", ranges.SPRING_LENGTH_M)
    d1_m: float = si("dimension D1 (m)", ranges.SPRING_LENGTH_M)
    d2_m: float = si("dimension D2 (m)", ranges.SPRING_LENGTH_M)
    d3_m: float = si("dimension D3 (m)", ranges.SPRING_LENGTH_M)
    outer_radius_m: float = si("outer radius R1 (m)", ranges.SPRING_LENGTH_M)
    ring_inner_radius_m: float = si("inner radius of the outer ring R2 (m)", ranges.SPRING_LENGTH_M)
    hub_radius_m: float = si("outer radius of the inner ring R3 (m)", ranges.SPRING_LENGTH_M)
    corner_radius_m: float = si("inner corner radius R4 (m)", ranges.SPRING_LENGTH_M)
    root_fillet_radius_m: float = si("root fillet radius R5 (m)", ranges.SPRING_LENGTH_M)
    bore_radius_m: float = si(
        "bore radius of the inner ring (m)", ranges.SPRING_LENGTH_M, default=8e-3
    )
    n_elements: int = si("number of flexible elements (-)", IntRange(1, 64), default=3)
    shape: FlexureShape = field(
        default=FlexureShape.MEANDER, metadata={"enum": FlexureShape, "doc": "element shape"}
    )
    min_gap_m: float = si("narrowest window accepted (m)", default=0.5e-3)
    inner_level_offset_m: float = si(
        "radial offset of the inner connectors from the rule (m)", Finite(), default=0.0
    )
    outer_level_offset_m: float = si(
        "radial offset of the outer connector from the rule (m)", Finite(), default=0.0
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        owner = type(self).__name__
        order = [
            ("bore_radius_m", "hub_radius_m"),
            ("hub_radius_m", "ring_inner_radius_m"),
            ("ring_inner_radius_m", "outer_radius_m"),
        ]
        for small, big in order:
            if getattr(self, small) >= getattr(self, big):
                raise ParameterError(
                    owner,
                    small,
                    getattr(self, small),
                    f"must be smaller than {big} = {getattr(self, big):g} m",
                )
        gap = self.ring_inner_radius_m - self.hub_radius_m
        if self.flexure_width_m >= gap:
            raise ParameterError(
                owner,
                "flexure_width_m",
                self.flexure_width_m,
                f"must be smaller than R2 − R3 = {gap:g} m",
            )
        if self.shape is FlexureShape.Z and self.z_outer_leg_m <= 0.0:
            raise ParameterError(
                owner,
                "d1_m",
                self.d1_m,
                "leaves no room for the Z's last leg √(R2² − D2²) − R3 − D1 "
                f"= {self.z_outer_leg_m * 1e3:.3g} mm",
            )
        if self.shape is FlexureShape.MEANDER:
            r_in, r_out = self.meander_levels_m
            if r_out - r_in < 2.0 * self.bend_radius_m:
                raise ParameterError(
                    owner,
                    "corner_radius_m",
                    self.corner_radius_m,
                    f"leaves radial legs of {(r_out - r_in) * 1e3:.3g} mm between the connectors "
                    f"at r = {r_in * 1e3:.3g} and {r_out * 1e3:.3g} mm: too short for two bends",
                )
            for name, length, r in (
                ("d1_m", self.d1_m, r_in),
                ("d2_m", self.d2_m, r_out),
                ("d3_m", self.d3_m, r_in),
            ):
                if length >= 1.8 * r:
                    raise ParameterError(
                        owner,
                        name,
                        length,
                        f"is too long for a connector on the circle r = {r * 1e3:.3g} mm "
                        f"(must be below {1.8 * r * 1e3:.3g} mm)",
                    )
        outline = self._build_outline()
        object.__setattr__(self, "_outline", outline)

    # ----------------------------------------------------------------------------------------
    @property
    def z_outer_leg_m(self) -> float:
        """Z shape: length of the last leg, from the second bend to the outer ring (m).

        √(R2² − D2²) − R3 − D1; 17.07 mm for Table 1, which lists D3 = 17.1 mm.
        """
        reach = math.sqrt(max(self.ring_inner_radius_m**2 - self.d2_m**2, 0.0))
        return reach - self.hub_radius_m - self.d1_m

    @property
    def dimensions_m(self) -> tuple[float, float, float]:
        """(D1, D2, D3) (m)."""
        return (self.d1_m, self.d2_m, self.d3_m)

    @property
    def bend_radius_m(self) -> float:
        """Centre-line radius of the bends, R4 + L/2 (m)."""
        return self.corner_radius_m + 0.5 * self.flexure_width_m

    @property
    def outline(self) -> Outline:
        """The validated boundary: outer circle, bore and one window per gap."""
        return self._outline  # type: ignore[attr-defined]

    @property
    def area_m2(self) -> float:
        """In-plane area of material (m²)."""
        return self.outline.area_m2

    def mass_kg(self, density_kg_m3: float) -> float:
        """Mass for a material density (kg)."""
        return self.area_m2 * self.thickness_m * density_kg_m3

    def with_corner_radius(
        self,
        corner_radius_m: float,
        scaling: DimensionScaling = DimensionScaling.STRAIGHT_LENGTH,
    ) -> SpringGeometry:
        """The same spring with R4 changed and D1–D3 following it (section 3.1's sweep)."""
        factor = corner_radius_m / self.corner_radius_m
        d1, d2, d3 = self.dimensions_m
        rule = DimensionScaling(scaling)
        if rule is DimensionScaling.PROPORTIONAL:
            d1, d2, d3 = d1 * factor, d2 * factor, d3 * factor
        elif rule is DimensionScaling.STRAIGHT_LENGTH:
            step = 2.0 * (corner_radius_m - self.corner_radius_m)
            d1, d2, d3 = d1 + step, d2 + step, d3 + step
        return dataclasses.replace(self, corner_radius_m=corner_radius_m, d1_m=d1, d2_m=d2, d3_m=d3)

    # ----------------------------------------------------------------------------------------
    @property
    def meander_levels_m(self) -> tuple[float, float]:
        """Radii (r_in, r_out) of the meander's inner and outer connectors' centre lines (m).

        The stub from the inner ring to the first corner is just long enough for the root
        fillet R5 and the first bend; the outer connector keeps the same clearance to the
        outer ring as the inner connectors keep to the inner ring; then
        :attr:`inner_level_offset_m` and :attr:`outer_level_offset_m` are added.
        """
        half = 0.5 * self.flexure_width_m
        rb = self.bend_radius_m
        r4 = self.corner_radius_m
        r_in = self.hub_radius_m + r4 + rb
        for _ in range(8):  # the first corner turns by 90° + half the first chord's angle
            a1 = 2.0 * math.asin(min(1.0, 0.5 * self.d1_m / r_in))
            tangent = rb * math.tan(math.pi / 4.0 + a1 / 4.0)
            r_in = self.hub_radius_m + r4 + tangent
        clearance = r_in - half - self.hub_radius_m
        r_out = self.ring_inner_radius_m - half - clearance
        return r_in + self.inner_level_offset_m, r_out + self.outer_level_offset_m

    def centre_line_local(self) -> list[Point]:
        """Vertices of one element's centre line, element axis along +x (m)."""
        far = 2.0 * self.outer_radius_m
        if self.shape is FlexureShape.SPOKE:
            return [(0.0, 0.0), (far, 0.0)]
        d1, d2, d3 = self.dimensions_m
        if self.shape is FlexureShape.Z:
            x1 = self.hub_radius_m + d1
            return [(0.0, 0.0), (x1, 0.0), (x1, d2), (far, d2)]
        r_in, r_out = self.meander_levels_m

        def polar(r: float, a: float) -> Point:
            return (r * math.cos(a), r * math.sin(a))

        def chord_angle(length: float, r: float) -> float:
            return 2.0 * math.asin(min(1.0, 0.5 * length / r))

        a1 = chord_angle(d1, r_in)
        a2 = a1 + chord_angle(d2, r_out)
        a3 = a2 + chord_angle(d3, r_in)
        return [
            (0.0, 0.0),
            polar(r_in, 0.0),
            polar(r_in, a1),
            polar(r_out, a1),
            polar(r_out, a2),
            polar(r_in, a2),
            polar(r_in, a3),
            polar(far, a3),
        ]

    def _fail(self, fld: str, why: str) -> ParameterError:
        return ParameterError(type(self).__name__, fld, getattr(self, fld), why)

    def _build_outline(self) -> Outline:
        verts = self.centre_line_local()
        chain, bends = round_polyline(verts, self.bend_radius_m)
        why = polyline_fit_defect(verts, bends)
        if why is not None:
            raise self._fail("corner_radius_m", f"the bends do not fit: {why}")
        half = 0.5 * self.flexure_width_m
        left = _label_bends(offset_chain(chain, +half), self.bend_radius_m)
        right = _label_bends(offset_chain(chain, -half), self.bend_radius_m)
        edges_local = [self._trim(left, +1.0), self._trim(right, -1.0)]
        n = self.n_elements
        edges = [[_rotate_edge(e, 2.0 * math.pi * i / n) for e in edges_local] for i in range(n)]
        windows = []
        for i in range(n):
            lft = edges[i][0]
            rgt = edges[(i + 1) % n][1]
            windows.append(self._window(lft, rgt))
        outline = Outline(self.outer_radius_m, self.bore_radius_m, tuple(windows))
        defect = first_defect(outline, self.min_gap_m)
        if defect is not None:
            raise self._fail("n_elements", f"{defect.describe()}; reduce n_elements or D1–D3")
        for k, w in enumerate(windows):
            pts = w.polyline()
            r = np.hypot(pts[:, 0], pts[:, 1])
            slack = 1e-9
            if r.max() > self.ring_inner_radius_m + slack or r.min() < self.hub_radius_m - slack:
                bad = int(
                    np.argmax(np.maximum(r - self.ring_inner_radius_m, self.hub_radius_m - r))
                )
                raise self._fail(
                    "tangential_leg_m",
                    f"flexible element {(k + 1) % n} runs into a ring at "
                    f"({pts[bad, 0] * 1e3:.2f}, {pts[bad, 1] * 1e3:.2f}) mm: it does "
                    f"not fit between R3 = {self.hub_radius_m * 1e3:g} mm and "
                    f"R2 = {self.ring_inner_radius_m * 1e3:g} mm",
                )
        return outline

    def _trim(self, edge: list[Segment], side: float) -> _Edge:
        """Cut an offset edge at the two rings with R5 fillets (window on the ``side``)."""
        first, last = edge[0], edge[-1]
        assert isinstance(first, Line) and isinstance(last, Line)
        root = self._fillet(first, self.hub_radius_m, self.corner_radius_m, side, outside=True)
        tip = self._fillet(
            last, self.ring_inner_radius_m, self.root_fillet_radius_m, side, outside=False
        )
        (_, root_on_line, _), (_, tip_on_line, _) = root, tip
        if _param(first, root_on_line) >= 1.0 - 1e-12:
            raise self._fail(
                "root_fillet_radius_m",
                "the fillet at the inner ring does not fit before the first bend",
            )
        if _param(last, tip_on_line) <= 1e-12:
            raise self._fail(
                "root_fillet_radius_m",
                "the fillet at the outer ring does not fit after the last bend",
            )
        body = [Line(root_on_line, first.end, first.feature), *edge[1:-1]]
        body.append(Line(last.start, tip_on_line, last.feature))
        if len(edge) == 1:
            body = [Line(root_on_line, tip_on_line, first.feature)]
        return _Edge(root=root, body=tuple(body), tip=tip)

    def _fillet(
        self, line: Line, radius_m: float, fillet_m: float, side: float, outside: bool
    ) -> tuple[Point, Point, Point]:
        d = np.subtract(line.end, line.start)
        d = d / np.hypot(d[0], d[1])
        normal = (float(-d[1] * side), float(d[0] * side))
        res = circle_line_fillet(line, radius_m, fillet_m, normal, outside)
        if res is None:
            raise self._fail(
                "ring_inner_radius_m", "a flexible element does not reach the outer ring"
            )
        return res

    def _window(self, left: _Edge, right: _Edge) -> Loop:
        r4, r5 = self.corner_radius_m, self.root_fillet_radius_m
        segs: list[Segment] = []
        c, on_line, on_circle = left.root
        segs.append(fillet_arc(c, r4, on_circle, on_line, Feature.ROOT_FILLET_HUB))
        segs.extend(left.body)
        c, on_line, on_circle = left.tip
        segs.append(fillet_arc(c, r5, on_line, on_circle, Feature.ROOT_FILLET_RING))
        rc, r_on_line, r_on_circle = right.tip
        segs.append(
            circle_arc(self.ring_inner_radius_m, on_circle, r_on_circle, True, Feature.RING)
        )
        segs.append(fillet_arc(rc, r5, r_on_circle, r_on_line, Feature.ROOT_FILLET_RING))
        segs.extend(s.reversed() for s in reversed(right.body))
        hc, h_on_line, h_on_circle = right.root
        segs.append(fillet_arc(hc, r4, h_on_line, h_on_circle, Feature.ROOT_FILLET_HUB))
        segs.append(circle_arc(self.hub_radius_m, h_on_circle, left.root[2], False, Feature.HUB))
        return Loop(tuple(segs))


@dataclass(frozen=True)
class _Edge:
    root: tuple[Point, Point, Point]  # fillet centre, point on the edge, point on the circle
    body: tuple[Segment, ...]
    tip: tuple[Point, Point, Point]


def _param(line: Line, p: Point) -> float:
    d = np.subtract(line.end, line.start)
    return float(np.dot(np.subtract(p, line.start), d) / np.dot(d, d))


def _label_bends(chain: list[Segment], bend_radius_m: float) -> list[Segment]:
    out: list[Segment] = []
    for s in chain:
        if isinstance(s, Arc):
            feat = Feature.BEND_INNER if s.radius_m < bend_radius_m else Feature.BEND_OUTER
            s = Arc(s.center, s.radius_m, s.start_angle_rad, s.sweep_rad, feat)
        out.append(s)
    return out


def _rot(p: Point, c: float, s: float) -> Point:
    return (c * p[0] - s * p[1], s * p[0] + c * p[1])


def _rotate_segment(seg: Segment, angle: float) -> Segment:
    c, s = math.cos(angle), math.sin(angle)
    if isinstance(seg, Line):
        return Line(_rot(seg.start, c, s), _rot(seg.end, c, s), seg.feature)
    return Arc(
        _rot(seg.center, c, s),
        seg.radius_m,
        seg.start_angle_rad + angle,
        seg.sweep_rad,
        seg.feature,
    )


def _rotate_edge(edge: _Edge, angle: float) -> _Edge:
    c, s = math.cos(angle), math.sin(angle)

    def rot3(t: tuple[Point, Point, Point]) -> tuple[Point, Point, Point]:
        return (_rot(t[0], c, s), _rot(t[1], c, s), _rot(t[2], c, s))

    return _Edge(
        root=rot3(edge.root),
        body=tuple(_rotate_segment(x, angle) for x in edge.body),
        tip=rot3(edge.tip),
    )


def table1_geometry(
    thickness_m: float = 8e-3,
    *,
    n_elements: int = 3,
    shape: FlexureShape = FlexureShape.MEANDER,
) -> SpringGeometry:
    """The spring of Table 1 (R4 = 2.8 mm) with a thickness E of 6, 7 or 8 mm (or any).

    D3 is not passed: it follows from D1, D2, R2 and R3 (17.07 mm; Table 1: 17.1 mm).
    """
    mm = 1e-3
    t = TABLE1_MM
    return SpringGeometry(
        thickness_m=thickness_m,
        flexure_width_m=t["L"] * mm,
        d1_m=t["D1"] * mm,
        d2_m=t["D2"] * mm,
        d3_m=t["D3"] * mm,
        outer_radius_m=t["R1"] * mm,
        ring_inner_radius_m=t["R2"] * mm,
        hub_radius_m=t["R3"] * mm,
        corner_radius_m=t["R4"] * mm,
        root_fillet_radius_m=t["R5"] * mm,
        n_elements=n_elements,
        shape=shape,
    )
