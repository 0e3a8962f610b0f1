"""Every `--json` command's stdout is one JSON document: banners and progress go to stderr.

The commands are found by walking the `studio` parser, so a new command with `--json` is run
here too (and fails until it is given its cheapest arguments in CHEAP).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT, run_cli

from studio.cli import main, parser
from studio.commands.json_output import json_stdout

# The cheapest arguments of each `--json` command ({run} is the search run made first).
_SMALL = ("--policy", "scripted", "--goals", "1", "--object", "board", "--scale", "1",
          "--forces", "2", "--no-progress")
CHEAP: dict[tuple[str, ...], tuple[str, ...]] = {
    ("params",): (),
    ("objects",): (),
    ("export",): ("--design", "v5", "--segments", "16", "--no-slice"),
    ("evaluate",): ("--design", "v5", *_SMALL),
    ("compare",): ("v5", "v3", *_SMALL),
    ("gate",): ("--design", "v5", "--policy", "{policy}", "--goals", "2", "--out", "{gated}",
                "--no-progress"),
    ("search",): ("--run-dir", "{run}", "--budget", "tiny", "--config", "{config}"),
    ("runs", "list"): ("{run}",),
    ("runs", "show"): ("{run}",),
    ("runs", "top"): ("{run}", "-k", "2"),
    ("bench", "cad"): ("--repeats", "1", "--segments", "16"),
    ("bench", "feasibility"): ("--designs", "3"),
    ("bench", "env"): ("--envs", "18", "--rounds", "1", "--steps", "1", "--skip-eval"),
    ("bench", "evaluate"): ("--design", "v5", "--policy", "scripted", "--goals", "1"),
    ("bench", "planner"): ("--designs", "1"),
    ("bench", "ui"): ("--changes", "3"),
    ("bench", "gallery"): ("--designs", "20", "--updates", "1"),
    ("bench", "transfer"): ("--targets", "v5", "--eval-goals", "1", "--budget", "tiny",
                            "--max-steps", "1", "--check-every", "1", "--q", "-100"),
    ("bench", "search"): ("--run-dir", "{run}", "--presets", "", "--plot", "{plot}"),
    ("bench", "search-quality"): ("--algorithms", "ga", "--seeds", "0", "--budget", "tiny",
                                  "--wall-min", "0.01", "--out-dir", "{quality}",
                                  "--plot", "{plot}"),
}


def json_commands(p: argparse.ArgumentParser, path: tuple[str, ...] = ()
                  ) -> list[tuple[str, ...]]:
    """Every command path under `p` whose parser has a `--json` option."""
    out = [path] if any("--json" in a.option_strings for a in p._actions) else []
    for action in p._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, child in action.choices.items():
                out += json_commands(child, (*path, name))
    return out


def test_the_walk_finds_the_json_commands():
    found = json_commands(parser())
    assert ("params",) in found and ("bench", "ui") in found and ("runs", "top") in found
    assert ("serve",) not in found and ("runs", "stop") not in found
    missing = sorted(set(found) - set(CHEAP))
    assert not missing, f"give the cheapest arguments of {missing} in CHEAP"
    assert not sorted(set(CHEAP) - set(found)), "CHEAP names a command without --json"


@pytest.mark.slow
def test_every_json_command_prints_only_json(tmp_path):
    config = tmp_path / "cfg.json"
    config.write_text(json.dumps({"N": 1, "evaluate_seeds": False, "initial_pool": ["v5"],
                                  "executor": "inline"}))
    names = {"run": str(tmp_path / "run"), "config": str(config),
             "policy": str(_zero_residual(tmp_path / "residual.pt")),
             "gated": str(tmp_path / "gated.pt"), "plot": str(tmp_path / "progress.png"),
             "quality": str(tmp_path / "quality")}
    # the commands that read the run after the one that makes it
    order = sorted(json_commands(parser()),
                   key=lambda c: c[0] == "runs" or c == ("bench", "search"))
    bad = []
    for command in order:
        args = [a.format(**names) for a in CHEAP[command]]
        r = run_cli(*command, *args, "--json", cwd=tmp_path, timeout=600)
        line = f"studio {' '.join((*command, *args))} --json"
        if r.returncode != 0:
            bad.append(f"{line}: exit {r.returncode}: {r.stderr[-500:]}")
            continue
        try:
            json.loads(r.stdout)
        except json.JSONDecodeError:
            bad.append(f"{line}: stdout is not JSON: {r.stdout[:200]!r}")
    assert not bad, "\n".join(bad)


def _zero_residual(path: Path) -> Path:
    """A residual policy of v5 whose correction is zero (what `studio gate` needs)."""
    from studio.design import PRESETS
    from studio.policies.checkpoint import save_ppo_policy
    from studio.policies.networks import ActorCritic
    from studio.task.env import Task

    layout = Task.for_design(PRESETS["v5"]).layout
    model = ActorCritic(layout.obs_dim, layout.act_dim, (8,), actor_gain=0.0)
    return save_ppo_policy(path, model, layout.to_json(), base="scripted")


def test_stdout_of_python_a_child_and_c_code_goes_to_stderr():
    """At the file-descriptor level (where viser's banner, a worker process or a C library
    writes): only the document reaches stdout."""
    code = ("import os, subprocess, sys\n"
            "from studio.commands.json_output import json_stdout\n"
            "with json_stdout() as out:\n"
            "    print('banner')\n"
            "    subprocess.run([sys.executable, '-c', 'print(\"child\")'], check=True)\n"
            "    os.write(1, b'c code\\n')\n"
            "    out.write('{\"a\": 1}\\n')\n"
            "print('after')\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       check=True, timeout=60)
    assert r.stdout == '{"a": 1}\nafter\n'
    assert all(w in r.stderr for w in ("banner", "child", "c code"))


def test_captured_stdout_gets_the_document_and_nothing_else(capsys):
    with json_stdout() as out:
        print("progress")
        out.write("[]\n")
    got = capsys.readouterr()
    assert got.out == "[]\n" and got.err == "progress\n"


def test_export_json_without_report_prints_the_report(capsys):
    assert main(["export", "--design", "v5", "--segments", "16", "--no-slice", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["design"] == "v5" and doc["parts"]


def test_export_object_refuses_json(capsys, tmp_path):
    out = tmp_path / "board.stl"
    assert main(["export", "--object", "board", "--out", str(out), "--json"]) == 2
    assert "--json prints a design's print report" in capsys.readouterr().err
    assert not Path(out).exists()
