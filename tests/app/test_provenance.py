"""One record of what made a result (``kneesea.app.provenance``): the package's source judged
against its commit in a scratch git checkout — its own changes count, the rest of the
checkout does not; outside a checkout or without git it is unknown, never clean."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

import kneesea.app.provenance as provenance
from kneesea.app.provenance import SourceState, current_provenance, source_is_clean

pytestmark = pytest.mark.skipif(shutil.which("git") is None, reason="needs git")


def _git(repo: Path, *args: str) -> str:
    done = subprocess.run(
        ["git", "-c", "user.name=t", "-c", "user.email=t@t", *args],
        cwd=repo,
        capture_output=True,
        text=True,
        check=True,
    )
    return done.stdout.strip()


@pytest.fixture
def checkout(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A checkout holding ``src/kneesea/__init__.py`` and a note beside ``src``; the module
    judges the scratch package."""
    pkg = tmp_path / "src" / "kneesea"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("x = 1\n")
    (tmp_path / "notes.md").write_text("a note\n")
    (tmp_path / ".gitignore").write_text("__pycache__/\n")
    _git(tmp_path, "init", "-q")
    _git(tmp_path, "add", ".")
    _git(tmp_path, "commit", "-q", "-m", "one")
    monkeypatch.setattr(provenance, "_PACKAGE_DIR", pkg)
    return tmp_path


def test_the_source_is_the_commits_until_the_package_changes(checkout: Path) -> None:
    pkg = checkout / "src" / "kneesea"
    p = current_provenance(["calibrate", "--paper", "--out", "a b.toml"])
    assert p.source is SourceState.CLEAN and p.clean
    assert p.commit == _git(checkout, "rev-parse", "--short", "HEAD")
    assert p.argv == ("kneesea", "calibrate", "--paper", "--out", "a b.toml")
    assert p.command == "kneesea calibrate --paper --out 'a b.toml'"
    assert source_is_clean(p.as_dict()) is True
    (checkout / "notes.md").write_text("changed, outside the package\n")
    (pkg / "__pycache__").mkdir()
    (pkg / "__pycache__" / "x.pyc").write_bytes(b"ignored")
    assert current_provenance([]).source is SourceState.CLEAN
    (pkg / "new_module.py").write_text("y = 2\n")  # untracked, imported as well as tracked
    assert current_provenance([]).source is SourceState.MODIFIED
    (pkg / "new_module.py").unlink()
    (pkg / "__init__.py").write_text("x = 2\n")
    modified = current_provenance([])
    assert modified.source is SourceState.MODIFIED and not modified.clean
    assert source_is_clean(modified.as_dict()) is False


def test_outside_a_checkout_or_without_git_the_source_is_unknown(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(provenance, "_PACKAGE_DIR", tmp_path)
    p = current_provenance([])
    assert p.source is SourceState.NOT_A_CHECKOUT and p.commit == "unknown" and not p.clean
    assert source_is_clean(p.as_dict()) is None
    monkeypatch.setenv("PATH", str(tmp_path))  # no git on the path
    assert current_provenance([]).source is SourceState.NO_GIT


def test_the_older_forms_of_the_shipped_files_are_read() -> None:
    assert source_is_clean({"clean_tree": True, "source": "the commit's, unmodified"}) is True
    assert source_is_clean({"clean_tree": True}) is True  # sobol.json: the whole checkout
    assert source_is_clean({"source": "MODIFIED (uncommitted changes)"}) is False
    assert source_is_clean({"source": "snapshot of src at c40b4b2 (git archive)"}) is None
    assert source_is_clean({}) is None
