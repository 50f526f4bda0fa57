"""The estimator's plumbing (crops, frames, solver, selector) with a ground-truth ROC network."""

import numpy as np
import pytest

from coordar.errors import EstimationError, InputError
from coordar.estimator import PoseEstimator
from coordar.geometry.transforms import rotation_angle
from coordar.bench.oracles import GroundTruthRocNet
from coordar.types import RGBDView


def test_gt_roc_network_recovers_pose_through_crops(views):
    refs, query, T_gt = views
    net = GroundTruthRocNet(resolution=64)
    net.set_ground_truth(T_gt)
    # the plumbing alone (no ICP): an exact ROC map must give the exact pose
    est = PoseEstimator(net).with_config(refine_icp=False).estimate(query, refs, selector="miou")
    assert np.linalg.norm(est.T_cam_obj[:3, 3] - T_gt[:3, 3]) < 1e-3
    assert np.rad2deg(rotation_angle(est.T_cam_obj, T_gt)) < 0.5
    assert len(est.hypotheses) == 3 and all(np.isfinite(h.score) for h in est.hypotheses)
    assert est.roc_map.shape == (64, 64, 3)
    assert 0.0 <= est.confidence <= 1.0
    # the three references' exact hypotheses are one answer: nothing different on offer
    assert est.margin == 1.0
    assert set(est.timing_ms) >= {"network", "pose", "select", "total"}
    # the selection tolerances are the estimator's: none agrees to a nanometre, so the exact
    # pose explains nothing
    from coordar.selection.config import SelectionConfig

    strict = PoseEstimator(net).with_config(refine_icp=False,
                                            selection=SelectionConfig(depth_tol_d=1e-8))
    assert strict.estimate(query, refs, selector="miou").confidence < 0.01 < est.confidence


def test_reference_without_pose_is_skipped_with_reason(views):
    refs, query, T_gt = views
    unposed = RGBDView(rgb=refs[1].rgb, depth=refs[1].depth, mask=refs[1].mask, K=refs[1].K)
    net = GroundTruthRocNet(resolution=64)
    net.set_ground_truth(T_gt)
    est = PoseEstimator(net).with_config(virtual_views=0).estimate(query, [refs[0], unposed])
    assert est.reference_index == 0 and "T_cam_obj" in est.skipped[1]
    with pytest.raises(EstimationError, match="no usable reference"):
        PoseEstimator(net).estimate(query, [unposed])


def test_bad_arguments(views):
    refs, query, T_gt = views
    est = PoseEstimator(GroundTruthRocNet(resolution=64))
    with pytest.raises(InputError, match="references"):
        est.estimate(query, [])
    with pytest.raises(InputError, match="query"):
        est.estimate("query.npz", refs)


def test_gated_icp_keeps_an_exact_pose_exact(views):
    refs, query, T_gt = views
    net = GroundTruthRocNet(resolution=64)
    net.set_ground_truth(T_gt)
    est = PoseEstimator(net).with_config(refine_icp=True, virtual_views=0).estimate(query, refs[0])
    assert np.linalg.norm(est.T_cam_obj[:3, 3] - T_gt[:3, 3]) < 2e-3
    assert np.rad2deg(rotation_angle(est.T_cam_obj, T_gt)) < 1.0
    assert est.confidence > 0.3  # a correct pose explains the query


def test_icp_onto_the_fused_references_corrects_a_rotated_roc_map(views, served):
    from coordar.geometry.transforms import axis_angle_to_matrix

    refs, query, T_gt = views
    net = GroundTruthRocNet(resolution=64)
    net.set_ground_truth(T_gt)
    est = PoseEstimator(net).with_config(refine_icp=True, symmetry_flips=False)
    preds = est.predict(query, refs)
    # every prediction 6 degrees off: the exact ROC maps rotated about the frame centre
    R = axis_angle_to_matrix(np.array([0.3, 1.0, 0.2]), np.deg2rad(6.0))
    for pred in preds:
        pred.roc = (pred.roc - 0.5) @ R.T + 0.5
    raw_err = np.rad2deg(rotation_angle(est.solve(preds[0], refs[0]).T_query_obj, T_gt))
    est.predict = served(preds, refs)
    out = est.estimate(query, refs)
    assert raw_err > 4.0  # the perturbation is really there
    # the gated ICP of every hypothesis onto the three views' fused surface pins the pose down
    for h in out.hypotheses:
        assert np.rad2deg(rotation_angle(h.T_cam_obj, T_gt)) < 0.3, raw_err
        assert np.linalg.norm(h.T_cam_obj[:3, 3] - T_gt[:3, 3]) < 1e-3


def test_virtual_views_add_hypotheses_for_a_single_reference_only(views):
    refs, query, T_gt = views
    net = GroundTruthRocNet(resolution=64)  # each virtual view's map from its own pose
    net.set_ground_truth(T_gt)
    # 2 turned and 2 rolled virtual views
    est = PoseEstimator(net).with_config(refine_icp=False, virtual_views=2, virtual_angle_deg=40,
                                         symmetry_flips=False,
                                         early_stop_score=0.0)
    out = est.estimate(query, refs[0], selector="fused+color")
    assert sorted(h.view for h in out.hypotheses) == [0, 1, 2, 3, 4]
    assert all(h.reference_index == 0 for h in out.hypotheses) and not out.skipped
    # every view's exact ROC map gives the pose: the virtual views are posed consistently
    for h in out.hypotheses:
        assert np.rad2deg(rotation_angle(h.T_cam_obj, T_gt)) < 1.0
        assert np.linalg.norm(h.T_cam_obj[:3, 3] - T_gt[:3, 3]) < 3e-3
    # several references: no virtual views
    net.set_ground_truth(T_gt)
    assert [h.view for h in est.estimate(query, refs[:2]).hypotheses] == [0, 0]


def test_margin_over_the_flips_of_an_exact_pose(views):
    refs, query, T_gt = views
    net = GroundTruthRocNet(resolution=64)
    net.set_ground_truth(T_gt)
    # the default's flips and selector, every stage run
    est = PoseEstimator(net).with_config(early_stop_score=0.0).estimate(query, refs)
    assert np.rad2deg(rotation_angle(est.T_cam_obj, T_gt)) < 1.0
    assert any(h.flip for h in est.hypotheses)
    # the half-turned poses are different answers, and on this asymmetric object they explain
    # the views clearly worse than the true pose (0.70 here)
    assert 0.4 < est.margin < 1.0



def test_the_estimator_takes_no_ground_truth(views):
    """The oracle is the benchmark's (coordar.bench.oracles): the runtime API cannot see the
    truth, neither as an argument nor as a selector."""
    refs, query, T_gt = views
    net = GroundTruthRocNet(resolution=64)
    net.set_ground_truth(T_gt)
    est = PoseEstimator(net)
    with pytest.raises(TypeError, match="ground_truth"):
        est.estimate(query, refs, ground_truth=(T_gt, np.zeros((1, 3))))
    with pytest.raises(InputError, match="oracle.*benchmark"):
        est.estimate(query, refs, selector="oracle")
