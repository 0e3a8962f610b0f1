"""`studio --help` names every sub-command and every benchmark (its summary is built from
the same tables the dispatcher uses, so none can be left out)."""

from __future__ import annotations

import argparse

import pytest

from studio.cli import main
from studio.commands.bench import BENCHES


def _subcommands(p: argparse.ArgumentParser) -> list[str]:
    (sub,) = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
    return list(sub.choices)


def test_the_summary_names_every_command_and_benchmark(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    # argparse wraps lines after a hyphen ("search-" / "quality"): join those back
    text = " ".join(capsys.readouterr().out.split()).replace("- ", "-")
    from studio.cli import parser

    commands = _subcommands(parser())
    assert "transfer" in commands and "bench" in commands
    assert f"command line: {' | '.join(commands)}." in text
    assert f"Run a benchmark and print its figures: {', '.join(BENCHES)}." in text
    assert "feasibility" in text
