import numpy as np
import pytest

from coordar.geometry.transforms import axis_angle_to_matrix, make_transform, transform_points
from coordar.selection import select
from coordar.selection.color import color_agreement
from coordar.selection.fused_color import FusedColorScorer
from coordar.selection.render import pixels_of
from coordar.selection.surface import FusedSurface
from coordar.selection.shading import lambertian_shading, shading_free_rgb
from coordar.types import Hypothesis
from tests.synthetic import camera_pose_on_sphere, render_view

HALF = np.array([0.06, 0.035, 0.025])  # the half extents of the test box (metres)


def _box():
    import open3d as o3d

    box = o3d.geometry.TriangleMesh.create_box(*(2 * HALF))
    box.translate(-HALF)
    box.compute_triangle_normals()
    return box


def _face_normals(points_obj: np.ndarray) -> np.ndarray:
    """Object-frame outward normal of the box face each surface point lies on."""
    axis = np.argmin(np.abs(np.abs(points_obj) - HALF), axis=1)
    normals = np.zeros_like(points_obj)
    normals[np.arange(len(points_obj)), axis] = np.sign(points_obj[np.arange(len(points_obj)), axis])
    return normals


def _albedo(points_obj: np.ndarray) -> np.ndarray:
    """Stripes across x of two hues of about the same brightness: a half turn about z swaps
    them."""
    stripe = np.sin(150.0 * points_obj[:, 0]) > 0
    return np.where(stripe[:, None], [[0.70, 0.55, 0.45]], [[0.55, 0.55, 0.65]])


def _lit(light_obj):
    """A texture function: the albedo lit by an ambient term and a distant light."""
    light = np.asarray(light_obj, float) / np.linalg.norm(light_obj)

    def texture(points_obj):
        shade = 0.25 + 0.75 * np.clip(_face_normals(points_obj) @ light, 0.0, None)
        return np.clip(255 * _albedo(points_obj) * shade[:, None], 0, 255).astype(np.uint8)
    return texture


def test_lambertian_shading_divides_out_how_a_face_is_lit():
    T = camera_pose_on_sphere(35, 40, 0.4)
    view = render_view(_box(), T, shape=(160, 200), texture=_lit([1.0, 0.4, 0.6]))
    shading = lambertian_shading(view)
    assert (shading[~view.mask] == 1).all()
    # per face (away from the edges, where the smoothed normals bend), the colours divided by
    # the fitted shading agree across faces lit very differently
    v, u = np.nonzero(view.mask)
    points_obj = transform_points(np.linalg.inv(T), np.stack(
        [(u - view.K[0, 2]) / view.K[0, 0], (v - view.K[1, 2]) / view.K[1, 1], np.ones(len(u))],
        1) * view.depth[v, u][:, None])
    normals = _face_normals(points_obj)
    free = shading_free_rgb(view)[v, u]
    raw = view.rgb[v, u] / 255.0
    albedo = _albedo(points_obj)
    means_raw, means_free = [], []
    for axis in range(3):
        face = np.abs(normals[:, axis]) > 0.5
        interior = face & ((np.abs(np.abs(points_obj) - HALF) > 0.006).sum(1) >= 2)
        if interior.sum() < 200:
            continue
        means_raw.append((raw[interior] / albedo[interior]).mean())
        means_free.append((free[interior] / albedo[interior]).mean())
    assert len(means_raw) >= 2
    assert max(means_raw) / min(means_raw) > 1.5  # the faces are lit very differently
    assert max(means_free) / min(means_free) < 1.1  # and no longer differ once divided


