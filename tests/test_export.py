"""Exports reload watertight with the same volume; bad input writes nothing."""

from __future__ import annotations

import json
import zipfile

import pytest
import trimesh
from conftest import design_doc as _doc

from studio.design import PRESETS
from studio.geometry.parts import PART_NAMES, build_parts


@pytest.fixture(scope="module")
def v7_volumes():
    return {n: s.volume() for n, s in build_parts(PRESETS["v7"]).items()}


def test_stl_folder_one_file_per_part(cli, tmp_path, v7_volumes):
    out = tmp_path / "parts"
    r = cli("export", "--design", "v7", "--format", "stl", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == sorted(f"{n}.stl" for n in PART_NAMES)
    for name in PART_NAMES:
        mesh = trimesh.load(out / f"{name}.stl", file_type="stl")
        assert mesh.is_watertight, name
        assert mesh.volume == pytest.approx(v7_volumes[name], rel=0.005), name


def test_stl_assembled_and_zip(cli, tmp_path, v7_volumes):
    r = cli("export", "--design", "v7", "--out", str(tmp_path / "hand.stl"))
    assert r.returncode == 0, r.stderr
    hand = trimesh.load(tmp_path / "hand.stl", file_type="stl")
    assert hand.is_watertight
    # Parts touch but do not overlap in v7, so the union keeps (almost) the summed volume.
    assert hand.volume == pytest.approx(sum(v7_volumes.values()), rel=0.005)
    r = cli("export", "--design", "v7", "--out", str(tmp_path / "parts.zip"))
    assert r.returncode == 0, r.stderr
    with zipfile.ZipFile(tmp_path / "parts.zip") as zf:
        assert sorted(zf.namelist()) == sorted(f"{n}.stl" for n in PART_NAMES)


def test_3mf_reloads_watertight(cli, tmp_path, v7_volumes):
    out = tmp_path / "hand.3mf"
    r = cli("export", "--design", "v7", "--format", "3mf", "--out", str(out))
    assert r.returncode == 0, r.stderr
    scene = trimesh.load(out, file_type="3mf")
    meshes = list(scene.geometry.values())
    assert len(meshes) == len(PART_NAMES)
    got = sorted(m.volume for m in meshes)
    for mesh in meshes:
        assert mesh.is_watertight
    assert got == pytest.approx(sorted(v7_volumes.values()), rel=0.005)


def test_glb_scene(cli, tmp_path):
    out = tmp_path / "hand.glb"
    r = cli("export", "--design", "v5", "--format", "glb", "--out", str(out))
    assert r.returncode == 0, r.stderr
    scene = trimesh.load(out, file_type="glb")
    assert len(scene.geometry) == len(PART_NAMES)
    # metres: the assembled hand is ~0.1-0.2 m across
    assert 0.1 < max(scene.extents) < 0.3


def test_report_json(cli):
    # --no-slice: PrusaSlicer's print times are tests/test_printing.py's.
    r = cli("export", "--design", "v5", "--report", "--json", "--no-slice")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert [p["name"] for p in doc["parts"]] == list(PART_NAMES)
    palm = doc["parts"][0]
    assert palm["material"] == "NinjaFlex Edge 83A"
    assert palm["mass_g"] == pytest.approx(palm["volume_cm3"] * 1.19, abs=0.01)
    assert all(p["watertight"] and p["winding_consistent"] for p in doc["parts"])
    fingers = [p for p in doc["parts"] if p["name"] in ("index", "middle", "ring", "thumb")]
    assert all(p["thinnest_crease_mm"] == pytest.approx(3.2) for p in fingers)
    assert doc["crease_walls_mm"]["pip"] == pytest.approx(3.2)


def _write(tmp_path, text):
    path = tmp_path / "design.json"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "expect"),
    [
        (_doc(palm_width=120), "parameter 'palm_width' = 120 is out of range; allowed range [69, 99] mm"),
        (_doc(finger_width="19"), "parameter 'finger_width' = '19' is not a number; allowed range [14, 24] mm"),
        (_doc(bogus=1), "unknown parameter 'bogus'; allowed: palm_width"),
        ('{"schema_version": 1, "name": "t", "parameters": {"palm_width": NaN}}', "NaN is not allowed"),
        ('{"schema_version": 1, "name": "t", "parameters": {"palm_width": 80}}',
         "missing parameter 'palm_height'; allowed: [69, 99] mm"),
        ('{"schema_version": 1, "name": "t", "parameters": {', "malformed JSON"),
    ],
)
def test_bad_design_file_fails_cleanly(cli, tmp_path, text, expect):
    design = _write(tmp_path, text)
    out = tmp_path / "out"
    r = cli("export", "--design", str(design), "--format", "stl", "--out", str(out))
    assert r.returncode != 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert expect in lines[0]
    assert "Traceback" not in r.stderr
    assert not out.exists()


def test_bad_arguments_fail_cleanly(cli, tmp_path):
    r = cli("export", "--design", "v9", "--out", str(tmp_path / "x.stl"))
    assert r.returncode == 2 and "neither a preset nor a .json file; presets: v3, v5, v6, v7" in r.stderr
    r = cli("export", "--design", "v5", "--format", "3mf", "--out", str(tmp_path / "x.stl"))
    assert r.returncode == 2 and "must end in .3mf" in r.stderr
    r = cli("export", "--design", "v5", "--segments", "30", "--out", str(tmp_path / "x.stl"))
    assert r.returncode == 2 and "multiple of 4" in r.stderr
    assert not any(tmp_path.iterdir())


def test_params_json(cli):
    r = cli("params", "--json")
    assert r.returncode == 0
    doc = json.loads(r.stdout)
    assert {p["name"] for p in doc["parameters"]} >= {"palm_width", "thumb_yaw", "fingertip"}
    tip = next(p for p in doc["parameters"] if p["name"] == "fingertip")
    # The fingertip is a categorical gene of the search (benchmark v3).
    assert tip["choices"] == ["rounded", "wedge", "flat"] and tip["searchable"] is True
    assert tip["kind"] == "categorical"
    assert {p["kind"] for p in doc["parameters"] if p["name"] != "fingertip"} == {"continuous"}
    assert doc["presets"]["v6"]["palm_height"] == 74
