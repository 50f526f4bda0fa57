"""``coordar demo`` and ``coordar track`` end to end in their reduced modes, with a tiny
untrained checkpoint: they run, write every picture and the report keys (accuracy is not
checked; the ground-truth run checks the grasp path)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from coordar_cli.main import main
from coordar_cli.commands import demo, track


def _check_pictures(out, names):
    for name in names:
        img = cv2.imread(str(out / name))
        assert img is not None and img.shape[0] > 50 and img.shape[1] > 50, name


@pytest.mark.slow
def test_demo_quick_writes_pictures_and_report(tiny_checkpoint, tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--quick", "--checkpoint", tiny_checkpoint, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    for words in ("[1/6]", "[6/6]", "Result", "pose:", "grasp:", "timings:"):
        assert words in printed
    _check_pictures(out, demo.PICTURES)
    report = json.loads((out / "report.json").read_text())
    assert set(demo.REPORT_KEYS) <= set(report)
    assert report["refs"] == 4 and report["object"]["name"] == "duck"
    assert set(report["pictures"]) == {p[:-4] for p in demo.PICTURES}
    pose, grasp = report["pose"], report["grasp"]
    assert {"rot_err_deg", "trans_err_mm", "add_m", "add_over_diameter",
            "T_cam_obj_gt"} <= set(pose)
    assert {"planned", "decline_reason", "picked", "placed", "success"} <= set(grasp)
    if pose["T_cam_obj_est"] is not None:
        hyps = report["selection"]["hypotheses"]
        assert len(hyps) >= 1 and all(np.isfinite(h["score"]) for h in hyps)


@pytest.mark.slow
def test_demo_with_the_true_pose_picks_and_places(tiny_checkpoint, tmp_path, monkeypatch):
    """The grasp half of the demo on its own: the network's answer replaced by the truth."""
    import graspkit.trials
    from coordar.estimator import PoseEstimator

    truth = {}
    capture = graspkit.trials.capture_query

    def capture_and_remember(*args, **kwargs):
        view = capture(*args, **kwargs)
        truth["T"] = view.T_cam_obj
        return view

    estimate = PoseEstimator.estimate

    def true_estimate(self, query, references, selector="miou"):
        assert query.T_cam_obj is None  # the demo never lets the estimator see the truth
        result = estimate(self, query, references, selector)
        result.T_cam_obj, result.confidence = truth["T"], 1.0
        return result

    monkeypatch.setattr(graspkit.trials, "capture_query", capture_and_remember)
    monkeypatch.setattr(PoseEstimator, "estimate", true_estimate)
    out = tmp_path / "demo_gt"
    assert main(["demo", "--quick", "--checkpoint", tiny_checkpoint, "--out", str(out)]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["pose"]["rot_err_deg"] < 1e-3 and report["pose"]["correct_at_0.1d"]
    assert report["grasp"]["planned"] and report["grasp"]["success"], report["grasp"]
    grasp_png = cv2.imread(str(out / "grasp.png"))
    assert grasp_png.shape[1] > 2 * 600  # planned grasp and the scene after, side by side


@pytest.mark.slow
def test_demo_with_onboarded_references_works_in_their_frame(tiny_checkpoint, tmp_path,
                                                            monkeypatch):
    """References from the arm's wrist camera: the estimate comes back in the onboarded frame,
    the grasp is planned in it, and the report maps it onto the mesh with the truth."""
    import graspkit.onboard
    import graspkit.trials
    from coordar.estimator import PoseEstimator

    truth = {}
    capture, onboard_in_sim = graspkit.trials.capture_query, graspkit.onboard.onboard_in_sim

    def capture_and_remember(*args, **kwargs):
        view = capture(*args, **kwargs)
        truth["T_cam_mesh"] = view.T_cam_obj
        return view

    def onboard_and_remember(*args, **kwargs):
        onboarding, T_mesh_obj = onboard_in_sim(*args, **kwargs)
        truth["T_mesh_obj"] = T_mesh_obj
        return onboarding, T_mesh_obj

    estimate = PoseEstimator.estimate

    def true_estimate(self, query, references, selector="miou"):
        result = estimate(self, query, references, selector)
        # the truth in the references' (onboarded) frame
        result.T_cam_obj = truth["T_cam_mesh"] @ truth["T_mesh_obj"]
        result.confidence = 1.0
        return result

    monkeypatch.setattr(graspkit.trials, "capture_query", capture_and_remember)
    monkeypatch.setattr(graspkit.onboard, "onboard_in_sim", onboard_and_remember)
    monkeypatch.setattr(PoseEstimator, "estimate", true_estimate)
    out = tmp_path / "demo_onboard"
    assert main(["demo", "--quick", "--references", "onboard", "--checkpoint", tiny_checkpoint,
                 "--out", str(out)]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["references"] == "onboard" and report["refs"] == 4
    assert not np.allclose(truth["T_mesh_obj"], np.eye(4))  # not the mesh frame
    assert report["pose"]["rot_err_deg"] < 1e-3 and report["pose"]["trans_err_mm"] < 1e-3
    assert report["grasp"]["planned"] and report["grasp"]["success"], report["grasp"]


def test_demo_without_a_checkpoint_says_what_to_do(tmp_path, capsys):
    missing = str(tmp_path / "nothing_here")
    assert main(["demo", "--quick", "--checkpoint", missing, "--out", str(tmp_path)]) == 2
    assert "--checkpoint" in capsys.readouterr().err


@pytest.mark.slow
def test_track_quick_writes_plot_and_json(tiny_checkpoint, tmp_path, capsys):
    out = tmp_path / "track"
    assert main(["track", "--quick", "--checkpoint", tiny_checkpoint, "--out", str(out)]) == 0
    assert "ADD AUC" in capsys.readouterr().out
    _check_pictures(out, ["errors.png", "frames.png"])
    report = json.loads((out / "track.json").read_text())
    assert set(track.REPORT_KEYS) <= set(report)
    assert len(report["per_frame"]) == report["frames"] - 1 == 3
    assert {"auc_add", "auc_adds", "add_recall", "adds_recall"} <= set(report["summary"])
    angles = [f["angle_from_reference_deg"] for f in report["per_frame"]]
    assert angles == sorted(angles)  # the camera moves steadily away from the reference


@pytest.mark.slow
def test_demo_reports_a_failed_estimate_and_still_draws(tiny_checkpoint, tmp_path, monkeypatch):
    from coordar.errors import EstimationError
    from coordar.estimator import PoseEstimator

    def refuse(self, query, references, selector="miou"):
        raise EstimationError("no reference gave a pose hypothesis")

    monkeypatch.setattr(PoseEstimator, "estimate", refuse)
    out = tmp_path / "demo_fail"
    assert main(["demo", "--quick", "--checkpoint", tiny_checkpoint, "--out", str(out)]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["pose"]["T_cam_obj_est"] is None
    assert "no reference" in report["selection"]["error"]
    assert report["grasp"]["decline_reason"] == "no_pose" and not report["grasp"]["success"]
    _check_pictures(out, demo.PICTURES)


def test_demo_unknown_object(tmp_path, capsys):
    assert main(["demo", "--object", "no-such-thing", "--out", str(tmp_path)]) == 2
    assert "duck" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["track", "--frames", "1"], "integer >= 2, got 1"),
    (["demo", "--steps", "0"], "integer >= 1, got 0"),
    (["estimate", "--query", "q.npz", "--refs", "r.npz", "--steps", "two"], "expected an integer"),
    (["estimate", "--query", "q.npz", "--refs", "r.npz", "--virtual-views", "-1"],
     "expected an integer >= 0"),
    (["demo", "--flip-axes", "icosahedron"], "invalid choice: 'icosahedron'"),
])
def test_commands_refuse_bad_counts(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_bad_input_is_one_line_naming_the_command_not_a_traceback(tmp_path, capsys):
    missing = str(tmp_path / "nowhere.npz")
    assert main(["estimate", "--query", missing, "--refs", missing]) == 2
    err = capsys.readouterr().err
    assert err.startswith("coordar estimate: error: ") and missing in err
    assert "Traceback" not in err and err.count("\n") == 1


def test_estimator_flags_map_onto_config_overrides():
    import argparse

    from coordar_cli.commands._shared import add_estimator_arguments, estimator_overrides

    parser = argparse.ArgumentParser()
    add_estimator_arguments(parser)
    assert estimator_overrides(parser.parse_args([])) == {}
    assert estimator_overrides(parser.parse_args(
        ["--steps", "4", "--virtual-views", "0", "--no-symmetry-flips"])) == {
        "steps": 4, "virtual_views": 0, "symmetry_flips": False}
    assert estimator_overrides(parser.parse_args(["--flip-axes", "principal"])) == {
        "flip_axes": "principal"}
    assert estimator_overrides(parser.parse_args(["--preset", "thorough"])) == {
        "preset": "thorough"}
    assert estimator_overrides(parser.parse_args(["--early-stop-score", "0"])) == {
        "early_stop_score": 0.0}
    with pytest.raises(SystemExit):
        parser.parse_args(["--preset", "quick"])


def test_estimate_command_writes_the_pose_and_flags_a_doubtful_one(tiny_checkpoint, tmp_path,
                                                                    monkeypatch, capsys):
    import dataclasses

    from coordar.estimator import PoseEstimator
    from coordar.types import LookAgainPolicy
    from tests.synthetic import asymmetric_object, camera_pose_on_sphere, render_view

    mesh = asymmetric_object()
    render_view(mesh, camera_pose_on_sphere(0, 35), shape=(120, 160)).save(tmp_path / "r.npz")
    query = render_view(mesh, camera_pose_on_sphere(20, 40, 0.45), shape=(120, 160))
    dataclasses.replace(query, T_cam_obj=None).save(tmp_path / "q.npz")
    estimate, confidences = PoseEstimator.estimate, iter([(0.9, 1.0), (0.2, 0.05)])

    def with_confidence(self, *args, **kwargs):
        result = estimate(self, *args, **kwargs)
        assert result.margin == 1.0  # one hypothesis: no other answer on offer
        result.confidence, result.margin = next(confidences)
        return result

    monkeypatch.setattr(PoseEstimator, "estimate", with_confidence)
    argv = ["estimate", "--query", str(tmp_path / "q.npz"), "--refs", str(tmp_path / "r.npz"),
            "--checkpoint", tiny_checkpoint, "--virtual-views", "0", "--no-symmetry-flips"]
    assert main(argv + ["--out", str(tmp_path / "pose.json")]) == 0
    out = capsys.readouterr()
    report = json.loads((tmp_path / "pose.json").read_text())
    assert np.asarray(report["T_cam_obj"]).shape == (4, 4) and report["confidence"] == 0.9
    assert report["margin"] == 1.0
    assert json.loads(out.out) == report and "note:" not in out.err
    assert main(argv) == 0
    err = capsys.readouterr().err
    # one reference: the calibrated rule for one reference, and what the estimate misses of it
    from types import SimpleNamespace

    rule = LookAgainPolicy.calibrated(1)
    missed = rule.why_not(SimpleNamespace(confidence=0.2, margin=0.05))
    assert missed and missed in err and rule.describe() in err
