import numpy as np
import pytest

from coordar.errors import InputError
from coordar.geometry.transforms import axis_angle_to_matrix, make_transform
from scipy.spatial import cKDTree

from coordar.geometry.transforms import transform_points
from coordar.selection import SELECTORS, scorer, select
from coordar.selection.color import color_agreement, texture_weight
from coordar.selection.free_space import nearest_depth, seen_through
from coordar.selection.fused_color import FUSED_COLOR_TERMS, FusedColorScorer, surface_fit
from coordar.selection.render import pixels_of, render_point_depth, render_points
from coordar.types import Hypothesis, RGBDView
from tests.synthetic import asymmetric_object, camera_pose_on_sphere, render_view


@pytest.fixture(scope="module")
def scene():
    mesh = asymmetric_object()
    refs = [render_view(mesh, camera_pose_on_sphere(az, 30)) for az in (0, 90, 180)]
    T_gt = camera_pose_on_sphere(45, 40, 0.45)
    query = render_view(mesh, T_gt)
    return mesh, refs, query, T_gt


def test_render_point_depth_keeps_nearest():
    K = np.array([[10.0, 0, 2], [0, 10.0, 2], [0, 0, 1]])
    pts = np.array([[0, 0, 1.0], [0, 0, 2.0]])
    d = render_point_depth(pts, K, (5, 5), splat_px=0)
    assert d[2, 2] == pytest.approx(1.0) and (d > 0).sum() == 1


def test_miou_picks_the_consistent_hypothesis(scene):
    mesh, refs, query, T_gt = scene
    wrong_rot = T_gt @ make_transform(axis_angle_to_matrix([0, 0, 1], np.deg2rad(70)), [0, 0, 0])
    wrong_shift = T_gt.copy()
    wrong_shift[:3, 3] += [0.03, 0.0, 0.0]
    hyps = [Hypothesis(T, i, 1.0, 1.0) for i, T in enumerate([wrong_rot, T_gt, wrong_shift])]
    best = select(hyps, query, refs, "miou")
    assert best == 1
    # each reference sees part of the object, so even the true pose scores below 1
    assert hyps[1].score > 0.5 and hyps[1].score > hyps[0].score + 0.1
    assert hyps[1].score > hyps[2].score + 0.1


def test_unknown_selectors_are_refused_and_the_oracle_is_not_a_runtime_selector(scene):
    mesh, refs, query, T_gt = scene
    hyps = [Hypothesis(T_gt, 0, 0.5, 0.5)]
    with pytest.raises(InputError, match="unknown 'best'"):
        select(hyps, query, refs, "best")
    # the oracle reads the ground truth: the benchmark's (coordar.bench.oracles), not a selector
    assert "oracle" not in SELECTORS
    with pytest.raises(InputError, match="coordar.bench.oracles"):
        select(hyps, query, refs, "oracle")


@pytest.mark.parametrize("selector", SELECTORS)
def test_a_scorer_scores_batches_as_select_scores_them_together(scene, selector):
    _, refs, query, T_gt = scene
    turned = [T_gt @ make_transform(axis_angle_to_matrix([0, 0, 1], np.deg2rad(a)), [0, 0, 0])
              for a in (0, 20, 90, 180)]
    together = [Hypothesis(T, i, 0.2 + 0.2 * i, 0.9 - 0.1 * i) for i, T in enumerate(turned)]
    staged = [Hypothesis(T, i, 0.2 + 0.2 * i, 0.9 - 0.1 * i) for i, T in enumerate(turned)]
    assert select(together, query, refs, selector) == int(np.argmax([h.score for h in together]))
    score = scorer(query, refs, selector)
    assert score(staged[:1]) == 0 and score(staged[1:]) == int(
        np.argmax([h.score for h in together[1:]]))
    np.testing.assert_allclose([h.score for h in staged], [h.score for h in together])
    with pytest.raises(InputError, match="empty"):
        score([])


