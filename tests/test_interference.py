"""The interference check: presets are feasible, crossing fingers are found with their exact
shared volume, and `studio evaluate` / `studio export` refuse such a design in one line."""

from __future__ import annotations

import dataclasses
import itertools
import json

import numpy as np
import pytest

from studio.cli import main
from studio.design import FINGERS, PRESETS, SEARCH_NAMES, HandDesign, save_design
from studio.errors import InfeasibleDesignError
from studio.geometry import dimensions as L
from studio.geometry.finger import envelope, finger
from studio.geometry.interference import (
    OVERLAP_TOLERANCE_MM3,
    POSES_DEG,
    check_feasible,
    interference,
)
from studio.geometry.parts import build_parts, print_orientation
from studio.geometry.primitives import place
from studio.geometry.report import report

# v5 with the index turned 20 deg toward the middle and the middle 20 deg toward the index.
CROSSING = dataclasses.replace(PRESETS["v5"], index_yaw=20.0, middle_yaw=-20.0, name="crossing")


@pytest.mark.parametrize("preset", ["v3", "v5", "v6", "v7"])
def test_presets_are_feasible(preset):
    result = interference(PRESETS[preset], cache=False)
    assert result.feasible and result.overlaps == () and result.worst is None
    check_feasible(PRESETS[preset])  # does not raise


def test_crossing_fingers_are_found():
    result = interference(CROSSING, cache=False)
    assert not result.feasible
    worst = result.worst
    assert worst is not None and (worst.first, worst.second) == ("index", "middle")
    assert worst.abduction_deg == 0.0 and worst.volume_mm3 > 1000.0
    assert result.describe().startswith(f"fingers index and middle overlap by "
                                        f"{worst.volume_mm3:.0f} mm3 at rest")
    with pytest.raises(InfeasibleDesignError, match="design 'crossing' is infeasible: fingers "
                                                    "index and middle overlap by [0-9]+ mm3"):
        check_feasible(CROSSING)


