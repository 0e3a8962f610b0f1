"""The 18 benchmark objects: order, lookup errors, real masses (density, scale cubed),
`studio objects`, symmetry groups, printable meshes, and that each rests on the table."""

from __future__ import annotations

import itertools
import json

import mujoco
import numpy as np
import pytest
import trimesh

from studio.cli import main
from studio.design import PRESETS
from studio.errors import ExportError, SimError
from studio.model.objects import (
    DENSITY,
    INSTANCES,
    MATERIAL,
    OBJECTS,
    SCALES,
    add_object,
    export_object,
    get_instance,
    object_mesh,
    symmetry_quats,
    symmetry_rotations,
)
from studio.model.scene import scene_spec


def test_instances_are_ordered_and_indexed() -> None:
    assert len(INSTANCES) == 18
    assert [(i.name, i.scale) for i in INSTANCES] == list(itertools.product(OBJECTS, SCALES))
    assert [i.index for i in INSTANCES] == list(range(18))
    assert len({i.key for i in INSTANCES}) == 18
    assert get_instance("pen", 1.25).key == "pen_1.25"


def test_unknown_object_or_scale_names_the_allowed_values() -> None:
    with pytest.raises(SimError, match="unknown object 'cube'; allowed: barbell, board, "
                                       "cross3d, pen, ring, sphere"):
        get_instance("cube")
    with pytest.raises(SimError, match="scale 2 is not allowed for pen; allowed: 0.75, 1, 1.25"):
        get_instance("pen", 2)


def test_dimensions_scale_and_cross3d_is_smallest() -> None:
    for name in OBJECTS:
        small, one, big = (get_instance(name, s) for s in SCALES)
        for (k, v1), (_, v0), (_, v2) in zip(one.dimensions, small.dimensions,
                                             big.dimensions, strict=True):
            assert (v0, v2) == pytest.approx((0.75 * v1, 1.25 * v1)), (name, k)
        assert big.volume == pytest.approx(1.25**3 * one.volume)
    size = {n: float(get_instance(n).extent.max()) for n in OBJECTS}
    assert min(size, key=size.__getitem__) == "cross3d"  # the paper's smallest object
    assert max(get_instance(n).extent.max() for n in OBJECTS) < 0.065  # fits an 84 mm palm


def test_masses_are_volume_times_a_real_density() -> None:
    for inst in INSTANCES:
        assert 300.0 <= inst.density <= 2500.0, inst.key  # 0.3 .. 2.5 g/cm3 [kg/m^3]
        assert inst.density == pytest.approx(1e3 * DENSITY[inst.name])
        assert inst.mass == pytest.approx(inst.volume * inst.density)
        assert MATERIAL[inst.name].startswith("PLA")
        assert inst.friction[0] == 1.0  # grip tape
    # The old ballast (150 g x scale) made pen 0.75 denser than tungsten: no more.
    assert get_instance("pen", 0.75).mass < 0.010
    assert get_instance("sphere", 1.0).mass == pytest.approx(113.1e-6 * 420, rel=1e-3)