def test_shading_free_colours_let_the_texture_decide_under_different_lights():
    """References lit from +x, the query from -x: a raw colour correlation prefers the pose
    turned half-way round (it puts the references' bright faces on the query's bright ones),
    the shading-free one the true pose."""
    box = _box()
    refs = [render_view(box, camera_pose_on_sphere(az, 35), shape=(160, 200),
                        texture=_lit([1.0, 0.2, 0.5])) for az in (10, 130, 250)]
    T_gt = camera_pose_on_sphere(20, 40, 0.45)
    query = render_view(box, T_gt, shape=(160, 200), texture=_lit([-1.0, -0.2, 0.5]))
    flipped = T_gt @ make_transform(axis_angle_to_matrix([0, 0, 1], np.pi), [0, 0, 0])

    def colour_correlation(T, shading_free):
        surface = FusedSurface(refs)
        cloud, colors = surface.cloud, (surface.colors if shading_free else surface.rgb)
        u, v, z, inside = pixels_of(transform_points(T, cloud), query.K, query.shape)
        on = inside & query.mask[v, u] & (np.abs(z - query.depth[v, u]) < 0.004)
        image = shading_free_rgb(query) if shading_free else query.rgb / 255.0
        return color_agreement(colors[on], image[v[on], u[on]])

    assert colour_correlation(flipped, False) > colour_correlation(T_gt, False) + 0.1
    assert colour_correlation(T_gt, True) > colour_correlation(flipped, True) + 0.2
    hyps = [Hypothesis(flipped, 0, 1.0, 1.0), Hypothesis(T_gt, 1, 1.0, 1.0)]
    assert select(hyps, query, refs, "fused+color") == 1
    terms = FusedColorScorer(query, refs).terms(hyps)
    assert terms["color"][1] > terms["color"][0] + 0.2
    assert terms["color"][1] == pytest.approx(colour_correlation(T_gt, True), abs=0.05)


def test_too_few_object_pixels_leave_the_colours_as_they_are():
    from coordar.types import RGBDView

    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (20, 30, 3), dtype=np.uint8)
    depth = np.zeros((20, 30), np.float32)
    depth[5:8, 5:8] = 0.5  # 9 pixels with depth: too few to fit four coefficients to noise
    mask = np.zeros((20, 30), bool)
    mask[4:9, 4:9] = True
    view = RGBDView(rgb, depth, mask, np.array([[50.0, 0, 14.5], [0, 50.0, 9.5], [0, 0, 1]]))
    assert (lambertian_shading(view) == 1).all()
    np.testing.assert_array_equal(shading_free_rgb(view), rgb / 255.0)


def test_the_fused_surface_is_the_references_surfaces_together_its_colours_made_once():
    from dataclasses import replace

    from coordar.errors import InputError
    from coordar.selection.config import SelectionConfig
    from coordar.selection.surface import reference_surface

    box = _box()
    refs = [render_view(box, camera_pose_on_sphere(az, 35), shape=(120, 160),
                        texture=_lit([1.0, 0.2, 0.5])) for az in (10, 130)]
    parts = [reference_surface(r, None) for r in refs]
    shading_free = [reference_surface(r, None, shading_free=True)[1] for r in refs]
    # room for every point: the union of the references' own surfaces, in order
    total = sum(len(p) for p, _ in parts)
    surface = FusedSurface(refs, replace(SelectionConfig(), fused_points=total))
    assert np.array_equal(surface.cloud, np.concatenate([p for p, _ in parts]))
    assert np.array_equal(surface.rgb, np.concatenate([c for _, c in parts]))
    assert np.array_equal(surface.colors, np.concatenate(shading_free))
    assert surface.colors is surface.colors  # fitted once
    # fewer points: a subsample of the same points, each with its own colours
    small = FusedSurface(refs, replace(SelectionConfig(), fused_points=500))
    assert small.cloud.shape == (500, 3) and small.colors.shape == (500, 3)
    row = {tuple(p): i for i, p in enumerate(surface.cloud)}
    index = [row[tuple(p)] for p in small.cloud]
    assert np.array_equal(small.colors, surface.colors[index])
    with pytest.raises(InputError, match="T_cam_obj"):
        FusedSurface([replace(refs[0], T_cam_obj=None)])
