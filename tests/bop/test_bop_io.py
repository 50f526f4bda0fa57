"""The BOP format on our side: PLY, images, writer -> reader round trip, bad folders, CSV."""

import json
import os

import numpy as np
import open3d as o3d
import pytest

from coordar.bop import format as bop
from coordar.bop.dataset import BopDataset
from coordar.bop.images import read_depth, write_depth
from coordar.bop.models_info import find_discrete_symmetries, model_info
from coordar.bop.ply import read_ply, write_ply
from coordar.bop.results import (
    HEADER, BopEstimate, read_bop19_csv, results_filename, write_bop19_csv,
)
from coordar.errors import InputError
from coordar.geometry.transforms import axis_angle_to_matrix, make_transform
from tests.bop._tiny import BOX_ID, OBJ_ID, box_mesh, write_tiny


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return write_tiny(str(tmp_path_factory.mktemp("bop") / "tiny"))


# -- PLY ------------------------------------------------------------------------------------
@pytest.mark.parametrize("binary", [True, False])
def test_ply_round_trip_and_open3d_reads_it(tmp_path, binary):
    v, f = box_mesh()
    v = v * 1000.0
    path = str(tmp_path / "m.ply")
    write_ply(path, v, f, binary=binary)
    v2, f2 = read_ply(path)
    np.testing.assert_allclose(v2, v.astype(np.float32), rtol=0, atol=0)
    np.testing.assert_array_equal(f2, f)
    mesh = o3d.io.read_triangle_mesh(path)
    np.testing.assert_allclose(np.asarray(mesh.vertices), v, atol=1e-4)
    np.testing.assert_array_equal(np.asarray(mesh.triangles), f)


def test_ply_reads_extra_properties_quads_and_other_elements(tmp_path):
    path = tmp_path / "bop_like.ply"
    path.write_text(
        "ply\nformat ascii 1.0\ncomment TextureFile tex.png\nelement vertex 4\n"
        "property float x\nproperty float y\nproperty float z\nproperty float nx\n"
        "property float ny\nproperty float nz\nproperty uchar red\nproperty uchar green\n"
        "property uchar blue\nelement face 1\nproperty list uchar int vertex_indices\n"
        "property list uchar float texcoord\nelement edge 1\nproperty int vertex1\n"
        "property int vertex2\nend_header\n"
        "0 0 0 0 0 1 255 0 0\n10 0 0 0 0 1 0 255 0\n10 10 0 0 0 1 0 0 255\n0 10 0 0 0 1 9 9 9\n"
        "4 0 1 2 3 8 0 0 1 0 1 1 0 1\n0 1\n")
    v, f = read_ply(str(path))
    np.testing.assert_array_equal(v, [[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0]])
    np.testing.assert_array_equal(f, [[0, 1, 2], [0, 2, 3]])  # the quad as a fan


def test_ply_refuses_bad_files_naming_them(tmp_path):
    bad = tmp_path / "bad.ply"
    bad.write_text("not a ply\n")
    with pytest.raises(InputError, match="bad.ply"):
        read_ply(str(bad))
    bad.write_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                   "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                   "end_header\n0 0 0\n3 0 1 2\n")
    with pytest.raises(InputError, match="bad.ply: face indices"):
        read_ply(str(bad))
    with pytest.raises(InputError, match="missing.ply"):
        read_ply(str(tmp_path / "missing.ply"))


# -- depth and models_info ----------------------------------------------------------------
def test_depth_png_quantisation_is_half_a_step(tmp_path):
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.2, 3.0, (30, 40)).astype(np.float32)
    depth[0, :5] = 0.0
    path = str(tmp_path / "d.png")
    write_depth(path, depth, depth_scale=0.1)
    back = read_depth(path, depth_scale=0.1)
    assert back.dtype == np.float32 and (back[0, :5] == 0).all()
    assert np.abs(back - depth).max() <= 0.05e-3 + 1e-7  # half of 0.1 mm (+ float32)
    with pytest.raises(InputError, match="larger depth_scale"):
        write_depth(path, np.full((4, 4), 7.0, np.float32), depth_scale=0.1)


def test_model_info_of_a_millimetre_box():
    v, _ = box_mesh()
    info = model_info(v * 1000.0)
    assert info["diameter"] == pytest.approx(np.sqrt(80**2 + 50**2 + 20**2))
    assert (info["min_x"], info["size_y"], info["size_z"]) == pytest.approx((-40.0, 50.0, 20.0))
    assert "symmetries_discrete" not in info


