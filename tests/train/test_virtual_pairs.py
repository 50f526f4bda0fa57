import numpy as np
import pytest

from coordar.data.pairs import PairDataset, PairRecord, ShardWriter
from coordar.data.virtual_pairs import padded_view, virtual_pair, virtual_pairs
from coordar.errors import InputError
from coordar.geometry.transforms import rotation_angle
from coordar.views.crops import zoom_in
from coordar.views.virtual import turned_view, virtual_turns
from tests.synthetic import asymmetric_object, camera_pose_on_sphere, render_view

K = np.array([[600.0, 0, 159.5], [0, 600.0, 119.5], [0, 0, 1]])
SHAPE = (240, 320)


def _crop_fields(view, prefix):
    c = zoom_in(view, 128)
    return {f"{prefix}_rgb": c.rgb, f"{prefix}_depth": c.depth, f"{prefix}_mask": c.mask,
            f"{prefix}_K": c.K, f"{prefix}_T_cam_obj": view.T_cam_obj}


@pytest.fixture(scope="module")
def scene():
    """A reference crop, and a query seen by the estimator's second turn of it by 70 degrees."""
    mesh = asymmetric_object()
    ref = render_view(mesh, camera_pose_on_sphere(30, 35), K=K, shape=SHAPE)
    T_qry_obj = turned_view(ref, virtual_turns(4, 70.0)[1]).T_cam_obj
    qry = render_view(mesh, T_qry_obj, K=K, shape=SHAPE)
    pair = PairRecord(**_crop_fields(ref, "ref"), **_crop_fields(qry, "qry"), diameter=0.2,
                      rot_deg=70.0, visib_fract=1.0, object_id=3)
    return mesh, pair


def test_the_virtual_reference_is_the_turn_nearest_the_query(scene):
    mesh, pair = scene
    out = virtual_pair(pair, 70.0)
    # the second turn lands on the query's viewpoint: no rotation left between them
    assert out["rot_deg"] == pytest.approx(0.0, abs=0.5)
    assert np.degrees(rotation_angle(out["ref_T_cam_obj"], pair.ref_T_cam_obj)) == \
        pytest.approx(70.0, abs=1e-6)
    # the query, its pose and the object are kept
    assert out["qry_rgb"] is pair.qry_rgb and out["object_id"] == 3
    np.testing.assert_array_equal(out["qry_T_cam_obj"], pair.qry_T_cam_obj)
    # a crop of the crop size, where a true render at its pose and intrinsics sees the object
    assert out["ref_rgb"].shape == (128, 128, 3) and out["ref_mask"].shape == (128, 128)
    truth = render_view(mesh, out["ref_T_cam_obj"], K=out["ref_K"], shape=(128, 128))
    both = out["ref_mask"] & truth.mask
    assert both.sum() / out["ref_mask"].sum() > 0.85
    assert np.median(np.abs(out["ref_depth"][both] - truth.depth[both])) < 2e-3
    assert not out["ref_rgb"][~out["ref_mask"]].any()  # background black, as the estimator's


def test_padding_keeps_the_geometry(scene):
    _, pair = scene
    ref = pair.ref_view()
    big = padded_view(ref, 10)
    assert big.shape == (148, 148)
    np.testing.assert_array_equal(big.depth[10:-10, 10:-10], ref.depth)
    # a pixel keeps its ray: u' = u + pad under K' = K with the principal point moved
    np.testing.assert_allclose(big.K[:2, 2], ref.K[:2, 2] + 10)
    with pytest.raises(InputError):
        padded_view(ref, -1)


def test_an_empty_virtual_view_keeps_the_rendered_reference(scene, tmp_path):
    _, pair = scene
    tiny = PairRecord(**{**pair.__dict__, "ref_mask": np.zeros_like(pair.ref_mask)})
    tiny.ref_mask[62:66, 62:67] = True  # 20 pixels: a view, too small to learn from
    assert virtual_pair(tiny, 70.0) is None
    with ShardWriter(tmp_path / "src", {"seed": 0}, [{"object_id": 3, "name": "o"}], 2) as w:
        for p in (pair, tiny, pair):
            w.add(p)
    src = PairDataset(tmp_path / "src")
    out = dict(virtual_pairs(src, seed=5))
    assert sorted(out) == [0, 1, 2]
    np.testing.assert_array_equal(out[1]["ref_mask"], src[1].ref_mask)  # kept as rendered
    assert not np.array_equal(out[0]["ref_mask"], src[0].ref_mask)
    # each pair's angle is drawn from (seed, i): a resumed run makes the same pairs
    again = dict(virtual_pairs(src, seed=5, start=2))
    np.testing.assert_array_equal(again[2]["ref_T_cam_obj"], out[2]["ref_T_cam_obj"])
    other = dict(virtual_pairs(src, seed=6, start=2))
    assert not np.allclose(other[2]["ref_T_cam_obj"], out[2]["ref_T_cam_obj"])
    with pytest.raises(InputError):
        list(virtual_pairs(src, seed=5, angle_deg=(90.0, 60.0)))


def test_the_generate_command_writes_and_resumes(scene, tmp_path):
    from coordar_cli.main import main

    _, pair = scene
    with ShardWriter(tmp_path / "src", {"seed": 0}, [{"object_id": 3, "name": "o"}], 2) as w:
        for _ in range(3):
            w.add(pair)
    args = ["generate", "--virtual-from", str(tmp_path / "src"), "--seed", "1",
            "--out", str(tmp_path / "virt"), "--shard-size", "2"]
    assert main(args + ["--pairs", "2"]) == 0
    assert len(PairDataset(tmp_path / "virt")) == 2
    assert main(args + ["--pairs", "2"]) == 2  # exists: needs --resume
    assert main(args + ["--pairs", "3", "--resume"]) == 2  # another config
    first = PairDataset(tmp_path / "virt")[1]
    assert first.rot_deg < 45.0  # the source pairs' 70 degrees, turned towards the query
    assert main(["generate", "--pairs", "2", "--out", str(tmp_path / "x")]) == 2  # no source
