"""Every command the README shows runs as written; every command the docs show exists.

The README's ``sh`` blocks are run line by line, in order, in a fresh directory (so a line may
use what an earlier one wrote): ``kneesea`` in-process through typer's ``CliRunner`` (a ``>``
redirection writes its output to the file), ``python`` as a subprocess. Three kinds of line
are not run as they stand, each for a stated reason:

* ``kneesea run``: real time, so its outcome would depend on the machine's load (a test may
  not). It runs as written except that :func:`~kneesea.app.run_backend.execute_run` gets
  ``lock_step=True``: the same options, the same runtime and simulated EPOS over CANopen, on
  the simulated clock.
* ``kneesea reproduce --quick``: two minutes; the same command is run, and its outputs
  checked, by ``tests/experiments/test_reproduce_cli.py`` (marked slow). Here it is parsed
  and its options validated (nothing starts). So is the ``kneesea identify`` of its raw data
  (``out/quick/...``), which ``tests/experiments/test_identification_checks.py`` runs on a
  file written exactly as ``reproduce`` writes it.
* ``make reproduce`` / ``make test``: the first is the long reproduction, the second is this
  suite; ``make -n`` checks that the targets exist and expand.

Every ``kneesea`` command in the README's command table and in the docs' code blocks is
checked for its sub-command and each ``--option`` it names; each of the docs' lines is also
parsed with its values as the command would take them (nothing runs).
"""

from __future__ import annotations

import functools
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from typer.main import get_command
from typer.testing import CliRunner

from kneesea.app.cli import build_app

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))


def _blocks(path: Path) -> list[str]:
    """The lines of the ``sh`` code blocks of a Markdown file (continuations joined)."""
    text = path.read_text(encoding="utf-8")
    lines: list[str] = []
    for block in re.findall(r"```(?:sh|bash|console)\n(.*?)```", text, flags=re.S):
        joined = re.sub(r"\\\n\s*", " ", block)
        lines.extend(line.strip() for line in joined.splitlines() if line.strip())
    return lines


def _argv(line: str) -> list[str]:
    return shlex.split(line, comments=True)


README_LINES = [line for line in _blocks(README) if _argv(line)]


def test_the_readme_shows_every_command() -> None:
    first = {_argv(line)[1] for line in README_LINES if _argv(line)[0] == "kneesea"}
    group = get_command(build_app())
    assert {"design", "synth", "spring", "faults", "run", "log", "identify", "reproduce"} <= first
    assert first - {"--version"} <= set(group.list_commands(None))  # type: ignore[attr-defined]


@functools.cache
def _commands() -> dict[str, object]:
    """``"spring analyse"`` → its click command, for every command of the application."""
    out: dict[str, object] = {}

    def walk(cmd: object, path: str) -> None:
        sub = getattr(cmd, "commands", None)
        if sub:
            for name, c in sub.items():
                walk(c, f"{path} {name}".strip())
        else:
            out[path] = cmd

    walk(get_command(build_app()), "")
    return out


def _options_of(line: str) -> tuple[str, set[str], set[str]]:
    """(command path, options named on the line, options the command has)."""
    argv = _argv(line)[1:]
    cmds = _commands()
    path = ""
    for tok in argv:
        trial = f"{path} {tok}".strip()
        if any(c == trial or c.startswith(trial + " ") for c in cmds):
            path = trial
        else:
            break
    assert path in cmds, f"{line!r}: no command {path!r}"
    params = getattr(cmds[path], "params", [])
    have = {o for p in params for o in (*p.opts, *getattr(p, "secondary_opts", ()))}
    named = {t.split("=")[0] for t in argv if t.startswith("--")}
    return path, named, have | {"--help"}


@pytest.mark.parametrize(
    "line",
    [
        line
        for path in [README, *DOCS]
        for line in _blocks(path)
        if line.startswith("kneesea ") and not line.startswith("kneesea --")
    ],
)
def test_every_documented_command_and_option_exists(line: str) -> None:
    _, named, have = _options_of(line)
    assert named <= have, f"{line!r}: no option {sorted(named - have)}"


