"""HandDesign: spec, presets, vector order, normalization, JSON round trip, validation."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from conftest import design_doc as _doc

from studio.design import (
    PARAMETERS,
    PRESETS,
    SEARCH_NAMES,
    HandDesign,
    denormalize,
    load_design,
    normalize,
    parse_design,
    save_design,
    spec_json,
)
from studio.errors import DesignError

PAPER = {  # the paper's Table "hand_parameters", mm and degrees
    "v3": dict(palm_width=84, palm_height=84, index_x=28, index_y=84, middle_x=0, middle_y=84,
               ring_x=-28, ring_y=84, index_yaw=0, middle_yaw=0, ring_yaw=0,
               proximal_length=45, middle_length=20, distal_length=35),
    "v5": dict(palm_width=84, palm_height=84, index_x=28, index_y=84, middle_x=0, middle_y=84,
               ring_x=-28, ring_y=84, index_yaw=0, middle_yaw=0, ring_yaw=0,
               proximal_length=45, middle_length=20, distal_length=35),
    "v6": dict(palm_width=92, palm_height=74, index_x=28, index_y=84, middle_x=0, middle_y=84,
               ring_x=-36, ring_y=84, index_yaw=0, middle_yaw=0, ring_yaw=0,
               proximal_length=45, middle_length=18, distal_length=35),
    "v7": dict(palm_width=92, palm_height=74, index_x=29, index_y=83, middle_x=0, middle_y=84,
               ring_x=-36, ring_y=83, index_yaw=2.9, middle_yaw=0, ring_yaw=-2.9,
               proximal_length=45, middle_length=18, distal_length=35),
}
RANGES = {"palm_width": (69, 99), "palm_height": (69, 99), "index_x": (8, 48),
          "index_y": (64, 84), "middle_x": (-20, 20), "middle_y": (64, 84),
          "ring_x": (-56, -16), "ring_y": (64, 84), "index_yaw": (0, 45),
          "middle_yaw": (-35, 35), "ring_yaw": (-45, 0), "proximal_length": (35, 55),
          "middle_length": (8, 28), "distal_length": (25, 45)}


@pytest.mark.parametrize("name", sorted(PAPER))
def test_presets_match_paper_table(name):
    params = PRESETS[name].parameters()
    for key, value in PAPER[name].items():
        assert params[key] == pytest.approx(value), key


def test_ranges_match_paper_table():
    spec = {p.name: p for p in PARAMETERS}
    for key, (lo, hi) in RANGES.items():
        assert (spec[key].min, spec[key].max) == (lo, hi)
        assert spec[key].source == "paper"


def test_thumb_and_tips_follow_paper_text():
    v3, v5, v6, v7 = (PRESETS[k] for k in ("v3", "v5", "v6", "v7"))
    assert v3.thumb_x == v5.thumb_x > 0 and v3.thumb_yaw == 0 and v5.thumb_yaw == 22.5
    assert v6.thumb_x == v7.thumb_x == 0
    assert (v3.fingertip, v5.fingertip, v6.fingertip, v7.fingertip) == \
        ("wedge", "flat", "rounded", "rounded")


def test_vector_order_is_stable_and_excludes_choice():
    assert SEARCH_NAMES[:3] == ("palm_width", "palm_height", "index_x")
    assert "fingertip" not in SEARCH_NAMES and len(SEARCH_NAMES) == 19
    v = PRESETS["v7"].vector()
    assert v[SEARCH_NAMES.index("index_yaw")] == 2.9


def test_normalize_round_trip_and_bounds():
    rng = np.random.default_rng(0)
    unit = rng.random((50, len(SEARCH_NAMES)))
    assert np.allclose(normalize(denormalize(unit)), unit)
    d = HandDesign.from_normalized(np.zeros(19))
    assert d.palm_width == 69 and d.ring_yaw == -45
    d = HandDesign.from_normalized(np.ones(19))
    assert d.palm_width == 99 and d.index_yaw == 45
    # v5: palm width 84 is the middle of [69, 99]
    assert PRESETS["v5"].normalized()[0] == pytest.approx(0.5)


def test_frozen_and_replace_validates():
    d = PRESETS["v5"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.palm_width = 90  # type: ignore[misc]
    assert dataclasses.replace(d, palm_width=90).palm_width == 90
    with pytest.raises(DesignError, match=r"'palm_width' = 120 is out of range; allowed range \[69, 99\] mm"):
        dataclasses.replace(d, palm_width=120)


def test_json_round_trip(tmp_path):
    for name, d in PRESETS.items():
        path = save_design(d, tmp_path / f"{name}.json")
        doc = json.loads(path.read_text())
        assert doc["schema_version"] == 1 and doc["name"] == name
        assert load_design(path) == d


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (_doc(palm_width=120), r"parameter 'palm_width' = 120 is out of range; allowed range \[69, 99\] mm"),
        (_doc(index_yaw=-1), r"'index_yaw' = -1 is out of range; allowed range \[0, 45\] deg"),
        (_doc(palm_width="wide"), r"'palm_width' = 'wide' is not a number; allowed range \[69, 99\] mm"),
        (_doc(palm_width=True), r"'palm_width' = True is not a number"),
        (_doc(fingertip="square"), r"'fingertip' = 'square' is not allowed; allowed: rounded, wedge, flat"),
        (_doc(thumb_size=3), r"unknown parameter 'thumb_size'; allowed: palm_width, "),
        ('{"schema_version": 1, "name": "t", "parameters": {"palm_width": NaN}}',
         r"NaN is not allowed"),
        ('{"schema_version": 2, "name": "t", "parameters": {}}', r"schema_version = 2 is not supported"),
        ('{"schema_version": 1, "parameters": [1]}', r"'parameters' must be an object"),
        ("{oops", r"malformed JSON at line 1 column 2"),
        ("[]", r"a design file is a JSON object"),
    ],
)
def test_bad_design_documents(text, message):
    with pytest.raises(DesignError, match=message):
        parse_design(text, source="f.json")


def test_missing_parameter_names_it_and_its_range():
    doc = json.loads(_doc())
    del doc["parameters"]["distal_length"]
    with pytest.raises(DesignError, match=r"missing parameter 'distal_length'; allowed: \[25, 45\] mm"):
        HandDesign.from_json(doc)


def test_nan_in_python_is_rejected():
    with pytest.raises(DesignError, match="'palm_height' = nan is not finite"):
        HandDesign(palm_height=math.nan)


def test_spec_json_format():
    doc = spec_json()
    names = [p["name"] for p in doc["parameters"]]
    assert names == [p.name for p in PARAMETERS]
    for p in doc["parameters"]:
        assert {"name", "unit", "default", "description", "searchable"} <= set(p)
        assert ("choices" in p) != ("min" in p and "max" in p)
    assert set(doc["presets"]) == {"v3", "v5", "v6", "v7"}
    assert doc["presets"]["v7"]["index_yaw"] == 2.9
