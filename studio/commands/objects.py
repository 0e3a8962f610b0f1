"""`studio objects`: the 18 benchmark object instances with size, volume, density, mass and
friction, and the command that writes each one's printable mesh; with `--design`, the grasp
the planner chose for that design on each instance and what its trial found."""

from __future__ import annotations

import argparse
from typing import Any

from studio.commands.json_output import print_json

__all__ = ["add_parser", "grasps_doc", "instances_doc", "run"]


def add_parser(sub: argparse._SubParsersAction, help_text: str) -> None:
    p = sub.add_parser("objects", help=help_text, description=help_text)
    p.add_argument("--design", default=None, metavar="DESIGN",
                   help="also list the grasps the planner chose for DESIGN (preset v3, v5, v6, "
                        "v7 or design JSON file) on each instance, with their trials "
                        "(5-7 s of planning on 2 cores per design and level)")
    p.add_argument("--level", choices=("grasp", "poses"), default="grasp",
                   help="with --design: the benchmark's grasps (grasp, default) or the "
                        "grasp of each goal pose (poses)")
    p.add_argument("--json", action="store_true", help="print machine-readable JSON")
    p.set_defaults(func=run)


def _export_command(name: str, scale: float) -> str:
    return f"studio export --object {name} --scale {scale:g} --out {name}_{scale:g}.stl"


def instances_doc() -> dict[str, Any]:
    """The document `studio objects --json` prints."""
    from studio.model.objects import INSTANCES, MATERIAL

    rows = []
    for inst in INSTANCES:
        rows.append({
            "name": inst.name,
            "key": inst.key,
            "scale": inst.scale,
            "size_mm": [round(2e3 * float(v), 2) for v in inst.extent],
            "volume_cm3": round(inst.volume * 1e6, 3),
            "mass_g": round(inst.mass * 1e3, 3),
            "density_g_cm3": round(inst.density * 1e-3, 4),
            "material": MATERIAL[inst.name],
            "friction": list(inst.friction),
            "export": _export_command(inst.name, inst.scale),
        })
    return {"instances": rows,
            "friction_fields": ["sliding [-]", "torsional [m]", "rolling [m]"],
            "export": "studio export --object NAME --scale S --out FILE.stl (or FILE.3mf)"}


def _trial(t: Any) -> dict[str, Any]:
    return {"grasp": t.label, "kind": t.kind, "lifted": bool(t.lifted), "thumb": bool(t.thumb),
            "stages_held": int(t.stages), "score": round(float(t.score), 4)}


def grasps_doc(design: Any, level: str = "grasp") -> dict[str, Any]:
    """The planner's grasps of `design` (a `HandDesign`) on every instance, as
    `studio objects --design` prints them. Level grasp: the kept grasps, best first (an
    episode runs the one whose hold is nearest its goal), and how many candidates were
    tried and lifted. Level poses: the grasp of each goal pose."""
    from studio.model.objects import INSTANCES
    from studio.policies.scripted import FORCE_SWEEP, choose_grasps, pose_grasps
    from studio.task.poses import POSES

    poses = level == "poses"
    choices = choose_grasps(design, candidates="poses" if poses else "grasp")
    rows = []
    for inst, choice in zip(INSTANCES, choices, strict=True):
        row: dict[str, Any] = {"instance": inst.key, "tried": len(choice.trials),
                               "lifted": sum(t.lifted for t in choice.trials)}
        if poses:
            picks = pose_grasps(inst, choice.trials)
            row["poses"] = {p: _trial(choice.trials[c])
                            for p, c in zip(POSES, picks, strict=True)}
        else:
            row["kept"] = [_trial(choice.trials[c]) for c in choice.kept]
        rows.append(row)
    return {"design": design.name, "level": level, "force_stages": len(FORCE_SWEEP),
            "instances": rows}


def _print_grasps(doc: dict[str, Any]) -> None:
    n = doc["force_stages"]

    def cell(t: dict[str, Any]) -> str:
        if not t["lifted"]:
            return f"{t['grasp']} (no lift)"
        return f"{t['grasp']} ({'thumb' if t['thumb'] else 'no thumb'}, {t['stages_held']}/{n})"

    print(f"\nplanner grasps of {doc['design']} at level {doc['level']} (in each trial: thumb on "
          f"the object or not, force stages held of {n}):")
    for r in doc["instances"]:
        head = f"{r['instance']:<13} {r['lifted']:>2}/{r['tried']:<2} lifted  "
        if doc["level"] == "poses":
            print(head + "; ".join(f"{p}: {cell(t)}" for p, t in r["poses"].items()))
        else:
            kept = r["kept"]
            more = f"  (+{len(kept) - 1} tied)" if len(kept) > 1 else ""
            print(head + cell(kept[0]) + more)


def run(args: argparse.Namespace) -> int:
    doc = instances_doc()
    if args.design is not None:
        from studio.design import resolve_design

        doc["grasps"] = grasps_doc(resolve_design(args.design), args.level)
    elif args.level != "grasp":
        from studio.errors import StudioError

        raise StudioError("--level applies to the planner's grasps: give --design too")
    if args.json:
        print_json(args, doc)
        return 0
    print(f"{'instance':<13} {'size [mm]':<20} {'volume [cm3]':>12} {'density [g/cm3]':>15} "
          f"{'mass [g]':>9} {'friction':>8}  material")
    for r in doc["instances"]:
        size = " x ".join(f"{v:g}" for v in r["size_mm"])
        print(f"{r['key']:<13} {size:<20} {r['volume_cm3']:>12.2f} {r['density_g_cm3']:>15.2f} "
              f"{r['mass_g']:>9.1f} {r['friction'][0]:>8g}  {r['material']}")
    print(f"printable mesh: {doc['export']}")
    print(f"  e.g. {doc['instances'][0]['export']}")
    if "grasps" in doc:
        _print_grasps(doc["grasps"])
    return 0
