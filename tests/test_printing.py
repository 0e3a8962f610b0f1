"""The printing guide (docs/printing.md): its profiles, the print report's filament and print
time, and the exported parts sliced by PrusaSlicer (those tests skip where it is missing)."""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from conftest import ROOT

from studio.cli import main
from studio.design import FINGERS, PRESETS, SEARCH_NAMES, HandDesign, bounds
from studio.errors import ExportError
from studio.geometry.parts import MATERIALS, PART_MATERIAL, PART_NAMES, print_parts
from studio.geometry.report import report
from studio.geometry.slicing import (
    PROFILE_DIR,
    filament_length_m,
    find_prusa_slicer,
    parse_duration,
    parse_gcode_summary,
    profile,
    profile_files,
    slice_command,
)

PRUSA = shutil.which("prusa-slicer")
needs_prusa = pytest.mark.skipif(PRUSA is None, reason="PrusaSlicer (prusa-slicer) is not installed")
GUIDE = ROOT / "docs" / "printing.md"
GCODE_KEYS = ("start_gcode", "end_gcode", "layer_gcode")  # printer-specific, named in the guide
V5_FINGER = 31.30  # v5 finger volume [cm^3] (studio export --design v5 --report)


def _ini(name: str) -> dict[str, str]:
    out = {}
    for line in (PROFILE_DIR / f"{name}.ini").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            key, _, value = line.partition("=")
            out[key.strip()] = value.strip()
    return out


def _guide_rows() -> list[list[str]]:
    """Table rows of the guide whose first cell is a PrusaSlicer key: [key, value, ...]."""
    rows = []
    for line in GUIDE.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and (m := re.fullmatch(r"`([a-z_0-9]+)`", cells[0])):
            rows.append([m.group(1), *cells[2:]])  # cells[1] says what the key is
    return rows


# ---- the profiles -----------------------------------------------------------------------------
def test_every_part_has_its_profiles_and_the_materials_agree_with_the_cad():
    for part in PART_NAMES:
        files = profile_files(part)
        assert [f.name for f in files] == [
            "printer.ini", f"{PART_MATERIAL[part]}.ini",
            f"{'finger' if part in FINGERS else part}.ini"]
        assert all(f.is_file() for f in files)
        settings = profile(part)
        assert settings["filament_diameter"] == "1.75"
        assert float(settings["filament_density"]) == MATERIALS[PART_MATERIAL[part]].density
        assert settings["nozzle_diameter"] == "0.4"
    assert profile("palm")["filament_type"] == "FLEX" and profile("housing")["filament_type"] == "PLA"
    # Only a wedge-tipped finger adds supports, on top of finger.ini.
    assert profile_files("index", "wedge")[-1].name == "wedge.ini"
    assert profile("index", "wedge")["support_material"] == "1"
    assert profile("index", "flat")["support_material"] == "0"
    assert profile_files("palm", "wedge") == profile_files("palm")
    with pytest.raises(ExportError, match="no print profile for part 'pinky'; parts: palm, "):
        profile_files("pinky")


def test_the_guide_quotes_every_setting_of_the_profiles():
    """The guide's tables are the profiles: each value equals the file's, none is left out."""
    per_part = {"finger": profile("index"), "palm": profile("palm"), "housing": profile("housing")}
    single = {**_ini("printer"), **_ini("wedge")}
    assert not set(_ini("printer")) & set(_ini("wedge"))
    quoted: set[str] = set()
    wrong = []
    for key, *values in _guide_rows():
        quoted.add(key)
        if len(values) == 3:
            want = [per_part[p][key] for p in ("finger", "palm", "housing")]
        else:
            want = [single[key]]
        if values != want:
            wrong.append(f"{key}: guide {values}, profiles {want}")
    assert not wrong, "\n".join(wrong)
    keys = set()
    for name in ("ninjaflex_edge", "pla", "finger", "palm", "housing", "printer", "wedge"):
        keys |= set(_ini(name))
    missing = sorted(keys - quoted - set(GCODE_KEYS))
    assert not missing, f"docs/printing.md does not quote: {missing}"
    text = GUIDE.read_text()
    assert all(f"`{k}`" in text for k in GCODE_KEYS)


def _corner(high: bool) -> HandDesign:
    """Every searched parameter at its upper (or lower) bound."""
    values = bounds()[1 if high else 0]
    return HandDesign(**dict(zip(SEARCH_NAMES, map(float, values))), name="corner")


