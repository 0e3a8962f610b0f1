"""The parts' PrusaSlicer profiles, and slicing the parts with PrusaSlicer's command line.

The profiles (`print_profiles/*.ini`, package data) are the settings docs/printing.md gives:
one printer file, one file per material, one per part type, and `wedge.ini` (supports) for
fingers with the wedge tip. PrusaSlicer merges the files it is given with `--load` in order,
a later one winning. PrusaSlicer is optional: without it the print report has no print times.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import shutil
import subprocess
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import cast

from manifold3d import Manifold

from studio.design import FINGERS, Fingertip
from studio.errors import ExportError
from studio.geometry.mesh import to_trimesh
from studio.geometry.parts import PART_MATERIAL

__all__ = [
    "PART_PROFILE",
    "PROFILE_DIR",
    "SliceResult",
    "filament_length_m",
    "find_prusa_slicer",
    "parse_duration",
    "parse_gcode_summary",
    "profile",
    "profile_files",
    "slice_command",
    "slice_parts",
    "slice_stl",
]

PROFILE_DIR = Path(__file__).parent / "print_profiles"
"""Folder of the shipped PrusaSlicer profiles (`.ini`)."""
PART_PROFILE: dict[str, str] = {"palm": "palm", **{f: "finger" for f in FINGERS},
                                "housing": "housing"}
"""Part name -> part-type profile (`print_profiles/<type>.ini`)."""
SLICE_TIMEOUT_S = 600.0
"""Longest a single part may take to slice [s]."""

_DURATION = re.compile(r"(\d+)([dhms])")
_UNIT_S = {"d": 86400, "h": 3600, "m": 60, "s": 1}


@dataclass(frozen=True)
class SliceResult:
    """What PrusaSlicer's G-code says about one part."""

    print_time_s: float
    """Estimated print time, normal mode (the G-code's `estimated printing time`) [s]."""
    filament_m: float
    """Filament the G-code extrudes: perimeters, the profile's infill, skirt [m]."""
    filament_g: float
    """The same as a mass at the profile's `filament_density` [g]."""
    slicer: str
    """The slicer and version that wrote the G-code (its first line)."""


def profile_files(part: str, fingertip: Fingertip | None = None) -> tuple[Path, ...]:
    """The profiles of `part`, in the order PrusaSlicer loads them: printer, material, part
    type, and `wedge.ini` for a finger with the wedge tip (its sloped back needs supports)."""
    if part not in PART_PROFILE:
        raise ExportError(f"no print profile for part {part!r}; parts: {', '.join(PART_PROFILE)}")
    names = ["printer", PART_MATERIAL[part], PART_PROFILE[part]]
    if part in FINGERS and fingertip == "wedge":
        names.append("wedge")
    return tuple(PROFILE_DIR / f"{n}.ini" for n in names)


def _read_ini(path: Path) -> dict[str, str]:
    out: dict[str, str] = {}
    for line in path.read_text().splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            key, sep, value = line.partition("=")
            if not sep:
                raise ExportError(f"{path}: line {line!r} is not 'key = value'")
            out[key.strip()] = value.strip()
    return out


def profile(part: str, fingertip: Fingertip | None = None) -> dict[str, str]:
    """The settings `part` slices with: its profiles merged, a later file winning."""
    merged: dict[str, str] = {}
    for path in profile_files(part, fingertip):
        merged.update(_read_ini(path))
    return merged


def filament_length_m(volume_mm3: float, diameter_mm: float) -> float:
    """Length of filament of `diameter_mm` that holds `volume_mm3` [m]."""
    return volume_mm3 / (math.pi * (0.5 * diameter_mm) ** 2) / 1000.0


def find_prusa_slicer() -> str | None:
    """The PrusaSlicer executable: `$PRUSA_SLICER` if set, else `prusa-slicer` (Debian) or
    `PrusaSlicer` on the PATH; None when there is none."""
    named = os.environ.get("PRUSA_SLICER")
    if named:
        found = shutil.which(named)
        if found is None:
            raise ExportError(f"PRUSA_SLICER={named!r} is not an executable file")
        return found
    return shutil.which("prusa-slicer") or shutil.which("PrusaSlicer")


