"""Object library: split, records, mesh loading, external folders, model points."""

import struct

import numpy as np
import pytest

from sim_scenes.mesh import MeshLoadError, diameter, load_mesh
from sim_scenes.objects import (
    NAMED_OBJECTS, RANDOM_URDF_SCALE, ObjectRecord, library, load_model_points,
    random_urdf_is_test,
)

CUBE_OBJ = """mtllib cube.mtl
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 0 0 1
v 1 0 1
v 1 1 1
v 0 1 1
vt 0 0
vt 1 0
vt 1 1
vt 0 1
f 1/1 4/4 3/3 2/2
f 5/1 6/2 7/3 8/4
f 1/1 2/2 6/3 5/4
f 2/1 3/2 7/3 6/4
f 3/1 4/2 8/3 7/4
f 4/1 1/2 5/3 8/4
"""


def _cube_obj(size: float, mtl: bool = False) -> str:
    lines = []
    for line in CUBE_OBJ.splitlines():
        if line.startswith("v "):
            line = "v " + " ".join(str(float(x) * size) for x in line.split()[1:])
        if line.startswith("mtllib") and not mtl:
            continue
        lines.append(line)
    return "\n".join(lines) + "\n"


def _binary_stl(path, tris):
    with open(path, "wb") as f:
        f.write(b"\0" * 80 + struct.pack("<I", len(tris)))
        for t in tris:
            f.write(struct.pack("<3f", 0, 0, 0) + struct.pack("<9f", *np.ravel(t)) + b"\0\0")


def test_split_rule_and_sizes():
    train, test = library("train"), library("test")
    assert all(random_urdf_is_test(int(o.name.split("/")[1][:3]))
               for o in test.objects if o.name.startswith("random_urdfs"))
    assert not any(random_urdf_is_test(int(o.name.split("/")[1])) for o in train.objects)
    assert len(train) > 850 and len(test) > 100
    names = {o.name for o in test.objects}
    assert set(NAMED_OBJECTS) <= names
    assert any(o.texture == "uniform" for o in test.objects)
    assert not any(o.texture == "uniform" for o in train.objects)
    assert {o.name for o in train.objects}.isdisjoint(names)
    assert all(o.scale == RANDOM_URDF_SCALE for o in train.objects)
    d = np.array([o.diameter_m for o in train.objects])
    assert 0.05 < np.median(d) < 0.1  # 12.7 cm median largest size x 0.6


def test_uniform_train_variants_are_the_train_meshes_in_one_colour():
    train, uniform = library("train"), library("train:uniform")
    assert len(uniform) == len(train) and uniform.source == "train:uniform"
    for a, b in zip(train.objects[:50], uniform.objects[:50]):
        assert b.name == a.name + ":uniform" and b.texture == "uniform"
        assert (b.mesh_path, b.diameter_m, b.object_id) == (a.mesh_path, a.diameter_m, a.object_id)
    assert len({o.texture_seed for o in uniform.objects}) == len(uniform)


def test_ids_are_indices_and_json_round_trip():
    test = library("test")
    assert [o.object_id for o in test.objects] == list(range(len(test)))
    rec = test.objects[len(test) - 1]
    assert ObjectRecord.from_json(rec.to_json()) == rec


def test_model_points_on_surface_and_deterministic():
    rec = library("test")[0]
    a, b = load_model_points(rec, 500, seed=3), load_model_points(rec, 500, seed=3)
    assert a.shape == (500, 3) and np.array_equal(a, b)
    assert diameter(a) <= rec.diameter_m + 1e-9
    cube = next(o for o in library("test").objects if o.name == "cube_small")
    pts = load_model_points(cube, 1000)
    half = np.abs(pts).max(axis=1)
    assert np.allclose(half, half.max(), atol=1e-6)  # every point on a face of the cube
    assert cube.diameter_m == pytest.approx(np.sqrt(3) * 2 * half.max(), rel=1e-6)
    with pytest.raises(ValueError, match="n"):
        load_model_points(cube, 0)


def test_obj_with_uvs_and_stl_binary_and_ascii(tmp_path):
    (tmp_path / "cube.obj").write_text(CUBE_OBJ)
    (tmp_path / "cube.mtl").write_text("newmtl m\nKd 0.2 0.3 0.4\nmap_Kd tex.png\n")
    import cv2
    cv2.imwrite(str(tmp_path / "tex.png"), np.zeros((8, 8, 3), np.uint8))
    m = load_mesh(tmp_path / "cube.obj")
    assert m.faces.shape == (12, 3) and m.corner_uvs.shape == (12, 3, 2)
    assert m.texture_path.endswith("tex.png")
    tris = m.vertices[m.faces]
    _binary_stl(tmp_path / "b.stl", tris)
    s = load_mesh(tmp_path / "b.stl")
    assert s.faces.shape == (12, 3) and len(s.vertices) == 8
    ascii_text = "solid x\n" + "".join(
        "facet normal 0 0 0\nouter loop\n" + "".join(f"vertex {a} {b} {c}\n" for a, b, c in t)
        + "endloop\nendfacet\n" for t in tris) + "endsolid x\n"
    (tmp_path / "a.stl").write_text(ascii_text)
    assert load_mesh(tmp_path / "a.stl").faces.shape == (12, 3)
    assert s.face_areas().sum() == pytest.approx(6.0)


def test_external_folder_mm_flag_and_bad_files_skipped(tmp_path):
    (tmp_path / "cube.obj").write_text(_cube_obj(50.0))  # a 50 mm cube
    (tmp_path / "broken.obj").write_text("v 0 0 0\nf 1 2 3\n")
    (tmp_path / "garbage.stl").write_bytes(b"\x01\x02 not an stl")
    (tmp_path / "notes.txt").write_text("ignored")
    lib = library(str(tmp_path), millimetres=True)
    assert [o.name for o in lib.objects] == ["cube.obj"]
    assert set(lib.skipped) == {str(tmp_path / "broken.obj"), str(tmp_path / "garbage.stl")}
    cube = lib.objects[0]
    assert cube.diameter_m == pytest.approx(0.05 * np.sqrt(3), rel=1e-6)
    assert cube.split == "external"
    # the same folder in metres is implausibly large for a tabletop object: reported, skipped
    lib_m = library(str(tmp_path), millimetres=False)
    assert not lib_m.objects and "millimetre" in lib_m.skipped[str(tmp_path / "cube.obj")]


def test_external_urdf(tmp_path):
    (tmp_path / "part.obj").write_text(_cube_obj(1.0))
    (tmp_path / "part.urdf").write_text("""<robot name="p"><link name="l">
      <inertial><mass value="0.2"/></inertial>
      <visual><origin xyz="0 0 0"/><geometry><mesh filename="part.obj" scale="0.04 0.04 0.04"/>
      </geometry></visual>
      <collision><origin xyz="0.02 0.02 0.02"/><geometry><box size="0.04 0.04 0.04"/></geometry>
      </collision></link></robot>""")
    lib = library(str(tmp_path))
    assert [o.name for o in lib.objects] == ["part.urdf"]  # its OBJ is not listed twice
    rec = lib.objects[0]
    assert rec.collision[0] == "box" and rec.mass_kg == pytest.approx(0.2)
    assert np.allclose(np.asarray(rec.T_mesh_collision)[:3, 3], [0.02, 0.02, 0.02])


def test_bad_inputs():
    with pytest.raises(ValueError, match="objects"):
        library("no/such/folder")
    with pytest.raises(MeshLoadError, match="no such file"):
        load_mesh("/nonexistent.obj")