def test_objects_json_lists_real_objects_with_mass_growing_with_scale_cubed(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["objects", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["instances"]
    assert [(r["name"], r["scale"]) for r in rows] == list(itertools.product(OBJECTS, SCALES))
    for r in rows:
        assert set(r) >= {"name", "scale", "size_mm", "volume_cm3", "mass_g", "density_g_cm3",
                          "friction"}
        assert 0.3 <= r["density_g_cm3"] <= 2.5
        assert r["mass_g"] == pytest.approx(r["volume_cm3"] * r["density_g_cm3"], rel=1e-3)
        assert r["export"] == (f"studio export --object {r['name']} --scale {r['scale']:g} "
                               f"--out {r['name']}_{r['scale']:g}.stl")
    for name in OBJECTS:
        one = next(r for r in rows if r["name"] == name and r["scale"] == 1.0)
        for r in rows:
            if r["name"] == name:
                ratio = r["mass_g"] / one["mass_g"]
                assert ratio == pytest.approx(r["scale"] ** 3, rel=0.02), (name, r["scale"])
    sphere = next(r for r in rows if r["name"] == "sphere" and r["scale"] == 1.0)
    assert sphere["size_mm"] == [60.0, 60.0, 60.0]
    assert main(["objects"]) == 0
    out = capsys.readouterr().out
    assert "sphere_1.25" in out and "studio export --object NAME --scale S --out" in out


@pytest.mark.parametrize("inst", INSTANCES[1::3], ids=lambda i: i.key)
def test_mesh_is_watertight_and_matches_the_primitives(inst) -> None:
    mesh = object_mesh(inst.name, inst.scale)
    assert mesh.is_watertight and mesh.is_winding_consistent
    # The analytic volume vs the printable solid (faceting, ring as capsules).
    assert mesh.volume * 1e-9 == pytest.approx(inst.volume, rel=0.02)
    lo, hi = mesh.bounds
    assert 0.5e-3 * (hi - lo) == pytest.approx(inst.extent, abs=5e-4)
    assert lo[2] == pytest.approx(0.0, abs=1e-6)  # rests on the print bed


def test_export_stl_and_3mf_reload(tmp_path) -> None:
    ref = object_mesh("barbell", 0.75)
    for suffix in (".stl", ".3mf"):
        path = export_object("barbell", 0.75, tmp_path / f"bar{suffix}")
        loaded = trimesh.load(path, force="mesh")
        assert loaded.is_watertight
        assert loaded.volume == pytest.approx(ref.volume, rel=0.005)
    with pytest.raises(ExportError, match="allowed: .stl, .3mf"):
        export_object("pen", 1, tmp_path / "pen.obj")
    assert not (tmp_path / "pen.obj").exists()


def _parts_signature(inst, rot: np.ndarray) -> list[tuple]:
    """The primitives (kind, size, centre, long axis up to sign) after rotating by `rot`."""
    out = []
    for p in inst.parts:
        q = np.zeros(9)
        mujoco.mju_quat2Mat(q, np.array(p.quat))
        axis = rot @ q.reshape(3, 3)[:, 2]
        axis = axis if axis[np.argmax(np.abs(axis))] > 0 else -axis
        centre = rot @ np.array(p.pos)
        size = np.sort(np.abs(rot @ np.array(p.size))) if p.kind == "box" else p.size
        key = (p.kind, tuple(np.round(size, 6)), tuple(np.round(centre, 6)))
        out.append(key + (() if p.kind in ("box", "sphere") else tuple(np.round(axis, 6)),))
    return sorted(out)


@pytest.mark.parametrize("name", OBJECTS)
def test_symmetries_map_the_object_onto_itself(name: str) -> None:
    inst = get_instance(name)
    rots = symmetry_rotations(inst)
    assert rots.shape == (len(inst.symmetry), 3, 3)
    assert symmetry_quats(inst).shape == (len(inst.symmetry), 4)
    assert rots[0] == pytest.approx(np.eye(3))
    expected = {"barbell": 2, "board": 4, "cross3d": 24, "pen": 2, "ring": 2, "sphere": 1}
    assert len(rots) == expected[name]
    for r in rots:
        assert r @ r.T == pytest.approx(np.eye(3), abs=1e-9)
        assert np.linalg.det(r) == pytest.approx(1.0)
        assert _parts_signature(inst, r) == _parts_signature(inst, np.eye(3))
    # A group: closed under composition.
    for a, b in itertools.product(rots, rots):
        assert min(np.abs(a @ b - r).max() for r in rots) < 1e-9
    assert inst.full_symmetry == (name == "sphere")
    assert (inst.axis is not None) == (name in ("barbell", "pen", "ring"))


def test_add_object_sets_the_exact_mass() -> None:
    inst = get_instance("barbell", 1.0)
    spec = mujoco.MjSpec()
    add_object(spec.worldbody, inst)
    model = spec.compile()
    assert model.body("object").mass[0] == pytest.approx(inst.mass)
    assert model.joint("object_free").type == mujoco.mjtJoint.mjJNT_FREE


@pytest.mark.parametrize("inst", INSTANCES, ids=lambda i: i.key)
def test_every_object_rests_on_the_table(inst) -> None:
    model = scene_spec(PRESETS["v5"], inst).compile()
    data = mujoco.MjData(model)
    for _ in range(250):
        mujoco.mj_step(model, data)
    pos = data.body("object").xpos
    assert pos[2] == pytest.approx(inst.rest_height, abs=1e-3)
    assert np.linalg.norm(pos[:2]) < 1e-3
    assert np.linalg.norm(data.joint("object_free").qvel) < 0.02
    assert not any(w.number for w in data.warning)


def test_objects_design_lists_the_planners_grasps_with_their_trials(capsys) -> None:
    """`studio objects --design v5 --json`: each instance's kept grasps, the first the
    planner's best, as `choose_grasps` keeps them; the thumb-opposed grasps of benchmark v2
    among them; the table prints one line per instance."""
    from studio.policies.scripted import choose_grasps

    assert main(["objects", "--design", "v5", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)["grasps"]
    assert doc["design"] == "v5" and doc["level"] == "grasp" and len(doc["instances"]) == 18
    for row, choice in zip(doc["instances"], choose_grasps(PRESETS["v5"]), strict=True):
        assert row["instance"] == choice.instance and row["tried"] == len(choice.trials)
        assert [k["grasp"] for k in row["kept"]] == [choice.trials[c].label for c in choice.kept]
        assert row["kept"][0]["stages_held"] == choice.trials[choice.kept[0]].stages
    assert any(r["kept"][0]["thumb"] for r in doc["instances"])
    assert main(["objects", "--design", "v5"]) == 0
    text = capsys.readouterr().out
    grasps = text.split("planner grasps of v5 at level grasp")[1].splitlines()[1:]
    assert [line.split()[0] for line in grasps] == [i.key for i in INSTANCES]
    # level poses: the grasp the goal-pose planner runs for each of the 4 poses
    from studio.policies.scripted import pose_grasps
    from studio.task.poses import POSES

    assert main(["objects", "--design", "v5", "--level", "poses", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["grasps"]["instances"]
    for row, inst, choice in zip(rows, INSTANCES, choose_grasps(PRESETS["v5"], candidates="poses"),
                                 strict=True):
        picks = pose_grasps(inst, choice.trials)
        assert list(row["poses"]) == list(POSES)
        assert [t["grasp"] for t in row["poses"].values()] == [choice.trials[c].label
                                                              for c in picks]


def test_objects_level_without_a_design_is_one_clear_error(capsys) -> None:
    assert main(["objects", "--level", "poses"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["studio objects: error: --level applies to the planner's grasps: give "
                   "--design too"]