def test_confidence_selector_prefers_confident(scene):
    _, refs, query, T_gt = scene
    hyps = [Hypothesis(T_gt, 0, 0.2, 0.9), Hypothesis(T_gt, 1, 0.9, 0.8)]
    assert select(hyps, query, refs, "confidence") == 1
    assert hyps[1].score == pytest.approx(0.72)


def test_fused_selector_scores_true_pose_near_one_and_picks_it(scene):
    mesh, refs, query, T_gt = scene
    wrong = T_gt @ make_transform(axis_angle_to_matrix([1, 0, 0], np.deg2rad(50)), [0, 0, 0])
    hyps = [Hypothesis(wrong, 0, 1.0, 1.0), Hypothesis(T_gt, 1, 1.0, 1.0)]
    assert select(hyps, query, refs, "fused") == 1
    # the fused cloud covers the whole visible object: the true pose explains the query
    assert hyps[1].score > 0.85 and hyps[0].score < hyps[1].score - 0.2


def test_render_points_colours_come_from_the_nearest_point():
    K = np.array([[10.0, 0, 2], [0, 10.0, 2], [0, 0, 1]])
    pts = np.array([[0, 0, 2.0], [0, 0, 1.0], [0.2, 0, 1.0]])
    colors = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    depth, image = render_points(pts, K, (5, 5), splat_px=0, colors=colors)
    assert depth[2, 2] == pytest.approx(1.0) and depth[2, 4] == pytest.approx(1.0)
    np.testing.assert_allclose(image[2, 2], [0, 1, 0])  # the far red point is hidden
    np.testing.assert_allclose(image[2, 4], [0, 0, 1])
    assert image[0, 0].sum() == 0 and render_points(pts, K, (5, 5), 0)[1] is None


def test_color_agreement_is_one_for_a_match_and_ignores_gain_and_offset():
    rng = np.random.default_rng(0)
    colors = rng.random((400, 3)).astype(np.float32)
    assert color_agreement(colors, colors) == pytest.approx(1.0)
    assert color_agreement(0.5 * colors + 0.2, colors) == pytest.approx(1.0)
    assert color_agreement(1.0 - colors, colors) == pytest.approx(0.0, abs=1e-9)
    assert 0.3 < color_agreement(colors[::-1], colors) < 0.7  # unrelated: about 0.5
    assert color_agreement(1.0 - colors[:5], colors[:5]) == 0.5  # too few pairs: neutral
    with pytest.raises(InputError, match="pair up"):
        color_agreement(colors, colors[:10])


def test_nearest_depth_is_the_minimum_valid_depth_over_the_window():
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.3, 2.0, (13, 17)).astype(np.float32)
    depth[rng.random(depth.shape) < 0.3] = 0.0  # dropouts are not depths
    depth[:5, :6] = 0.0  # a hole wider than the window: nothing near
    view = RGBDView(np.zeros((13, 17, 3), np.uint8), depth, depth > 0, np.eye(3))
    padded = np.pad(np.where(depth > 0, depth, np.inf), 2, mode="edge")  # the edge repeated
    for w in (3, 5):
        near = nearest_depth(view, w)
        o = 2 - w // 2
        expected = [[padded[o + i:o + i + w, o + j:o + j + w].min() for j in range(17)]
                    for i in range(13)]
        assert near.dtype == np.float32
        np.testing.assert_array_equal(near, np.array(expected, np.float32))
    assert np.isinf(nearest_depth(view, 3)[1, 1]) and np.isfinite(nearest_depth(view, 3)).any()


