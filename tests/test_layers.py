"""The layers of docs/architecture.md, enforced on the source: no import above its layer, no cycle.

The table of ``docs/architecture.md`` is read as the contract: each row names the layers a
package may import ("every layer below", "nothing", or a list), and each named layer must be a
row below it. Every ``import`` statement of ``src/kneesea`` counts, wherever it stands — at
module level, inside a function (a lazy import is still a dependency) or under
``TYPE_CHECKING``. The checker is plain :mod:`ast` (no dependency), and is itself tested on a
synthetic package with violations.
"""

from __future__ import annotations

import ast
import functools
import re
import sys
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
DOC = ROOT / "docs" / "architecture.md"

THIRD_PARTY: Mapping[str, frozenset[str]] = {
    # top-level distribution module -> the layers that may import it (docs/architecture.md)
    "gmsh": frozenset({"spring"}),
    "skfem": frozenset({"spring"}),
    "dask": frozenset({"spring", "cluster"}),
    "distributed": frozenset({"spring", "cluster"}),
}
STDLIB_ONLY = frozenset({"hal", "units"})

KNOWN_CYCLES: Mapping[frozenset[str], str] = {
    # modules -> why the cycle is there; each entry is checked to still be a cycle. None
    # today: the console's bridge takes the run options from app.run_options, which imports
    # neither run_backend nor the console.
}


@dataclass(frozen=True)
class Import:
    """One imported kneesea module, where it is imported."""

    module: str
    """The importing module (dotted)."""
    line: int
    target: str
    """The imported module (dotted; a name imported from a package resolves to the package,
    a submodule imported from a package to the submodule)."""


def module_name(path: Path, src: Path) -> str:
    """``src/kneesea/a/b.py`` → ``kneesea.a.b``; a package's ``__init__`` is the package."""
    parts = path.relative_to(src).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules_of(src: Path, top: str = "kneesea") -> dict[str, Path]:
    """Every module of the package ``top`` under ``src``."""
    return {module_name(p, src): p for p in sorted((src / top).rglob("*.py"))}


@functools.cache
def _import_statements(text: str, filename: str) -> tuple[ast.Import | ast.ImportFrom, ...]:
    """Every import statement of a module's source, at any depth (parsed and walked once per
    source text: three checks read the same 200 modules)."""
    return tuple(
        node
        for node in ast.walk(ast.parse(text, filename))
        if isinstance(node, ast.Import | ast.ImportFrom)
    )


def import_statements(path: Path) -> tuple[ast.Import | ast.ImportFrom, ...]:
    """:func:`_import_statements` of the file as it is now."""
    return _import_statements(path.read_text(encoding="utf-8"), str(path))


def imports_in(path: Path, module: str, modules: Mapping[str, Path]) -> Iterator[Import]:
    """The kneesea modules ``path`` imports, from every import statement at any depth."""
    is_package = path.name == "__init__.py"
    for node in import_statements(path):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolve against the importing module's package
                package = module if is_package else module.rpartition(".")[0]
                for _ in range(node.level - 1):
                    package = package.rpartition(".")[0]
                base = f"{package}.{base}" if base else package
            targets = [
                f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names
            ]
        else:
            continue
        for target in targets:
            if target == "kneesea" or target.startswith("kneesea."):
                yield Import(module, node.lineno, target)


def third_party_in(path: Path) -> Iterator[tuple[int, str]]:
    """(line, top-level module) of every absolute import of a module outside kneesea."""
    for node in import_statements(path):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        for name in names:
            top = name.split(".")[0]
            if top != "kneesea":
                yield node.lineno, top


def layer_of(module: str) -> str | None:
    """``kneesea.sim.plant`` → ``sim``; ``kneesea.__main__`` → ``app``; the root → ``None``."""
    parts = module.split(".")
    if len(parts) == 1:
        return None
    return "app" if parts[1] == "__main__" else parts[1]


@dataclass(frozen=True)
class LayerTable:
    """The layers top to bottom and what each may import."""

    order: tuple[str, ...]
    allowed: Mapping[str, frozenset[str]]


