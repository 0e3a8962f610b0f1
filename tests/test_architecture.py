"""The package tree's rules: one-way dependencies between packages, no import cycle between
modules, no two modules with the same base name, and docs/architecture.md's tree and
dependency table as the code has them."""

from __future__ import annotations

import ast
import re
from collections import Counter
from pathlib import Path

import studio

ROOT = Path(studio.__file__).parent

# Lowest first: a module may import from its own layer and the layers below it only.
LAYERS: list[tuple[str, ...]] = [
    ("studio.errors", "studio.text", "studio.atomic", "studio.progress", "studio.lazy"),
    ("studio.design",),
    ("studio.geometry",),
    ("studio.model",),
    ("studio.task",),
    ("studio.policies",),
    ("studio.learn",),
    ("studio.search",),
    ("studio.ui",),
    ("studio.bench", "studio.commands", "studio.cli", "studio"),
]


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """Studio modules `name` imports anywhere in its file (deferred imports included)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        for t in targets:
            if t in modules and t != name:
                out.add(t)
    return out


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {n: _imports(n, p, modules) for n, p in modules.items()}


def _layer(module: str) -> int:
    best = -1, 0
    for i, prefixes in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > best[1]:
                best = i, len(p)
    assert best[0] >= 0, f"{module} is in no layer of LAYERS; add its package there"
    return best[0]


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                return stack[stack.index(m):] + [m]
            if m not in state and (found := visit(m)):
                return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (found := visit(n)):
            return found
    return None


def _package(module: str) -> str:
    return module if _modules()[module].name == "__init__.py" else module.rpartition(".")[0]


def test_dependencies_point_down():
    bad = [f"{a} imports {b}" for a, deps in _graph().items() for b in deps
           if _layer(b) > _layer(a)]
    assert not bad, "imports against the layer order:\n" + "\n".join(sorted(bad))


def test_no_import_cycle_between_modules():
    # A package's __init__ re-exports its modules, so edges into an __init__ are left out
    # (they stand for the modules it re-exports, already in the graph).
    modules = _modules()
    graph = {a: {b for b in deps if modules[b].name != "__init__.py"}
             for a, deps in _graph().items()}
    assert _cycle(graph) is None, f"import cycle: {' -> '.join(_cycle(graph) or [])}"


def test_no_import_cycle_between_packages():
    graph: dict[str, set[str]] = {}
    for a, deps in _graph().items():
        pa = _package(a)
        graph.setdefault(pa, set()).update(
            p for p in map(_package, deps) if p != pa and not pa.startswith(p + "."))
    graph = {a: {b for b in deps if not b.startswith(a + ".")} for a, deps in graph.items()}
    assert _cycle(graph) is None, f"package cycle: {' -> '.join(_cycle(graph) or [])}"


def test_cycle_finder_finds_cycles():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_no_duplicate_module_base_names():
    # Sub-command and benchmark files are named after their sub-command on purpose.
    names = [p.stem for p in ROOT.rglob("*.py")
             if p.stem != "__init__" and p.parent.name not in ("commands", "bench")]
    dup = sorted(n for n, k in Counter(names).items() if k > 1)
    assert not dup, f"module base names used twice: {dup}"


def test_no_private_name_is_imported_across_modules():
    bad = []
    for name, path in _modules().items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("studio"):
                bad += [f"{name} imports {node.module}.{a.name}" for a in node.names
                        if a.name.startswith("_")]
    assert not bad, "\n".join(bad)


def _doc() -> str:
    return (ROOT.parent / "docs" / "architecture.md").read_text()


def _top(module: str) -> str:
    """The package (`task`) or top-level module (`errors`) a studio module belongs to."""
    return module.split(".")[1] if "." in module else module


def _package_edges() -> dict[str, set[str]]:
    """Top-level package or module -> those it imports directly (deferred imports too)."""
    edges: dict[str, set[str]] = {}
    for a, deps in _graph().items():
        edges.setdefault(_top(a), set()).update(_top(b) for b in deps)
    return {a: deps - {a} for a, deps in edges.items()}


def _doc_edges() -> dict[str, set[str]]:
    """The dependency table of docs/architecture.md: package -> what it imports from."""
    section = _doc().split("| package | imports from |", 1)[1].split("\n\n", 1)[0]
    rows = re.findall(r"^\| (`[^|]*`) \| ([^|]*) \|$", section, re.M)
    assert rows, "docs/architecture.md has no dependency table"
    table = {}
    for packages, deps in rows:
        listed = set() if deps.strip() == "nothing in studio" else {
            d.strip() for d in deps.split(",")}
        table.update({p: listed for p in re.findall(r"`(\w+)`", packages)})
    return table


def test_the_architecture_doc_says_what_each_package_imports():
    real, doc = _package_edges(), _doc_edges()
    top = {"cli", "commands", "bench", "studio"}  # on top: may import anything
    assert set(doc) == set(real) - top, (
        f"docs/architecture.md's dependency table lists {sorted(doc)}; the packages below "
        f"the command line are {sorted(set(real) - top)}")
    wrong = [f"{p}: the doc says {sorted(doc[p])}, the code imports {sorted(real[p])}"
             for p in sorted(doc) if doc[p] != real[p]]
    assert not wrong, "docs/architecture.md's dependency table:\n" + "\n".join(wrong)


def test_the_dependency_table_reader_reads_rows():
    assert _package_edges()["atomic"] == {"errors"}
    assert _doc_edges()["errors"] == set() and _doc_edges()["atomic"] == {"errors"}


def test_the_architecture_doc_lists_every_script():
    tree = _doc().split("```text", 1)[1].split("```", 1)[0]
    listed = {w for line in tree.splitlines() for w in line.split()[:1]}
    scripts = sorted(p.name for p in (ROOT.parent / "scripts").iterdir() if p.is_file())
    missing = [s for s in scripts if s not in listed]
    assert not missing, f"docs/architecture.md does not list scripts/{missing}"


def test_the_architecture_doc_lists_every_module():
    doc = _doc()
    tree = doc.split("```text", 1)[1].split("```", 1)[0]
    listed = set()
    for line in tree.splitlines():
        listed.update(w.rstrip("/") for w in line.split()[:1])
        listed.update(w.rstrip(",()") for w in line.split() if w.endswith((".py", ".py,", ".py)")))
    missing = sorted(p.relative_to(ROOT).as_posix() for p in ROOT.rglob("*.py")
                     if p.stem != "__init__" and p.parent.name not in ("commands", "bench")
                     and p.name not in listed)
    assert not missing, f"docs/architecture.md does not list: {missing}"


def _shared_pools(tree: ast.Module) -> list[int]:
    """Lines of executors created in a module's or a class's own body (not in a function)."""
    lines = []
    bodies = [tree.body] + [n.body for n in ast.walk(tree) if isinstance(n, ast.ClassDef)]
    for body in bodies:
        for stmt in body:
            if isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                continue
            lines += [n.lineno for n in ast.walk(stmt) if isinstance(n, ast.Call)
                      and getattr(n.func, "id", getattr(n.func, "attr", "")).endswith(
                          ("PoolExecutor", "ThreadPool", "Pool"))]
    return lines


def test_no_module_or_class_owns_a_thread_pool():
    """A pool belongs to whoever starts it (the server, a call), passed in where shared: a
    module- or class-level pool would be shared by every tab and test and never shut down."""
    bad = [f"{name}:{line}" for name, path in _modules().items()
           for line in _shared_pools(ast.parse(path.read_text()))]
    assert not bad, "pools in a module or class body: " + ", ".join(bad)
    sample = ast.parse("from concurrent.futures import ThreadPoolExecutor as T\n"
                       "import concurrent.futures as cf\n"
                       "P = cf.ThreadPoolExecutor(2)\n"
                       "class A:\n    _p = cf.ThreadPoolExecutor(2)\n"
                       "    def f(self):\n        return cf.ThreadPoolExecutor(2)\n")
    assert _shared_pools(sample) == [3, 5]
