"""SelectionConfig: the selector's tolerances in one place, checked, and reaching the scores."""

import dataclasses

import numpy as np
import pytest

from coordar.errors import InputError
from coordar.estimator import EstimatorConfig
from coordar.selection.config import SelectionConfig
from coordar.selection.consistency import fused_scores
from coordar.selection.margin import selection_margin
from coordar.types import Hypothesis
from tests.synthetic import asymmetric_object, camera_pose_on_sphere, render_view


def test_defaults_are_the_shipped_tolerances():
    """Changing one changes what the shipped estimator answers: it must be a deliberate edit."""
    assert dataclasses.asdict(SelectionConfig()) == {
        "depth_tol_d": 0.05, "free_space_tol_d": 0.05, "surface_tol_d": 0.05, "fit_tol_d": 0.05,
        "fit_tol_single_d": 0.10, "occlusion_tol_m": 0.01, "max_splat_px": 6,
        "query_window_px": 3, "reference_window_px": 5, "min_color_pairs": 30,
        "chroma_floor": 0.004, "min_support_points": 30, "miou_confidence_floor": 0.5,
        "margin_add_d": 0.1, "margin_points": 1000, "reference_points": 4000,
        "fused_points": 8000, "query_points": 3000, "normal_window_box": 0.12,
        "shading_floor": 0.05}
    assert EstimatorConfig().selection == SelectionConfig()


@pytest.mark.parametrize("field, value", [
    ("depth_tol_d", 0.0), ("fit_tol_single_d", -0.1), ("occlusion_tol_m", float("nan")),
    ("max_splat_px", 0), ("min_color_pairs", 2.5), ("query_points", True),
    ("miou_confidence_floor", 1.5), ("chroma_floor", "0.004")])
def test_bad_values_are_refused_by_name(field, value):
    with pytest.raises(InputError, match=field):
        SelectionConfig(**{field: value})


@pytest.fixture(scope="module")
def scene():
    mesh = asymmetric_object()
    refs = [render_view(mesh, camera_pose_on_sphere(az, 30)) for az in (0, 120)]
    T_gt = camera_pose_on_sphere(40, 40, 0.45)
    return refs, render_view(mesh, T_gt), T_gt


def test_the_depth_tolerance_reaches_the_consistency_score(scene):
    refs, query, T_gt = scene
    true = [Hypothesis(T_gt, 0, 1.0, 1.0)]
    default = fused_scores(true, query, refs)[0]
    assert default > 0.5  # the true pose explains the query
    # no rendered depth agrees with the observed one to a nanometre: nothing agrees
    assert fused_scores(true, query, refs, config=SelectionConfig(depth_tol_d=1e-8))[0] < 0.01
    assert fused_scores(true, query, refs, config=SelectionConfig())[0] == default


def test_the_margin_threshold_says_what_a_different_answer_is():
    points = np.stack([np.linspace(-0.05, 0.05, 101), np.zeros(101), np.zeros(101)], axis=1)
    T = np.eye(4)
    T[2, 3] = 0.5
    shifted = T.copy()
    shifted[0, 3] += 0.02  # 2 cm: a different answer at 0.1 x a 10 cm diameter
    hyps = [Hypothesis(T, 0, 1.0, 1.0, score=0.8), Hypothesis(shifted, 1, 1.0, 1.0, score=0.6)]
    assert selection_margin(hyps, 0, points, 0.1) == pytest.approx(0.25)
    assert selection_margin(hyps, 0, points, 0.1, SelectionConfig(margin_add_d=0.3)) == 1.0