def parse_layer_table(text: str) -> LayerTable:
    """Read the ``| layer | package | may import |`` table of docs/architecture.md."""
    rows: list[tuple[str, str]] = []
    lines = iter(text.splitlines())
    for line in lines:
        if re.match(r"\|\s*layer\s*\|\s*package\s*\|\s*may import\s*\|", line):
            next(lines)  # |---|---|---|
            for row in lines:
                if not row.startswith("|"):
                    break
                cells = [c.strip() for c in row.strip().strip("|").split("|")]
                rows.append((cells[0], cells[-1]))
            break
    if not rows:
        raise ValueError("docs/architecture.md has no '| layer | package | may import |' table")
    order = tuple(name for name, _ in rows)
    allowed: dict[str, frozenset[str]] = {}
    for k, (name, deps) in enumerate(rows):
        if deps == "every layer below":
            allowed[name] = frozenset(order[k + 1 :])
        elif deps == "nothing":
            allowed[name] = frozenset()
        else:
            allowed[name] = frozenset(d.strip() for d in deps.split(","))
    return LayerTable(order, allowed)


def table_errors(table: LayerTable) -> list[str]:
    """Rows that name an unknown layer or a layer that is not below them."""
    errors = []
    for k, name in enumerate(table.order):
        for dep in sorted(table.allowed[name]):
            if dep not in table.order:
                errors.append(f"{name}: may import {dep!r}, which is no layer of the table")
            elif table.order.index(dep) <= k:
                errors.append(f"{name}: may import {dep}, which is not below it")
    return errors


def layer_violations(src: Path, table: LayerTable) -> list[str]:
    """Every import of a layer the importing module's layer may not import."""
    modules = modules_of(src)
    out = []
    for module, path in modules.items():
        own = layer_of(module)
        for imp in imports_in(path, module, modules):
            target = layer_of(imp.target)
            if own is None:
                out.append(f"{module}:{imp.line}: the root package imports {imp.target}")
            elif own not in table.allowed:
                out.append(f"{module}: layer {own!r} is not in the table")
                break
            elif target is not None and target != own and target not in table.allowed[own]:
                out.append(f"{module}:{imp.line}: {own} imports {imp.target} (layer {target})")
    return out


def import_cycles(src: Path) -> list[frozenset[str]]:
    """The strongly connected components (more than one module) of the import graph."""
    modules = modules_of(src)
    graph = {
        m: sorted({i.target for i in imports_in(p, m, modules) if i.target in modules} - {m})
        for m, p in modules.items()
    }
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[frozenset[str]] = []

    def visit(v: str) -> None:  # Tarjan
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.add(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(frozenset(component))

    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(limit, 10 * len(graph)))
    try:
        for v in graph:
            if v not in index:
                visit(v)
    finally:
        sys.setrecursionlimit(limit)
    return found


TABLE = parse_layer_table(DOC.read_text(encoding="utf-8"))


# ---------------------------------------------------------------------------------- the source
def test_the_table_points_downwards_and_names_every_package() -> None:
    assert table_errors(TABLE) == []
    packages = {layer_of(m) for m in modules_of(SRC)} - {None}
    assert packages == set(TABLE.order)


def test_no_package_imports_above_its_layer() -> None:
    assert layer_violations(SRC, TABLE) == []


def test_no_import_cycle_between_modules() -> None:
    cycles = import_cycles(SRC)
    unknown = [sorted(c) for c in cycles if c not in KNOWN_CYCLES]
    assert unknown == []
    gone = [sorted(c) for c in KNOWN_CYCLES if c not in cycles]
    assert gone == [], "a known cycle is gone: remove it from KNOWN_CYCLES"


def test_no_product_module_has_a_test_name() -> None:
    """pytest's patterns (``test_*.py``, ``*_test.py``) are for tests only (issue 10 item 9)."""
    named = [
        str(p.relative_to(SRC))
        for p in (SRC / "kneesea").rglob("*.py")
        if p.name.startswith("test_") or p.stem.endswith("_test")
    ]
    assert named == []


def test_third_party_imports_stay_in_their_layers() -> None:
    out = []
    for module, path in modules_of(SRC).items():
        layer = layer_of(module)
        for line, top in third_party_in(path):
            if layer in STDLIB_ONLY and top not in sys.stdlib_module_names:
                out.append(f"{module}:{line}: {top} is not the standard library")
            if top in THIRD_PARTY and layer not in THIRD_PARTY[top]:
                out.append(f"{module}:{line}: {top} belongs to {sorted(THIRD_PARTY[top])}")
    assert out == []


