"""studio.atomic: files and folders appear whole or not at all; failures are one WriteError;
temporaries of dead writers are cleaned on the next write in their folder."""

from __future__ import annotations

import errno
import os
import time
from pathlib import Path

import pytest

from studio import atomic
from studio.atomic import (
    STALE_AFTER_S,
    clean_stale,
    copy_file_atomic,
    replace_folder,
    write_bytes_atomic,
)
from studio.errors import StudioError, WriteError


def _enospc(*_: object) -> None:
    raise OSError(errno.ENOSPC, "No space left on device")


def _entries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_a_full_disk_is_one_write_error_and_leaves_the_file_as_it_was(tmp_path, monkeypatch):
    target = tmp_path / "a.pt"
    target.write_bytes(b"old")
    monkeypatch.setattr(atomic.os, "fsync", _enospc)
    with pytest.raises(WriteError) as info:
        write_bytes_atomic(target, b"new" * 1000)
    assert isinstance(info.value, StudioError) and isinstance(info.value, OSError)
    assert info.value.errno == errno.ENOSPC
    assert str(info.value) == (f"cannot write {str(target)!r}: no space left on the device; "
                               f"nothing was written")
    with pytest.raises(WriteError, match="no space left"):
        copy_file_atomic(target, tmp_path / "b.pt")
    assert target.read_bytes() == b"old" and _entries(tmp_path) == ["a.pt"]


def test_copy_is_whole_or_absent(tmp_path):
    src = tmp_path / "src.pt"
    src.write_bytes(os.urandom(3 << 20))
    dst = copy_file_atomic(src, tmp_path / "sub" / "dst.pt")
    assert dst.read_bytes() == src.read_bytes()
    with pytest.raises(WriteError, match="cannot copy .*missing.pt"):
        copy_file_atomic(tmp_path / "missing.pt", tmp_path / "sub" / "x.pt")
    assert _entries(tmp_path / "sub") == ["dst.pt"]


def test_replace_folder_shows_the_old_folder_until_the_new_one_is_whole(tmp_path, monkeypatch):
    out = tmp_path / "parts"
    for exchange in (True, False):  # renameat2 swap, and the two-rename fallback
        if not exchange:
            monkeypatch.setattr(atomic, "_exchange", lambda a, b: False)
        with replace_folder(out) as tmp:
            write_bytes_atomic(tmp / "a.stl", b"1")
        assert _entries(out) == ["a.stl"]
        with replace_folder(out, lambda e: e.suffix == ".stl") as tmp:
            write_bytes_atomic(tmp / "b.stl", b"2")
            write_bytes_atomic(tmp / "c.stl", b"3")
            assert _entries(out) == ["a.stl"]  # the old folder, whole, while the new is built
        assert _entries(out) == ["b.stl", "c.stl"]
        with pytest.raises(RuntimeError), replace_folder(out) as tmp:
            write_bytes_atomic(tmp / "d.stl", b"4")
            raise RuntimeError("killed halfway")
        assert _entries(out) == ["b.stl", "c.stl"]
        assert _entries(tmp_path) == ["parts"]  # no temporary left
        for p in out.iterdir():
            p.unlink()
        out.rmdir()


def test_replace_folder_refusals(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(WriteError, match="exists and is not a folder"), \
            replace_folder(tmp_path / "f"):
        pass
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "notes.txt").write_text("mine")
    with pytest.raises(WriteError, match="holds other files"), \
            replace_folder(tmp_path / "d", lambda e: e.suffix == ".stl"):
        pass
    os.symlink(tmp_path / "d", tmp_path / "link")
    with pytest.raises(WriteError, match="not a folder"), replace_folder(tmp_path / "link"):
        pass
    assert (tmp_path / "d" / "notes.txt").read_text() == "mine"


def test_stale_temporaries_of_dead_writers_are_cleaned(tmp_path):
    import subprocess
    import sys

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    pid = int(dead.stdout)
    old = time.time() - STALE_AFTER_S - 5
    names = {
        f".a.stl.{pid}.abcd1234.tmp": (old, True),          # dead writer, old: removed
        f".b.stl.{pid}.abcd1234.tmp": (time.time(), False),  # dead writer, young: kept
        f".c.stl.{os.getpid()}.abcd1234.tmp": (old, False),  # a live writer: kept
        ".d.pt.k2j4h5g6.tmp": (old, True),                   # older studio's name: removed
        ".notes.k2j4h5g6.tmp": (old, False),                 # not ours: kept
        "e.stl": (old, False),
    }
    for name, (mtime, _) in names.items():
        (tmp_path / name).write_text("x")
        os.utime(tmp_path / name, (mtime, mtime))
    folder = tmp_path / f".parts.{pid}.abcd1234.tmp"  # a dead writer's folder
    folder.mkdir()
    (folder / "palm.stl").write_text("x")
    os.utime(folder, (old, old))
    write_bytes_atomic(tmp_path / "new.stl", b"1")  # the next write cleans
    kept = {n for n, (_, gone) in names.items() if not gone} | {"new.stl"}
    assert set(_entries(tmp_path)) == kept
    assert clean_stale(tmp_path) == []  # at most once a minute per folder
