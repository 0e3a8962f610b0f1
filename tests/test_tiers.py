"""The test tiers (tests/conftest.py): what marks a test by its cost, and a fast tier that
still reaches every package of studio/."""

from __future__ import annotations

import ast
import re
import subprocess
import tomllib
from pathlib import Path

import pytest
from conftest import COST_MARKERS, ROOT, TESTS, TIERS, _starts_processes, run_cli

FAST_COMMAND = ".venv/bin/pytest -q -m fast"
"""The README's command for the unit tier."""


def _studio_packages() -> set[str]:
    """studio's subpackages by their first name (`task`, `search`, ...)."""
    return {p.parent.relative_to(ROOT / "studio").parts[0]
            for p in (ROOT / "studio").glob("*/__init__.py")}


def _imported_packages(path: Path) -> set[str]:
    """studio's subpackages a test file imports, anywhere in it."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
            [node.module] if isinstance(node, ast.ImportFrom) and node.module else [])
        found.update(n.split(".")[1] for n in names if n.startswith("studio.") and "." in n)
    return found


def test_every_studio_package_has_a_test_in_the_fast_tier(request):
    tiers = request.config.stash.get(TIERS, {})
    collected = {nodeid.split("::")[0] for nodeid in tiers}
    files = {p.relative_to(ROOT).as_posix() for p in TESTS.glob("test_*.py")}
    if not files <= {f"tests/{Path(c).name}" for c in collected}:
        pytest.skip("the whole tests folder was not collected")
    fast_files = {Path(n.split("::")[0]).name for n, cost in tiers.items() if not cost}
    reached = set().union(*(_imported_packages(TESTS / f) for f in fast_files))
    missing = sorted(_studio_packages() - reached)
    assert not missing, f"no test of the fast tier imports studio.{missing}"


def _spawns() -> None:
    subprocess.run(["true"], check=True)


def _calls_a_helper_that_spawns() -> None:
    _spawns()


def _runs_the_cli() -> None:
    run_cli("params")


def _pure() -> int:
    return len("no process")


SAMPLES = {"spawns": _spawns, "calls a helper that spawns": _calls_a_helper_that_spawns,
           "runs the cli": _runs_the_cli, "pure": _pure}
"""(Reached through a dict, so the test below is not itself marked `cli`.)"""


def test_a_process_is_found_in_the_test_or_the_helpers_it_calls():
    found = {name: _starts_processes(func, set()) for name, func in SAMPLES.items()}
    assert found == {"spawns": True, "calls a helper that spawns": True, "runs the cli": True,
                     "pure": False}


def test_the_markers_are_registered_and_the_readme_names_the_fast_command():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    registered = {m.split(":")[0] for m in config["tool"]["pytest"]["ini_options"]["markers"]}
    assert registered == {*COST_MARKERS, "fast"}
    readme = (ROOT / "README.md").read_text()
    setup = readme.split("## Set up", 1)[1].split("\n## ", 1)[0]
    assert f"`{FAST_COMMAND}`" in " ".join(setup.split()), "README's Set up lacks the fast command"
    assert re.search(r"--durations=25", (ROOT / ".ci" / "run").read_text())


def test_this_module_is_in_the_fast_tier(request):
    assert request.node.get_closest_marker("fast") is not None
    assert not any(request.node.get_closest_marker(m) for m in COST_MARKERS)
