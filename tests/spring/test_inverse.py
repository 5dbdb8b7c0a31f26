"""Inverse design of the spring's unpublished dimensions: objective, cache, recorded result."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pytest

from kneesea.spring.geometry import table1_geometry
from kneesea.spring.inverse import (
    BORE_RANGE_M,
    COARSE_MESH,
    FemCache,
    InverseTargets,
    _best_bore,
    fitted_geometry,
    misfit,
    paper_targets,
)
from kneesea.spring.material import aisi_6150

RECORD = Path(__file__).resolve().parents[2] / "docs" / "figures" / "spring_inverse.json"


def test_paper_targets_are_section_3_1_and_table_2() -> None:
    t = paper_targets()
    assert t.stiffness_nm_per_rad == (150.0, 175.0, 200.0)
    assert [round(s / 1e6) for s in t.stress_pa] == [732, 622, 541]
    assert t.area_m2 == pytest.approx(6155e-6, rel=2e-3)  # mass / (ρ E), mean of three


def test_misfit_is_zero_on_its_own_numbers_and_plane_stress_scales(tmp_path: Path) -> None:
    g = table1_geometry(8e-3)
    cache = FemCache(tmp_path / "fem.json")
    k8, s8 = cache.solve(g, COARSE_MESH, aisi_6150(), 15.0)
    es = (6e-3, 7e-3, 8e-3)
    own = InverseTargets(
        thickness_m=es,
        stiffness_nm_per_rad=tuple(k8 * e / 8e-3 for e in es),
        stress_pa=tuple(s8 * 8e-3 / e for e in es),
        area_m2=g.area_m2,
    )
    m = misfit(g, own, cache=cache)
    assert m.cost == pytest.approx(0.0, abs=1e-18) and cache.solves == 1  # cached, no re-solve
    again = FemCache(tmp_path / "fem.json")  # from the file
    k6, s6 = again.solve(dataclasses.replace(g, thickness_m=6e-3), COARSE_MESH, aisi_6150(), 15.0)
    assert again.solves == 0
    assert k6 == pytest.approx(0.75 * k8) and s6 == pytest.approx(s8 / 0.75)
    paper = misfit(g, paper_targets(), cache=cache)
    assert all(x > 0 for x in paper.stiffness + paper.stress) and paper.area < 0


def test_a_corrupt_cache_is_refused_in_one_line(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from kneesea.app.cli import build_app

    bad = tmp_path / "cache.json"
    bad.write_text("[1, 2", encoding="utf-8")
    r = CliRunner().invoke(build_app(), ["spring", "inverse", "--cache", str(bad), "--quiet"])
    assert r.exit_code == 2 and "is not a FEM cache" in r.output
    assert len(r.output.strip().splitlines()) == 1
    # well-formed JSON whose entry is no FEM result (NaN, a negative stiffness)
    for entry in ("[NaN, 1.0]", "[-5.0, 1.0]"):
        bad.write_text(f'{{"geometry": {entry}}}', encoding="utf-8")
        r = CliRunner().invoke(build_app(), ["spring", "inverse", "--cache", str(bad), "--quiet"])
        assert r.exit_code == 2 and "is not a FEM result" in r.output, r.output
        assert len(r.output.strip().splitlines()) == 1


def test_best_bore_solves_the_area_and_stays_in_range() -> None:
    g = table1_geometry(8e-3)
    t = paper_targets()
    assert _best_bore(g, t) == BORE_RANGE_M[0]  # the paper's steel is more than any bore leaves
    small = dataclasses.replace(t, area_m2=g.area_m2 - math.pi * (9e-3**2 - 8e-3**2))
    assert _best_bore(g, small) == pytest.approx(9e-3)


def test_the_recorded_inverse_design_is_what_the_code_gives() -> None:
    rec = json.loads(RECORD.read_text(encoding="utf-8"))
    f = rec["fitted"]["geometry"]
    g = dataclasses.replace(
        table1_geometry(8e-3),
        n_elements=f["n_elements"],
        inner_level_offset_m=f["inner_level_offset_mm"] * 1e-3,
        outer_level_offset_m=f["outer_level_offset_mm"] * 1e-3,
        bore_radius_m=f["bore_radius_mm"] * 1e-3,
    )
    assert g.area_m2 * 1e6 == pytest.approx(f["area_mm2"], rel=1e-9)
    m = misfit(g, paper_targets())  # one coarse solve
    coarse = rec["fitted"]["coarse"]
    assert m.stiffness_nm_per_rad == pytest.approx(coarse["stiffness_at_8mm_nm_per_rad"], rel=1e-6)
    assert m.stress_pa / 1e6 == pytest.approx(coarse["stress_at_8mm_mpa"], rel=1e-6)
    assert m.cost < rec["default"]["coarse"]["cost"]  # the fit improves on the default
    assert rec["fitted"]["converged"]["cost"] < rec["default"]["converged"]["cost"]
    assert rec["fitted"]["fig5"]["stiffness_rises"] and rec["fitted"]["fig5"]["stress_falls"]
    preset = fitted_geometry(8e-3)  # the preset the report uses is the recorded fit
    assert preset.n_elements == g.n_elements and preset.bore_radius_m == g.bore_radius_m
    assert preset.inner_level_offset_m == pytest.approx(g.inner_level_offset_m, abs=1e-7)
    assert preset.outer_level_offset_m == pytest.approx(g.outer_level_offset_m, abs=1e-7)