# ---------------------------------------------------------------------------------- the checker
SYNTHETIC_DOC = """
| layer | package | may import |
|---|---|---|
| app | `kneesea.app` | every layer below |
| sim | `kneesea.sim` | model, units |
| model | `kneesea.model` | units |
| units | `kneesea.units` | nothing |
"""


def _write(src: Path, files: Mapping[str, str]) -> None:
    for name, text in files.items():
        path = src / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")


@pytest.fixture
def synthetic(tmp_path: Path) -> Path:
    """A clean kneesea package of four layers: app → sim → model → units."""
    _write(
        tmp_path,
        {
            "kneesea/__init__.py": '__version__ = "0"\n',
            "kneesea/__main__.py": "from kneesea.app import cli\n",
            "kneesea/units.py": "import math\n",
            "kneesea/model/__init__.py": "",
            "kneesea/model/params.py": "from kneesea.units import math\nimport kneesea\n",
            "kneesea/sim/__init__.py": "from kneesea.sim import plant\n",
            "kneesea/sim/plant.py": "from kneesea.model import params\nfrom . import kernel\n",
            "kneesea/sim/kernel.py": "import numpy\n",
            "kneesea/app/__init__.py": "",
            "kneesea/app/cli.py": "import kneesea.sim.plant\nfrom kneesea import model\n",
        },
    )
    return tmp_path


def test_checker_passes_a_clean_package(synthetic: Path) -> None:
    table = parse_layer_table(SYNTHETIC_DOC)
    assert table.order == ("app", "sim", "model", "units")
    assert table.allowed["app"] == {"sim", "model", "units"} and table.allowed["units"] == set()
    assert table_errors(table) == []
    assert layer_violations(synthetic, table) == []
    assert import_cycles(synthetic) == []


@pytest.mark.parametrize(
    ("path", "line", "expected"),
    [
        # top level, lazy in a function, under TYPE_CHECKING, relative, `from kneesea import`
        ("model/params.py", "from kneesea.sim import plant", "model imports kneesea.sim.plant"),
        (
            "model/params.py",
            "def f():\n    from kneesea.app.cli import x",
            "model imports kneesea.app.cli",
        ),
        (
            "model/params.py",
            "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import kneesea.sim",
            "model imports kneesea.sim (layer sim)",
        ),
        ("model/params.py", "from ..sim import kernel", "model imports kneesea.sim.kernel"),
        ("sim/kernel.py", "from kneesea import app", "sim imports kneesea.app (layer app)"),
        ("units.py", "from kneesea.model import params", "units imports kneesea.model.params"),
        ("__init__.py", "from kneesea import units", "the root package imports kneesea.units"),
    ],
)
def test_checker_finds_an_import_above_its_layer(
    synthetic: Path, path: str, line: str, expected: str
) -> None:
    target = synthetic / "kneesea" / path
    target.write_text(target.read_text(encoding="utf-8") + line + "\n", encoding="utf-8")
    found = layer_violations(synthetic, parse_layer_table(SYNTHETIC_DOC))
    assert len(found) == 1 and expected in found[0], found


def test_checker_refuses_a_table_that_points_up_or_names_no_layer() -> None:
    bad = SYNTHETIC_DOC.replace("| model, units |", "| app, model |").replace(
        "| units |\n| units", "| units, spring |\n| units"
    )
    assert table_errors(parse_layer_table(bad)) == [
        "sim: may import app, which is not below it",
        "model: may import 'spring', which is no layer of the table",
    ]
    with pytest.raises(ValueError, match=re.escape("no '| layer | package | may import |' table")):
        parse_layer_table("# nothing here\n")


def test_checker_finds_an_import_cycle_through_a_lazy_import(synthetic: Path) -> None:
    """The shape of the former synthesis circle: a lazy import back to the importer."""
    _write(
        synthetic,
        {
            "kneesea/model/design.py": "from kneesea.model.analysis import a\n"
            "def f():\n    from kneesea.model.reduction import r\n",
            "kneesea/model/analysis.py": "a = 1\n",
            "kneesea/model/reduction.py": "from kneesea.model.design import f\n",
        },
    )
    assert import_cycles(synthetic) == [
        frozenset({"kneesea.model.design", "kneesea.model.reduction"})
    ]
