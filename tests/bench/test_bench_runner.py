"""MethodRunner, CaseEvaluator and BenchCase on analytic scenes (Open3D raycast renders)."""

import numpy as np
import pytest

from coordar.bench.cases import BenchCase
from coordar.bench.runner import (
    O3D_SELECTORS, CaseEvaluator, MethodRunner, Outcome, Variant, choose, make_record, run_cases,
)
from coordar.errors import EstimationError, InputError
from coordar.estimator import PoseEstimator
from coordar.geometry.transforms import axis_angle_to_matrix, make_transform
from coordar.metrics import MeshDepthRenderer, evaluate_pose
from coordar.bench.oracles import GroundTruthRocNet
from coordar.types import Hypothesis, RGBDView
from tests.synthetic import asymmetric_object, camera_pose_on_sphere, render_view


def surface_points(mesh, n: int) -> np.ndarray:
    """(n, 3) points uniformly by area on the mesh (deterministic)."""
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.triangles)
    tri = v[f]  # (F, 3, 3)
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    rng = np.random.default_rng(0)
    idx = rng.choice(len(f), n, p=area / area.sum())
    a, b = rng.random((2, n, 1))
    flip = (a + b) > 1
    a, b = np.where(flip, 1 - a, a), np.where(flip, 1 - b, b)
    return tri[idx, 0] + a * (tri[idx, 1] - tri[idx, 0]) + b * (tri[idx, 2] - tri[idx, 0])


@pytest.fixture(scope="module")
def case():
    mesh = asymmetric_object()
    refs = [render_view(mesh, camera_pose_on_sphere(az, 35)) for az in (0, 150)]
    T_gt = camera_pose_on_sphere(40, 45, 0.45)
    q = render_view(mesh, T_gt)
    return BenchCase(
        case_id=7, object_name="l-shape", diameter_m=0.13, symmetric=False,
        model_points=surface_points(mesh, 1000), mesh_vertices=np.asarray(mesh.vertices),
        mesh_triangles=np.asarray(mesh.triangles), query=RGBDView(q.rgb, q.depth, q.mask, q.K),
        T_cam_obj_gt=T_gt, references=tuple(refs), single_ref_index=1, visib_fract=0.9)


def test_case_rot_deg_is_the_angle_to_the_single_reference(case):
    assert case.k == 2 and case.single_reference is case.references[1]
    assert 0 < case.rot_deg < 180 and case.rot_deg == case.ref_rot_deg[1]


def test_case_round_trip(case, tmp_path):
    path = tmp_path / "case.npz"
    case.save(path)
    back = BenchCase.load(path)
    assert back.case_id == 7 and back.object_name == "l-shape" and back.single_ref_index == 1
    np.testing.assert_array_equal(back.query.depth, case.query.depth)
    np.testing.assert_array_equal(back.references[0].rgb, case.references[0].rgb)
    np.testing.assert_allclose(back.T_cam_obj_gt, case.T_cam_obj_gt)
    assert back.query.T_cam_obj is None and back.rot_deg == pytest.approx(case.rot_deg)


def test_case_refuses_a_query_that_carries_its_answer(case):
    leaky = RGBDView(case.query.rgb, case.query.depth, case.query.mask, case.query.K,
                     T_cam_obj=case.T_cam_obj_gt)
    with pytest.raises(InputError, match="query.T_cam_obj"):
        BenchCase(0, "x", 0.1, False, case.model_points, case.mesh_vertices, case.mesh_triangles,
                  leaky, case.T_cam_obj_gt, case.references)
    with pytest.raises(InputError, match="single_ref_index"):
        BenchCase(0, "x", 0.1, False, case.model_points, case.mesh_vertices, case.mesh_triangles,
                  case.query, case.T_cam_obj_gt, case.references, single_ref_index=2)


def test_gt_roc_runner_fills_every_variant_with_exact_poses(case):
    net = GroundTruthRocNet(resolution=64)
    runner = MethodRunner("gt-roc", PoseEstimator(net).with_config(refine_icp=False,
                                                                    virtual_views=0),
                          ground_truth_net=net)
    assert [v.selector for v in runner.variants(2)] == [
        "single", "miou", "fused", "fused+color", "confidence", "miou+confidence", "oracle"]
    assert [v.refs for v in runner.variants(1)] == [1]
    records = run_cases([case], [runner])
    assert [(r["refs"], r["selector"]) for r in records] == [
        (1, "single"), (2, "miou"), (2, "fused"), (2, "fused+color"), (2, "confidence"),
        (2, "miou+confidence"), (2, "oracle")]
    for r in records:
        assert r["ok"] and r["add_m"] < 1e-3 and r["ms"] > 0
        assert max(r["vsd"]) < 0.05 and r["mspd_px"] < 1.0
    assert records[0]["reference_index"] == 1