def _posed(solid, design, f, deg):
    """The printed finger `f` with everything past its MCP centre turned `deg` about Z'
    (built independently of the check: the halves are cut with boxes, then united)."""
    from manifold3d import Manifold

    big = 1000.0
    root = solid ^ Manifold.cube((big, big, big)).translate((-big / 2, -big, -big / 2))
    rest = solid ^ Manifold.cube((big, big, big)).translate((-big / 2, 0.0, -big / 2))
    a = np.radians(deg)
    rz = np.eye(4)
    rz[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    m = L.finger_frame(design, f).matrix()
    return place(root, m) + place(rest, m @ rz)


def _exact(design):
    """{(first, second, deg): shared volume} of the printed fingers, every pair and pose."""
    solid = finger(design)
    out = {}
    for deg in POSES_DEG:
        posed = {f: _posed(solid, design, f, deg) for f in FINGERS}
        for f, g in itertools.combinations(FINGERS, 2):
            out[(f, g, deg)] = (posed[f] ^ posed[g]).volume()
    return out


RNG = np.random.default_rng(12)
SAMPLES = [CROSSING, PRESETS["v7"]] + [
    HandDesign.from_normalized(RNG.random(len(SEARCH_NAMES)), fingertip=tip, name=f"r{k}")
    for k, tip in enumerate(["flat", "rounded", "wedge"] * 3)]
# and v5 nudged toward infeasible: index turned in until it just meets the middle finger
SAMPLES += [dataclasses.replace(PRESETS["v5"], index_yaw=y, name=f"v5_yaw{y:g}")
            for y in (4.0, 6.0, 8.0)]


@pytest.mark.parametrize("design", SAMPLES, ids=[d.name for d in SAMPLES])
def test_check_agrees_with_exact_intersections(design):
    exact = _exact(design)
    found = {(o.first, o.second, o.abduction_deg): o.volume_mm3
             for o in interference(design, cache=False).overlaps}
    want = {k: v for k, v in exact.items() if v > OVERLAP_TOLERANCE_MM3}
    assert set(found) == set(want)
    for key, volume in want.items():
        assert found[key] == pytest.approx(volume, rel=1e-6, abs=1e-3), key


def test_nudged_v5_crosses_the_line_between_feasible_and_not():
    # the samples above include both sides, so the agreement test covers the boundary
    feasible = [interference(d).feasible for d in SAMPLES if d.name.startswith("v5_yaw")]
    assert True in feasible and False in feasible


def test_rest_pose_matches_the_assembled_parts():
    parts = build_parts(CROSSING, with_housing=False)
    found = {(o.first, o.second): o.volume_mm3 for o in interference(CROSSING).overlaps
             if o.abduction_deg == 0.0}
    for f, g in itertools.combinations(FINGERS, 2):
        shared = (parts[f] ^ parts[g]).volume()
        if shared > OVERLAP_TOLERANCE_MM3:
            assert found[(f, g)] == pytest.approx(shared, rel=1e-6)
        else:
            assert (f, g) not in found


@pytest.mark.parametrize("tip", ["rounded", "wedge", "flat"])
def test_envelope_contains_the_printed_finger(tip):
    # the check's fast path skips pairs whose envelopes share nothing: it relies on this
    for k in range(3):
        d = HandDesign.from_normalized(np.random.default_rng(k).random(len(SEARCH_NAMES)),
                                       fingertip=tip)
        printed, outer = finger(d), envelope(d)
        assert (printed - outer).volume() == pytest.approx(0.0, abs=1e-6)
        assert outer.volume() > printed.volume()


def test_result_is_cached_per_design():
    a = interference(CROSSING)
    assert interference(dataclasses.replace(CROSSING, name="other name")) is a


# ---- the command line ----------------------------------------------------------------------
@pytest.fixture()
def crossing_file(tmp_path):
    return str(save_design(CROSSING, tmp_path / "crossing.json"))


def _one_line_refusal(capsys, rc):
    out, err = capsys.readouterr()
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def test_evaluate_refuses_an_infeasible_design(crossing_file, capsys):
    rc = main(["evaluate", "--design", crossing_file, "--goals", "1", "--forces", "2",
               "--no-progress"])
    line = _one_line_refusal(capsys, rc)
    assert line.startswith("studio evaluate: error: design 'crossing' is infeasible: fingers "
                           "index and middle overlap by ")
    assert "mm3 at rest" in line


@pytest.mark.parametrize("out, fmt", [("parts", None), ("hand.stl", None), ("parts.zip", None),
                                      ("hand.3mf", None), ("hand.glb", None), ("mj", "mjcf")])
def test_export_refuses_an_infeasible_design_and_writes_nothing(tmp_path, crossing_file,
                                                                 capsys, out, fmt):
    target = tmp_path / "out" / out
    rc = main(["export", "--design", crossing_file, "--out", str(target),
               *(["--format", fmt] if fmt else [])])
    line = _one_line_refusal(capsys, rc)
    assert line.startswith("studio export: error: design 'crossing' is infeasible: fingers "
                           "index and middle overlap by ")
    assert line.endswith("--allow-overlap exports it anyway")
    assert not (tmp_path / "out").exists()


def test_export_allow_overlap_exports_anyway(tmp_path, crossing_file, capsys):
    rc = main(["export", "--design", crossing_file, "--out", str(tmp_path / "hand.stl"),
               "--allow-overlap", "--report", "--json", "--no-slice"])
    assert rc == 0 and (tmp_path / "hand.stl").stat().st_size > 0
    doc = json.loads(capsys.readouterr().out)
    check = doc["interference"]
    assert check["feasible"] is False and check["poses_deg"] == list(POSES_DEG)
    assert check["overlaps"][0]["fingers"] == ["index", "middle"]
    assert check["message"] == interference(CROSSING).describe()


def test_feasible_design_exports_without_the_flag(tmp_path, capsys):
    rc = main(["export", "--design", "v5", "--out", str(tmp_path / "hand.stl")])
    assert rc == 0 and (tmp_path / "hand.stl").is_file()


# ---- the print report and the studio -------------------------------------------------------
def test_report_flags_the_overlap_and_the_studio_shows_it_red():
    from studio.ui.cad_view import report_markdown

    def doc(design):
        parts = build_parts(design, with_housing=False)
        return report(design, {n: print_orientation(n, s, design) for n, s in parts.items()})

    bad, good = doc(CROSSING), doc(PRESETS["v5"])
    assert bad["interference"]["feasible"] is False
    assert good["interference"] == {"feasible": True, "poses_deg": list(POSES_DEG),
                                    "overlaps": [],
                                    "message": interference(PRESETS["v5"]).describe()}
    red = report_markdown(bad)
    assert 'style="color:#d0021b"' in red and bad["interference"]["message"] in red
    assert "color:" not in report_markdown(good)
