"""Atomic file writes: a file (or a whole folder) appears whole or not at all.

A write goes to a hidden temporary sibling `.NAME.<pid>.<random>.dash-studio.tmp` (a file, or
a folder for `replace_folder`), is flushed to disk, and is renamed into place. A writer killed
in between leaves only such a temporary; the next write into the same folder removes the
temporaries of writers that are gone (`clean_stale`), and only those that are provably the
studio's own: a file with the studio's tag in its name, or a folder with that tag whose claim
file, made before it, names it. Nothing else is ever removed. Every OSError of a write
becomes a `WriteError` (one line: which path, and why) after the temporary is removed.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
import shutil
import stat
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from studio.errors import WriteError

__all__ = ["DISK_ERRNOS", "STALE_AFTER_S", "TAG", "clean_stale", "copy_file_atomic",
           "is_disk_error", "is_temporary", "replace_folder", "write_bytes_atomic",
           "write_error"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_MODE = 0o666 & ~_umask()
_DIR_MODE = 0o777 & ~_umask()

STALE_AFTER_S = 600.0
"""A temporary of a writer that is no longer running is removed once it is this old [s]
(a live writer on another machine sharing the folder is never that slow to rename)."""
_STALE_ALIVE_S = 24 * 3600.0
"""A temporary whose recorded pid is alive again (a reused pid) is removed after a day."""
_CLEAN_EVERY_S = 60.0
TAG = "dash-studio"
# Ours, and only these are ever removed: a file `.NAME.<pid>.<8 random>.dash-studio.tmp`;
# a folder of that name whose claim, the file `.NAME.<pid>.<8 random>.dash-studio-folder.tmp`
# beside it, is made before the folder and names it. Studio versions before the tag wrote
# `.NAME.<pid>.<8 random>.tmp`, a shape a user's `.photos.1999.holidays.tmp` has too: never
# removed.
_TMP = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)\.[a-z0-9_]{8}\." + TAG +
                  r"(?P<claim>-folder)?\.tmp$")
_SUFFIX = f".{TAG}.tmp"
_CLAIM = f".{TAG}-folder.tmp"
_cleaned: dict[str, float] = {}


def _prefix(path: Path) -> str:
    return f".{path.name}.{os.getpid()}."


def _claim_of(folder: Path) -> Path:
    return folder.with_name(folder.name[:-len(_SUFFIX)] + _CLAIM)


def is_temporary(name: str) -> bool:
    """Whether `name` has the shape of the studio's temporaries and claims (the tagged names
    above); what `clean_stale` removes is only these, checked further."""
    return _TMP.match(name) is not None


DISK_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EIO, errno.EROFS})
"""errnos of a disk that refuses a write whatever is written: full, over quota, failing,
read-only. Not the input's fault: what failed is worth doing again once it is fixed."""
_SQLITE_DISK = (10, 13)  # SQLITE_IOERR, SQLITE_FULL (primary result codes)


def is_disk_error(exc: BaseException | None) -> bool:
    """Whether `exc`, or an exception that caused it, is the disk refusing (`DISK_ERRNOS`,
    or SQLite's "database or disk is full" and I/O errors)."""
    for _ in range(16):
        if exc is None:
            return False
        if isinstance(exc, OSError) and exc.errno in DISK_ERRNOS:
            return True
        code = getattr(exc, "sqlite_errorcode", None)
        if isinstance(code, int) and code & 0xFF in _SQLITE_DISK:
            return True
        exc = exc.__cause__ or exc.__context__
    return False


def write_error(path: str | os.PathLike[str], exc: OSError) -> WriteError:
    """The one-line WriteError of a failed write of `path`."""
    path = Path(path)
    code = exc.errno
    if code in (errno.EEXIST, errno.ENOTDIR):
        parent = next((p for p in path.parents if p.exists()), None)
        if parent is not None and not parent.is_dir():
            reason = f"{str(parent)!r} is a file, not a folder"
        else:
            reason = "a part of the path is not a folder"
    elif code == errno.EISDIR:
        reason = "it is an existing folder"
    elif code == errno.ENOSPC:
        reason = "no space left on the device"
    elif code == errno.EDQUOT:
        reason = "disk quota exceeded"
    elif code in (errno.EACCES, errno.EPERM):
        reason = "permission denied"
    elif code == errno.EROFS:
        reason = "read-only file system"
    elif code == errno.ENOENT:
        reason = ("this folder does not take new files" if path.parent.is_dir()
                  else "its folder does not exist and cannot be created")
    else:
        reason = exc.strerror or str(exc) or type(exc).__name__
    err = WriteError(f"cannot write {str(path)!r}: {reason}; nothing was written")
    err.errno = code
    return err


