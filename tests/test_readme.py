"""The README's set-up commands are the ones CI runs."""

from __future__ import annotations

import re
from pathlib import Path

from conftest import ROOT


def _setup() -> str:
    text = (ROOT / "README.md").read_text()
    return text.split("## Set up", 1)[1].split("\n## ", 1)[0]


def _blocks() -> list[str]:
    return re.findall(r"```bash\n(.*?)\n```", _setup(), re.S)


def test_exactly_two_setup_commands_and_ci_runs_the_test_one():
    blocks = _blocks()
    assert len(blocks) == 2 and all("\n" not in b for b in blocks)
    ci = (ROOT / ".ci" / "run").read_text()
    assert blocks[1] in ci.splitlines()


def test_setup_says_where_the_commands_are_and_what_the_browser_tests_need():
    section = _setup()
    assert "source .venv/bin/activate" in section and "`.venv/bin/studio`" in section
    # next to the test command: the paragraph that introduces it
    before_tests = section.split(_blocks()[1])[0].rsplit("\n\n", 2)[-2]
    assert "`apt-get install chromium" in before_tests


def test_setup_offers_pytorchs_cpu_index_without_making_it_the_default():
    section = " ".join(_setup().split())
    index = "https://download.pytorch.org/whl/cpu"
    (alt,) = re.findall(r"`(python3 -m venv \.venv && [^`]*)`", section)
    steps = alt.split(" && ")
    # torch alone from PyTorch's index (its CPU build), then the package and the rest from PyPI
    assert steps == ["python3 -m venv .venv",
                     f".venv/bin/pip install torch --index-url {index}",
                     ".venv/bin/pip install -e '.[test]'"]
    assert all(index not in b and "torch==2.13.0" in b for b in _blocks())
    assert "torch>=2.2" in section
    assert '"torch>=2.2"' in (ROOT / "pyproject.toml").read_text()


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


def _anchors(page: Path) -> set[str]:
    """GitHub's heading anchors of a markdown page: lower case, punctuation but `-` and `_`
    dropped, spaces to `-`."""
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
    heads = re.findall(r"^#{1,6} +(.+?) *$", text, flags=re.M)
    return {re.sub(r"[^\w\- ]", "", h.replace("`", "").lower()).replace(" ", "-") for h in heads}


def test_docs_links_resolve():
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    for page in pages:
        for link, anchor in re.findall(r"\]\(([^)#\s]*)(?:#([^)\s]*))?\)", page.read_text()):
            if link.startswith(("http://", "https://", "mailto:")):
                continue
            target = page.parent / link if link else page
            assert target.exists(), f"{page.name} links a missing {link}"
            if anchor and target.suffix == ".md":
                assert anchor in _anchors(target), f"{page.name} links a missing {link}#{anchor}"


def test_benchmark_results_hold_no_machine_paths():
    for path in sorted((ROOT / "benchmarks" / "results").glob("*.json")):
        text = path.read_text()
        assert not re.search(r'"/(work|home|tmp|root|Users)/', text), path.name


def test_the_demos_best_design_is_described_from_its_data(tmp_path):
    """The README's line on the demo's best elite is what `seed_changes` says of it."""
    import shutil

    from studio.search.changes import seed_changes
    from studio.search.demo import shipped_demos
    from studio.search.store import RunStore
    from studio.ui.gallery import seed_of

    (demo,) = shipped_demos()
    run = tmp_path / demo.name
    shutil.copytree(demo, run)
    with RunStore.open(run) as store:
        snap = store.snapshot(demo.name)
    best = snap.elites[0]
    seed = seed_of(best, snap)
    assert seed is not None
    said = seed_changes(best.parameters, seed.parameters, seed.name).describe()
    readme = " ".join((ROOT / "README.md").read_text().split())
    assert f"the best, {best.name} ({said}), confirms at {best.score:.1f}" in readme
