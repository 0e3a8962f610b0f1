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