class Failing:
    def estimate(self, query, references, selector="miou"):
        raise EstimationError("no reference gave a pose hypothesis")


def test_a_failed_estimate_is_a_recorded_miss(case):
    got = []
    records = run_cases([case], [MethodRunner("broken", Failing())], on_record=got.append)
    assert got == records and len(records) == 7
    for r in records:
        assert not r["ok"] and r["add_m"] is None and r["vsd"] == [1.0] * 10
        assert "EstimationError" in r["error"]


def test_resume_skips_methods_whose_variants_are_done(case):
    runner = MethodRunner("broken", Failing())
    done = {(case.case_id, *v.key) for v in runner.variants(case.k)}
    assert run_cases([case], [runner], done=done) == []


def test_fitness_selector_takes_the_best_icp_fitness(case):
    hyps = [Hypothesis(np.eye(4), 0, 0.3, float("nan")), Hypothesis(np.eye(4), 1, 0.9,
                                                                    float("nan"))]
    assert choose(hyps, case.query, list(case.references), "fitness", None) == 1
    assert hyps[1].score == pytest.approx(0.9)
    assert "fitness" in O3D_SELECTORS


def test_the_oracle_row_is_the_smallest_add_against_the_cases_truth(case):
    """The bench's oracle chooses among the estimate's hypotheses with the case's ground truth;
    its scores are minus the ADD (metres), and nothing else may reach the truth."""
    T_gt = case.T_cam_obj_gt
    turned = T_gt @ make_transform(axis_angle_to_matrix([0, 0, 1], np.deg2rad(30)), [0, 0, 0])
    shifted = T_gt.copy()
    shifted[:3, 3] += [0.01, 0.0, 0.0]
    hyps = [Hypothesis(T, i, 1.0, 1.0) for i, T in enumerate([turned, shifted, T_gt])]
    truth = (T_gt, case.model_points)
    assert choose(hyps, case.query, list(case.references), "oracle", truth) == 2
    # a pure 1 cm shift moves every model point by 1 cm; the exact pose has no error
    assert hyps[1].score == pytest.approx(-0.01) and hyps[2].score == pytest.approx(0.0)
    assert hyps[0].score < hyps[1].score
    with pytest.raises(InputError, match="ground_truth"):
        choose(hyps, case.query, list(case.references), "oracle", None)


@pytest.mark.parametrize("shift", [[0.0, 0.0, 0.0], [0.02, -0.01, 0.01], [0.3, 0.0, 0.0]])
def test_windowed_vsd_equals_the_full_frame_vsd(case, shift):
    """The fast path (VSD inside the window of both meshes) against evaluate_pose's full frame;
    the last estimate lies mostly outside the image."""
    T_est = case.T_cam_obj_gt @ make_transform(axis_angle_to_matrix([1, 2, 0], 0.3), [0, 0, 0])
    T_est[:3, 3] += shift
    fast = CaseEvaluator().evaluate(case, T_est)
    slow = evaluate_pose(T_est, case.T_cam_obj_gt, case.model_points, case.diameter_m,
                         K=case.query.K, depth_test=case.query.depth,
                         mesh=MeshDepthRenderer(case.mesh_vertices, case.mesh_triangles))
    np.testing.assert_allclose(fast.vsd, slow.vsd, atol=1e-12)
    assert fast.add_m == pytest.approx(slow.add_m) and fast.mspd_px == pytest.approx(slow.mspd_px)


def test_record_is_json_safe_for_a_miss(case):
    import json

    errors = CaseEvaluator().evaluate(case, None)
    rec = make_record(case, Variant("m", None, 1, "single"), Outcome(None, 5.0, error="x"),
                      errors)
    json.dumps(rec, allow_nan=False)
    assert rec["add_m"] is None and rec["T_est"] is None and rec["rot_deg"] == case.rot_deg
