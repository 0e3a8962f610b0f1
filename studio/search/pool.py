"""The initial pool of a run: resolve each entry's design and expert, copy the experts into
the run folder, and record them as the seed designs of the store."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from studio.design import PRESETS, HandDesign, resolve_design
from studio.errors import SearchError, StudioError
from studio.search.config import PoolEntry, SearchConfig
from studio.search.store import STORE_FILE, RunStore, sha256_file

__all__ = ["confine_entry", "create_run", "design_json", "entry_policy"]


def entry_policy(entry: PoolEntry) -> Path | None:
    """The expert file of a pool entry: its own, or the shipped expert of a preset; None when
    the preset's shipped expert was trained under an older metric than this studio scores
    (today every preset's: they were trained under benchmark v2): the run then seeds that
    design with its script (`untrained_residual`), so its chains never fine-tune from a
    policy the current metric has not measured."""
    from studio.policies.experts import POLICY_DIR, is_current

    if entry.policy is not None:
        path = Path(entry.policy)
        if not path.is_file():
            raise SearchError(f"initial pool entry {entry.design!r}: policy file "
                              f"{entry.policy!r} does not exist")
        return path
    shipped = POLICY_DIR / f"{entry.design}.pt"
    if entry.design not in PRESETS or not shipped.is_file():
        raise SearchError(f"initial pool entry {entry.design!r} has no policy: there is no "
                          f"shipped expert {str(shipped)!r}; give one as "
                          f"{{\"design\": {entry.design!r}, \"policy\": FILE}}")
    return shipped if is_current(shipped) else None


def confine_entry(entry: PoolEntry, roots: Sequence[Path], source: str) -> PoolEntry:
    """`entry` with its files as absolute paths, refused unless they lie under `roots`.

    For pool entries from the browser (the CLI user's own files are not confined): a preset
    name stays as it is; any other design, and the policy, must resolve (symlinks followed,
    relative paths from the current folder, as `resolve_design` reads them) inside one of
    `roots`. The refusal reads the same whether or not the file exists.
    """
    allowed = [Path(os.path.abspath(r)).resolve() for r in roots]

    def inside(ref: str, what: str) -> str:
        path = Path(os.path.abspath(ref)).resolve()
        if any(path.is_relative_to(root) for root in allowed):
            return str(path)
        raise SearchError(f"{source}: {what} {ref!r} is not allowed; allowed: a preset "
                          f"({', '.join(PRESETS)}) or a file under "
                          f"{' or '.join(repr(str(r)) for r in roots)}")

    design = entry.design if entry.design in PRESETS else inside(entry.design, "design")
    policy = None if entry.policy is None else inside(entry.policy, "policy")
    return PoolEntry(design, policy)


def design_json(parameters: dict[str, Any], name: str) -> dict[str, Any]:
    """A design document from a parameter mapping."""
    return HandDesign.from_parameters(parameters, name=name).to_json()


def current_metric_version() -> str:
    """The metric a run started now scores its designs under (the default task's)."""
    from studio.task.definition import TaskConfig

    return TaskConfig().metric_version


def check_metric_version(store: RunStore) -> None:
    """Refuse to continue a run scored under another metric version: its scores and new ones
    are not comparable, so they must never be ranked together."""
    stored, current = store.meta("metric_version"), current_metric_version()
    if stored != current:
        raise SearchError(f"run {str(store.run_dir)!r} was scored under metric "
                          f"{stored or 'grasp-v1 (before versions were recorded)'}; this "
                          f"studio scores {current}; its scores cannot be continued or ranked "
                          f"with new ones: start a new run")


def create_run(run_dir: str | Path, config: SearchConfig) -> RunStore:
    """A new run folder: the store with its config and one seed design per pool entry.

    Every entry is checked before anything is written: its design resolves, its policy file
    exists and is a readable policy checkpoint. The experts are copied (atomically) into
    `DIR/policies/seeds/`, so the run does not depend on files outside its folder; a preset
    whose shipped expert predates the current metric gets an untrained residual there (its
    script exactly, `entry_policy`).
    """
    from studio.atomic import replace_folder
    from studio.policies.checkpoint import load_checkpoint

    folder = Path(run_dir)
    seeds: list[tuple[int, HandDesign, Path | None]] = []
    for k, entry in enumerate(config.initial_pool):
        try:
            design = resolve_design(entry.design)
        except StudioError as exc:
            raise SearchError(f"initial pool entry {entry.design!r}: {exc}") from None
        policy = entry_policy(entry)
        if policy is None:  # a stale shipped expert: the design's script seeds it
            seeds.append((k, design, None))
            continue
        try:
            load_checkpoint(policy)
        except StudioError as exc:
            raise SearchError(f"initial pool entry {entry.design!r}: {exc}; it was not "
                              f"loaded") from None
        except Exception as exc:  # noqa: BLE001  # torch raises anything on a non-checkpoint
            raise SearchError(f"initial pool entry {entry.design!r}: {str(policy)!r} is not a "
                              f"policy checkpoint ({type(exc).__name__}); it was not "
                              f"loaded") from None
        seeds.append((k, design, policy))
    if not folder.exists() or (folder.is_dir() and not any(folder.iterdir())):
        # A new run folder appears whole (store, config, seed policies) or not at all.
        with replace_folder(folder) as tmp:
            _populate(tmp, config, seeds).close()
        return RunStore.open(folder)
    return _populate(folder, config, seeds)


def _where(policy: Path) -> str:
    """How the run's log names a seed's policy: a shipped expert by its place in the package
    (a run folder, and a demo packed from it, then names no machine's paths), else its path."""
    from studio.policies.experts import POLICY_DIR

    try:
        rel = policy.resolve().relative_to(POLICY_DIR.resolve())
    except ValueError:
        return str(policy)
    return f"the shipped expert studio/policies/experts/{rel.as_posix()}"


def _populate(folder: Path, config: SearchConfig, seeds: list[Any]) -> RunStore:
    """Write the store, config.json and seed policies of a run into `folder`; on failure
    remove what was written (a run is not left half-made)."""
    from studio.atomic import copy_file_atomic, write_bytes_atomic

    existed = (folder / STORE_FILE).exists()
    try:
        store = RunStore.create(folder, config.to_json())
        store.set_meta(metric_version=current_metric_version())
    except BaseException:
        if not existed:
            _remove_new_run(folder, [])
        raise
    written: list[Path] = []
    try:
        written.append(write_bytes_atomic(folder / "config.json",
                                          (json.dumps(config.to_json(), indent=2) + "\n")
                                          .encode()))
        for k, design, policy in seeds:
            rel = Path("policies") / "seeds" / f"{k:02d}_{_safe(design.name)}.pt"
            if policy is None:
                from studio.learn.trainer import untrained_residual

                written.append(untrained_residual(design, folder / rel, seed=config.seed))
                source = "its script (the shipped expert predates the metric)"
            else:
                written.append(copy_file_atomic(policy, folder / rel))
                source = _where(Path(policy))
            store.add_design({
                "key": f"seed:{k}", "kind": "seed", "name": design.name, "stone": 0,
                "lineage": [], "vector": design.normalized().tolist(),
                "parameters": design.parameters(), "policy": str(rel),
                "policy_sha256": sha256_file(folder / rel), "status": "seed", "in_pool": True,
                "env_steps": 0, "fine_tuned": False,
            }, event=f"seed {design.name} from {source}")
    except BaseException:
        # A run that could not be created whole (a full disk) is not left half-made.
        store.close()
        _remove_new_run(folder, written)
        raise
    return store


def _remove_new_run(folder: Path, written: list[Path]) -> None:
    for name in (STORE_FILE, f"{STORE_FILE}-wal", f"{STORE_FILE}-shm",
                 f"{STORE_FILE}-journal"):
        (folder / name).unlink(missing_ok=True)
    for path in written:
        path.unlink(missing_ok=True)
    for empty in (folder / "policies" / "seeds", folder / "policies"):
        try:
            empty.rmdir()
        except OSError:
            pass


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in name)[:40] or "design"
