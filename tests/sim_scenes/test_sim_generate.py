"""``coordar generate`` end to end on tiny datasets: determinism, resume, ground truth, sheet."""

import json
import os
import shutil

import numpy as np
import pytest
from scipy.spatial import cKDTree

from coordar_cli.main import main
from coordar.data.pairs import DEPTH_UNIT_M, PairDataset
from coordar.geometry.camera import backproject, project
from coordar.geometry.roc import estimate_roc_frame, query_roc_map, reference_roc_map
from coordar.geometry.transforms import invert, rotation_angle, transform_points
from sim_scenes.objects import ObjectRecord, load_model_points

ARGS = ["--objects", "train", "--pairs", "20", "--seed", "7", "--shard-size", "8",
        "--noise", "off"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("gen") / "train"
    assert main(["generate", *ARGS, "--out", str(out)]) == 0
    return out


def _equal(a: PairDataset, b: PairDataset) -> bool:
    x, y = a.arrays(), b.arrays()
    return all(np.array_equal(x[k], y[k]) for k in x)


def test_layout_shapes_and_size(dataset):
    ds = PairDataset(dataset)
    assert len(ds) == 20 and [s["pairs"] for s in ds.shards] == [8, 8, 4]
    a = ds.arrays()
    assert a["ref_rgb"].shape == (20, 128, 128, 3) and a["qry_mask"].shape == (20, 128, 128)
    assert a["ref_K"].shape == (20, 3, 3) and a["qry_T_cam_obj"].shape == (20, 4, 4)
    assert a["ref_mask"].any(axis=(1, 2)).all() and a["qry_mask"].any(axis=(1, 2)).all()
    assert ((a["rot_deg"] >= 0) & (a["rot_deg"] <= 90 + 1e-3)).all()
    assert ((a["visib_fract"] >= 0.3) & (a["visib_fract"] <= 1)).all()
    # the background is kept: clutter/table pixels outside the mask have depth
    assert (a["qry_depth"][~a["qry_mask"]] > 0).mean() > 0.5
    size = sum(os.path.getsize(dataset / s["file"]) for s in ds.shards)
    assert size / len(ds) < 100_000
    manifest = json.loads((dataset / "manifest.json").read_text())
    assert manifest["config"]["seed"] == 7 and manifest["config"]["pair_config"]["rot_deg"] == [0, 90]
    for i in np.unique(a["object_id"]):
        rec = ObjectRecord.from_json(ds.objects[int(i)])
        assert np.allclose(a["diameter"][a["object_id"] == i], rec.diameter_m)


def test_rot_deg_is_the_relative_rotation(dataset):
    ds = PairDataset(dataset)
    for i in range(0, len(ds), 5):
        p = ds[i]
        assert p.rot_deg == pytest.approx(np.degrees(rotation_angle(
            p.ref_T_cam_obj, p.qry_T_cam_obj)), abs=1e-3)


def test_gt_consistency_query_roc_equals_reference_coordinates(dataset):
    """X_Q from GT poses holds the reference-camera coordinates of the same surface points:
    where a query point is visible in the reference too, the reference ROC at its projection
    equals the query ROC (within depth quantisation and one pixel's footprint), and every point
    lies on the mesh surface."""
    ds = PairDataset(dataset)
    checked = 0
    for i in range(len(ds)):
        p = ds[i]
        frame = estimate_roc_frame(p.ref_depth, p.ref_mask, p.ref_K)
        x_r, valid_r, _ = reference_roc_map(p.ref_depth, p.ref_mask, p.ref_K)
        x_q, valid_q = query_roc_map(p.qry_depth, p.qry_mask, p.qry_K, p.T_ref_qry, frame)
        pts_q, pix_q = backproject(p.qry_depth, p.qry_K, p.qry_mask)
        # (1) on the mesh surface, object frame
        rec = ObjectRecord.from_json(ds.objects[p.object_id])
        d, _ = cKDTree(load_model_points(rec, 100_000, seed=2)).query(
            transform_points(invert(p.qry_T_cam_obj), pts_q))
        assert np.percentile(d, 95) < 1e-3
        # (2) cross-view: project into the reference crop
        pts_ref = transform_points(p.T_ref_qry, pts_q)
        uv, z = project(pts_ref, p.ref_K)
        u, v = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
        inside = (u >= 0) & (u < 128) & (v >= 0) & (v < 128)
        u, v, z, src = u[inside], v[inside], z[inside], pix_q[inside]
        seen = valid_r[v, u] & (np.abs(p.ref_depth[v, u] - z) < 2e-3)  # visible in both
        if seen.sum() < 30:
            continue
        diff_m = np.linalg.norm(x_r[v[seen], u[seen]] - x_q[src[seen, 1], src[seen, 0]],
                                axis=1) * frame.diameter
        pixel_m = np.median(z) / p.ref_K[0, 0]  # one reference pixel's footprint
        assert np.median(diff_m) < pixel_m + DEPTH_UNIT_M
        checked += 1
    assert checked >= 10


@pytest.mark.slow
def test_deterministic_across_workers_and_runs(dataset, tmp_path):
    out = tmp_path / "w2"
    assert main(["generate", *ARGS, "--out", str(out), "--workers", "2"]) == 0
    assert _equal(PairDataset(dataset), PairDataset(out))


def test_resume_after_crash_gives_the_same_data(dataset, tmp_path):
    out = tmp_path / "resumed"
    shutil.copytree(dataset, out)
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["shards"] = manifest["shards"][:1]  # crash after the first shard
    manifest["num_pairs"] = 8
    (out / "manifest.json").write_text(json.dumps(manifest))
    os.remove(out / "shard_00002.npz")
    (out / "shard_00001.tmp.1.npz").write_bytes(b"partial")
    assert main(["generate", *ARGS, "--out", str(out), "--resume"]) == 0
    assert _equal(PairDataset(dataset), PairDataset(out))
    # without --resume an existing dataset is refused; with another seed resume is refused
    assert main(["generate", *ARGS, "--out", str(out)]) == 2
    bad = [a if a != "7" else "8" for a in ARGS]
    assert main(["generate", *bad, "--out", str(out), "--resume"]) == 2


def test_contact_sheet(dataset, tmp_path):
    import cv2

    png = tmp_path / "sheet.png"
    assert main(["contact-sheet", "--data", str(dataset), "--out", str(png), "--rows", "4"]) == 0
    img = cv2.imread(str(png))
    assert img is not None and img.shape[1] == 6 * 130 and img.shape[0] > 4 * 130


def test_external_folder_with_noise_and_wide_rotations(tmp_path):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    corners = [(x, y, z) for z in (0, 0.05) for y in (0, 0.05) for x in (0, 0.05)]
    quads = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (2, 4, 8, 6), (4, 3, 7, 8), (3, 1, 5, 7)]
    (meshes / "box.obj").write_text("".join(f"v {x} {y} {z}\n" for x, y, z in corners)
                                    + "".join("f %d %d %d %d\n" % q for q in quads))
    (meshes / "bad.stl").write_bytes(b"nope")
    out = tmp_path / "ext"
    assert main(["generate", "--objects", str(meshes), "--pairs", "8", "--seed", "1",
                 "--out", str(out), "--rot-max", "180", "--noise", "on"]) == 0
    ds = PairDataset(out)
    assert len(ds) == 8 and [o["name"] for o in ds.objects.values()] == ["box.obj"]
    assert ds.config["pair_config"]["noise"] is True
    assert (ds.arrays()["object_id"] == 0).all()
