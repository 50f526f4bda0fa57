"""The selector's tolerances and sample sizes, in one frozen config.

Distances are in units of the object's diameter ``d`` (fields ending ``_d``; the diameter is the
one estimated from the query's mask and depth, :func:`coordar.geometry.roc.estimate_diameter`),
in metres (``_m``) or in pixels (``_px``). The defaults are the shipped selector's; the
measurements behind them are in docs/experiments.md.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from coordar.errors import InputError


@dataclass(frozen=True)
class SelectionConfig:
    """Tolerances of the selectors (:func:`coordar.selection.select`), of the estimate's
    confidence and margin, and of the shading fit.

    Attributes:
        depth_tol_d: ``fused`` (also the ICP gate and the estimate's confidence): an overlapping
            pixel agrees when the fused references' rendered depth and the query's observed
            depth differ by less than this.
        free_space_tol_d: ``fused+color``: a point contradicts a view when it lies more than
            this in front of the surface the view observed around its pixel (the camera saw
            past where the hypothesis puts surface).
        surface_tol_d: ``fused+color``: a fused reference point lands on the query's observed
            surface (its colour is compared and it counts as support) when its depth is within
            this of the observed depth at its pixel.
        fit_tol_d: ``fused+color``'s surface fit with two references or more: a query point is
            on the fused surface within this distance of its nearest fused point.
        fit_tol_single_d: the same with a single reference. Looser, because one reference shows
            one side of the object: at a large rotation much of what the query sees is surface
            it never saw, and a tight fit would favour poses that turn the query's surface onto
            the seen side.
        occlusion_tol_m: ``miou`` and ``fused``: a query pixel outside the mask whose observed
            depth is more than this in front of the rendered surface is hidden by something
            else (clutter), so it neither supports nor contradicts the hypothesis. Metres.
        max_splat_px: largest half side of the square a reference point covers when rendered
            into the query (the ratio of the two pixel footprints, rounded up, at least 1).
        query_window_px: side of the square over which the nearest observed query depth around
            a pixel is taken by the free-space test, so that it is lenient at depth edges and
            sensor dropouts.
        reference_window_px: the same in the references.
        min_color_pairs: fewer (fused point, query pixel) colour pairs than this give the
            neutral colour agreement 0.5.
        chroma_floor: the colour term counts by ``s^2 / (s^2 + chroma_floor^2)``, ``s`` the
            spread of the references' chromaticity, which shading does not change: texture-less
            objects (``s`` below about 0.0025) get a weight near 0, textured ones (above about
            0.006) near 1.
        min_support_points: fewer fused points than this on the query's observed surface scale
            the ``fused+color`` score down (a pose that puts the object out of sight contradicts
            nothing, but explains nothing either).
        miou_confidence_floor: ``miou+confidence`` multiplies the mIoU by
            ``floor + (1 - floor) x confidence``.
        margin_add_d: for the estimate's margin another hypothesis is a different answer when
            it moves the references' points by more than this on average from where the chosen
            pose puts them: the ADD criterion, on what the estimator has instead of the model.
        margin_points: the margin's mean distances use every ``N // margin_points``-th point
            (between ``margin_points`` and twice as many), enough to tell 0.1 d.
        reference_points: points per reference rendered by ``miou`` (seeded subsample).
        fused_points: points of the fused reference surface, and of each reference before they
            are fused (seeded subsample).
        query_points: the query's points used by ``fused+color`` (seeded subsample).
        normal_window_box: the shading fit smooths the normals over this fraction of the
            object's extent in the image (its mask's larger bounding-box side).
        shading_floor: the fitted shading is floored at this fraction of the mean luminance, so
            that a face lit edge-on (or a normal gone wrong) does not blow its colours up.
    """

    depth_tol_d: float = 0.05
    free_space_tol_d: float = 0.05
    surface_tol_d: float = 0.05
    fit_tol_d: float = 0.05
    fit_tol_single_d: float = 0.10
    occlusion_tol_m: float = 0.01
    max_splat_px: int = 6
    query_window_px: int = 3
    reference_window_px: int = 5
    min_color_pairs: int = 30
    chroma_floor: float = 0.004
    min_support_points: int = 30
    miou_confidence_floor: float = 0.5
    margin_add_d: float = 0.1
    margin_points: int = 1000
    reference_points: int = 4000
    fused_points: int = 8000
    query_points: int = 3000
    normal_window_box: float = 0.12
    shading_floor: float = 0.05

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type == "int":
                if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                    raise InputError(f"{f.name}: expected an integer >= 1, got {value!r}")
            elif isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise InputError(f"{f.name}: expected a positive number, got {value!r}")
        if not self.miou_confidence_floor <= 1.0:
            raise InputError("miou_confidence_floor: must be in (0, 1], got "
                             f"{self.miou_confidence_floor}")
