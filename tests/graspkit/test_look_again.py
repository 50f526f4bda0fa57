"""Knowing when to look again: the calibrated policy, the pipeline's look loop and the trials'
looks and gave-up counts, with scripted stand-in estimators."""

import math
import os

import numpy as np
import pytest

from coordar.errors import InputError
from coordar.geometry.transforms import invert, look_at, make_transform
from coordar.types import LookAgainPolicy, PoseEstimate, RGBDView
from graspkit.kinematics import PandaKinematics
from graspkit.pipeline import LOW_CONFIDENCE, NO_POSE, GraspPipeline, PipelineConfig
from graspkit.trials import ObjectPlanner, TrialConfig, run_trial, summarize
from sim_scenes.objects import library

from .conftest import ROBOT_BASE, reference_views
from .test_trials import write_box_obj

BOX = (0.025, 0.02, 0.03)
T_WORLD_OBJ = make_transform(np.eye(3), [0.0, 0.0, 0.03])
SURE, UNSURE = (0.95, 0.9), (0.2, 0.05)   # (confidence, margin)


def _estimate(T_cam_obj, confidence, margin):
    return PoseEstimate(T_cam_obj=T_cam_obj, reference_index=0, confidence=confidence,
                        inlier_ratio=1.0, margin=margin)


class Scripted:
    """Returns the true pose with the scripted (confidence, margin) of each call in turn (the
    last repeated); remembers the cameras it was shown."""

    def __init__(self, *scores):
        self.scores = list(scores)
        self.cameras = []

    def estimate(self, query, references):
        self.cameras.append(query.T_world_cam)
        conf, margin = self.scores[min(len(self.cameras), len(self.scores)) - 1]
        T_cam_obj = (query.T_cam_obj if query.T_cam_obj is not None
                     else invert(query.T_world_cam) @ T_WORLD_OBJ)
        return _estimate(T_cam_obj, conf, margin)


def test_policy_refuses_a_low_confidence_estimate_and_accepts_a_high_one():
    for refs in (1, 8):
        policy = LookAgainPolicy.calibrated(refs)
        assert not policy.accepts(_estimate(np.eye(4), *UNSURE)), refs
        assert policy.why_not(_estimate(np.eye(4), *UNSURE)), refs
        assert policy.accepts(_estimate(np.eye(4), *SURE)), refs
        assert policy.why_not(_estimate(np.eye(4), *SURE)) is None
    # one reference: the margin tells right from wrong; several: the confidence
    assert "margin" in LookAgainPolicy.calibrated(1).why_not(_estimate(np.eye(4), 0.9, 0.1))
    assert LookAgainPolicy.calibrated(8).accepts(_estimate(np.eye(4), 0.9, 0.1))
    assert not LookAgainPolicy.calibrated(8).accepts(_estimate(np.eye(4), 0.3, 1.0))
    assert LookAgainPolicy() == LookAgainPolicy.accept_all()
    policy = LookAgainPolicy.calibrated(8)
    assert not policy.accepts_scores(float("nan"), 1.0)      # NaN never passes
    strict = LookAgainPolicy(min_confidence=0.5, min_margin=0.2, min_product=0.0)
    assert strict.why_not(_estimate(np.eye(4), 0.9, 0.1)) == "margin 0.100 < 0.2"
    assert LookAgainPolicy.score(_estimate(np.eye(4), 0.5, 0.4)) == pytest.approx(0.2)
    assert LookAgainPolicy.accept_all().accepts(_estimate(np.eye(4), 0.0, 0.0))


def test_policy_and_config_refuse_bad_values():
    with pytest.raises(InputError, match="min_product"):
        LookAgainPolicy(min_product=1.5)
    with pytest.raises(InputError, match="min_confidence"):
        LookAgainPolicy(min_confidence=-0.1)
    with pytest.raises(InputError, match="references"):
        LookAgainPolicy.calibrated(0)
    with pytest.raises(InputError, match="max_looks"):
        PipelineConfig(max_looks=0)
    with pytest.raises(InputError, match="look_again"):
        PipelineConfig(look_again=0.5)


