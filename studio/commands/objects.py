"""`studio objects`: the 18 benchmark object instances with size, volume, density, mass and
friction, and the command that writes each one's printable mesh."""

from __future__ import annotations

import argparse
from typing import Any

from studio.commands.json_output import print_json

__all__ = ["add_parser", "instances_doc", "run"]


def add_parser(sub: argparse._SubParsersAction, help_text: str) -> None:
    p = sub.add_parser("objects", help=help_text, description=help_text)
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


def run(args: argparse.Namespace) -> int:
    doc = instances_doc()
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
    return 0
