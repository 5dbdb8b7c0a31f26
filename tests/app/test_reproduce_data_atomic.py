"""reproduce swaps its raw data in whole: a failed write leaves the previous data/ intact."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pytest

from kneesea.app.reproduce_cmd import _write_data_atomically


@dataclass
class _Run:
    name: str
    fail: bool = False

    def write(self, directory: Path, fmt: str = "parquet") -> Path:
        if self.fail:
            raise OSError(28, "No space left on device")
        path = directory / f"{self.name}.{fmt}"
        path.write_text(f"new {self.name}")
        return path


@dataclass
class _Outcome:
    runs: list[_Run] = field(default_factory=list)


def _old_data(tmp_path: Path) -> Path:
    data = tmp_path / "data"
    data.mkdir()
    (data / "a.parquet").write_text("old a")
    return data


def test_a_complete_write_replaces_the_data(tmp_path: Path) -> None:
    data = _old_data(tmp_path)
    _write_data_atomically([_Outcome([_Run("a"), _Run("b")])], data, "parquet")
    assert sorted(p.name for p in data.iterdir()) == ["a.parquet", "b.parquet"]
    assert (data / "a.parquet").read_text() == "new a"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data"]  # no temporaries left


def test_a_failed_write_leaves_the_previous_data_whole(tmp_path: Path) -> None:
    data = _old_data(tmp_path)
    with pytest.raises(OSError, match="No space left"):
        _write_data_atomically([_Outcome([_Run("a"), _Run("b", fail=True)])], data, "parquet")
    assert sorted(p.name for p in data.iterdir()) == ["a.parquet"]
    assert (data / "a.parquet").read_text() == "old a"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data"]


def test_a_first_run_creates_the_data(tmp_path: Path) -> None:
    data = tmp_path / "data"
    _write_data_atomically([_Outcome([_Run("a")])], data, "csv")
    assert (data / "a.csv").read_text() == "new a"
