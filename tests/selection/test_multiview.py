"""Choosing a pose across several views: a half-turn one view cannot tell from the true pose is
told apart by a second view (``coordar.selection.multiview``)."""

import numpy as np
import pytest
from dataclasses import replace

from coordar.errors import InputError
from coordar.geometry.transforms import invert, make_transform
from coordar.selection.multiview import choose_across_views
from tests.synthetic import box_with_back_knob, camera_pose_on_sphere, render_view

#: half turn about the object's x axis: the box maps onto itself, the knob does not
HALF_TURN_X = np.diag([1.0, -1.0, -1.0, 1.0])
T_WORLD_OBJ = make_transform(np.eye(3), [0.4, -0.1, 0.05])


def _query(mesh, azimuth_deg, elevation_deg):
    """A query view of the object at T_WORLD_OBJ: its camera pose set, its object pose not."""
    T_cam_obj = camera_pose_on_sphere(azimuth_deg, elevation_deg, 0.45)
    view = render_view(mesh, T_cam_obj)
    return replace(view, T_cam_obj=None, T_world_cam=T_WORLD_OBJ @ invert(T_cam_obj))


@pytest.fixture(scope="module")
def scene():
    mesh = box_with_back_knob()
    refs = [render_view(mesh, camera_pose_on_sphere(az, el))
            for az, el in ((0, 30), (90, 30), (180, 30), (270, 30), (135, -25), (315, -25))]
    front = _query(mesh, 0, 0)       # sees the +x face only: true and half-turned look alike
    back = _query(mesh, 180, 25)     # sees the knob
    # candidates: the half turn, the true pose, and the true pose 3 cm off
    shifted = T_WORLD_OBJ.copy()
    shifted[:3, 3] += [0.0, 0.03, 0.0]
    candidates = np.stack([T_WORLD_OBJ @ HALF_TURN_X, T_WORLD_OBJ, shifted])
    return refs, front, back, candidates


def test_one_ambiguous_view_cannot_tell_the_half_turn(scene):
    refs, front, _, candidates = scene
    choice = choose_across_views([front], candidates, refs)
    assert choice.scores.shape == (1, 3)
    true_score, turned_score, shifted_score = choice.scores[0, 1], choice.scores[0, 0], \
        choice.scores[0, 2]
    assert abs(true_score - turned_score) < 0.05 * true_score      # a close call
    assert choice.margin < 0.05
    assert shifted_score < 0.5 * true_score                        # a shift it does see


def test_a_second_view_resolves_the_half_turn(scene):
    refs, front, back, candidates = scene
    for views in ([front, back], [back, front]):
        choice = choose_across_views(views, candidates, refs)
        assert choice.best == 1                                    # the true pose
        assert choice.scores.shape == (2, 3)
        np.testing.assert_allclose(choice.mean_scores, choice.scores.mean(axis=0))
        # the back view alone separates them; the mean keeps a clear margin
        v_back = 1 if views[1] is back else 0
        assert choice.scores[v_back, 1] > 1.5 * choice.scores[v_back, 0]
        assert choice.margin > 0.2
        assert 0.5 < choice.confidence <= 1.0


def test_convention_candidates_are_world_poses_mapped_by_each_views_camera(scene):
    refs, front, back, candidates = scene
    # moving the world frame (cameras and candidates together) changes nothing
    T_new_world = make_transform(np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]]), [1.0, 2.0, 0.5])
    moved = [replace(v, T_world_cam=T_new_world @ v.T_world_cam) for v in (front, back)]
    a = choose_across_views([front, back], candidates, refs)
    b = choose_across_views(moved, np.einsum("ij,cjk->cik", T_new_world, candidates), refs)
    np.testing.assert_allclose(a.scores, b.scores, atol=1e-9)
    assert a.best == b.best and a.margin == pytest.approx(b.margin)


def test_bad_inputs_are_refused(scene):
    refs, front, back, candidates = scene
    with pytest.raises(InputError, match="views"):
        choose_across_views([], candidates, refs)
    with pytest.raises(InputError, match=r"views\[1\]"):
        choose_across_views([front, replace(back, T_world_cam=None)], candidates, refs)
    with pytest.raises(InputError, match="T_world_obj"):
        choose_across_views([front], candidates[0], refs)              # (4, 4), not (C, 4, 4)
    with pytest.raises(InputError, match="T_world_obj"):
        choose_across_views([front], np.zeros((0, 4, 4)), refs)
    skewed = candidates.copy()
    skewed[1, :3, :3] *= 2.0
    with pytest.raises(InputError, match=r"T_world_obj\[1\]"):
        choose_across_views([front], skewed, refs)
    with pytest.raises(InputError, match="references"):
        choose_across_views([front], candidates, [replace(refs[0], T_cam_obj=None)])
    with pytest.raises(InputError, match="references"):
        choose_across_views([front], candidates, [])
    with pytest.raises(InputError, match="selector"):
        choose_across_views([front], candidates, refs, selector="oracle")
