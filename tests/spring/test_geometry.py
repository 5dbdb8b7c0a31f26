"""Geometry: Table 1 read consistently, every invalid geometry refused before any meshing."""

import dataclasses
import math

import pytest

from kneesea.model.params import paper_spring
from kneesea.model.validation import ParameterError
from kneesea.spring.geometry import (
    TABLE1_MM,
    DimensionScaling,
    FlexureShape,
    SpringGeometry,
    table1_geometry,
)
from kneesea.spring.material import aisi_6150
from kneesea.spring.outline import (
    Arc,
    Feature,
    Line,
    Loop,
    Outline,
    circle_line_fillet,
    first_defect,
)
from kneesea.spring.sweep import paper_sweep_plan


def test_table1_values_in_metres():
    g = table1_geometry(7e-3)
    assert g.thickness_m == 7e-3
    assert g.flexure_width_m == pytest.approx(2e-3)
    assert g.dimensions_m == pytest.approx((17.6e-3, 17.0e-3, 17.1e-3))
    assert (g.outer_radius_m, g.ring_inner_radius_m, g.hub_radius_m) == pytest.approx(
        (62.5e-3, 52.5e-3, 15e-3)
    )
    assert (g.corner_radius_m, g.root_fillet_radius_m) == pytest.approx((2.8e-3, 5.3e-3))
    assert g.shape is FlexureShape.MEANDER and g.n_elements == 3


def test_radii_not_diameters_from_table2_masses():
    """Table 2's masses need ≈6.1e-3 m² of steel: impossible if R1, R2, R3 were diameters."""
    rho = aisi_6150().density_kg_m3
    areas = [paper_spring(n).mass_kg / (paper_spring(n).thickness_m * rho) for n in (1, 2, 3)]
    assert areas == pytest.approx([6.1e-3] * 3, rel=0.02)
    whole_disc_if_diameter = math.pi * (TABLE1_MM["R1"] / 2 * 1e-3) ** 2
    assert whole_disc_if_diameter < 0.55 * min(areas)
    # As radii, the rings alone take 4.1e-3 m² and the whole spring fits under the bound.
    g = table1_geometry()
    assert 0.7 * min(areas) < g.area_m2 < max(areas)


def test_z_shape_closes_on_table1_d3():
    """With a Z, R3 + D1 + D3 = √(R2² − D2²): Table 1's D3 (17.1 mm) is what closes it."""
    g = table1_geometry(shape=FlexureShape.Z)
    assert g.z_outer_leg_m == pytest.approx(TABLE1_MM["D3"] * 1e-3, abs=0.05e-3)


def test_area_is_exact_for_circles_and_arcs():
    circle = Loop((Arc((0.01, 0.0), 0.003, 0.5, 2 * math.pi),))
    assert circle.area_m2 == pytest.approx(math.pi * 0.003**2, rel=1e-12)
    half = Loop((Arc((0.0, 0.0), 1.0, 0.0, math.pi), Line((-1.0, 0.0), (1.0, 0.0))))
    assert half.area_m2 == pytest.approx(math.pi / 2, rel=1e-12)


def test_fillet_is_tangent_to_line_and_circle():
    line = Line((0.0, 0.001), (0.05, 0.001))
    c, on_line, on_circle = circle_line_fillet(line, 0.015, 0.0028, (0.0, 1.0), outside=True)
    assert math.hypot(*c) == pytest.approx(0.015 + 0.0028)
    assert c[1] - 0.001 == pytest.approx(0.0028)
    assert on_line[1] == pytest.approx(0.001)
    assert math.hypot(*on_circle) == pytest.approx(0.015)
    assert math.dist(c, on_circle) == pytest.approx(0.0028)


def test_every_window_is_a_closed_simple_loop_with_the_expected_features():
    g = table1_geometry()
    assert len(g.outline.holes) == g.n_elements
    for w in g.outline.holes:
        assert w.closure_gap_m() < 1e-12
    assert first_defect(g.outline, 0.5e-3) is None
    feats = {s.feature for w in g.outline.holes for s in w.segments}
    assert {Feature.BEND_INNER, Feature.ROOT_FILLET_HUB, Feature.ROOT_FILLET_RING} <= feats
    inner = [s for w in g.outline.holes for s in w.segments if s.feature is Feature.BEND_INNER]
    assert all(s.radius_m == pytest.approx(g.corner_radius_m) for s in inner)


@pytest.mark.parametrize(
    "rule,expected_d1",
    [
        (DimensionScaling.PROPORTIONAL, 17.6 * 3.2 / 2.8),
        (DimensionScaling.STRAIGHT_LENGTH, 17.6 + 2 * 0.4),
        (DimensionScaling.FIXED, 17.6),
    ],
)
def test_corner_radius_scaling_rules(rule, expected_d1):
    g = table1_geometry().with_corner_radius(3.2e-3, rule)
    assert g.corner_radius_m == 3.2e-3
    assert g.d1_m * 1e3 == pytest.approx(expected_d1)
    assert g.root_fillet_radius_m == pytest.approx(5.3e-3)  # R5, L, R1–R3 are kept