# -- the pipeline's loop ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def pipeline_parts():
    return reference_views(BOX), PandaKinematics()


def _views(n):
    """Look callback over ``n`` distinct cameras around the box (None past them)."""
    cameras = [look_at([0.35 * np.cos(a), 0.35 * np.sin(a), 0.45], [0.0, 0.0, 0.02])
               for a in np.linspace(-0.8, 0.8, n)]
    rgb = np.zeros((24, 32, 3), np.uint8)
    depth = np.full((24, 32), 0.5, np.float32)
    mask = np.zeros((24, 32), bool)
    mask[8:16, 10:20] = True
    K = np.array([[30.0, 0, 15.5], [0, 30.0, 11.5], [0, 0, 1]])
    return cameras, lambda i: (RGBDView(rgb, depth, mask, K, T_world_cam=cameras[i])
                               if i < n else None)


def _pipeline(parts, estimator, **config):
    refs, kin = parts
    return GraspPipeline(refs, estimator, kin, ROBOT_BASE,
                         PipelineConfig(runtime_seeds=0, **config), support_height_m=0.0)


def test_second_look_when_the_first_is_unsure(pipeline_parts):
    est = Scripted(UNSURE, SURE)
    cameras, look = _views(3)
    plan = _pipeline(pipeline_parts, est).plan_looks(look)
    assert plan.ok, plan.detail
    assert plan.looks == 2 and len(est.cameras) == 2
    assert plan.look_scores == pytest.approx([0.2 * 0.05, 0.95 * 0.9])
    np.testing.assert_allclose(plan.T_world_cam, cameras[1])    # planned from the second view
    np.testing.assert_allclose(plan.T_world_obj, T_WORLD_OBJ, atol=1e-9)
    assert not np.allclose(est.cameras[0], est.cameras[1])      # the camera moved


def test_never_sure_gives_up_with_the_reason(pipeline_parts):
    est = Scripted((0.2, 0.05), (0.3, 0.1), (0.1, 0.1))
    cameras, look = _views(5)
    plan = _pipeline(pipeline_parts, est, max_looks=3).plan_looks(look)
    assert not plan.ok and plan.refused and plan.decline_reason == LOW_CONFIDENCE
    assert plan.looks == 3 and len(est.cameras) == 3
    assert "gave up after 3 looks" in plan.detail and "0.03" in plan.detail
    assert plan.pose.confidence == 0.3                         # the best-scored look is kept
    np.testing.assert_allclose(plan.T_world_cam, cameras[1])
    assert plan.T_world_grip is None and plan.q_grasp is None   # nothing to grasp with


def test_an_unseen_viewpoint_is_a_look_without_an_estimate(pipeline_parts):
    est = Scripted(SURE)
    cameras, look = _views(2)
    plan = _pipeline(pipeline_parts, est).plan_looks(lambda i: None if i == 0 else look(i))
    assert plan.ok and plan.looks == 2 and math.isnan(plan.look_scores[0])
    plan = _pipeline(pipeline_parts, est).plan_looks(lambda i: None)
    assert plan.decline_reason == NO_POSE and plan.refused and plan.looks == 3


def test_look_again_off_acts_on_the_first_estimate(pipeline_parts):
    est = Scripted(UNSURE)
    _, look = _views(3)
    plan = _pipeline(pipeline_parts, est).plan_looks(look, max_looks=1,
                                                     policy=LookAgainPolicy.accept_all())
    assert plan.ok and plan.looks == 1 and len(est.cameras) == 1
    with pytest.raises(InputError, match="max_looks"):
        _pipeline(pipeline_parts, est).plan_looks(look, max_looks=0)


# -- trials -------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def box_objects(tmp_path_factory):
    folder = tmp_path_factory.mktemp("look_box")
    write_box_obj(os.path.join(folder, "box.obj"), (0.045, 0.035, 0.05))
    return library(str(folder)).objects


def _trial(objects, estimator, **config):
    cfg = TrialConfig(refs=6, distractors=(1, 2), snapshots=0, **config)
    planner = ObjectPlanner(cfg, {}, PandaKinematics(), seed=3)
    # the "gt" source lets the stand-in see the true pose: it scripts only the scores
    return run_trial(0, objects[0], objects, "gt", planner, seed=3, estimator=estimator)