@pytest.mark.parametrize("doc", DOCS, ids=[d.name for d in DOCS])
def test_every_command_the_docs_show_is_accepted_as_written(
    doc: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Each ``kneesea`` line of a doc's code blocks is parsed with its values, as the command
    would take it (the options' own checks, nothing runs), in a fresh directory; a file it
    names that is missing there must be one an earlier line of the same doc writes."""
    from kneesea.model.validation import InputError

    monkeypatch.chdir(tmp_path)
    cmds = _commands()
    earlier: list[str] = []
    for line in _blocks(doc):
        argv = _argv(line)
        if argv[:1] != ["kneesea"] or argv[1:2] == ["--version"]:
            continue
        for stop in (">", "|"):
            argv = argv[: argv.index(stop)] if stop in argv else argv
        path, _, _ = _options_of(shlex.join(argv))
        try:
            cmds[path].make_context(path, argv[1 + len(path.split()) :])  # type: ignore[attr-defined]
        except InputError as exc:
            written = any(str(exc.value) in _argv(e) for e in earlier)
            assert "no such" in exc.line() and written, f"{doc.name}: {line!r}: {exc.line()}"
        earlier.append(line)


def test_the_command_table_of_the_readme_names_real_commands() -> None:
    text = README.read_text(encoding="utf-8")
    section = text[text.index("## Commands") : text.index("## `kneesea design`")]
    cells = re.findall(r"\| `(kneesea [^`]+)`", section)
    assert len(cells) >= 7, section  # the table is found and read (7 rows when written)
    for cell in cells:
        for part in cell.split("`, `"):
            words = part.split()[1:]
            head = words[0]
            rest = [w for w in words[1:] if w not in ("/",)]
            if head == "spring":
                for sub in rest:
                    assert f"spring {sub}" in _commands(), part
            else:
                line = " ".join(["kneesea", head, *[w for w in rest if w.islower()]])
                _, named, have = _options_of(line)
                assert named <= have, part


@pytest.mark.slow
def test_every_readme_line_runs_as_written(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import kneesea.app.run_backend as run_backend

    real = run_backend.execute_run
    monkeypatch.setattr(
        run_backend, "execute_run", functools.partial(real, lock_step=True)
    )  # see the module docstring: the README's run, on the simulated clock
    monkeypatch.chdir(tmp_path)
    ran = []
    for line in README_LINES:
        argv = _argv(line)
        if argv[0] == "make":
            done = subprocess.run(
                ["make", "-n", *argv[1:]], cwd=ROOT, capture_output=True, text=True
            )
            assert done.returncode == 0, (line, done.stderr)
            continue
        if argv[0] == "python":
            done = subprocess.run(
                [sys.executable, *argv[1:]], cwd=tmp_path, capture_output=True, text=True
            )
            assert done.returncode == 0, (line, done.stderr)
            ran.append(line)
            continue
        assert argv[0] == "kneesea", line
        target = None
        if ">" in argv:
            k = argv.index(">")
            argv, target = argv[:k], argv[k + 1]
        if argv[1:2] == ["reproduce"] or "out/quick" in line:  # see the module docstring
            sub = _commands()[argv[1]]
            sub.make_context(argv[1], argv[2:])  # type: ignore[attr-defined]
            continue
        result = CliRunner().invoke(build_app(), argv[1:])
        assert result.exit_code == 0, (line, result.output, result.exception)
        assert "Traceback" not in result.output and "error:" not in result.stderr, line
        if target is not None:
            (tmp_path / target).write_text(result.stdout, encoding="utf-8")
        ran.append(line)
    assert any(line.startswith("kneesea run ") for line in ran)
    assert (tmp_path / "design.json").read_text().startswith("{")