@pytest.mark.parametrize("design", [*PRESETS.values(), _corner(True), _corner(False)],
                         ids=[*PRESETS, "high", "low"])
def test_every_part_fits_the_printer_of_the_profile(design):
    printer = _ini("printer")
    corners = [tuple(map(float, c.split("x"))) for c in printer["bed_shape"].split(",")]
    bed_x, bed_y = max(c[0] for c in corners), max(c[1] for c in corners)
    for name, solid in print_parts(design).items():
        x0, y0, z0, x1, y1, z1 = solid.bounding_box()
        assert z0 == pytest.approx(0.0, abs=1e-6), name
        assert x1 - x0 < bed_x and y1 - y0 < bed_y, (name, x1 - x0, y1 - y0)
        assert z1 - z0 < float(printer["max_print_height"]), name


# ---- filament and print time ------------------------------------------------------------------
def test_filament_length_worked_example():
    # 1 m of 1.75 mm filament holds pi * 0.875^2 * 1000 = 2405.28 mm^3.
    assert filament_length_m(math.pi * 0.875**2 * 1000.0, 1.75) == pytest.approx(1.0)
    # The v5 finger, 31.30 cm^3: 31300 / 2.40528 / 1000 = 13.01 m.
    assert filament_length_m(V5_FINGER * 1000.0, 1.75) == pytest.approx(13.013, abs=1e-3)


def test_parse_duration_and_the_gcode_summary():
    assert parse_duration("8h 42m 33s") == 8 * 3600 + 42 * 60 + 33
    assert parse_duration("1d 0h 5m 0s") == 86400 + 300
    assert parse_duration("45s") == 45
    with pytest.raises(ExportError, match=r"print time '8 hours' is not PrusaSlicer's '1d 2h 3m 4s' form"):
        parse_duration("8 hours")
    gcode = textwrap.dedent("""\
        ; generated by PrusaSlicer 2.5.0 on 2026-12-16 at 06:37:59 UTC
        G1 X1 Y1 E0.1
        ; filament used [mm] = 13807.11
        ; filament used [cm3] = 33.21
        ; filament used [g] = 39.52
        ; estimated printing time (normal mode) = 5h 12m 19s
        ; estimated printing time (silent mode) = 5h 14m 24s
        """)
    got = parse_gcode_summary(gcode)
    assert got.print_time_s == 5 * 3600 + 12 * 60 + 19
    assert got.filament_m == pytest.approx(13.807) and got.filament_g == pytest.approx(39.52)
    assert got.slicer == "PrusaSlicer 2.5.0"
    with pytest.raises(ExportError, match=r"the G-code has no 'estimated printing time \(normal "
                                          r"mode\)' comment; is it PrusaSlicer's\?"):
        parse_gcode_summary("\n".join(gcode.splitlines()[:5]))


