"""Fault injection: a full disk (a small tmpfs), kill -9 at chosen and at random points, and
overwritten store pages. After each, nothing half-written is visible under a final name,
every store passes `PRAGMA integrity_check` (unless it was damaged on purpose), and what
failed said so in one line with exit status 2.

The kill tests run the real commands in a child process through a small driver that can
SIGKILL itself at an exact point (a deterministic kill) or is killed after a random delay;
the transfer and search drivers replace only the physics (evaluation, task compile) with
stand-ins so that stones take milliseconds, not seconds.
"""

from __future__ import annotations

import json
import os
import random
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from fault_helpers import (
    corrupt_pages,
    fill,
    filled_store,
    hidden_tmp,
    integrity_ok,
    seed_policies,
    small_disk,
)

from studio.cli import main

ROOT = Path(__file__).resolve().parents[1]
PARTS = ["housing.stl", "index.stl", "middle.stl", "palm.stl", "ring.stl", "thumb.stl"]

# Preamble of every driver: optional deterministic self-kill at the N-th call of a function.
_DRIVER = '''
import os, signal, sys
KILL_AT = int(os.environ.get("KILL_AT", "-1"))
_calls = {"n": 0}
def killing(fn):
    def wrapper(*a, **k):
        if _calls["n"] == KILL_AT:
            os.kill(os.getpid(), signal.SIGKILL)
        _calls["n"] += 1
        return fn(*a, **k)
    return wrapper
'''

# The physics stand-ins of the transfer and search drivers: every stone passes, each
# evaluation taking 0.3 s so that a run lasts long enough for kills to land inside it.
_FAST_SIM = '''
import time
import studio.task.metric as metric, studio.task.env as env, studio.policies.checkpoint as ck
class _Ev:
    auc, success_at_zero, wall_s, per_object = 50.0, 0.5, 0.0, {"sphere": 50.0}
    goals, seed, per_goal = 2, 0, (49.0, 51.0)
    def to_json(self):
        return {"per_object": self.per_object, "curve": [{"force": 0.0, "success": 0.5}],
                "auc_se": 1.0}
def _slow_ev(*a, **k):
    time.sleep(0.3)
    return _Ev()
metric.evaluate = _slow_ev
env.Task.for_design = classmethod(lambda cls, *a, **k: None)
import studio.policies.place as place
place.task_for = lambda *a, **k: None  # the one task factory (it would read the None task)
ck.load_policy = lambda path, task: ck.load_checkpoint(path)  # the file must be whole
import studio.search.chain as chain
chain._evaluate = lambda design, policy, goals, seed, should_stop=None: (
    ck.load_checkpoint(policy), _slow_ev())[1]
'''


def _driver(tmp_path: Path, body: str, fast_sim: bool = False) -> Path:
    path = tmp_path / "driver.py"
    path.write_text(_DRIVER + (_FAST_SIM if fast_sim else "") + textwrap.dedent(body) +
                    "\nfrom studio.cli import main\nsys.exit(main(sys.argv[1:]))\n")
    return path