def test_box_symmetries_are_the_three_half_turns_and_an_l_shape_has_none():
    v, f = box_mesh()
    syms = find_discrete_symmetries(v + [0.01, 0.02, 0.0], f)  # off-origin: about its centre
    assert len(syms) == 3
    for S in syms:
        assert np.trace(S[:3, :3]) == pytest.approx(-1.0)  # half turns
        np.testing.assert_allclose(S[:3, :3] @ [0.01, 0.02, 0.0] + S[:3, 3], [0.01, 0.02, 0.0],
                                   atol=1e-12)  # the box centre stays
    cube = o3d.geometry.TriangleMesh.create_box(0.05, 0.05, 0.05)
    assert len(find_discrete_symmetries(np.asarray(cube.vertices),
                                        np.asarray(cube.triangles))) == 23
    from tests.synthetic import asymmetric_object
    l_shape = asymmetric_object()
    assert find_discrete_symmetries(np.asarray(l_shape.vertices),
                                    np.asarray(l_shape.triangles)) == []


# -- writer -> reader ---------------------------------------------------------------------
def test_round_trip_recovers_poses_cameras_depth_masks_and_rgb(tiny):
    ds = BopDataset(tiny.root, split="test")
    assert ds.scene_ids == [1, 2]
    assert [a.key for a in ds.annotations] == [(s, i, 0) for s in (1, 2) for i in range(3)]
    for a in ds.annotations:
        key = (a.scene_id, a.im_id)
        assert a.obj_id == OBJ_ID
        np.testing.assert_allclose(a.T_cam_model, tiny.poses[key], rtol=0, atol=1e-12)
        frame = ds.frame(*key)
        np.testing.assert_array_equal(frame.K, tiny.K)
        np.testing.assert_allclose(frame.T_world_cam, tiny.T_world_cam[key], atol=1e-12)
        np.testing.assert_array_equal(frame.rgb, tiny.rgb[key])
        assert np.abs(frame.depth_m - tiny.depth[key]).max() <= 0.05e-3 + 1e-6
        np.testing.assert_array_equal(frame.depth_m > 0, tiny.depth[key] > 0)
        np.testing.assert_array_equal(ds.mask(a, visible=True), tiny.mask_visib[key])
        np.testing.assert_array_equal(ds.mask(a, visible=False), tiny.mask[key])
        visib, full = tiny.mask_visib[key].sum(), tiny.mask[key].sum()
        assert a.visib_fract == pytest.approx(visib / full)


def test_gt_info_and_targets_follow_the_toolkit(tiny):
    scene = bop.scene_dir(tiny.root, "test", 1)
    info = json.load(open(os.path.join(scene, bop.SCENE_GT_INFO)))["0"][0]
    mask, visib = tiny.mask[(1, 0)], tiny.mask_visib[(1, 0)]
    ys, xs = np.nonzero(mask)
    assert info["bbox_obj"] == [xs.min(), ys.min(), xs.max() - xs.min(), ys.max() - ys.min()]
    ys, xs = np.nonzero(visib)
    assert info["bbox_visib"] == [xs.min(), ys.min(), xs.max() - xs.min(), ys.max() - ys.min()]
    assert info["px_count_all"] == mask.sum() and info["px_count_visib"] == visib.sum()
    assert info["px_count_valid"] == (mask & (tiny.depth[(1, 0)] > 0)).sum()
    targets = json.load(open(os.path.join(tiny.root, "test_targets_bop19.json")))
    assert targets[0] == {"im_id": 0, "inst_count": 1, "obj_id": OBJ_ID, "scene_id": 1}
    assert len(targets) == 6
    cam = json.load(open(os.path.join(scene, bop.SCENE_CAMERA)))["0"]
    assert cam["cam_K"] == tiny.K.reshape(-1).tolist() and cam["depth_scale"] == 0.1


def test_models_are_millimetres_on_disk_and_metres_after_import(tiny):
    v_mm, _ = read_ply(bop.model_path(tiny.root, OBJ_ID))
    np.testing.assert_allclose(v_mm, tiny.vertices * 1000.0, atol=1e-3)
    ds = BopDataset(tiny.root)
    model = ds.model(OBJ_ID)
    np.testing.assert_allclose(model.vertices_m, tiny.vertices, atol=1e-6)
    from coordar.bop.models_info import diameter
    assert model.diameter_m == pytest.approx(diameter(tiny.vertices), abs=1e-6)
    assert 0.1 < model.diameter_m < 0.2  # ~13 cm, not 130 m
    assert not model.symmetric
    box = ds.model(BOX_ID)
    assert box.symmetric and len(box.symmetries) == 3
    assert box.diameter_m == pytest.approx(np.sqrt(0.08**2 + 0.05**2 + 0.02**2), abs=1e-6)