def test_seen_through_flags_points_in_front_of_the_observed_surface():
    K = np.array([[100.0, 0, 16], [0, 100.0, 12], [0, 0, 1]])
    depth = np.full((24, 32), 1.0, np.float32)  # a wall 1 m away
    depth[:, :4] = 0.0  # dropouts: nothing observed there
    view = RGBDView(np.zeros((24, 32, 3), np.uint8), depth, depth > 0, K)
    near = nearest_depth(view, 3)
    points = np.array([[0, 0, 0.9],        # in front of the wall: the camera saw past it
                       [0, 0, 0.995],      # on the wall, within the 1 cm tolerance
                       [0, 0, 1.3],        # behind the wall: hidden, not contradicted
                       [-0.13, 0, 0.9],    # in front, but where the sensor saw nothing
                       [5.0, 0, 0.9],      # outside the image
                       [0, 0, -0.9]])      # behind the camera
    np.testing.assert_array_equal(seen_through(points, K, near, 0.01),
                                  [True, False, False, False, False, False])
    u, v, z, inside = pixels_of(points, K, depth.shape)
    assert (u[0], v[0]) == (16, 12) and z[2] == pytest.approx(1.3)
    assert inside.tolist() == [True, True, True, True, False, False]


def _centred_box():
    """A 12 x 7 x 5 cm box centred on the origin: symmetric under 180 deg about z."""
    import open3d as o3d

    box = o3d.geometry.TriangleMesh.create_box(0.12, 0.07, 0.05)
    box.translate([-0.06, -0.035, -0.025])
    box.compute_triangle_normals()
    return box


def _half_red_half_blue(points_obj: np.ndarray) -> np.ndarray:
    """Texture of the box test: red where x > 0, blue where x < 0, green stripes along y."""
    rgb = np.zeros((len(points_obj), 3), np.uint8)
    rgb[points_obj[:, 0] > 0, 0] = 220
    rgb[points_obj[:, 0] <= 0, 2] = 220
    rgb[np.sin(points_obj[:, 1] * 200) > 0, 1] = 160
    return rgb


def test_fused_color_tells_apart_poses_that_only_the_texture_distinguishes():
    box = _centred_box()
    refs = [render_view(box, camera_pose_on_sphere(az, 35), texture=_half_red_half_blue)
            for az in (10, 130, 250)]
    T_gt = camera_pose_on_sphere(60, 45, 0.45)
    query = render_view(box, T_gt, texture=_half_red_half_blue)
    flipped = T_gt @ make_transform(axis_angle_to_matrix([0, 0, 1], np.pi), [0, 0, 0])
    hyps = [Hypothesis(flipped, 0, 1.0, 1.0), Hypothesis(T_gt, 1, 1.0, 1.0)]
    select(hyps, query, refs, "fused")
    geometric = [h.score for h in hyps]
    assert abs(geometric[0] - geometric[1]) < 0.05  # the shape alone cannot tell them apart
    assert select(hyps, query, refs, "fused+color") == 1
    assert hyps[1].score > 0.9 and hyps[0].score < 0.2
    terms = FusedColorScorer(query, refs).terms(hyps)
    assert tuple(terms) == FUSED_COLOR_TERMS
    np.testing.assert_allclose(np.prod(list(terms.values()), axis=0), [h.score for h in hyps])
    # the free-space terms see the same shape either way round: the colour term decides
    assert abs(terms["free_query"][0] - terms["free_query"][1]) < 0.05
    assert terms["color"][1] > terms["color"][0] + 0.5


def test_texture_weight_tells_texture_from_shading():
    rng = np.random.default_rng(0)
    shading = rng.uniform(0.2, 1.0, (500, 1))
    uniform = np.array([[0.8, 0.3, 0.2]]) * shading  # one colour, lit unevenly
    assert texture_weight(uniform) < 0.01
    two_colours = np.where(rng.random((500, 1)) < 0.5, [[0.9, 0.1, 0.1]], [[0.1, 0.1, 0.9]])
    assert texture_weight(two_colours * shading) > 0.99
    assert texture_weight(uniform[:1]) == 0.0