def parse_duration(text: str) -> float:
    """PrusaSlicer's `1d 2h 3m 4s` (any of the fields) as seconds."""
    fields = _DURATION.findall(text)
    if not fields or _DURATION.sub("", text).strip():
        raise ExportError(f"print time {text!r} is not PrusaSlicer's '1d 2h 3m 4s' form")
    return float(sum(int(n) * _UNIT_S[u] for n, u in fields))


def parse_gcode_summary(gcode: str) -> SliceResult:
    """Print time and filament from the comments PrusaSlicer writes into its G-code."""
    found: dict[str, str] = {}
    for line in gcode.splitlines():
        if line.startswith("; ") and " = " in line:
            key, _, value = line[2:].partition(" = ")
            found.setdefault(key.strip(), value.strip())
    need = ("estimated printing time (normal mode)", "filament used [mm]", "filament used [g]")
    missing = [k for k in need if k not in found]
    if missing:
        raise ExportError(f"the G-code has no {', '.join(repr(k) for k in missing)} comment; "
                          "is it PrusaSlicer's?")
    first = gcode.split("\n", 1)[0]
    slicer = first.removeprefix("; generated by ").split(" on ")[0].strip()
    return SliceResult(
        print_time_s=parse_duration(found[need[0]]),
        filament_m=round(float(found[need[1]].split(",")[0]) / 1000.0, 3),
        filament_g=round(float(found[need[2]].split(",")[0]), 2),
        slicer=slicer,
    )


def slice_command(exe: str, part: str, stl: Path, gcode: Path,
                  fingertip: Fingertip | None = None) -> list[str]:
    """The PrusaSlicer command line that slices `stl` (part `part`) into `gcode`."""
    cmd = [exe, "--loglevel", "1", "--export-gcode"]
    for path in profile_files(part, fingertip):
        cmd += ["--load", str(path)]
    return [*cmd, "--output", str(gcode), str(stl)]


def slice_stl(exe: str, part: str, stl: Path, gcode: Path,
              fingertip: Fingertip | None = None) -> SliceResult:
    """Slice one part's STL with its profiles; the G-code is left at `gcode`."""
    try:
        run = subprocess.run(slice_command(exe, part, stl, gcode, fingertip), capture_output=True,
                             text=True, timeout=SLICE_TIMEOUT_S, check=False)
    except subprocess.TimeoutExpired:
        raise ExportError(f"PrusaSlicer took over {SLICE_TIMEOUT_S:.0f} s on {part}; "
                          "--no-slice skips slicing") from None
    except OSError as exc:
        raise ExportError(f"PrusaSlicer ({exe}) did not start: {exc}") from None
    if run.returncode != 0 or not gcode.is_file():
        lines = [ln for ln in (run.stderr + run.stdout).splitlines() if ln.strip()]
        last = lines[-1].strip() if lines else f"exit status {run.returncode}"
        raise ExportError(f"PrusaSlicer could not slice {part}: {last}; --no-slice skips slicing")
    return parse_gcode_summary(gcode.read_text(errors="replace"))


def slice_parts(parts: dict[str, Manifold], exe: str, fingertip: Fingertip | None = None
                ) -> dict[str, SliceResult]:
    """Slice every part (print orientation) of a design with `fingertip` with its profiles,
    two at a time.

    Identical meshes with the same profiles (the four fingers) are sliced once.
    """
    with tempfile.TemporaryDirectory(prefix="studio-slice-") as tmp:
        jobs: dict[str, tuple[str, Path]] = {}  # mesh+profile key -> (part, stl)
        key_of: dict[str, str] = {}
        for name, solid in parts.items():
            data = cast(bytes, to_trimesh(solid).export(file_type="stl"))
            key = f"{PART_PROFILE[name]}:{hashlib.sha256(data).hexdigest()}"
            key_of[name] = key
            if key not in jobs:
                stl = Path(tmp) / f"{name}.stl"
                stl.write_bytes(data)
                jobs[key] = (name, stl)
        with ThreadPoolExecutor(max_workers=2, thread_name_prefix="slice") as pool:
            futures = {key: pool.submit(slice_stl, exe, part, stl, stl.with_suffix(".gcode"),
                                        fingertip)
                       for key, (part, stl) in jobs.items()}
            done = {key: f.result() for key, f in futures.items()}
    return {name: done[key_of[name]] for name in parts}
