"""The default selector, ``fused+color``: it asks of a hypothesis only what the views can
actually contradict, point by point and without a z-buffer.

The references rarely show the whole object: the face it rested on at the registration station
is never seen, so the true pose of a query that sees that face renders the far side of the
fused surface and looks wrong to a rendering score such as ``fused``. Instead, the score is the
product of these terms, each in [0, 1] (tolerances: :class:`~coordar.selection.config.
SelectionConfig`, in units of the diameter estimated from the query):

- ``free_query``: the fraction of the fused points that are *not* in front of the query's
  observed depth at their pixel (the query camera looked past where the hypothesis puts
  surface; this also counts a silhouette that spills onto seen background). Points behind the
  observed depth are hidden (the far side, clutter) and contradict nothing;
- ``free_references``: the fraction of the query's points, placed in the object frame by the
  hypothesis, that no reference saw past. A query point on a face no reference saw lies behind
  their surfaces, so it is not counted against the pose;
- ``color``: where fused points land on the query's observed surface, their colours in the
  references are correlated with the query's there, since on an object that looks alike in
  shape from two sides a hypothesis turned the wrong way round still puts the texture in the
  wrong place. Every view's shading is divided out of its colours first
  (:mod:`coordar.selection.shading`: each view has its own lights). The term counts by how
  textured the references are (:func:`~coordar.selection.color.texture_weight`): on a
  texture-less object the correlation only measures what is left of the shading;
- ``support``: fewer fused points on the query's observed surface than
  ``min_support_points`` scale the score down;
- ``fit``: the fraction of the query's points near the fused surface, the one term that
  rewards covering the query's surface; looser with a single reference, which shows one side
  of the object only.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from coordar.geometry.roc import estimate_diameter
from coordar.geometry.transforms import invert, transform_points
from coordar.selection.color import color_agreement, texture_weight
from coordar.selection.config import SelectionConfig
from coordar.selection.free_space import nearest_depth, seen_through, seen_through_pixels
from coordar.selection.render import pixels_of
from coordar.selection.shading import shading_free_rgb
from coordar.selection.surface import FusedSurface, query_points
from coordar.types import Hypothesis, RGBDView

#: The factors of the ``fused+color`` score, in the order :meth:`FusedColorScorer.terms` gives them.
FUSED_COLOR_TERMS = ("free_query", "free_references", "color", "support", "fit")


def surface_fit(surface_tree: cKDTree, T_cam_obj: np.ndarray, query_points_cam: np.ndarray,
                tol_m: float) -> float:
    """Fraction of the query's points within ``tol_m`` of the object surface placed by a pose.

    Args:
        surface_tree: KD-tree of the object-frame surface points (metres).
        T_cam_obj: 4x4 pose hypothesis of the object in the query camera.
        query_points_cam: (M, 3) the query's object points in its camera frame, metres.
        tol_m: distance in metres under which a query point counts as on the surface.
    """
    if len(query_points_cam) == 0:
        return 0.0
    # bounded at the tolerance (farther points read inf, the search stops early) and one
    # worker: a few thousand points a call, where starting threads costs more than it saves
    distance, _ = surface_tree.query(transform_points(invert(T_cam_obj), query_points_cam),
                                     distance_upper_bound=tol_m)
    return float(np.mean(distance < tol_m))


class FusedColorScorer:
    """The ``fused+color`` score of any pose against one query and its references, with the
    work that depends on the views alone done once: the query's shading-free colours, every
    view's nearest-depth map, the query's points and a KD-tree of the fused surface. A staged
    search scores its hypotheses in several batches with one scorer.

    Args:
        query: the query view. references: the posed views.
        surface: the :class:`~coordar.selection.surface.FusedSurface` of ``references``
            when the caller has it (its colours have the shading divided out, as the query's
            are here).
        config: the tolerances (``free_space_tol_d``, ``surface_tol_d``, ``fit_tol_d`` or
            ``fit_tol_single_d``, the windows, counts and the query's ``query_points``).
        diameter: the query's estimated diameter (metres) when the caller has it.
    """

    def __init__(self, query: RGBDView, references: list[RGBDView],
                 surface: FusedSurface | None = None,
                 config: SelectionConfig = SelectionConfig(), diameter: float | None = None):
        self.query, self.references, self.config = query, references, config
        surface = FusedSurface(references, config) if surface is None else surface
        self.cloud, self.colors = surface.cloud, surface.colors
        self.query_colors = shading_free_rgb(query, config)
        if diameter is None:
            diameter = estimate_diameter(query.depth, query.mask, query.K)
        self.free_tol = config.free_space_tol_d * diameter
        self.surface_tol = config.surface_tol_d * diameter
        self.fit_tol = (config.fit_tol_d if len(references) >= 2
                        else config.fit_tol_single_d) * diameter
        self.weight = texture_weight(self.colors, config.chroma_floor)
        self.query_near = nearest_depth(query, config.query_window_px)
        self.reference_near = surface.nearest_depths(config.reference_window_px)
        self.points = query_points(query, config.query_points)
        self.tree = cKDTree(self.cloud)

    def terms(self, hypotheses: list[Hypothesis]) -> dict[str, np.ndarray]:
        """``{name: (H,) array in [0, 1]}`` for each of :data:`FUSED_COLOR_TERMS`, the colour
        term already raised to the references' texture weight; their product is the score."""
        query, config = self.query, self.config
        terms = {name: np.zeros(len(hypotheses)) for name in FUSED_COLOR_TERMS}
        for i, h in enumerate(hypotheses):
            cloud_cam = transform_points(h.T_cam_obj, self.cloud)
            u, v, z, inside = pixels_of(cloud_cam, query.K, query.shape)
            terms["free_query"][i] = 1.0 - (  # one projection serves this test and the colours
                np.count_nonzero(seen_through_pixels(u, v, z, inside, self.query_near,
                                                     self.free_tol))
                / max(np.count_nonzero(inside), 1))
            observed = np.where(inside, query.depth[v, u], 0.0)
            on_surface = (inside & query.mask[v, u] & (observed > 0)
                          & (np.abs(z - observed) < self.surface_tol))
            terms["color"][i] = color_agreement(
                self.colors[on_surface], self.query_colors[v[on_surface], u[on_surface]],
                config.min_color_pairs) ** self.weight
            points_obj = transform_points(invert(h.T_cam_obj), self.points)
            carved = np.zeros(len(points_obj), bool)
            for r, near in zip(self.references, self.reference_near):
                carved |= seen_through(transform_points(r.T_cam_obj, points_obj), r.K, near,
                                       self.free_tol)
            terms["free_references"][i] = 1.0 - carved.mean() if len(carved) else 0.0
            terms["support"][i] = min(1.0, np.count_nonzero(on_surface)
                                      / config.min_support_points)
            terms["fit"][i] = surface_fit(self.tree, h.T_cam_obj, self.points, self.fit_tol)
        return terms

    def __call__(self, hypotheses: list[Hypothesis]) -> np.ndarray:
        """(H,) the score of each hypothesis: the product of its :meth:`terms`."""
        terms = self.terms(hypotheses)
        return np.prod([terms[name] for name in FUSED_COLOR_TERMS], axis=0)