def _claim(folder: Path) -> Path:
    """Claim the temporary folder name `folder` (its claim file, made exclusively, holds the
    folder's name); the folder itself is made or renamed into that name after this."""
    claim = _claim_of(folder)
    fd = os.open(claim, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o644)
    with os.fdopen(fd, "wb") as fh:
        fh.write(folder.name.encode())
    return claim


def _claimed(folder: Path) -> bool:
    """Whether the claim beside `folder` (a regular file, not a link) names it."""
    try:
        fd = os.open(_claim_of(folder), os.O_RDONLY | os.O_NOFOLLOW)
    except OSError:
        return False
    with os.fdopen(fd, "rb") as fh:
        return fh.read(4097) == folder.name.encode()


def _remove_claimed(folder: Path) -> None:
    """Remove the claimed temporary `folder` (recursively; links inside are not followed),
    then its claim."""
    shutil.rmtree(folder, ignore_errors=True)
    if not folder.exists():
        _claim_of(folder).unlink(missing_ok=True)


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_stale(folder: str | os.PathLike[str], *, now: float | None = None,
                force: bool = False) -> list[Path]:
    """Remove the temporaries in `folder` left by writers that are gone; returns them.

    Only what is provably the studio's own is removed: a regular file named
    `.NAME.<pid>.<random>.dash-studio.tmp`, a folder of such a name whose claim file beside
    it names it (then the claim too), and a claim whose folder is gone. A folder without its
    claim, a link, anything named otherwise is never touched. A temporary is stale when its
    writer's pid is not running and it is older than `STALE_AFTER_S` (a folder's age is its
    claim's), or when it is a day old. Runs at most once a minute per folder per process
    unless `force`.
    """
    folder = Path(folder)
    now = time.time() if now is None else now
    key = str(folder.resolve()) if folder.exists() else str(folder)
    if not force and now - _cleaned.get(key, -1e18) < _CLEAN_EVERY_S:
        return []
    _cleaned[key] = now
    removed: list[Path] = []
    try:
        entries = sorted(os.scandir(folder), key=lambda e: e.name.endswith(_CLAIM))
    except OSError:
        return removed
    for entry in entries:  # folders and files first, then the claims left without a folder
        m = _TMP.match(entry.name)
        if m is None:
            continue
        path = Path(entry.path)
        try:
            st = entry.stat(follow_symlinks=False)
            if stat.S_ISDIR(st.st_mode) and not m.group("claim"):
                if not _claimed(path):
                    continue  # not provably ours: never removed
                st = _claim_of(path).stat()
            elif not stat.S_ISREG(st.st_mode):
                continue
            elif m.group("claim") and os.path.lexists(path.with_name(
                    entry.name[:-len(_CLAIM)] + _SUFFIX)):
                continue  # the claim of a folder still there
        except OSError:
            continue
        alive = _pid_alive(int(m.group("pid")))
        if now - st.st_mtime < (_STALE_ALIVE_S if alive else STALE_AFTER_S):
            continue
        try:
            if stat.S_ISDIR(entry.stat(follow_symlinks=False).st_mode):
                _remove_claimed(path)
                if path.exists():
                    continue
            else:
                path.unlink()
        except OSError:
            continue
        removed.append(path)
    return removed


def _mkdirs(folder: Path, target: Path) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise write_error(target, exc) from None


def write_bytes_atomic(path: Path, data: bytes) -> Path:
    """Write `data` to `path` through a temporary file in the same folder and a rename.

    The file gets the permissions a plain `open(path, "wb")` would give it (umask applied).
    Any failure (full disk, a folder in the way, no permission) is a `WriteError` and leaves
    `path` as it was.
    """
    path = Path(path)
    _mkdirs(path.parent, path)
    clean_stale(path.parent)
    try:
        fd, tmp = tempfile.mkstemp(prefix=_prefix(path), suffix=_SUFFIX, dir=path.parent)
    except OSError as exc:
        raise write_error(path, exc) from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, _MODE)
        os.replace(tmp, path)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError) and not isinstance(exc, WriteError):
            raise write_error(path, exc) from None
        raise
    _fsync_dir(path.parent)
    return path


