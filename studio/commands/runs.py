"""`studio runs list|show|top|export|stop`: read search runs from their stores (no torch
needed), and stop a running one."""

from __future__ import annotations

import argparse
import datetime
import sys
from pathlib import Path
from typing import Any

from studio.commands.json_output import print_json
from studio.errors import SearchError
from studio.text import cut

__all__ = ["add_parser", "run", "top_json"]

FORMATS = ("stl", "3mf", "mjcf")


def add_parser(sub: argparse._SubParsersAction, help_text: str) -> None:
    p = sub.add_parser("runs", help=help_text, description=help_text)
    verbs = p.add_subparsers(dest="verb", metavar="VERB")
    verbs.required = True
    v = verbs.add_parser("list", help="the runs in a folder (or the run it is)")
    v.add_argument("dir", help="a run folder, or a folder of run folders")
    v.add_argument("--json", action="store_true", help="print JSON")
    v = verbs.add_parser("show", help="status, counts and the best design of a run")
    v.add_argument("dir", help="the run folder")
    v.add_argument("--json", action="store_true", help="print JSON")
    v = verbs.add_parser("top", help="the best designs of a run, best first")
    v.add_argument("dir", help="the run folder")
    v.add_argument("-k", type=int, default=10, help="how many (default 10)")
    v.add_argument("--pool", action="store_true", help="only designs in the elite pool")
    v.add_argument("--json", action="store_true", help="print JSON")
    v = verbs.add_parser("export", help="export the best pool designs as parts or MJCF")
    v.add_argument("dir", help="the run folder")
    v.add_argument("--top", type=int, default=3, help="how many elites (default 3)")
    v.add_argument("--format", choices=FORMATS, default="stl", help="stl, 3mf or mjcf")
    v.add_argument("--out", required=True, help="folder to write into")
    v = verbs.add_parser("stop", help="stop a running run at its next stone boundary (SIGTERM)")
    v.add_argument("dir", help="the run folder")
    v.add_argument("--wait", type=float, default=120.0,
                   help="seconds to wait for it to end (default 120)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from studio.commands.paths import path_arg
    from studio.search.store import damaged_store_errors

    args.dir = path_arg(args.dir, "DIR")
    if getattr(args, "out", None) is not None:
        args.out = path_arg(args.out, "--out")

    with damaged_store_errors(args.dir):
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    from studio.search.store import RunStore

    if args.verb == "stop":
        from studio.search.runner import stop_run

        if not stop_run(args.dir, wait_s=args.wait):
            raise SearchError(f"run {str(args.dir)!r} is not running; nothing to stop")
        with RunStore.open(args.dir) as store:
            status = store.summary()["status"]
        print(f"run {args.dir}: {status}")
        return 0

    if args.verb == "list":
        rows = [_list_row(d) for d in _run_dirs(args.dir)]
        if args.json:
            print_json(args, rows)
        elif not rows:
            print(f"No runs yet in {args.dir.resolve()}")
        for r in [] if args.json else rows:
            if r["status"] == "unreadable":
                print(f"{r['run_dir']}  unreadable: {cut(r['reason'], 300)}")
                continue
            print(f"{r['run_dir']}  {r['status']:<8}  candidates {r['candidates_done']}/"
                  f"{r['N']}  evaluated {r['designs_evaluated']}  pool {r['pool_size']}  "
                  f"best {_m(r['best_auc'])}  updated {_when(r['updated_at'])}")
        return 0
    if getattr(args, "k", 1) < 1 or getattr(args, "top", 1) < 1:
        raise SearchError("-k / --top must be >= 1")
    with RunStore.open(args.dir) as store:
        if args.verb == "show":
            summary = store.summary()
            if args.json:
                print_json(args, summary)
            else:
                _print_show(summary, store.events().tail(8))
        elif args.verb == "top":
            rows = top_json(store, args.k, args.pool)
            if args.json:
                print_json(args, rows)
            for rank, r in enumerate([] if args.json else rows, start=1):
                if r["candidate_id"] is None:
                    where = "seed design of the run"
                else:
                    where = f"candidate {r['candidate_id']} stone {r['stones']}"
                    if r["source_id"] is not None:
                        where += f", from design {r['source_id']}"
                pool = "pool" if r["in_pool"] else "    "
                print(f"rank {rank:<3} · design {r['id']:<5} {_score_text(r)}  {pool}"
                      f"  {where}")
        else:
            _export(store, args.top, args.format, args.out)
    return 0


def top_json(store: Any, k: int, pool_only: bool = False) -> list[dict[str, Any]]:
    """The document `studio runs top --json` prints: best first by `score` (the confirmed M
    where there is one, else the screened `auc`), with `score_se` and `confirmed`, and the
    validated M on held-out episodes where the finished run validated it."""
    out = []
    for r in store.top(k, pool_only).to_dict("records"):
        out.append({"id": int(r["id"]), "score": float(r["score"]),
                    "score_se": _float(r["score_se"]), "confirmed": bool(r["confirmed"]),
                    "confirmed_goals": _int(r["confirmed_goals"]),
                    "validated_auc": _float(r["validated_auc"]),
                    "validated_auc_se": _float(r["validated_auc_se"]),
                    "validated_seed": _int(r["validated_seed"]), "auc": float(r["auc"]),
                    "auc_se": _float(r["auc_se"]), "parameters": r["parameters"],
                    "source_id": _int(r["source_id"]), "stones": int(r["stone"]),
                    "in_pool": bool(r["in_pool"]), "candidate_id": _int(r["candidate_id"]),
                    "lineage": r["lineage"], "per_object": r["per_object"],
                    "policy": r["policy"]})
    return out


def _run_dirs(folder: Path) -> list[Path]:
    from studio.search.store import STORE_FILE

    if (folder / STORE_FILE).is_file():
        return [folder]
    if not folder.is_dir():
        raise SearchError(f"{str(folder)!r} is not a folder")
    return sorted(p.parent for p in folder.glob(f"*/{STORE_FILE}"))


def _list_row(folder: Path) -> dict[str, Any]:
    """One run's row; a store that cannot be read is listed as `unreadable` with the reason."""
    from studio.errors import StudioError
    from studio.search.store import RunStore, damaged_store_errors

    try:
        with damaged_store_errors(folder), RunStore.open(folder) as store:
            s = store.summary()
    except StudioError as exc:
        return {"run_dir": str(folder), "status": "unreadable", "reason": str(exc),
                "candidates_done": None, "N": None, "designs_evaluated": None,
                "pool_size": None, "best_auc": None, "updated_at": None}
    c = s["candidates"]
    return {"run_dir": s["run_dir"], "status": s["status"], "reason": s["reason"],
            "candidates_done": c["done"] + c["abandoned"] + c["failed"] + c["infeasible"],
            "N": c["total"],
            "designs_evaluated": s["designs_evaluated"], "pool_size": s["pool_size"],
            "best_auc": None if s["best"] is None else s["best"]["score"],
            "updated_at": s["updated_at"]}


def _print_show(s: dict[str, Any], events: Any) -> None:
    c = s["candidates"]
    print(f"run {s['run_dir']}: {s['status']}" + (f" ({cut(s['reason'], 300)})" if s["reason"]
                                                   else ""))
    wall, active = s["config"].get("wall_s"), s.get("active_s")
    of = (f"{c['sampled']} sampled (wall budget {float(wall) / 60:g} min, "
          f"{'-' if active is None else f'{float(active) / 60:.1f} min'} worked)"
          if wall is not None else f"{c['sampled']}/{c['total']} sampled")
    print(f"  candidates {of}: done {c['done']}, abandoned "
          f"{c['abandoned']}, failed {c['failed']}, infeasible {c['infeasible']}, "
          f"running {c['running']}")
    print(f"  designs evaluated {s['designs_evaluated']}, pool {s['pool_size']}, confirmed "
          f"{s['designs_confirmed']}, validated {s['designs_validated']}")
    if s["best"] is not None:
        b = s["best"]
        print(f"  best: design {cut(str(b['name']))} (#{b['id']}) {_score_text(b)}"
              + ("" if b["candidate_id"] is None else
                 f" (candidate {b['candidate_id']} stone {b['stone']})")
              + _validated_text(b))
    print("  seeds: " + ", ".join(f"#{x['id']} {cut(str(x['name']))} M {_m(x['score'])}"
                                  + (" confirmed" if x["confirmed"] else "")
                                  + _validated_text(x) for x in s["seeds"]))
    for e in events.itertuples():
        print(f"  {_when(e.time)}  {cut(str(e.message), 300)}")


def _export(store: Any, k: int, fmt: str, out: Path) -> None:
    from studio.atomic import replace_folder
    from studio.design import HandDesign, save_design

    rows = store.top(k, pool_only=True).to_dict("records")
    if not rows:
        raise SearchError(f"run {str(store.run_dir)!r} has no scored design in its pool yet")
    for rank, r in enumerate(rows, start=1):
        design = HandDesign.from_parameters(r["parameters"], name=f"run-design-{r['id']}")
        folder = out / f"rank{rank:02d}_design{r['id']}"
        with replace_folder(folder, lambda e: e.name in _EXPORT_NAMES) as tmp:
            written = [save_design(design, tmp / "design.json")]
            if fmt == "mjcf":
                from studio.model.mjcf import write_mjcf_files

                written += list(write_mjcf_files(design, tmp))
            else:
                from studio.geometry.export import export_parts
                from studio.geometry.parts import build_parts, print_orientation

                parts = build_parts(design)
                printable = {n: print_orientation(n, s, design) for n, s in parts.items()}
                target = tmp / ("hand.3mf" if fmt == "3mf" else "parts")
                written += export_parts(parts, printable, fmt, target)  # type: ignore[arg-type]
        # Each design's folder appears whole (or replaces the previous export's) at once.
        for path in written:
            print(f"wrote {folder / path.relative_to(tmp)}", file=sys.stderr)


# What a design folder of `runs export` holds (a previous export of it may be replaced).
_EXPORT_NAMES = frozenset({"design.json", "parts", "hand.3mf", "hand.xml", "scene.xml"})


def _score_text(r: dict[str, Any]) -> str:
    """`M 31.20 +- 1.10 % confirmed` (or `screened`; no +- where the SE is unknown)."""
    se = "" if r["score_se"] is None else f" +- {r['score_se']:4.2f}"
    return f"M {r['score']:6.2f}{se} % {'confirmed' if r['confirmed'] else 'screened '}"


def _validated_text(r: dict[str, Any]) -> str:
    """`; validated 84.34 +- 1.28 %` (empty when not validated)."""
    if r.get("validated_auc") is None:
        return ""
    se = "" if r["validated_auc_se"] is None else f" +- {r['validated_auc_se']:.2f}"
    return f"; validated {r['validated_auc']:.2f}{se} %"


def _float(v: Any) -> float | None:
    import pandas as pd

    return None if v is None or pd.isna(v) else float(v)


def _int(v: Any) -> int | None:
    import pandas as pd

    return None if v is None or pd.isna(v) else int(v)


def _m(auc: float | None) -> str:
    return "-" if auc is None else f"{auc:.2f} %"


def _when(t: float | None) -> str:
    if t is None:
        return "-"
    return datetime.datetime.fromtimestamp(t).strftime("%Y-%m-%d %H:%M:%S")
