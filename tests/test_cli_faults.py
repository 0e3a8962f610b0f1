"""Hostile input and unwritable outputs on the command line: one line, exit status 2, no
traceback, nothing written. Design files and names have a size cap; a checkpoint that is not
a policy, a damaged run store and a refused background resume are one line too."""

from __future__ import annotations

import json
import random
import sys
import time
from pathlib import Path

import pytest
from fault_helpers import corrupt_pages, filled_store

from studio.cli import main
from studio.design import PRESETS

V5 = dict(PRESETS["v5"].parameters())


def _one_line(capsys, command: str) -> str:
    """The command's stderr, checked to be one error line; returns it."""
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"studio {command}: error: "), err
    return lines[0]


def _doc(**changes: object) -> dict:
    return {"schema_version": 1, "name": "t", "parameters": {**V5, **changes}}


# ---- design files ---------------------------------------------------------------------------
@pytest.mark.parametrize("content, expect", [
    (b'{"schema_version": 1, "name": "\xff\xfe"}', "not UTF-8 text"),
    (b"[" * 100_000, "nested too deeply"),
    (json.dumps(_doc(palm_width=1)).replace('"palm_width": 1', '"palm_width": ' + "9" * 5000)
     .encode(), "not a valid design file: Exceeds the limit"),
    (json.dumps(_doc(palm_width=1)).replace('"palm_width": 1', '"palm_width": ' + "9" * 4000)
     .encode(), "'palm_width' is a number too large"),
    (json.dumps({**_doc(), "name": "n" * 65}).encode(), "has 65 characters; allowed: at most 64"),
], ids=["not-utf8", "deep-nesting", "5000-digits", "4000-digits", "long-name"])
def test_hostile_design_files_are_one_line(tmp_path, capsys, content, expect):
    design = tmp_path / "d.json"
    design.write_bytes(content)
    out = tmp_path / "out.stl"
    assert main(["export", "--design", str(design), "--out", str(out)]) == 2
    line = _one_line(capsys, "export")
    assert expect in line and len(line) < 400, line
    assert not out.exists()


def test_a_huge_design_file_is_refused_before_it_is_read(tmp_path, capsys, monkeypatch):
    from studio import design as design_mod

    design = tmp_path / "huge.json"
    with open(design, "wb") as fh:  # 200 MB, sparse: no disk or memory used
        fh.write(b'{"schema_version": 1, "name": "')
        fh.truncate(200 * 1024 * 1024)
    reads: list[int] = []
    real_open = open

    class _Counting:
        def __init__(self, fh) -> None:  # type: ignore[no-untyped-def]
            self.fh = fh

        def __enter__(self):  # type: ignore[no-untyped-def]
            return self

        def __exit__(self, *exc: object) -> None:
            self.fh.close()

        def fileno(self) -> int:
            return self.fh.fileno()

        def read(self, n: int = -1) -> bytes:
            reads.append(n)
            return self.fh.read(n)

    monkeypatch.setattr(design_mod, "open", lambda p, m="r": _Counting(real_open(p, m)),
                        raising=False)
    assert main(["export", "--design", str(design), "--out", str(tmp_path / "x.stl")]) == 2
    line = _one_line(capsys, "export")
    assert "larger than 1048576 bytes" in line and reads == []
    # a stream that does not tell its size (a pipe, /dev/zero) is read only up to the cap
    assert main(["export", "--design", "/dev/zero", "--out", str(tmp_path / "x.stl")]) == 2
    assert "larger than 1048576 bytes" in _one_line(capsys, "export")
    assert reads == [design_mod.MAX_DESIGN_BYTES + 1]


