"""The table of unpublished parameters: no published one in it, ranges admissible, documented."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from kneesea.experiments.config import ExperimentConfig, flatten
from kneesea.experiments.unpublished import (
    PUBLISHED_PATHS,
    UNPUBLISHED,
    PublishedParameterError,
    UnpublishedParameter,
    UnpublishedValueError,
    apply_unpublished,
    default_values,
    from_unit,
    to_unit,
    unpublished,
)

DOC = Path(__file__).resolve().parents[2] / "docs" / "calibration.md"
LEAVES = flatten(ExperimentConfig())


@pytest.mark.parametrize("path", sorted(PUBLISHED_PATHS))
def test_a_published_parameter_cannot_be_put_in_the_table(path: str) -> None:
    # the published list names real fields (or tables) of the configuration
    assert any(k == path or k.startswith(path + ".") for k in LEAVES), path
    leaf = next(k for k in LEAVES if k == path or k.startswith(path + "."))
    with pytest.raises(PublishedParameterError, match="published"):
        UnpublishedParameter("x", leaf, 0.0, 1.0, "", "because")


def test_no_entry_is_published_and_every_path_is_a_numeric_field() -> None:
    for p in UNPUBLISHED:
        assert not any(p.path == q or p.path.startswith(q + ".") for q in PUBLISHED_PATHS)
        assert isinstance(LEAVES[p.path], int | float) and not isinstance(LEAVES[p.path], bool)
    assert len({p.name for p in UNPUBLISHED}) == len(UNPUBLISHED)
    assert len({p.path for p in UNPUBLISHED}) == len(UNPUBLISHED)


@pytest.mark.parametrize("p", UNPUBLISHED, ids=lambda p: p.name)
def test_default_inside_range_and_both_ends_build(p: UnpublishedParameter) -> None:
    default = p.default()
    assert p.low <= default <= p.high
    for v in (p.low, p.high):
        cfg = apply_unpublished(ExperimentConfig(), {p.name: v})
        assert float(flatten(cfg)[p.path]) == pytest.approx(v)
    assert p.why and p.unit is not None
    assert p.enters().split(".")[1].split(" ")[0] == p.path.split(".")[-1]


def test_every_corner_of_the_cube_builds() -> None:
    # the ranges are chosen so that any admissible set is a valid configuration
    # (e.g. the peak current is never below the continuous one)
    for corner in (0.0, 1.0):
        cfg = apply_unpublished(ExperimentConfig(), from_unit([corner] * len(UNPUBLISHED)))
        assert cfg.sea.drive.peak_current_a >= cfg.sea.drive.continuous_current_a
    lo = from_unit([0.0] * len(UNPUBLISHED))
    lo["peak_current"] = unpublished("peak_current").low
    lo["continuous_current"] = unpublished("continuous_current").high
    apply_unpublished(ExperimentConfig(), lo)


def test_unit_cube_round_trip() -> None:
    values = default_values()
    back = from_unit(to_unit(values))
    for p in UNPUBLISHED:
        assert back[p.name] == pytest.approx(values[p.name], rel=1e-12)
    p = unpublished("excitation_corner")  # log scale: the geometric mean in the middle
    assert p.from_unit(0.5) == pytest.approx((p.low * p.high) ** 0.5)
    assert unpublished("delay").from_unit(0.4) == 1.0


def test_refusals_are_input_errors_naming_the_parameter() -> None:
    with pytest.raises(
        UnpublishedValueError, match=r"^delay = 1.5 is not allowed: must be a whole"
    ):
        apply_unpublished(ExperimentConfig(), {"delay": 1.5})
    with pytest.raises(UnpublishedValueError, match="must be one of arm_stiffness"):
        apply_unpublished(ExperimentConfig(), {"k_s": 1.0})
    with pytest.raises(UnpublishedValueError, match=r"peak_current = 11"):
        apply_unpublished(ExperimentConfig(), {"peak_current": 11})


def test_applied_set_changes_only_its_fields() -> None:
    base = ExperimentConfig()
    values = from_unit([0.3] * len(UNPUBLISHED))
    cfg = apply_unpublished(base, values)
    before, after = flatten(base), flatten(cfg)
    changed = {k for k in before if before[k] != after[k]}
    assert changed <= {p.path for p in UNPUBLISHED}
    assert dataclasses.replace(cfg) == cfg


def test_docs_table_matches_the_module() -> None:
    text = DOC.read_text(encoding="utf-8")
    rows = {
        m.group(1): m.group(0) for m in re.finditer(r"^\| `(\w+)` \|.*$", text, flags=re.MULTILINE)
    }
    assert set(rows) >= {p.name for p in UNPUBLISHED}
    for p in UNPUBLISHED:
        row = rows[p.name]
        assert f"`{p.path}`" in row
        assert f"[{p.low:g}, {p.high:g}]" in row, row