@pytest.mark.slow
def test_trial_takes_two_looks_when_the_first_is_unsure(box_objects):
    est = Scripted(UNSURE, SURE)
    rec = _trial(box_objects, est, look_again=True)
    assert rec.looks == 2 and len(est.cameras) == 2, rec.detail
    assert not rec.gave_up and rec.failure is None and rec.success, rec.detail
    assert rec.look_scores == pytest.approx([0.01, 0.855])
    assert rec.confidence == 0.95 and rec.rot_err_deg < 1e-3    # the error of the look used


@pytest.mark.slow
def test_trial_that_never_gets_sure_gives_up_apart_from_the_failures(box_objects):
    rec = _trial(box_objects, Scripted(UNSURE), look_again=True)
    assert rec.gave_up and rec.failure == LOW_CONFIDENCE and not rec.picked
    assert rec.looks == PipelineConfig().max_looks and "gave up" in rec.detail
    row = summarize([rec], "gt")
    assert (row["success_rate"], row["gave_up_rate"], row["failure_rate"]) == (0.0, 100.0, 0.0)
    assert row["failure_reasons"] == {} and row["gave_up_reasons"] == {LOW_CONFIDENCE: 1}
    assert row["mean_looks"] == 3.0
    off = _trial(box_objects, Scripted(UNSURE), look_again=False)
    assert off.looks == 1 and not off.gave_up           # off: the unsure estimate is acted on


def test_cli_look_again_flag():
    from coordar_cli.graspkit_main import build_parser

    parser = build_parser()
    assert parser.parse_args(["trials", "--out", "x"]).look_again == "off"
    args = parser.parse_args(["trials", "--look-again", "on", "--max-looks", "2", "--out", "x"])
    assert args.look_again == "on" and args.max_looks == 2
    assert parser.parse_args(["trials", "--look-again", "fuse", "--out", "x"]).look_again == "fuse"
    with pytest.raises(SystemExit):
        parser.parse_args(["trials", "--look-again", "maybe", "--out", "x"])


# -- the looks combined -------------------------------------------------------------------------
HALF_TURN_X = np.diag([1.0, -1.0, -1.0, 1.0])
T_WORLD_KNOB = make_transform(np.eye(3), [0.0, 0.0, 0.03])   # the box resting on the table


@pytest.fixture(scope="module")
def knob_box():
    """References and two query views of a box whose half turn about x only a view from
    behind tells apart (``tests.synthetic.box_with_back_knob``): front (ambiguous), back."""
    from dataclasses import replace

    from tests.synthetic import box_with_back_knob, camera_pose_on_sphere, render_view

    mesh = box_with_back_knob()
    refs = [render_view(mesh, camera_pose_on_sphere(az, el))
            for az, el in ((0, 30), (90, 30), (180, 30), (270, 30), (135, -25), (315, -25))]
    views = []
    for az, el in ((0, 0), (180, 25)):
        T_cam_obj = camera_pose_on_sphere(az, el, 0.45)
        views.append(replace(render_view(mesh, T_cam_obj), T_cam_obj=None,
                             T_world_cam=T_WORLD_KNOB @ invert(T_cam_obj)))
    return refs, views


class HalfTurnUnsure:
    """Chooses the half-turned pose with a near-zero margin at every look, the true pose its
    equal runner-up (a close call it cannot settle alone)."""

    def __init__(self, margin=0.0):
        self.margin = margin
        self.cameras = []

    def estimate(self, query, references):
        from coordar.types import Hypothesis

        self.cameras.append(query.T_world_cam)
        T_true = invert(query.T_world_cam) @ T_WORLD_KNOB
        T_turned = T_true @ HALF_TURN_X
        return PoseEstimate(T_cam_obj=T_turned, reference_index=0, confidence=0.8,
                            inlier_ratio=1.0, margin=self.margin,
                            hypotheses=[Hypothesis(T_turned, 0, 1.0, 1.0, score=0.5),
                                        Hypothesis(T_true, 1, 1.0, 1.0, score=0.5)])