def test_surface_fit_counts_the_query_points_on_the_surface():
    u, v = np.meshgrid(np.linspace(-0.05, 0.05, 21), np.linspace(-0.05, 0.05, 21))
    plane_obj = np.stack([u.ravel(), v.ravel(), np.zeros(u.size)], 1)  # 5 mm grid
    tree = cKDTree(plane_obj)
    T_cam_obj = make_transform(axis_angle_to_matrix([1, 0, 0], 0.3), [0.01, 0, 0.5])
    on = transform_points(T_cam_obj, plane_obj)
    assert surface_fit(tree, T_cam_obj, on, 0.002) == 1.0
    lifted = plane_obj + [0, 0, 0.004]  # 4 mm off the plane, over the 2 mm tolerance
    half = np.concatenate([plane_obj[::2], lifted[1::2]])
    assert surface_fit(tree, T_cam_obj, transform_points(T_cam_obj, lifted), 0.002) == 0.0
    expected = len(plane_obj[::2]) / len(half)
    assert surface_fit(tree, T_cam_obj, transform_points(T_cam_obj, half), 0.002) == expected
    assert surface_fit(tree, T_cam_obj, np.zeros((0, 3)), 0.002) == 0.0


def test_fused_color_leaves_a_textureless_flip_to_the_geometry():
    box = _centred_box()

    def lit_from_above(view):  # one colour, shaded by the camera's own light
        rows = np.arange(view.shape[0], dtype=np.float64)[:, None] / view.shape[0]
        shade = np.broadcast_to(1.0 - 0.7 * rows, view.shape)[view.mask]
        view.rgb[view.mask] = (np.array([200, 90, 60]) * shade[:, None]).astype(np.uint8)
        return view

    refs = [lit_from_above(render_view(box, camera_pose_on_sphere(az, 35)))
            for az in (10, 130, 250)]
    T_gt = camera_pose_on_sphere(60, 45, 0.45)
    query = lit_from_above(render_view(box, T_gt))
    flipped = T_gt @ make_transform(axis_angle_to_matrix([0, 0, 1], np.pi), [0, 0, 0])
    hyps = [Hypothesis(flipped, 0, 1.0, 1.0), Hypothesis(T_gt, 1, 1.0, 1.0)]
    select(hyps, query, refs, "fused+color")
    # the shading carries no weight: the shape cannot tell the two apart, so neither can the score
    scores = np.array([h.score for h in hyps])
    assert scores.min() > 0.9 and abs(scores[0] - scores[1]) < 0.02


def test_fused_color_does_not_count_faces_no_reference_saw_against_the_pose():
    from coordar.geometry.camera import backproject
    from coordar.selection.surface import fused_reference_cloud

    box = _centred_box()
    plain = lambda points: np.tile(np.array([[180, 120, 40]], np.uint8), (len(points), 1))
    ref = render_view(box, camera_pose_on_sphere(10, 35), texture=plain)
    T_gt = camera_pose_on_sphere(60, 45, 0.45)
    query = render_view(box, T_gt, texture=plain)
    # the query sees faces the reference did not: a tight surface fit would count against it
    tree = cKDTree(fused_reference_cloud([ref]))
    fit = surface_fit(tree, T_gt, backproject(query.depth, query.K, query.mask)[0], 0.003)
    assert fit < 0.9
    shifted = T_gt.copy()
    shifted[:3, 3] += [0.02, 0.0, 0.0]
    tilted = T_gt @ make_transform(axis_angle_to_matrix([1, 0, 0], 0.6), [0, 0, 0])
    out_of_sight = T_gt.copy()
    out_of_sight[:3, 3] += [0.0, 0.0, 5.0]
    hyps = [Hypothesis(T, 0, 1.0, 1.0) for T in (shifted, T_gt, tilted, out_of_sight)]
    assert select(hyps, query, [ref], "fused+color") == 1
    scores = [h.score for h in hyps]
    # nothing the views saw contradicts the true pose; the wrong ones put surface in seen space
    assert scores[1] > 0.95 and max(scores[0], scores[2]) < scores[1] - 0.1 and scores[3] == 0.0