def test_caps_are_named_constants_and_apply_to_parse_and_names():
    from studio.design import (
        MAX_DESIGN_BYTES,
        MAX_NAME_CHARS,
        HandDesign,
        parse_design,
    )
    from studio.errors import DesignError

    assert (MAX_DESIGN_BYTES, MAX_NAME_CHARS) == (1 << 20, 64)
    with pytest.raises(DesignError, match="larger than 1048576 bytes"):
        parse_design(" " * (MAX_DESIGN_BYTES + 1))
    with pytest.raises(DesignError, match="larger than 1048576 bytes"):
        parse_design("é" * (MAX_DESIGN_BYTES // 2 + 1))  # characters of two bytes each
    with pytest.raises(DesignError, match="at most 64"):
        HandDesign(name="x" * 65)
    assert HandDesign(name="x" * 64).name == "x" * 64


# ---- outputs --------------------------------------------------------------------------------
def test_unwritable_outputs_are_one_line(tmp_path, capsys):
    (tmp_path / "x.stl").mkdir()
    (tmp_path / "file").write_text("a file")
    cases = [
        (tmp_path / "x.stl", "it is an existing folder"),
        ("/proc/x.stl", "cannot write '/proc/x.stl'"),
        ("/sys/x.stl", "cannot write '/sys/x.stl'"),
        (tmp_path / "file" / "x.stl", "is a file, not a folder"),
        (tmp_path / "file" / "sub" / "x.stl", "is a file, not a folder"),
        (tmp_path / "file" / "parts", "is a file, not a folder"),
        ("/proc", "holds other files"),
    ]
    for out, expect in cases:
        assert main(["export", "--design", "v5", "--segments", "8", "--out", str(out)]) == 2
        line = _one_line(capsys, "export")
        assert expect in line, (out, line)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "x.stl"]
    assert not any((tmp_path / "x.stl").iterdir())
    assert (tmp_path / "file").read_text() == "a file"


def test_a_per_part_export_does_not_replace_a_folder_of_other_files(tmp_path, capsys):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    assert main(["export", "--design", "v5", "--segments", "8", "--out",
                 str(tmp_path / "mine")]) == 2
    assert "holds other files (such as 'notes.txt')" in _one_line(capsys, "export")
    assert [p.name for p in (tmp_path / "mine").iterdir()] == ["notes.txt"]


@pytest.mark.parametrize("argv", [
    ["export", "--design", "v5", "--out", ""],
    ["export", "--object", "pen", "--out", " "],
    ["train", "--design", "v5", "--out", ""],
    ["transfer", "--from", "v3", "--to", "v5", "--out", ""],
    ["search", "--run-dir", "", "--budget", "tiny"],
    ["runs", "export", "somewhere", "--out", ""],
])
def test_an_empty_out_is_refused(tmp_path, capsys, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    line = _one_line(capsys, argv[0])
    assert "is empty; give a file or folder path" in line
    assert list(tmp_path.iterdir()) == []  # not written into the current folder


# ---- checkpoints ----------------------------------------------------------------------------
def test_files_that_are_not_policies_are_one_line(tmp_path, capsys):
    import torch

    from studio.errors import SimError
    from studio.policies.checkpoint import load_checkpoint

    rnd = tmp_path / "random.pt"
    rnd.write_bytes(random.Random(0).randbytes(4096))
    torch.save([1, 2, 3], tmp_path / "list.pt")
    torch.save({"layout": [1]}, tmp_path / "bad-layout.pt")
    for path, expect in [("/etc/passwd", "is not a readable torch checkpoint"),
                         (rnd, "is not a readable torch checkpoint"),
                         (tmp_path / "list.pt", "has no 'layout' entry"),
                         (tmp_path / "bad-layout.pt", "task layout is a mapping")]:
        with pytest.raises(SimError, match=expect) as info:
            load_checkpoint(path)
        assert "weights_only" not in str(info.value) and "\n" not in str(info.value)
    assert main(["evaluate", "--design", "v5", "--policy", "/etc/passwd", "--object", "sphere",
                 "--scale", "1", "--goals", "1", "--forces", "2", "--no-progress"]) == 2
    line = _one_line(capsys, "evaluate")
    assert "'/etc/passwd' is not a readable torch checkpoint" in line


# ---- damaged run stores ---------------------------------------------------------------------
@pytest.fixture
def runs(tmp_path):
    """A folder of two runs: `good`, and `bad` whose designs pages are overwritten."""
    filled_store(tmp_path / "good")
    db = filled_store(tmp_path / "bad")
    corrupt_pages(db, "designs")
    return tmp_path


@pytest.mark.parametrize("verb", [["show"], ["top"], ["export", "--out", "OUT"]])
def test_a_damaged_store_is_one_line(runs, capsys, verb):
    argv = ["runs", verb[0], str(runs / "bad"), *verb[1:]]
    argv = [str(runs / "out") if a == "OUT" else a for a in argv]
    assert main(argv) == 2
    line = _one_line(capsys, "runs")
    assert "is damaged and cannot be read" in line
    assert not (runs / "out").exists()


def test_runs_list_lists_a_damaged_store_as_unreadable(runs, capsys):
    assert main(["runs", "list", str(runs)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 2
    assert out[0].startswith(f"{runs / 'bad'}  unreadable: ") and "damaged" in out[0]
    assert out[1].startswith(f"{runs / 'good'}  finished")
    assert main(["runs", "list", str(runs), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["status"] for r in rows] == ["unreadable", "finished"]


def test_a_resume_of_a_damaged_store_is_one_line(runs, capsys):
    assert main(["search", "--run-dir", str(runs / "bad"), "--resume"]) == 2
    assert "is damaged and cannot be read" in _one_line(capsys, "search")


# ---- two background resumes of one run ------------------------------------------------------
def _runner_stub(folder: Path) -> str:
    """A run process stand-in: holds the run lock, records its pid, waits to be killed."""
    return (
        "import os, sys, time\n"
        "from studio.search.lock import run_lock\n"
        "from studio.search.store import RunStore\n"
        "from studio.errors import StudioError\n"
        f"folder = {str(folder)!r}\n"
        "try:\n"
        "    with run_lock(folder):\n"
        "        with RunStore.open(folder) as s:\n"
        "            s.set_meta(pid=os.getpid())\n"
        "        time.sleep(60)\n"
        "except StudioError as exc:\n"
        "    print(f'studio search: error: {exc}', file=sys.stderr)\n"
        "    sys.exit(2)\n"
    )


def test_the_second_of_two_background_resumes_is_refused(tmp_path, capsys, monkeypatch):
    """Both resumes pass the "is it running" check before either child holds the lock (the
    race); the parent of the loser waits for its child and reports the refusal, exit 2."""
    import subprocess

    from studio.search import runner

    folder = tmp_path / "run"
    filled_store(folder, designs=1)
    stub = _runner_stub(folder)
    real_popen = subprocess.Popen
    procs: list[subprocess.Popen] = []

    def popen(cmd, **kw):  # type: ignore[no-untyped-def]
        proc = real_popen([sys.executable, "-c", stub], **kw)
        procs.append(proc)
        return proc

    monkeypatch.setattr(runner.subprocess, "Popen", popen)
    real_is_running = runner.is_running

    def is_running(folder):  # type: ignore[no-untyped-def]
        if sys._getframe(1).f_code.co_name == "start_run":
            return False  # both starts pass the check before a child holds the lock
        return real_is_running(folder)

    monkeypatch.setattr(runner, "is_running", is_running)
    try:
        assert main(["search", "--run-dir", str(folder), "--resume", "--background"]) == 0
        assert "started as pid" in capsys.readouterr().err
        t0 = time.monotonic()
        assert main(["search", "--run-dir", str(folder), "--resume", "--background"]) == 2
        line = _one_line(capsys, "search")
        assert "is already running in another process" in line, line
        assert time.monotonic() - t0 < 60
        assert procs[0].poll() is None and procs[1].poll() == 2
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    assert "already running" in (folder / "run.log").read_text()
