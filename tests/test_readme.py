"""The README's set-up commands are the ones CI runs."""

from __future__ import annotations

import re

from conftest import ROOT


def _blocks() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Set up", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```bash\n(.*?)\n```", section, re.S)


def test_exactly_two_setup_commands_and_ci_runs_the_test_one():
    blocks = _blocks()
    assert len(blocks) == 2 and all("\n" not in b for b in blocks)
    ci = (ROOT / ".ci" / "run").read_text()
    assert blocks[1] in ci.splitlines()


def test_readme_is_a_first_page_and_links_only_what_a_clone_has():
    readme = (ROOT / "README.md").read_text()
    assert len(readme) < 10_000
    for link in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", readme):
        if not link.startswith(("http://", "https://")):
            assert (ROOT / link).exists(), f"README links a missing file: {link}"


def test_nothing_points_outside_the_repository():
    texts = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
             *sorted((ROOT / "studio").rglob("*.py"))]
    for path in texts:
        text = path.read_text()
        for needle in ("../shared", "DESIGN.md", "STYLE.md"):
            assert needle not in text, f"{path.relative_to(ROOT)} mentions {needle}"


def test_docs_links_resolve():
    for page in sorted((ROOT / "docs").glob("*.md")):
        for link in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", page.read_text()):
            if not link.startswith(("http://", "https://", "mailto:")):
                assert (page.parent / link).exists(), f"{page.name} links a missing {link}"


def test_benchmark_results_hold_no_machine_paths():
    for path in sorted((ROOT / "benchmarks" / "results").glob("*.json")):
        text = path.read_text()
        assert not re.search(r'"/(work|home|tmp|root|Users)/', text), path.name