def _knob_pipeline(knob_box, estimator, **config):
    refs, _ = knob_box
    return GraspPipeline(refs, estimator, PandaKinematics(), ROBOT_BASE,
                         PipelineConfig(runtime_seeds=0, fuse_looks=True, **config),
                         support_height_m=0.0)


def _angle_deg(T_a, T_b):
    from coordar.geometry.transforms import rotation_angle

    return float(np.degrees(rotation_angle(T_a, T_b)))


def test_combined_looks_settle_a_half_turn_neither_look_settles_alone(knob_box):
    _, views = knob_box
    est = HalfTurnUnsure()
    plan = _knob_pipeline(knob_box, est).plan_looks(lambda i: views[i] if i < 2 else None)
    assert len(est.cameras) == 2 and plan.looks == 2          # the first look was a close call
    # both looks chose the half turn; scored in both views, the true pose wins
    assert _angle_deg(plan.T_world_obj, T_WORLD_KNOB) < 1e-6
    assert _angle_deg(plan.T_world_obj, T_WORLD_KNOB @ HALF_TURN_X) == pytest.approx(180.0)
    np.testing.assert_allclose(plan.T_world_cam, views[1].T_world_cam)  # in the last camera
    np.testing.assert_allclose(plan.T_world_cam @ plan.pose.T_cam_obj, T_WORLD_KNOB, atol=1e-9)
    assert plan.pose.margin >= PipelineConfig().fuse_policy.min_margin
    assert plan.look_scores[0] == 0.0 and plan.look_scores[1] > 0.0
    assert plan.ok, plan.detail
    # each look judged alone, the same estimator's half turn would be acted on
    alone = _knob_pipeline(knob_box, HalfTurnUnsure()).plan_looks(
        lambda i: views[i], fuse=False, max_looks=1, policy=LookAgainPolicy.accept_all())
    assert _angle_deg(alone.T_world_obj, T_WORLD_KNOB) == pytest.approx(180.0)


def test_a_sure_first_look_is_grasped_without_combining(knob_box):
    _, views = knob_box
    est = HalfTurnUnsure(margin=0.9)
    plan = _knob_pipeline(knob_box, est).plan_looks(lambda i: views[i])
    assert len(est.cameras) == 1 and plan.looks == 1 and "fuse" not in plan.timing_ms
    assert _angle_deg(plan.T_world_obj, T_WORLD_KNOB) == pytest.approx(180.0)  # as estimated


def test_combined_looks_give_up_when_the_last_estimate_is_refused(knob_box):
    _, views = knob_box
    plan = _knob_pipeline(knob_box, HalfTurnUnsure(), max_looks=2,
                          fuse_final=LookAgainPolicy(min_margin=0.99),
                          fuse_policy=LookAgainPolicy(min_margin=0.99)).plan_looks(
        lambda i: views[i])
    assert plan.refused and plan.decline_reason == LOW_CONFIDENCE and plan.looks == 2
    assert "gave up after 2 looks" in plan.detail and "combined" in plan.detail
    assert plan.T_world_grip is None
    # no look seen at all: no pose
    plan = _knob_pipeline(knob_box, HalfTurnUnsure()).plan_looks(lambda i: None)
    assert plan.decline_reason == NO_POSE and plan.looks == 3


def test_fuse_settings_and_inputs_are_checked(knob_box):
    with pytest.raises(InputError, match="fuse_policy"):
        PipelineConfig(fuse_policy=0.1)
    with pytest.raises(InputError, match="fuse_final"):
        PipelineConfig(fuse_final=None)
    with pytest.raises(InputError, match="fuse_candidates"):
        PipelineConfig(fuse_candidates=0)
    pipeline = _knob_pipeline(knob_box, HalfTurnUnsure())
    with pytest.raises(InputError, match="looks"):
        pipeline.fuse_looks([])
    _, views = knob_box
    from dataclasses import replace

    estimate = HalfTurnUnsure().estimate(views[0], [])
    with pytest.raises(InputError, match=r"looks\[0\]"):
        pipeline.fuse_looks([(replace(views[0], T_world_cam=None), estimate)])
