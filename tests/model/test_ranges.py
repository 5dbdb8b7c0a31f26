"""The admissible ranges: documented as coded, and every value outside them refused."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import pytest

from kneesea.model import ranges as R
from kneesea.model.config import default_config
from kneesea.model.validation import ParameterError, Range

DOC = Path(__file__).resolve().parents[2] / "docs" / "design.md"


def _doc_rows() -> dict[str, str]:
    text = DOC.read_text(encoding="utf-8")
    section = text[text.index("## Admissible ranges") :]
    return dict(re.findall(r"^\| `([A-Z0-9_]+)` \| (\S+, \S+) \|", section, flags=re.M))


def _interval(r: Range) -> str:
    return f"{'(' if r.low_open else '['}{r.low:g}, {r.high:g}{')' if r.high_open else ']'}"


def test_the_docs_table_is_the_ranges_module() -> None:
    rows = _doc_rows()
    assert set(rows) == set(R.__all__)
    for name in R.__all__:
        r = getattr(R, name)
        assert isinstance(r, Range) and r.why, name
        assert rows[name] == _interval(r), name


def _ranged_fields(obj: object, prefix: str = "") -> list[tuple[str, object, str, Range]]:
    out = []
    for f in dataclasses.fields(obj):  # type: ignore[arg-type]
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            out.extend(_ranged_fields(v, f"{prefix}{f.name}."))
        rule = f.metadata.get("rule")
        if isinstance(rule, Range):
            out.append((prefix + f.name, obj, f.name, rule))
    return out


FIELDS = _ranged_fields(default_config())


def test_the_paper_hardware_lies_well_inside_every_range() -> None:
    assert len(FIELDS) >= 50  # the walk finds the ranged fields (53 when this was written)
    for key, obj, name, rule in FIELDS:
        v = getattr(obj, name)
        assert rule.low <= v <= rule.high, key


@pytest.mark.parametrize(("key", "obj", "name", "rule"), FIELDS, ids=[f[0] for f in FIELDS])
def test_each_field_refuses_beyond_its_range_and_accepts_its_edges(
    key: str, obj: object, name: str, rule: Range
) -> None:
    above = rule.high * 10 if rule.high > 0 else rule.high + 1
    below = rule.low - (abs(rule.low) * 10 or 1.0)
    for bad in (above, below, math.nan, math.inf, -math.inf):
        with pytest.raises(ParameterError, match=re.escape(_interval(rule))):
            dataclasses.replace(obj, **{name: bad})  # type: ignore[type-var]
    for edge in (rule.low, rule.high):
        open_edge = (edge == rule.low and rule.low_open) or (edge == rule.high and rule.high_open)
        if open_edge:
            continue
        try:
            dataclasses.replace(obj, **{name: edge})  # type: ignore[type-var]
        except ParameterError as err:  # only a rule across fields may refuse an edge
            assert err.field != name or "must lie in" not in err.rule, err