def _spawn(driver: Path, *args: str, kill_at: int = -1) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "KILL_AT": str(kill_at)}
    return subprocess.Popen([sys.executable, str(driver), *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _run(driver: Path, *args: str, kill_at: int = -1,
         timeout: float = 120) -> subprocess.CompletedProcess:
    proc = _spawn(driver, *args, kill_at=kill_at)
    out, err = proc.communicate(timeout=timeout)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def _one_line(r: subprocess.CompletedProcess, command: str) -> str:
    """The one error line of a failed command (after any progress lines), checked."""
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith(f"studio {command}: error: ")]
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert len(errors) == 1 and lines[-1] == errors[0], r.stderr
    return errors[0]


def _parts_whole_or_absent(folder: Path, reference: dict[str, bytes] | None) -> None:
    """A per-part folder is absent, or holds exactly the six parts, each whole."""
    if not folder.exists():
        return
    assert sorted(p.name for p in folder.iterdir()) == PARTS
    if reference is not None:
        for name in PARTS:
            assert (folder / name).read_bytes() == reference[name], name


# ---- full disk ------------------------------------------------------------------------------
def test_full_disk_during_a_per_part_export(tmp_path, cli):
    ref = tmp_path / "ref"
    assert cli("export", "--design", "v5", "--segments", "8", "--out", str(ref)).returncode == 0
    with small_disk(tmp_path / "disk", "256k") as disk:
        # a new export that does not fit: no folder at all
        r = cli("export", "--design", "v5", "--out", str(disk / "parts"))
        assert "no space left on the device" in _one_line(r, "export")
        assert not (disk / "parts").exists() and hidden_tmp(disk) == []
        # replacing a smaller export that fits with one that does not: the old stays whole
        r = cli("export", "--design", "v5", "--segments", "8", "--out", str(disk / "parts"))
        assert r.returncode == 0, r.stderr
        r = cli("export", "--design", "v5", "--out", str(disk / "parts"))
        assert "no space left on the device" in _one_line(r, "export")
        _parts_whole_or_absent(disk / "parts", {p: (ref / p).read_bytes() for p in PARTS})
        assert hidden_tmp(disk) == []


def test_full_disk_during_a_transfer_copy(tmp_path):
    """Stone 1's policy fits, stone 2's does not: the chain ends with one line; stone 2 is
    absent, not a 0-byte or truncated file."""
    from studio.policies.experts import POLICY_DIR

    source = POLICY_DIR / "v5.pt"
    driver = _driver(tmp_path, "", fast_sim=True)
    size = source.stat().st_size
    with small_disk(tmp_path / "disk", f"{(size * 3 // 2) // 1024}k") as disk:
        r = _run(driver, "transfer", "--from", "v5", "--to", "v6", "--out", str(disk / "chain"),
                 "--xi", "0.2", "--q", "0")
        assert "no space left on the device" in _one_line(r, "transfer")
        names = sorted(p.name for p in (disk / "chain").iterdir())
        assert names == ["stone_01.pt"]
        assert (disk / "chain" / "stone_01.pt").read_bytes() == source.read_bytes()


def test_full_disk_under_store_writes(tmp_path):
    from studio.search.store import RunStore

    with small_disk(tmp_path / "disk", "512k") as disk:
        filled_store(disk / "run", designs=5)
        store = RunStore.open(disk / "run")
        fill(disk)
        with pytest.raises(sqlite3.OperationalError, match="full"):
            for i in range(2000):
                store.add_event("note", "x" * 4000, key=f"fill:{i}")
        store.close()
        (disk / "filler").unlink()
        assert integrity_ok(disk / "run" / "run.sqlite")
        with RunStore.open(disk / "run") as store:
            assert store.integrity_check(check_files=False) == []
            assert len(store.designs()) == 5 and store.summary()["status"] == "finished"


def test_full_disk_when_a_search_creates_its_run(tmp_path, capsys):
    policies = seed_policies(tmp_path / "policies")
    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps({"initial_pool": [{"design": d, "policy": p}
                                                for d, p in policies.items()]}))
    size = Path(policies["v3"]).stat().st_size
    with small_disk(tmp_path / "disk", f"{(size * 3 // 2) // 1024}k") as disk:
        assert main(["search", "--run-dir", str(disk / "run"), "--budget", "tiny",
                     "--config", str(cfg)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "no space left on the device" in err[0], err
        assert sorted(disk.iterdir()) == []  # no half-made run folder


# ---- kill -9 --------------------------------------------------------------------------------
def test_kill_9_of_a_per_part_export_at_every_write(tmp_path):
    """Killed before each of the six part writes and before the folder is put in place: the
    folder is absent (new) or the previous export, whole (replaced)."""
    driver = _driver(tmp_path, '''
        import types
        import studio.atomic as atomic, studio.geometry.export as gx
        gx.write_bytes_atomic = killing(gx.write_bytes_atomic)  # the six part files
        atomic._exchange = killing(atomic._exchange)  # putting the folder in place
        atomic.os = types.SimpleNamespace(**{**vars(os), "rename": killing(os.rename)})
    ''')
    out = tmp_path / "parts"
    for k in range(7):
        r = _run(driver, "export", "--design", "v5", "--segments", "8", "--out", str(out),
                 kill_at=k)
        assert r.returncode == -signal.SIGKILL, r.stderr
        assert not out.exists(), k
    r = _run(driver, "export", "--design", "v5", "--segments", "8", "--out", str(out))
    assert r.returncode == 0, r.stderr
    ref = {p: (out / p).read_bytes() for p in PARTS}
    leftovers = [p for p in tmp_path.iterdir() if p.name.startswith(".parts.")]
    # the hidden temporary folders of the seven killed writers, each with its claim
    assert sum(p.is_dir() for p in leftovers) == 7 and len(leftovers) == 14
    for k in range(7):  # now replacing an existing export (segments 12: other bytes)
        r = _run(driver, "export", "--design", "v5", "--segments", "12", "--out", str(out),
                 kill_at=k)
        assert r.returncode == -signal.SIGKILL, r.stderr
        _parts_whole_or_absent(out, ref)
        assert out.exists()
    # the next export cleans the temporaries of the dead writers (once they are old)
    old = time.time() - 3600
    for p in tmp_path.iterdir():
        if p.name.startswith(".parts."):
            os.utime(p, (old, old))
    r = _run(driver, "export", "--design", "v5", "--segments", "8", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_kill_9_of_a_transfer_copy_mid_file(tmp_path):
    """Killed after the stone policy's bytes are written, before they are flushed and renamed
    into place: no stone file, only a hidden temporary."""
    driver = _driver(tmp_path, '''
        import types
        import studio.atomic as atomic
        atomic.os = types.SimpleNamespace(**{**vars(os), "fsync": killing(os.fsync)})
    ''', fast_sim=True)
    r = _run(driver, "transfer", "--from", "v5", "--to", "v6", "--out", str(tmp_path / "c"),
             "--xi", "0.2", "--q", "0", kill_at=0)
    assert r.returncode == -signal.SIGKILL, r.stderr
    assert len([p for p in (tmp_path / "c").iterdir() if p.name.startswith(".stone_01.pt.")]) == 1
    assert [p.name for p in (tmp_path / "c").iterdir() if not p.name.startswith(".")] == []


@pytest.mark.slow
def test_kill_9_of_exports_and_transfers_at_random_points(tmp_path):
    from studio.policies.checkpoint import load_checkpoint
    from studio.policies.experts import POLICY_DIR

    rng = random.Random(7)
    driver = _driver(tmp_path, "", fast_sim=True)
    source = (POLICY_DIR / "v5.pt").read_bytes()
    t_end = time.monotonic() + 45
    kills = stones = 0
    while time.monotonic() < t_end:
        out = tmp_path / f"parts{kills % 2}"
        proc = _spawn(driver, "export", "--design", "v5", "--segments", "8", "--out", str(out))
        time.sleep(rng.uniform(0.3, 2.5))
        proc.kill()
        proc.communicate()
        _parts_whole_or_absent(out, None)
        chain = tmp_path / f"chain{kills}"  # fresh: its appearance marks the start
        proc = _spawn(driver, "transfer", "--from", "v5", "--to", "v6", "--out", str(chain),
                      "--xi", "0.05", "--q", "0")
        # The random point counts from the chain's start (the folder appears), not from the
        # spawn: on a loaded machine the imports alone can outlast a fixed delay.
        started = time.monotonic()
        while not chain.exists() and proc.poll() is None and time.monotonic() - started < 30:
            time.sleep(0.05)
        time.sleep(rng.uniform(0.2, 3.0))
        proc.kill()
        proc.communicate()
        for stone in chain.glob("stone_*.pt") if chain.exists() else []:
            assert stone.read_bytes() == source, stone  # each copy whole, none truncated
            load_checkpoint(stone)
            stones += 1
        if (chain / "transfer.json").exists():
            json.loads((chain / "transfer.json").read_text())
        kills += 1
    assert kills >= 3 and stones > 0  # the kills did land inside chains


def _search_driver(tmp_path: Path) -> Path:
    return _driver(tmp_path, "", fast_sim=True)


def _search_config(tmp_path: Path) -> Path:
    policies = seed_policies(tmp_path / "policies")
    cfg = tmp_path / "search.json"
    cfg.write_text(json.dumps({
        "initial_pool": [{"design": d, "policy": p} for d, p in policies.items()],
        "N": 4, "xi": 0.08, "q": -1.0, "executor": "inline", "evaluate_seeds": True}))
    return cfg


def _store_sound(run: Path) -> None:
    from studio.search.store import RunStore

    assert integrity_ok(run / "run.sqlite")
    with RunStore.open(run) as store:
        assert store.integrity_check() == []  # pool policy files present and matching
    for p in (run / "policies").rglob("*.pt"):
        assert p.stat().st_size > 0, p


@pytest.mark.slow
def test_kill_9_of_a_search_at_random_points_then_resume(tmp_path):
    driver = _search_driver(tmp_path)
    cfg = _search_config(tmp_path)
    rng = random.Random(11)
    run = tmp_path / "run"
    proc = _spawn(driver, "search", "--run-dir", str(run), "--budget", "tiny", "--config",
                  str(cfg))
    time.sleep(rng.uniform(1.0, 4.0))
    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate()
    if not (run / "run.sqlite").exists():  # killed while creating the run: nothing there
        assert not run.exists() or not any(run.iterdir())
        # Start again and kill it once the run exists, so the resumes below have work left
        # (running this one to its end left them nothing to be killed in).
        proc = _spawn(driver, "search", "--run-dir", str(run), "--budget", "tiny",
                      "--config", str(cfg))
        end = time.monotonic() + 120
        while not (run / "run.sqlite").exists() and proc.poll() is None:
            assert time.monotonic() < end, "the search never created its run"
            time.sleep(0.05)
        time.sleep(rng.uniform(0.2, 1.0))
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        assert (run / "run.sqlite").exists()
    killed_running = 0
    for _ in range(4):
        _store_sound(run)
        proc = _spawn(driver, "search", "--run-dir", str(run), "--resume")
        time.sleep(rng.uniform(1.0, 3.0))  # (a loaded machine's resume can end within 5 s)
        if proc.poll() is not None:
            break
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        killed_running += 1
    assert killed_running >= 1
    _store_sound(run)
    r = _run(driver, "search", "--run-dir", str(run), "--resume", timeout=240)
    assert r.returncode == 0, r.stderr
    _store_sound(run)
    from studio.search.store import RunStore

    with RunStore.open(run) as store:
        s = store.summary()
        assert s["status"] == "finished" and s["candidates"]["done"] == 4, s


# ---- damaged store pages --------------------------------------------------------------------
def test_random_damaged_pages_never_give_a_traceback(tmp_path, capsys):
    """Overwrite pages of every table at random (the header page intact): each `runs`
    command either works or fails in one line with exit status 2."""
    tables = ["designs", "events", "candidates", "meta", "designs_by_candidate"]
    for seed in range(10):
        run = tmp_path / f"r{seed}"
        db = filled_store(run, designs=30)
        corrupt_pages(db, tables[seed % len(tables)], seed=seed)
        for argv in (["runs", "show", str(run)], ["runs", "top", str(run)],
                     ["runs", "show", str(run), "--json"]):
            code = main(argv)
            err = capsys.readouterr().err.strip().splitlines()
            assert code in (0, 2), (seed, argv)
            if code == 2:
                assert len(err) == 1 and err[0].startswith("studio runs: error: "), err
    assert main(["runs", "list", str(tmp_path)]) == 0
    assert len(capsys.readouterr().out.splitlines()) == 10
