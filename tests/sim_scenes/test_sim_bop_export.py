"""``coordar export-bop``: rendered scenes written as a BOP dataset that reads back coherent."""

import json

import numpy as np
import open3d as o3d
import pytest

from coordar.bop.dataset import BopDataset
from coordar.bop.format import model_path
from coordar_cli.main import main
from coordar.metrics import MeshDepthRenderer
from sim_scenes import library


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    root = tmp_path_factory.mktemp("export") / "simbop"
    argv = ["export-bop", "--objects", "test", "--scenes", "2", "--images", "2", "--seed", "4",
            "--noise", "off", "--occlusion-rate", "0.5", "--width", "320", "--height", "240",
            "--out", str(root)]
    assert main(argv) == 0
    return str(root)


def test_every_object_of_every_frame_is_annotated_with_a_coherent_pose(exported):
    ds = BopDataset(exported)
    assert ds.scene_ids == [1, 2]
    checked = 0
    for a in ds.annotations:
        frame = ds.frame(a.scene_id, a.im_id)
        visib, full = ds.mask(a, visible=True), ds.mask(a, visible=False)
        assert frame.rgb.shape == (240, 320, 3) and not (visib & ~full).any()
        if visib.sum() < 50:
            continue
        model = ds.model(a.obj_id)
        rendered = MeshDepthRenderer(model.vertices_m, model.faces).render(
            a.T_cam_model, frame.K, 320, 240)
        seen = visib & (frame.depth_m > 0) & (rendered > 0)
        assert seen.sum() > 0.9 * visib.sum()  # the posed model covers what is seen of it
        # clean depth: the depth image is the posed model's surface (to the 0.1 mm step)
        assert np.median(np.abs(frame.depth_m[seen] - rendered[seen])) < 1e-3
        # the full mask is the posed model's silhouette
        iou = ((rendered > 0) & full).sum() / ((rendered > 0) | full).sum()
        assert iou > 0.9, iou
        checked += 1
    assert checked >= 4
    targets = {(t["scene_id"], t["im_id"], t["obj_id"]) for t in ds.targets()}
    assert {(1, 0, a.obj_id) for a in ds.annotations if a.key[:2] == (1, 0)
            and a.visib_fract >= 0.1} == {t for t in targets if t[:2] == (1, 0)}


def test_models_are_millimetre_plys_centred_with_library_names(exported):
    ds = BopDataset(exported)
    info = json.load(open(f"{exported}/dataset_info.json"))
    lib = library("test")
    for obj_id in ds.models_info:
        name = info["objects"][str(obj_id)]["name"]
        record = lib.objects[obj_id - 1]
        assert record.name == name and ds.names[obj_id] == name
        model = ds.model(obj_id)
        assert model.diameter_m == pytest.approx(record.diameter_m, rel=1e-4)
        lo, hi = model.vertices_m.min(axis=0), model.vertices_m.max(axis=0)
        np.testing.assert_allclose((lo + hi) / 2, 0.0, atol=1e-6)  # the box centre is the origin
        mesh = o3d.io.read_triangle_mesh(model_path(exported, obj_id))
        np.testing.assert_allclose(np.asarray(mesh.vertices) / 1000.0, model.vertices_m,
                                   atol=1e-6)


def test_an_existing_split_is_not_overwritten(exported, capsys):
    argv = ["export-bop", "--objects", "test", "--scenes", "1", "--out", exported]
    assert main(argv) == 2
    assert "exists" in capsys.readouterr().err
