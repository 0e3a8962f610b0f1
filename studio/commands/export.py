"""`studio export`: a design as printable STL / 3MF / GLB parts or MJCF; a benchmark object mesh."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from studio.commands.json_output import print_json
from studio.design import resolve_design
from studio.errors import ExportError
from studio.model.actuation import ACTUATIONS

FORMATS = ("stl", "3mf", "glb", "mjcf")


def add_parser(sub: argparse._SubParsersAction, help_text: str) -> None:
    p = sub.add_parser(
        "export", help=help_text, description=help_text,
        epilog="stl: --out X.stl gets the assembled hand, X.zip a zip of per-part STLs, any "
               "other path a folder with one STL per printable part. mjcf: --out is a folder "
               "that receives hand.xml and scene.xml.",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--design", help="preset (v3, v5, v6, v7) or design JSON file")
    src.add_argument("--object", help="benchmark object (barbell, board, cross3d, pen, ring, "
                                      "sphere) to export as a printable mesh")
    p.add_argument("--scale", type=float, default=1.0, help="object scale (0.75, 1, 1.25)")
    p.add_argument("--format", choices=FORMATS, default=None,
                   help="output format (default: from --out's suffix, else stl)")
    p.add_argument("--out", help="output file or folder")
    p.add_argument("--report", action="store_true",
                   help="print volume, mass, filament, bounding box, watertightness, crease "
                        "walls and, where PrusaSlicer is installed, each part's print time "
                        "sliced with its profile (docs/printing.md)")
    p.add_argument("--no-slice", action="store_true",
                   help="leave PrusaSlicer out of the report (no print times)")
    p.add_argument("--json", action="store_true",
                   help="print the print report as JSON (implies --report)")
    p.add_argument("--segments", type=int, default=32,
                   help="circular resolution, a multiple of 4 (default 32)")
    p.add_argument("--actuation", choices=ACTUATIONS, default="joint",
                   help="MJCF actuation: 16 joint servos or 12 tendon actuators")
    p.add_argument("--allow-overlap", action="store_true",
                   help="export a design whose fingers overlap each other (refused otherwise)")
    p.set_defaults(func=run)


def _format(args: argparse.Namespace) -> str:
    if args.format:
        return str(args.format)
    suffix = args.out.suffix.lower().lstrip(".") if args.out else ""
    return suffix if suffix in ("stl", "3mf", "glb") else "stl"


def run(args: argparse.Namespace) -> int:
    from studio.commands.paths import path_arg

    args.out = path_arg(args.out, "--out")
    args.report = args.report or args.json
    if args.object:
        if args.json:
            raise ExportError("--json prints a design's print report; --object writes an "
                              "object mesh only (drop --json)")
        if args.out is None:
            raise ExportError("--object needs --out FILE.stl or FILE.3mf")
        from studio.model.objects import export_object

        path = export_object(args.object, args.scale, args.out)
        print(f"wrote {path}", file=sys.stderr)
        return 0
    design = resolve_design(args.design)
    if args.out is None and not args.report:
        raise ExportError("nothing to do: give --out PATH and/or --report")
    fmt = _format(args)
    from studio.geometry.primitives import check_segments

    check_segments(args.segments)
    if not args.allow_overlap:
        from studio.geometry.interference import check_feasible

        check_feasible(design, hint="; --allow-overlap exports it anyway")
    written: list[Path] = []
    if args.out is not None and fmt == "mjcf":
        from studio.model.mjcf import write_mjcf

        written = list(write_mjcf(design, args.out, actuation=args.actuation))
    printable = None
    if args.report or (args.out is not None and fmt != "mjcf"):
        from studio.geometry.parts import build_parts, print_orientation

        parts = build_parts(design, args.segments)
        printable = {n: print_orientation(n, s, design) for n, s in parts.items()}
        if args.out is not None and fmt != "mjcf":
            from studio.geometry.export import export_parts

            written = export_parts(parts, printable, fmt, args.out)  # type: ignore[arg-type]
    for path in written:
        print(f"wrote {path}", file=sys.stderr)
    if args.report and printable is not None:
        from studio.geometry.report import report
        from studio.geometry.slicing import find_prusa_slicer

        slicer = None if args.no_slice else find_prusa_slicer()
        if slicer is not None:
            print(f"slicing each part with {slicer} (docs/printing.md) ...", file=sys.stderr)
        doc = report(design, printable, args.segments, slicer=slicer)
        if args.json:
            print_json(args, doc)
        else:
            _print_report(doc)
    return 0


def _duration(seconds: float | None) -> str:
    if seconds is None:
        return ""
    minutes = round(seconds / 60.0)
    return f"{minutes // 60}h {minutes % 60:02d}m"


def _print_report(doc: dict) -> None:
    sliced = doc["slicer"] is not None
    print(f"design {doc['design']}  (densities g/cm3: "
          + ", ".join(f"{k} {v}" for k, v in doc["densities_g_cm3"].items()) + ")")
    print(f"{'part':<9}{'volume cm3':>11}{'mass g':>8}  {'bbox mm':<22}{'watertight':>11}"
          f"{'crease mm':>10}{'solid m':>9}" + (f"{'sliced m':>10}{'time':>9}" if sliced else ""))
    for r in doc["parts"]:
        bbox = " x ".join(f"{v:.1f}" for v in r["bbox_mm"])
        crease = "" if r["thinnest_crease_mm"] is None else f"{r['thinnest_crease_mm']:.2f}"
        line = (f"{r['name']:<9}{r['volume_cm3']:>11.2f}{r['mass_g']:>8.1f}  {bbox:<22}"
                f"{str(r['watertight'] and r['winding_consistent']):>11}{crease:>10}"
                f"{r['filament_solid_m']:>9.2f}")
        if sliced:
            line += f"{r['filament_sliced_m']:>10.2f}{_duration(r['print_time_s']):>9}"
        print(line)
    walls = ", ".join(f"{k} {v:.2f}" for k, v in doc["crease_walls_mm"].items())
    print(f"total mass {doc['total_mass_g']:.1f} g; crease walls (mm): {walls}")
    filament = "; ".join(
        f"{m} {f['solid_m']:.1f} m solid" + ("" if f["sliced_m"] is None
                                             else f", {f['sliced_m']:.1f} m sliced")
        for m, f in doc["filament_by_material"].items())
    print(f"filament (1.75 mm): {filament}")
    if sliced:
        print(f"print time {_duration(doc['print_time_total_s'])} in all, one part at a time "
              f"({doc['slicer']}, the profiles of docs/printing.md)")
    else:
        print("print time: not sliced (PrusaSlicer not found, or --no-slice); solid m: the "
              "filament of the solid volume (100 % infill, no skirt or supports)")
    check = doc["interference"]
    print(("" if check["feasible"] else "INFEASIBLE: ") + check["message"])