def test_report_without_prusa_slicer(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("PRUSA_SLICER", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))  # no prusa-slicer on it
    assert find_prusa_slicer() is None
    assert main(["export", "--design", "v5", "--report", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["slicer"] is None and doc["print_time_total_s"] is None
    for p in doc["parts"]:
        assert p["print_time_s"] is None and p["filament_sliced_m"] is None
        assert p["filament_solid_m"] == pytest.approx(
            filament_length_m(p["volume_cm3"] * 1000.0, 1.75), abs=0.01)
    index = next(p for p in doc["parts"] if p["name"] == "index")
    assert index["filament_solid_m"] == pytest.approx(13.01, abs=0.01)
    flex = doc["filament_by_material"]["NinjaFlex Edge 83A"]
    assert flex["sliced_m"] is None
    assert flex["solid_m"] == pytest.approx(sum(p["filament_solid_m"] for p in doc["parts"]
                                                if p["name"] != "housing"), abs=0.02)
    assert main(["export", "--design", "v5", "--report"]) == 0
    text = capsys.readouterr().out
    assert "solid m" in text and "print time: not sliced (PrusaSlicer not found, or --no-slice)" in text


_FAKE = '''#!{python}
"""A stand-in for prusa-slicer: logs its arguments, writes PrusaSlicer's summary comments."""
import json, os, sys
args = sys.argv[1:]
with open(os.environ["FAKE_SLICER_LOG"], "a") as log:
    log.write(json.dumps(args) + "\\n")
if os.environ.get("FAKE_SLICER_FAIL"):
    print("[2026-12-16] [error] Error: no layers were detected", file=sys.stderr)
    sys.exit(1)
part = os.path.basename(args[-1])
minutes = {{"palm.stl": 500, "housing.stl": 540}}.get(part, 300)
with open(args[args.index("--output") + 1], "w") as out:
    out.write("; generated by PrusaSlicer 9.9.9+fake on 2026-12-16 at 06:37:59 UTC\\n")
    out.write("G1 X1 Y1 E0.1\\n; filament used [mm] = 12345.6\\n; filament used [g] = 35.1\\n")
    out.write(f"; estimated printing time (normal mode) = {{minutes // 60}}h {{minutes % 60}}m 0s\\n")
'''


@pytest.fixture
def fake_slicer(tmp_path, monkeypatch):
    exe = tmp_path / "fake-prusa-slicer"
    exe.write_text(_FAKE.format(python=sys.executable))
    exe.chmod(0o755)
    log = tmp_path / "calls.jsonl"
    monkeypatch.setenv("PRUSA_SLICER", str(exe))
    monkeypatch.setenv("FAKE_SLICER_LOG", str(log))
    return log


def test_report_with_a_slicer_slices_each_distinct_part_once(fake_slicer, capsys):
    assert main(["export", "--design", "v5", "--report", "--json"]) == 0
    out, err = capsys.readouterr()
    doc = json.loads(out)
    assert "slicing each part with" in err
    assert doc["slicer"] == "PrusaSlicer 9.9.9+fake"
    times = {p["name"]: p["print_time_s"] for p in doc["parts"]}
    assert times == {"palm": 30000, "index": 18000, "middle": 18000, "ring": 18000,
                     "thumb": 18000, "housing": 32400}
    assert doc["print_time_total_s"] == sum(times.values())
    assert all(p["filament_sliced_m"] == pytest.approx(12.346) for p in doc["parts"])
    assert doc["filament_by_material"]["PLA"]["sliced_m"] == pytest.approx(12.35, abs=0.01)
    # The four fingers are one mesh: palm, one finger and the housing are sliced.
    calls = [json.loads(line) for line in fake_slicer.read_text().splitlines()]
    assert sorted(Path(c[-1]).name for c in calls) == ["housing.stl", "index.stl", "palm.stl"]
    finger_call = next(c for c in calls if c[-1].endswith("index.stl"))
    loads = [finger_call[i + 1] for i, a in enumerate(finger_call) if a == "--load"]
    assert loads == [str(p) for p in profile_files("index")]
    assert finger_call[:3] == ["--loglevel", "1", "--export-gcode"]
    # Text: sliced filament and time columns, the total.
    assert main(["export", "--design", "v5", "--report"]) == 0
    text = capsys.readouterr().out
    assert "sliced m" in text and "print time 37h 20m in all" in text


def test_a_wedge_design_slices_its_fingers_with_supports(fake_slicer, capsys):
    assert main(["export", "--design", "v3", "--report", "--json"]) == 0
    json.loads(capsys.readouterr().out)
    calls = [json.loads(line) for line in fake_slicer.read_text().splitlines()]
    finger_call = next(c for c in calls if c[-1].endswith("index.stl"))
    assert str(PROFILE_DIR / "wedge.ini") in finger_call
    palm_call = next(c for c in calls if c[-1].endswith("palm.stl"))
    assert str(PROFILE_DIR / "wedge.ini") not in palm_call


def test_a_failing_slicer_is_one_clear_error(fake_slicer, monkeypatch, capsys):
    monkeypatch.setenv("FAKE_SLICER_FAIL", "1")
    assert main(["export", "--design", "v5", "--report", "--json"]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    line = err.strip().splitlines()[-1]
    assert re.fullmatch(r"studio export: error: PrusaSlicer could not slice (palm|index|housing): "
                        r"\[2026-12-16\] \[error\] Error: no layers were detected; --no-slice "
                        r"skips slicing", line), line
    # --no-slice leaves the slicer out.
    assert main(["export", "--design", "v5", "--report", "--json", "--no-slice"]) == 0
    assert json.loads(capsys.readouterr().out)["slicer"] is None


def test_prusa_slicer_named_by_the_environment_must_exist(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("PRUSA_SLICER", str(tmp_path / "nowhere"))
    assert main(["export", "--design", "v5", "--report"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"studio export: error: PRUSA_SLICER='{tmp_path / 'nowhere'}' is not an executable file"


def test_the_studio_report_shows_the_filament():
    from studio.ui.cad_view import report_markdown

    design = PRESETS["v5"]
    text = report_markdown(report(design, print_parts(design)))
    assert "| part | cm³ | g | filament m | bbox mm | ok |" in text
    assert "| index | 31.3 | 37.2 | 13.0 | 19×112×16 | ✔ |" in text
    assert "solid volume (100 % infill)" in text


# ---- PrusaSlicer itself (skipped where it is missing) ----------------------------------------
def _dumped_config(gcode: str) -> dict[str, str]:
    """The settings PrusaSlicer writes at the end of its G-code."""
    block = gcode.split("; prusaslicer_config = begin", 1)[1].split("; prusaslicer_config = end", maxsplit=1)[0]
    out = {}
    for line in block.splitlines():
        key, sep, value = line.removeprefix("; ").partition(" = ")
        if sep:
            out[key] = value
    return out


@needs_prusa
@pytest.mark.slow
def test_prusa_slicer_slices_every_exported_part_with_its_profile(tmp_path):
    """`studio export --out parts/`, then each STL through PrusaSlicer's CLI with the profiles
    of docs/printing.md: G-code for every part, sliced with exactly the profile's settings."""
    assert main(["export", "--design", "v5", "--out", str(tmp_path / "parts")]) == 0
    stls = sorted((tmp_path / "parts").glob("*.stl"))
    assert sorted(p.stem for p in stls) == sorted(PART_NAMES)
    for stl in stls:
        gcode = tmp_path / f"{stl.stem}.gcode"
        cmd = slice_command(PRUSA or "", stl.stem, stl, gcode)
        assert cmd[:4] == [PRUSA, "--loglevel", "1", "--export-gcode"]
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)
        assert run.returncode == 0, run.stderr[-2000:]
        text = gcode.read_text()
        assert text.count(";LAYER_CHANGE") > 50, stl.stem
        summary = parse_gcode_summary(text)
        assert summary.print_time_s > 600 and summary.filament_m > 1.0, (stl.stem, summary)
        assert summary.slicer.startswith("PrusaSlicer ")
        dumped = _dumped_config(text)
        differ = {k: (v, dumped.get(k)) for k, v in profile(stl.stem).items()
                  if k not in GCODE_KEYS and dumped.get(k) != v}
        assert not differ, (stl.stem, differ)
        assert ";TYPE:Support material" not in text, stl.stem  # v5 has no wedge tips
    # A wedge tip (v3) slices with supports under its sloped back.
    assert main(["export", "--design", "v3", "--out", str(tmp_path / "v3")]) == 0
    gcode = tmp_path / "v3_index.gcode"
    cmd = slice_command(PRUSA or "", "index", tmp_path / "v3" / "index.stl", gcode, "wedge")
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)
    assert run.returncode == 0, run.stderr[-2000:]
    text = gcode.read_text()
    assert ";TYPE:Support material" in text
    dumped = _dumped_config(text)
    assert {k: v for k, v in profile("index", "wedge").items()
            if k not in GCODE_KEYS and dumped.get(k) != v} == {}


@needs_prusa
@pytest.mark.slow
def test_the_report_gives_prusa_slicers_print_time_per_part(monkeypatch, capsys):
    monkeypatch.delenv("PRUSA_SLICER", raising=False)
    assert find_prusa_slicer() == PRUSA
    assert main(["export", "--design", "v5", "--report", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["slicer"].startswith("PrusaSlicer 2.")
    times = {p["name"]: p["print_time_s"] for p in doc["parts"]}
    assert all(t > 3600 for t in times.values()), times  # every part takes hours in TPU / PLA
    assert len({times[f] for f in FINGERS}) == 1
    assert doc["print_time_total_s"] == sum(times.values())
    for p in doc["parts"]:
        # Infill under 100 % uses less than the solid volume's filament; the solid fingers
        # more (the extrusion multiplier 1.05 and the skirt).
        if p["name"] in FINGERS:
            assert p["filament_solid_m"] < p["filament_sliced_m"] < 1.15 * p["filament_solid_m"]
        else:
            assert p["filament_sliced_m"] < p["filament_solid_m"]