def copy_file_atomic(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> Path:
    """Copy `src` to `dst` atomically (temporary sibling, fsync, rename); returns `dst`."""
    src, dst = Path(src), Path(dst)

    def unreadable(exc: OSError) -> WriteError:
        return WriteError(f"cannot copy {str(src)!r} to {str(dst)!r}: cannot read it: "
                          f"{exc.strerror or exc}; nothing was written")

    try:
        fh = open(src, "rb")  # closed below, after the copy
    except OSError as exc:
        raise unreadable(exc) from None
    with fh:
        _mkdirs(dst.parent, dst)
        clean_stale(dst.parent)
        try:
            fd, tmp = tempfile.mkstemp(prefix=_prefix(dst), suffix=_SUFFIX, dir=dst.parent)
        except OSError as exc:
            raise write_error(dst, exc) from None
        try:
            with os.fdopen(fd, "wb") as out:
                while True:
                    try:
                        block = fh.read(1 << 20)
                    except OSError as exc:
                        raise unreadable(exc) from None
                    if not block:
                        break
                    out.write(block)
                out.flush()
                os.fsync(out.fileno())
            os.chmod(tmp, _MODE)
            os.replace(tmp, dst)
        except BaseException as exc:
            Path(tmp).unlink(missing_ok=True)
            if isinstance(exc, OSError) and not isinstance(exc, WriteError):
                raise write_error(dst, exc) from None
            raise
    _fsync_dir(dst.parent)
    return dst


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux renameat2 RENAME_EXCHANGE); False if unsupported."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    rc = fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange)
    if rc == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False
    raise OSError(code, os.strerror(code), str(b))


@contextlib.contextmanager
def replace_folder(path: str | os.PathLike[str],
                   replaceable: Callable[[Path], bool] | None = None) -> Iterator[Path]:
    """Build a folder in a temporary sibling and put it in place of `path` whole.

        with replace_folder(out) as tmp:
            write_bytes_atomic(tmp / "a.stl", ...)

    On success the temporary takes `path`'s name: an existing folder is swapped with it in
    one step (or, where the file system cannot swap, renamed away first, so `path` is briefly
    absent but never half-written) and then removed. On any failure the temporary is removed
    and `path` is left as it was. An existing `path` must be a folder (not a link) whose every
    entry `replaceable(entry)` accepts (default: any), else WriteError.
    """
    path = Path(path)
    if path.is_symlink() or (path.exists() and not path.is_dir()):
        raise WriteError(f"cannot write folder {str(path)!r}: it exists and is not a folder")
    if replaceable is not None and path.is_dir():
        try:
            others = [e for e in path.iterdir()
                      if not replaceable(e) and not is_temporary(e.name)]
        except OSError as exc:
            raise write_error(path, exc) from None
        if others:
            raise WriteError(f"cannot write folder {str(path)!r}: it holds other files "
                             f"(such as {others[0].name!r}) that replacing it would delete; "
                             f"give a new or empty folder")
    _mkdirs(path.parent, path)
    clean_stale(path.parent)
    try:
        tmp = _new_folder(path)
    except OSError as exc:
        raise write_error(path, exc) from None
    old: Path | None = None
    try:
        yield tmp
        os.chmod(tmp, _DIR_MODE)
        _fsync_dir(tmp)
        if not path.exists():
            os.rename(tmp, path)
            _claim_of(tmp).unlink(missing_ok=True)
        elif _exchange(tmp, path):  # `tmp` now holds the old folder, still claimed
            old = tmp
        else:
            old = path.parent / f"{_prefix(path)}{secrets.token_hex(4)}{_SUFFIX}"
            _claim(old)
            os.rename(path, old)
            os.rename(tmp, path)
            _claim_of(tmp).unlink(missing_ok=True)
        _fsync_dir(path.parent)
    except BaseException as exc:
        _remove_claimed(tmp)  # the unfinished new folder, or the old one swapped out
        if old is not None and old != tmp:  # the two-rename fallback, interrupted
            if not path.exists():
                with contextlib.suppress(OSError):
                    os.rename(old, path)  # the old folder back in place
            if path.exists():
                _remove_claimed(old)
        if isinstance(exc, OSError) and not isinstance(exc, WriteError):
            raise write_error(path, exc) from None
        raise
    if old is not None:
        _remove_claimed(old)


def _new_folder(path: Path) -> Path:
    """A new, claimed, empty temporary folder beside `path`."""
    for _ in range(100):
        tmp = path.parent / f"{_prefix(path)}{secrets.token_hex(4)}{_SUFFIX}"
        try:
            _claim(tmp)
        except FileExistsError:
            continue
        try:
            os.mkdir(tmp, 0o700)
        except BaseException:
            _claim_of(tmp).unlink(missing_ok=True)
            raise
        return tmp
    raise FileExistsError(errno.EEXIST, "no free temporary name", str(path.parent))