@pytest.mark.parametrize("splat", [0, 1, 3])
def test_render_points_equals_drawing_every_square(splat):
    rng = np.random.default_rng(splat)
    K = np.array([[80.0, 0, 31.5], [0, 80.0, 23.5], [0, 0, 1]])
    pts = np.column_stack([rng.uniform(-0.5, 0.5, 400), rng.uniform(-0.4, 0.4, 400),
                           rng.uniform(0.8, 1.5, 400)])
    pts[:5, 2] = -1.0  # behind the camera: never drawn
    colors = rng.random((400, 3))
    depth, image = render_points(pts, K, (48, 64), splat, colors)
    # brute force: every point paints its square, the nearest wins
    best = np.full((48, 64), np.inf)
    want = np.zeros((48, 64, 3))
    for p, c in zip(pts, colors):
        if p[2] <= 0:
            continue
        u = int(np.round(K[0, 0] * p[0] / p[2] + K[0, 2]))
        v = int(np.round(K[1, 1] * p[1] / p[2] + K[1, 2]))
        for vv in range(max(v - splat, 0), min(v + splat + 1, 48)):
            for uu in range(max(u - splat, 0), min(u + splat + 1, 64)):
                if p[2] < best[vv, uu]:
                    best[vv, uu], want[vv, uu] = p[2], c
    drawn = np.isfinite(best)
    np.testing.assert_array_equal(depth > 0, drawn)
    np.testing.assert_allclose(depth[drawn], best[drawn], rtol=1e-6)
    np.testing.assert_allclose(image[drawn], want[drawn], rtol=1e-6)


def test_selection_margin_against_the_best_different_answer():
    from coordar.selection.margin import selection_margin

    # a 10 cm bar along x: a half turn about z moves its points 2.5 cm on average (a different
    # answer at 0.1 d), a 1 mm shift does not
    points = np.stack([np.linspace(-0.05, 0.05, 101), np.zeros(101), np.zeros(101)], axis=1)
    T = make_transform(np.eye(3), [0.0, 0.0, 0.5])
    turned = T @ make_transform(axis_angle_to_matrix([0, 0, 1], np.pi), [0, 0, 0])
    shifted = T @ make_transform(np.eye(3), [0.001, 0.0, 0.0])

    def hyps(scores, poses):
        return [Hypothesis(P, 0, 1.0, 1.0, score=s) for P, s in zip(poses, scores)]

    # the look-alike close by does not count; the turned one at 0.6 against 0.8 leaves 1/4
    assert selection_margin(hyps([0.8, 0.79, 0.6], [T, shifted, turned]), 0, points, 0.1) \
        == pytest.approx(0.25)
    assert selection_margin(hyps([0.8, 0.79], [T, shifted]), 0, points, 0.1) == 1.0
    # a different answer that scores as high leaves no margin; one scoring higher neither
    assert selection_margin(hyps([0.8, 0.8], [T, turned]), 0, points, 0.1) == 0.0
    assert selection_margin(hyps([0.5, 0.9], [T, turned]), 0, points, 0.1) == 0.0
    # at a larger diameter the turn is no longer a different answer
    assert selection_margin(hyps([0.8, 0.6], [T, turned]), 0, points, 1.0) == 1.0
    with pytest.raises(InputError, match="non-negative"):
        selection_margin(hyps([-0.01, -0.02], [T, turned]), 0, points, 0.1)
    with pytest.raises(InputError, match="non-negative"):
        selection_margin([Hypothesis(T, 0, 1.0, 1.0)], 0, points, 0.1)  # unscored: NaN
    with pytest.raises(InputError, match="best"):
        selection_margin(hyps([0.8], [T]), 1, points, 0.1)
