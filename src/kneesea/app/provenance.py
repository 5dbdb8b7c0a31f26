"""What made a result: the one record of its commit, its source and its command line.

``kneesea calibrate``, ``sensitivity``, ``compare`` and ``robustness`` write it into every
result they write (``provenance`` of ``calibration.*.json``, ``reach.*.json``, ``sobol.json``,
``sensitivity.json``, ``comparison.json``, ``robustness.json``); :func:`current_provenance`
takes it once per command, :func:`made_by` says it in the report's words.

*Is the source the commit's?* asks git about the **package's source only** (the directory of
``kneesea``, tracked files and untracked ones that are not ignored): a changed notebook or a
note elsewhere in the checkout does not mark a result, a module changed or added in the
package does. An installed package outside a checkout, or a machine without git, is
"unknown", never taken as clean.

Files written before this module used two other forms, both still read by
:func:`source_is_clean`: ``clean_tree`` (``git status`` of the whole checkout) and ``source``
(``git diff HEAD`` of the package, the words of :class:`SourceState`).

Examples
--------
>>> p = Provenance("0.1.0", "abc1234", SourceState.CLEAN, ("kneesea", "calibrate", "--out", "a b"))
>>> p.command, p.clean
("kneesea calibrate --out 'a b'", True)
>>> d = p.as_dict()
>>> d["source"], d["argv"], source_is_clean(d)
("the commit's, unmodified", ['kneesea', 'calibrate', '--out', 'a b'], True)
>>> source_is_clean({"clean_tree": False}), source_is_clean({"source": "a snapshot"})
(False, None)
>>> made_by(d)
"`kneesea calibrate --out 'a b'` at commit abc1234 (source: the commit's, unmodified)"
"""

from __future__ import annotations

import enum
import shlex
import subprocess
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = [
    "SOURCE_SCOPE",
    "Provenance",
    "SourceState",
    "current_provenance",
    "kernel_run_provenance",
    "made_by",
    "source_is_clean",
]

_PACKAGE_DIR = Path(__file__).resolve().parents[1]
"""The directory of the ``kneesea`` package: the scope of "is the source the commit's"."""

SOURCE_SCOPE = "the kneesea package (src/kneesea: tracked and untracked, not ignored)"
"""What :attr:`Provenance.source` judges, as written beside it."""

_GIT_TIMEOUT_S = 10.0


class SourceState(enum.Enum):
    """Whether the package's source is the commit's; the values are the files' words."""

    CLEAN = "the commit's, unmodified"
    """Nothing in the package differs from the commit (no change, no untracked file)."""
    MODIFIED = "MODIFIED (uncommitted changes)"
    """Something in the package differs from the commit."""
    NO_GIT = "unknown (no git)"
    """git could not be run."""
    NOT_A_CHECKOUT = "unknown (not a git checkout)"
    """The package is not in a git checkout (an installed copy)."""


@dataclass(frozen=True)
class Provenance:
    """What made a result.

    Attributes
    ----------
    kneesea
        The package version.
    commit
        Short hash of the checkout's HEAD, ``"unknown"`` outside a checkout.
    source
        Whether the package's source (:data:`SOURCE_SCOPE`) is the commit's.
    argv
        The command line as given, ``"kneesea"`` first (the program's path is not recorded).
    """

    kneesea: str
    commit: str
    source: SourceState
    argv: tuple[str, ...]

    def __post_init__(self) -> None:
        if not isinstance(self.source, SourceState):
            raise TypeError(f"Provenance.source = {self.source!r} is not a SourceState")
        if not self.commit or not all(isinstance(a, str) for a in self.argv):
            raise ValueError(f"Provenance: commit {self.commit!r}, argv {self.argv!r}")
        object.__setattr__(self, "argv", tuple(self.argv))

    @property
    def clean(self) -> bool:
        """True only when the package's source is known to be the commit's."""
        return self.source is SourceState.CLEAN

    @property
    def command(self) -> str:
        """The command line, shell-quoted (pasted into a shell, it runs the same)."""
        return shlex.join(self.argv)

    def as_dict(self) -> dict[str, Any]:
        """The JSON form: ``command`` the quoted line, ``argv`` the list, ``source`` the words
        of :class:`SourceState` with its scope."""
        return {
            "kneesea": self.kneesea,
            "commit": self.commit,
            "source": self.source.value,
            "source_scope": SOURCE_SCOPE,
            "command": self.command,
            "argv": list(self.argv),
        }


def _git(*args: str) -> subprocess.CompletedProcess[str] | None:
    try:
        return subprocess.run(
            ["git", *args],
            capture_output=True,
            text=True,
            timeout=_GIT_TIMEOUT_S,
            cwd=_PACKAGE_DIR,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None


def _source_state() -> SourceState:
    tracked = _git("ls-files", "--", "__init__.py")
    if tracked is None:
        return SourceState.NO_GIT
    if tracked.returncode != 0 or not tracked.stdout.strip():  # not in a checkout, or ignored
        return SourceState.NOT_A_CHECKOUT
    status = _git("status", "--porcelain", "--untracked-files=normal", "--", ".")
    if status is None:
        return SourceState.NO_GIT
    if status.returncode != 0:
        return SourceState.NOT_A_CHECKOUT
    return SourceState.CLEAN if not status.stdout.strip() else SourceState.MODIFIED


def current_provenance(argv: Sequence[str] | None = None) -> Provenance:
    """The provenance of the running command.

    Parameters
    ----------
    argv
        The arguments after the program (default ``sys.argv[1:]``).
    """
    from kneesea import __version__

    args = tuple(sys.argv[1:] if argv is None else argv)
    source = _source_state()
    head = (
        None
        if source in (SourceState.NO_GIT, SourceState.NOT_A_CHECKOUT)
        else _git("rev-parse", "--short", "HEAD")
    )
    commit = head.stdout.strip() if head is not None and head.returncode == 0 else ""
    return Provenance(__version__, commit or "unknown", source, ("kneesea", *args))


def kernel_run_provenance(
    workers: int | None, scheduler: str | None, argv: Sequence[str] | None = None
) -> dict[str, Any]:
    """The ``provenance`` of a run on the compiled kernel over Dask: :func:`current_provenance`
    with the engine, the number of workers and the scheduler (``"local"``: a local cluster)."""
    return current_provenance(argv).as_dict() | {
        "engine": "kernel",
        "workers": workers,
        "scheduler": scheduler or "local",
    }


def source_is_clean(provenance: Mapping[str, Any]) -> bool | None:
    """Whether a recorded provenance says its source was the commit's (``None``: it does not
    say). Reads this module's form and the two older ones (module docstring)."""
    source = provenance.get("source")
    if source in (SourceState.CLEAN.value, SourceState.MODIFIED.value):
        return source == SourceState.CLEAN.value
    if isinstance(provenance.get("clean_tree"), bool):
        return bool(provenance["clean_tree"])
    return None


def made_by(provenance: Mapping[str, Any]) -> str:
    """A recorded provenance in the report's words: the command, its commit and whether the
    package's source was the commit's (what the record does not say is left out)."""
    command = provenance.get("command")
    parts = [f"`{command}`" if command else "", f"at commit {provenance.get('commit', '?')}"]
    source = provenance.get("source")
    if isinstance(source, str) and source:
        parts.append(f"(source: {source})")
    return " ".join(p for p in parts if p)
