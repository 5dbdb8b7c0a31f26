"""The EDS is parsed once per process (kneesea.hal.epos.parsed_once): every caller gets an
object dictionary of its own, the same as a fresh parse."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import canopen

from kneesea.hal.epos import eds_path, parsed_once


def _state(obj: Any, seen: frozenset[int] = frozenset()) -> Any:
    """Everything an object dictionary holds, as plain values (parents by identity only)."""
    if isinstance(obj, (int, float, str, bytes, bool, type(None))):
        return obj
    if id(obj) in seen:
        return "<cycle>"
    seen |= {id(obj)}
    if isinstance(obj, dict):
        return {k: _state(v, seen) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_state(v, seen) for v in obj]
    if isinstance(obj, (set, frozenset)):
        return sorted(map(repr, obj))
    items = vars(obj).items()
    return type(obj).__name__, {k: _state(v, seen) for k, v in items if k != "parent"}


def test_each_caller_gets_its_own_copy_of_one_parse(tmp_path: Path) -> None:
    path = Path(shutil.copy(eds_path(), tmp_path / "epos.eds"))
    calls: list[int] = []

    def parse(source: str, node_id: int) -> Any:
        calls.append(node_id)
        return canopen.import_od(source, node_id=node_id)

    first, second = (parsed_once(path, 3, parse) for _ in range(2))
    assert calls == [3]  # parsed once
    fresh = canopen.import_od(str(path), node_id=3)
    assert _state(second) == _state(first) == _state(fresh)
    assert second[0x1800][1].default == 0x40000183  # $NODEID resolved for node 3
    assert second[0x2300][1].parent is second[0x2300]
    second[0x6410][1].max = 1  # python-canopen's objects are mutable: copies do not share
    assert parsed_once(path, 3, parse)[0x6410][1].max == first[0x6410][1].max == 5000
    parsed_once(path, 4, parse)  # another node id, another parse
    path.write_text(path.read_text() + "\n")  # an edited file is parsed again
    parsed_once(path, 3, parse)
    assert calls == [3, 4, 3]