def _copy(tiny, tmp_path):
    import shutil
    root = tmp_path / "copy"
    shutil.copytree(tiny.root, root)
    return root


def test_a_missing_scene_gt_is_named(tiny, tmp_path):
    root = _copy(tiny, tmp_path)
    os.remove(root / "test" / "000002" / "scene_gt.json")
    with pytest.raises(InputError, match=r"000002.scene_gt\.json: missing"):
        BopDataset(str(root))


def test_a_gt_of_an_unknown_object_is_named(tiny, tmp_path):
    root = _copy(tiny, tmp_path)
    path = root / "test" / "000001" / "scene_gt.json"
    gt = json.loads(path.read_text())
    gt["1"][0]["obj_id"] = 77
    path.write_text(json.dumps(gt))
    with pytest.raises(InputError, match=r"000001.scene_gt\.json: image 1 annotates obj_id 77, "
                                         r"which .*models_info\.json does not list"):
        BopDataset(str(root))


def test_depth_without_depth_scale_is_named(tiny, tmp_path):
    root = _copy(tiny, tmp_path)
    path = root / "test" / "000001" / "scene_camera.json"
    cams = json.loads(path.read_text())
    del cams["2"]["depth_scale"]
    path.write_text(json.dumps(cams))
    with pytest.raises(InputError, match=r"000001.scene_camera\.json: image 2 has no "
                                         r"depth_scale"):
        BopDataset(str(root))


def test_missing_models_info_and_split_are_named(tiny, tmp_path):
    root = _copy(tiny, tmp_path)
    with pytest.raises(InputError, match="val: no such split"):
        BopDataset(str(root), split="val")
    os.remove(root / "models" / "models_info.json")
    with pytest.raises(InputError, match=r"models_info\.json: missing"):
        BopDataset(str(root))


# -- results CSV ----------------------------------------------------------------------------
def test_bop19_csv_has_the_standard_layout_and_reads_back(tmp_path):
    R = axis_angle_to_matrix([0.3, -0.5, 0.8], 1.1)
    ests = [BopEstimate(1, 4, 5, 0.75, make_transform(R, [0.01, -0.02, 0.5]), 0.25),
            BopEstimate(1, 4, 2, 0.5, make_transform(R.T, [0.0, 0.1, 0.9]), 0.25),
            BopEstimate(3, 0, 5, 1.0, np.eye(4), -1.0)]
    path = str(tmp_path / "coordar_tiny-test.csv")
    write_bop19_csv(path, ests)
    lines = open(path).read().splitlines()
    assert lines[0] == HEADER == "scene_id,im_id,obj_id,score,R,t,time"
    cells = lines[1].split(",")
    assert len(cells) == 7 and cells[:3] == ["1", "4", "5"]
    R_txt, t_txt = [float(x) for x in cells[4].split(" ")], [float(x) for x in cells[5].split()]
    assert len(R_txt) == 9 and len(t_txt) == 3
    np.testing.assert_array_equal(np.reshape(R_txt, (3, 3)), R)  # row-major, exact
    np.testing.assert_allclose(t_txt, [10.0, -20.0, 500.0], rtol=0, atol=1e-12)  # millimetres
    back = read_bop19_csv(path)
    assert [(e.scene_id, e.im_id, e.obj_id, e.score, e.time_s) for e in back] == \
        [(e.scene_id, e.im_id, e.obj_id, e.score, e.time_s) for e in ests]
    for a, b in zip(back, ests):
        np.testing.assert_allclose(a.T_cam_model, b.T_cam_model, rtol=0, atol=1e-15)


def test_bop19_times_must_agree_within_an_image(tmp_path):
    ests = [BopEstimate(1, 4, 5, 0.5, np.eye(4), 0.2), BopEstimate(1, 4, 6, 0.5, np.eye(4), 0.3)]
    with pytest.raises(InputError, match="per image"):
        write_bop19_csv(str(tmp_path / "x.csv"), ests)


def test_bop19_csv_refuses_a_malformed_line(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text(HEADER + "\n1,0,5,0.5,1 0 0 0 1 0 0 0,0 0 0,-1\n")
    with pytest.raises(InputError, match="line 2: R has 8 numbers"):
        read_bop19_csv(str(path))


def test_results_filename_is_what_the_toolkit_parses():
    assert results_filename("coordar-s1-k1", "lm", "test") == "coordar-s1-k1_lm-test.csv"
    assert results_filename("o3d_k8", "my_data", "test_primesense") == \
        "o3d-k8_mydata-test-primesense.csv"