def test_the_whole_paper_range_is_valid():
    """Section 3.1's sweep, R4 = 2.5 … 3.5 mm: every geometry builds (construction checks it),
    keeps R4 and the straight lengths, and is a closed outline of three windows with no gap
    narrower than the minimum, every bend at R4."""
    g = table1_geometry()
    radii = paper_sweep_plan(g).corner_radii_m
    assert len(radii) == 21 and (radii[0], radii[-1]) == pytest.approx((2.5e-3, 3.5e-3))
    for r4 in radii:
        h = g.with_corner_radius(r4)
        assert h.corner_radius_m == r4
        assert h.d1_m == pytest.approx(g.d1_m + 2 * (r4 - g.corner_radius_m), abs=1e-15)
        assert len(h.outline.holes) == 3
        assert all(w.closure_gap_m() < 1e-12 for w in h.outline.holes)
        assert first_defect(h.outline, h.min_gap_m) is None
        bends = [s for w in h.outline.holes for s in w.segments if s.feature is Feature.BEND_INNER]
        assert bends and all(s.radius_m == pytest.approx(r4) for s in bends), r4


@pytest.mark.parametrize(
    "change,field,message",
    [
        ({"thickness_m": -6e-3}, "thickness_m", r"must lie in \[0.0001, 0.1\]"),
        ({"thickness_m": 6.0}, "thickness_m", r"must lie in \[0.0001, 0.1\]"),  # 6 m, not mm
        ({"flexure_width_m": 0.0}, "flexure_width_m", r"must lie in \[0.0001, 0.5\]"),
        ({"d2_m": float("nan")}, "d2_m", r"must lie in \[0.0001, 0.5\]"),
        ({"corner_radius_m": -2.8e-3}, "corner_radius_m", r"must lie in \[0.0001, 0.5\]"),
        ({"ring_inner_radius_m": 70e-3}, "ring_inner_radius_m", "smaller than outer_radius_m"),
        ({"bore_radius_m": 20e-3}, "bore_radius_m", "smaller than hub_radius_m"),
        ({"n_elements": 4}, "n_elements", "crosses itself"),
        ({"n_elements": 0}, "n_elements", "whole number"),
        ({"d2_m": 40e-3}, "n_elements", "window 0 crosses itself"),
        ({"d1_m": 45e-3}, "d1_m", "too long for a connector"),
        ({"root_fillet_radius_m": 20e-3}, "root_fillet_radius_m", "does not fit"),
        ({"corner_radius_m": 9e-3}, "corner_radius_m", "too short for two bends"),
        ({"flexure_width_m": 9e-3}, "corner_radius_m", "too short for two bends"),
        ({"shape": "helix"}, "shape", "must be one of"),
    ],
)
def test_invalid_geometry_is_refused_before_meshing(monkeypatch, change, field, message):
    import gmsh

    def no_meshing(*args, **kwargs):  # pragma: no cover - must not be reached
        raise AssertionError("gmsh was started for an invalid geometry")

    monkeypatch.setattr(gmsh, "initialize", no_meshing)
    with pytest.raises(ParameterError, match=message) as err:
        dataclasses.replace(table1_geometry(), **change)
    assert err.value.field == field
    assert "SpringGeometry" in str(err.value)


def test_self_intersection_error_names_a_location_in_mm():
    with pytest.raises(ParameterError) as err:
        dataclasses.replace(table1_geometry(), n_elements=5)
    assert " mm" in str(err.value) and "reduce n_elements" in str(err.value)


def test_outline_checker_finds_crossing_and_narrow_windows():
    square = [(0.02, 0.02), (0.03, 0.02), (0.03, 0.03), (0.02, 0.03)]
    bow_tie = Loop.from_points([(0.02, 0.02), (0.03, 0.03), (0.03, 0.02), (0.02, 0.03)])
    assert "crosses itself" in first_defect(Outline(0.06, 0.005, (bow_tie,)), 1e-4).message
    a = Loop.from_points(square)
    b = Loop.from_points([(x + 0.0102, y) for x, y in square])
    d = first_defect(Outline(0.06, 0.005, (a, b)), 0.5e-3)
    assert d is not None and "apart" in d.message
    assert first_defect(Outline(0.06, 0.005, (a,)), 0.5e-3) is None


def test_geometry_is_frozen_and_hashable_by_value():
    g = table1_geometry()
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.thickness_m = 1.0  # type: ignore[misc]
    assert g == table1_geometry()
    assert isinstance(g, SpringGeometry)
