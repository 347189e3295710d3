"""The house from its code: no import cycles, core's sciences in order, and docs/layout.md drawn from the code.

Every import counts, a function's lazy one too: a cycle hidden in a function is still a cycle.
"""

import ast
import re
from pathlib import Path

import pytest

import sma_nodes.core as core

PACKAGE = Path(__file__).resolve().parents[1] / "sma_nodes" / "sma_nodes"
#: core's subpackages, each importing only those before it (and itself)
SCIENCES = core.__all__


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set:
    """Every sma_nodes module ``path`` imports, at any depth of its code."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("sma_nodes")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.startswith("sma_nodes"):
                found.add(target)
                found |= {f"{target}.{a.name}" for a in node.names}
    return found


@pytest.fixture(scope="module")
def graph() -> dict:
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    return {
        name: {m for m in _imports(path) if m in modules} - {name} for name, path in modules.items()
    }


def _cycles(edges: dict) -> list:
    """Strongly connected components of more than one node (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = set()
            while True:
                w = stack.pop()
                on.discard(w)
                component.add(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def _level(name: str, depth: int) -> str:
    return ".".join(name.split(".")[:depth])


def _collapse(graph: dict, depth: int, within: str = "sma_nodes") -> dict:
    edges: dict = {}
    for source, targets in graph.items():
        if not source.startswith(within + ".") or len(source.split(".")) < depth:
            continue
        a = _level(source, depth)
        for target in targets:
            if target.startswith(within + ".") and len(target.split(".")) >= depth:
                b = _level(target, depth)
                if a != b:
                    edges.setdefault(a, set()).add(b)
    return edges


def test_no_module_imports_itself_back(graph):
    # a package's face imports its modules, and they import each other through it: leave faces out
    modules = {
        name: {
            t for t in targets if not PACKAGE.joinpath(*t.split(".")[1:], "__init__.py").exists()
        }
        for name, targets in graph.items()
        if not PACKAGE.joinpath(*name.split(".")[1:], "__init__.py").exists()
    }
    assert _cycles(modules) == []


def test_the_folders_of_the_house_import_each_other_without_a_cycle(graph):
    assert _cycles(_collapse(graph, 2)) == []


def test_every_import_between_core_sciences_goes_down(graph):
    order = {f"sma_nodes.core.{name}": rank for rank, name in enumerate(SCIENCES)}
    upward = sorted(
        f"{source} imports {target}"
        for source, targets in _collapse(graph, 3, "sma_nodes.core").items()
        for target in targets
        if source in order and target in order and order[target] > order[source]
    )
    assert upward == []
    assert set(_collapse(graph, 3, "sma_nodes.core")) <= set(order), "a module outside the sciences"


def test_core_holds_only_its_sciences():
    assert sorted(p.name for p in (PACKAGE / "core").iterdir() if p.suffix == ".py") == [
        "__init__.py"
    ]
    folders = {p.name for p in (PACKAGE / "core").iterdir() if (p / "__init__.py").exists()}
    assert folders == set(SCIENCES)


def test_each_science_exports_what_its_modules_export():
    import importlib

    for name in SCIENCES:
        face = importlib.import_module(f"sma_nodes.core.{name}")
        expected = []
        for path in sorted((PACKAGE / "core" / name).glob("*.py")):
            if path.name != "__init__.py":
                expected += importlib.import_module(f"sma_nodes.core.{name}.{path.stem}").__all__
        assert face.__all__ == expected, name


def test_the_layout_page_lists_every_science_and_its_modules(repo_root):
    """docs/layout.md has one line per science, ``core/<science>/`` and its modules by name."""
    text = (repo_root / "docs" / "layout.md").read_text()
    listed = dict(re.findall(r"^- `core/(\w+)/`[^:]*: (.+)$", text, flags=re.M))
    assert list(listed) == list(SCIENCES)
    for name, line in listed.items():
        in_doc = set(re.findall(r"`(\w+)\.py`", line))
        in_code = {p.stem for p in (PACKAGE / "core" / name).glob("*.py")} - {"__init__"}
        assert in_doc == in_code, name
