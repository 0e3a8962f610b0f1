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


def _dead_pid() -> int:
    import subprocess
    import sys

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    return int(dead.stdout)


def test_stale_temporaries_of_dead_writers_are_cleaned(tmp_path):
    pid = _dead_pid()
    old = time.time() - STALE_AFTER_S - 5
    tag = "dash-studio.tmp"
    names = {
        f".a.stl.{pid}.abcd1234.{tag}": (old, True),          # dead writer, old: removed
        f".b.stl.{pid}.abcd1234.{tag}": (time.time(), False),  # dead writer, young: kept
        f".c.stl.{os.getpid()}.abcd1234.{tag}": (old, False),  # a live writer: kept
        f".d.pt.{pid}.abcd1234.tmp": (old, False),  # untagged (older studios, or a user's)
        ".d.pt.k2j4h5g6.tmp": (old, False),
        ".notes.k2j4h5g6.tmp": (old, False),
        f".e.{pid}.abcd1234.dash-studio-folder.tmp": (old, True),  # a claim, folder gone
        "e.stl": (old, False),
    }
    for name, (mtime, _) in names.items():
        (tmp_path / name).write_text("x")
        os.utime(tmp_path / name, (mtime, mtime))
    folder = tmp_path / f".parts.{pid}.abcd1234.{tag}"  # a dead writer's folder, claimed
    folder.mkdir()
    (folder / "palm.stl").write_text("x")
    claim = tmp_path / f".parts.{pid}.abcd1234.dash-studio-folder.tmp"
    claim.write_text(folder.name)
    os.utime(claim, (old, old))
    unclaimed = tmp_path / f".mine.{pid}.abcd1234.{tag}"  # tagged, but no claim: kept
    unclaimed.mkdir()
    (unclaimed / "photo.jpg").write_text("x")
    os.utime(unclaimed, (old, old))
    write_bytes_atomic(tmp_path / "new.stl", b"1")  # the next write cleans
    kept = {n for n, (_, gone) in names.items() if not gone} | {"new.stl", unclaimed.name}
    assert set(_entries(tmp_path)) == kept
    assert (unclaimed / "photo.jpg").read_text() == "x"
    assert clean_stale(tmp_path) == []  # at most once a minute per folder


def test_a_users_folder_shaped_like_an_old_temporary_is_never_deleted(tmp_path, capsys):
    """Issue 34's probe: `mkdir d/.photos.1999.holidays.tmp` holding a photo, two hours old,
    then `studio export --design v5 --out d/hand.stl`: the folder and the photo stay."""
    from studio.cli import main

    d = tmp_path / "d"
    photos = d / ".photos.1999.holidays.tmp"
    photos.mkdir(parents=True)
    (photos / "beach.jpg").write_bytes(b"\xff\xd8 a photo")
    two_hours_ago = time.time() - 7200
    for p in (photos / "beach.jpg", photos):
        os.utime(p, (two_hours_ago, two_hours_ago))
    assert main(["export", "--design", "v5", "--segments", "8", "--out",
                 str(d / "hand.stl")]) == 0
    capsys.readouterr()
    assert (photos / "beach.jpg").read_bytes() == b"\xff\xd8 a photo"
    assert sorted(_entries(d)) == [".photos.1999.holidays.tmp", "hand.stl"]
    # a per-part export into the same folder, and a force-clean, leave it too
    assert main(["export", "--design", "v5", "--segments", "8", "--out", str(d / "parts")]) == 0
    assert clean_stale(d, force=True, now=time.time() + 10 * 24 * 3600) == []
    assert (photos / "beach.jpg").exists()


def test_temporary_folders_are_claimed_and_a_kill_leaves_only_what_is_cleaned(tmp_path,
                                                                              monkeypatch):
    """A folder's claim is made before the folder; the old folder swapped out stays claimed
    until it is removed, so whatever a kill leaves is removed later, and nothing else."""
    out = tmp_path / "parts"
    with replace_folder(out) as tmp:
        assert atomic._claimed(tmp)
        write_bytes_atomic(tmp / "a.stl", b"1")
    assert _entries(tmp_path) == ["parts"] and _entries(out) == ["a.stl"]

    class Killed(BaseException):
        pass

    def killed(*_: object) -> None:
        raise Killed

    monkeypatch.setattr(atomic, "_remove_claimed", killed)  # killed right after the swap
    with pytest.raises(Killed), replace_folder(out) as tmp:
        write_bytes_atomic(tmp / "b.stl", b"2")
    monkeypatch.undo()
    assert _entries(out) == ["b.stl"]
    leftovers = [n for n in _entries(tmp_path) if n != "parts"]
    assert len(leftovers) == 2 and all(atomic.is_temporary(n) for n in leftovers)
    removed = clean_stale(tmp_path, force=True, now=time.time() + 2 * 24 * 3600)
    assert [p.name for p in removed] == [n for n in leftovers if n.endswith(".dash-studio.tmp")]
    assert _entries(tmp_path) == ["parts"] and _entries(out) == ["b.stl"]
