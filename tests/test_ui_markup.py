"""User text in markdown: one escaping helper, and every panel that shows a name uses it."""

from __future__ import annotations

from pathlib import Path

import pytest

from studio.design import PRESETS
from studio.search.snapshot import Elite, RunSnapshot
from studio.ui.compare import parameter_differences
from studio.ui.gallery import elite_markdown
from studio.ui.markup import md_escape
from studio.ui.runs_panel import runs_table

HOSTILE = [
    "<img src=x onerror=alert(1)>",
    "<iframe src=https://evil.example.com></iframe>",
    "<a href=javascript:alert(1)>click</a>",
    "[click](javascript:alert(1))",
    "a`code`<b>bold</b>",
    "**bold** _it_ &amp; &lt;script&gt;",
    "| cell | break |\n# heading\n\n<script>alert(1)</script>",
    "![x](https://evil.example.com/track.png)",
    "plain name v5-d3_c1s2",
]


def _render(text: str) -> str:
    markdown_it = pytest.importorskip("markdown_it")  # rich's dependency, via viser
    # CommonMark with raw HTML enabled, as viser renders it, plus GFM tables.
    return str(markdown_it.MarkdownIt("commonmark", {"html": True}).enable("table")
               .render(text))


@pytest.mark.parametrize("text", HOSTILE)
def test_md_escape_renders_exactly_the_text(text):
    import html

    out = _render(md_escape(text))
    # One paragraph whose text is the input (line breaks as spaces), every '<' an entity:
    # no element, link, image or emphasis came from the user's text.
    assert out == f"<p>{html.escape(' '.join(text.split(chr(10))), quote=False)}</p>\n"


@pytest.mark.parametrize("text", [*HOSTILE, "`", "``a`", " lead", "trail ", "a```b"])
def test_md_escape_code_is_a_code_span_of_exactly_the_text(text):
    import html

    out = _render(md_escape(text, code=True))
    flat = " ".join(text.split(chr(10)))
    assert out == f"<p><code>{html.escape(flat, quote=False)}</code></p>\n"


def test_md_escape_is_one_line_and_drops_control_characters():
    assert md_escape("a\nb\r\nc\x00d\x1b") == "a b  cd"
    assert md_escape(3.5) == "3\\.5"


def _elite(name: str, id: int = 1, **kw) -> Elite:
    base = dict(id=id, name=name, kind="stone", candidate_id=2, stone=1, source_id=7,
                lineage=(7,), auc=41.0, success_at_zero=0.9, per_object={"board": 40.0},
                parameters=PRESETS["v5"].parameters(), policy="p.pt", env_steps=1000,
                fine_tuned=True)
    base.update(kw)
    return Elite(**base)


EVIL = "<img src=x onerror=alert(1)>`x`"


def test_gallery_card_escapes_names():
    text = elite_markdown(1, _elite(EVIL), {7: "<iframe src=x>"})
    out = _render(text)
    assert "<img" not in out and "<iframe" not in out
    assert "<code>&lt;img src=x onerror=alert(1)&gt;`x`</code>" in out
    assert "<code>&lt;iframe src=x&gt;</code>" in out


def test_compare_header_escapes_names():
    head, _table = parameter_differences(_elite(EVIL, 1), _elite("<a href=javascript:1>", 2))
    out = _render(head)
    assert "<img" not in out and "<a " not in out and "&lt;a href=javascript:1&gt;" in out


def test_runs_table_escapes_run_names():
    snap = RunSnapshot("<img src=x>", Path("runs/x"), "stopped", reason="x")
    out = _render(runs_table({"x": snap}, Path("runs")))
    assert "<img" not in out and "&lt;img src=x&gt;" in out


def test_an_empty_runs_folder_says_where_it_looked(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    text = runs_table({}, Path("runs"))
    assert text.startswith(f"No runs yet in `{tmp_path / 'runs'}`.")
    assert "`studio search --run-dir runs/NAME`" in text
    odd = runs_table({}, Path("a`b <i>"))
    assert "<i>" not in _render(odd) and "&lt;i&gt;" in _render(odd)
