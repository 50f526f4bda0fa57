"""Model-free parallel-jaw grasp synthesis from reference views (no mesh).

The reference views' object points are fused into the object frame with their known poses
(:func:`fuse_reference_points`); antipodal contact pairs are proposed on that cloud from seeds
spread over normal directions (:func:`normal_space_sample`) and turned into gripper poses around
each pair's closing axis at several approach angles and depths (:func:`synthesize_grasps`). A
gripper pose is kept only if, with the geometry of :mod:`graspkit.collision`:

- the object under the pads is narrower than the opening minus clearance;
- neither the palm nor the pre-shaped fingers, swept along the approach, touch the cloud;
- the normals at the extreme points under each pad (where the pads will touch) lie inside the
  friction cone of the closing axis, and the two contact patches face each other (their
  centres are not offset across the pad or along the approach).

Candidates are scored in [0, 1] from antipodality, closeness to the cloud's centre, contact
support, patch alignment, width margin and depth. :func:`evaluate_grasp` re-checks a candidate
after it is re-oriented at run time, and :func:`square_up` turns one that crosses an edge or a
bar obliquely (which would twist the object in the hand) to squeeze straight across it.

A grasp is ``T_obj_grip``: the pose of the gripper frame ``panda_grasptarget`` in the object
frame (z the approach direction, y the closing axis; see :mod:`graspkit.kinematics`). At run time
``T_world_grip = T_world_obj @ T_obj_grip``. A parallel gripper is symmetric under a half turn
about its approach axis: :func:`flipped` gives the twin.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from coordar.errors import InputError
from coordar.geometry.camera import backproject
from coordar.geometry.transforms import invert, make_transform, transform_points
from coordar.types import RGBDView
from graspkit.collision import (
    FINGER_HALF_WIDTH_M, FINGER_PARTS, FINGER_Z_RANGE, PALM_BOX, WRIST_BOX,
)
from graspkit.robot import MAX_OPENING_M


@dataclass(frozen=True)
class GraspConfig:
    """Grasp synthesis settings (metres, degrees).

    Attributes:
        max_opening_m: the gripper's widest opening.
        clearance_m: free space wanted on each side of the object before closing; the object
            must be narrower than ``max_opening_m - 2 * clearance_m`` across the pads.
        preshape_margin_m: the fingers approach opened this much wider than the object on
            each side (at most ``max_opening_m``), like a pre-shaped hand.
        max_patch_offset_m: the two contact patches' centres (across the pad and along the
            approach) may be offset at most this much, else the squeeze twists the object.
        square_tol_m: a candidate whose contact patches are offset more than this across the
            pads is turned about its approach to lie along the surface (:func:`square_up`).
        finger_margin_m: the fingers are grown by this much on every side when they are
            swept along the approach against the cloud: the cloud samples the surface a voxel
            apart, and PyBullet's finger hulls reach about 1 mm past the box model.
        contact_points: the most extreme points on each side under the pads whose (median)
            normal must lie inside the friction cone.
        min_width_m: thinner contact pairs are ignored (noise).
        voxel_m: the fused cloud is voxel-downsampled to at most this size (smaller for thin
            objects, see :func:`fuse_reference_points`).
        normal_neighbours: neighbours used to estimate normals.
        friction_cone_deg: the normals where the pads touch must lie within this angle of the
            closing axis.
        pair_cone_deg: looser cone for proposing contact pairs (seed point and exit point),
            before the pads' contacts are checked with ``friction_cone_deg``.
        seeds: contact points tried as the first contact.
        line_radius_m: points this close to a closing line count as on it.
        approaches: approach directions tried per contact pair (evenly around the axis).
        depths_m: gripper origin placements beyond the contact midpoint along the approach
            (deeper means more finger overlap).
        max_candidates: the best this many are kept.
        seed: random seed of the seed-point choice (synthesis is deterministic).
    """

    max_opening_m: float = MAX_OPENING_M
    clearance_m: float = 0.006
    preshape_margin_m: float = 0.015
    max_patch_offset_m: float = 0.012
    square_tol_m: float = 0.001
    finger_margin_m: float = 0.002
    contact_points: int = 5
    min_width_m: float = 0.004
    voxel_m: float = 0.003
    normal_neighbours: int = 16
    friction_cone_deg: float = 35.0
    pair_cone_deg: float = 45.0
    seeds: int = 300
    line_radius_m: float = 0.004
    approaches: int = 12
    depths_m: tuple[float, ...] = (-0.012, -0.006, 0.0, 0.012, 0.024)
    max_candidates: int = 4000
    seed: int = 0


@dataclass(frozen=True)
class GraspCandidate:
    """One parallel-jaw grasp in the object frame.

    Attributes:
        T_obj_grip: 4x4 pose of the gripper frame in the object frame (metres).
        width_m: object width between the finger pads at this grasp (metres).
        score: quality in [0, 1] (higher is better), from antipodality, distance to the cloud's
            centre, pad support, alignment of the two contact patches, width margin and depth.
        contacts_obj: (2, 3) the two contact points in the object frame.
        center_obj: (3,) the point midway between the pads (object frame); the gripper origin
            is ``depth_m`` beyond it along the approach.
        depth_m: that offset (metres; negative = a shallower grasp).
        antipodal: antipodal quality of the contact pair in [0, 1].
        preshape_m: finger opening for the approach (the width plus the pre-shape margin on
            each side, at most the full opening); collision checks use it.
        patch_offset_m: (2,) centre of the far contact patch minus that of the near one
            (the ``+y`` pad's minus the ``-y`` pad's) along the gripper x and z axes (metres);
            zero when the pads squeeze straight through each other.
    """

    T_obj_grip: np.ndarray
    width_m: float
    score: float
    contacts_obj: np.ndarray
    center_obj: np.ndarray
    depth_m: float = 0.0
    antipodal: float = 1.0
    preshape_m: float = MAX_OPENING_M
    patch_offset_m: np.ndarray = field(default_factory=lambda: np.zeros(2))


@dataclass(frozen=True)
class FusedCloud:
    """Reference points fused in the object frame: points (N, 3) m, unit normals (N, 3)
    pointing out of the object (toward the camera that saw them)."""

    points: np.ndarray
    normals: np.ndarray

    @property
    def centroid(self) -> np.ndarray:
        return self.points.mean(axis=0)

    @property
    def center(self) -> np.ndarray:
        """(3,) middle of the axis-aligned bounding box in the object frame (metres)."""
        return 0.5 * (self.points.min(axis=0) + self.points.max(axis=0))

    @property
    def extent(self) -> np.ndarray:
        """(3,) axis-aligned size in the object frame (metres)."""
        return self.points.max(axis=0) - self.points.min(axis=0)


def fuse_reference_points(references: Sequence[RGBDView], voxel_m: float = 0.003,
                          normal_neighbours: int = 16, min_voxel_m: float = 0.001) -> FusedCloud:
    """Back-project every reference's masked depth, orient normals toward its camera, map into
    the object frame with ``inv(T_cam_obj)`` and voxel-downsample the union.

    The voxel adapts to thin objects: it is a quarter of the object's thinnest extent, between
    ``min_voxel_m`` and ``voxel_m``, so a 4 mm tile still has points across its edge.

    Args:
        references: views with known ``T_cam_obj``.
        voxel_m: largest voxel size of the result (metres).
        normal_neighbours: neighbours for normal estimation.
        min_voxel_m: smallest voxel size (metres).

    Raises:
        InputError: no references, a reference without ``T_cam_obj``, or too few points.
    """
    import open3d as o3d

    if len(references) == 0:
        raise InputError("references: need at least one reference view")
    raw = []  # (camera-frame points, T_obj_cam) per usable view
    for i, view in enumerate(references):
        if not isinstance(view, RGBDView):
            raise InputError(f"references[{i}]: expected an RGBDView, got {type(view).__name__}")
        if view.T_cam_obj is None:
            raise InputError(f"references[{i}]: T_cam_obj is required for a reference view")
        pts_cam, _ = backproject(view.depth, view.K, view.mask)
        if len(pts_cam) >= normal_neighbours:
            raw.append((pts_cam, invert(view.T_cam_obj)))
    if not raw:
        raise InputError("references: no view has enough valid depth inside its mask")
    union = np.concatenate([transform_points(T, pts) for pts, T in raw])
    extent = np.percentile(union, 99, axis=0) - np.percentile(union, 1, axis=0)
    voxel = float(np.clip(extent.min() / 4.0, min_voxel_m, voxel_m))
    points, normals = [], []
    for pts_cam, T_obj_cam in raw:
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts_cam))
        pcd = pcd.voxel_down_sample(voxel)
        if len(pcd.points) < normal_neighbours:
            continue
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(normal_neighbours))
        pcd.orient_normals_towards_camera_location(np.zeros(3))
        points.append(transform_points(T_obj_cam, np.asarray(pcd.points)))
        normals.append(np.asarray(pcd.normals) @ T_obj_cam[:3, :3].T)
    if not points:
        raise InputError("references: no view has enough valid depth inside its mask")
    fused = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.concatenate(points)))
    fused.normals = o3d.utility.Vector3dVector(np.concatenate(normals))
    fused = fused.voxel_down_sample(voxel)
    fused, _ = fused.remove_statistical_outlier(nb_neighbors=12, std_ratio=3.0)
    pts = np.asarray(fused.points)
    nrm = np.asarray(fused.normals)
    norm = np.linalg.norm(nrm, axis=1, keepdims=True)
    keep = norm[:, 0] > 0.3  # opposite normals averaged in one voxel: unreliable
    if keep.sum() < 10:
        raise InputError("references: fewer than 10 usable fused points")
    return FusedCloud(points=pts[keep], normals=nrm[keep] / norm[keep])


def flipped(T_obj_grip: np.ndarray) -> np.ndarray:
    """The same parallel-jaw grasp turned half a turn about its approach (z) axis."""
    return T_obj_grip @ np.diag([-1.0, -1.0, 1.0, 1.0])


#: 26 bin directions for normal-space sampling (cube faces, edges and corners).
_NORMAL_BINS = np.array([(x, y, z) for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1)
                         if (x, y, z) != (0, 0, 0)], dtype=np.float64)
_NORMAL_BINS /= np.linalg.norm(_NORMAL_BINS, axis=1, keepdims=True)


def normal_space_sample(normals: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of ``n`` points (at most all) spread evenly over normal directions.

    Points are binned by their nearest of 26 directions and drawn from the bins in turn, so
    the small faces of a flat object (its rim, where top-down grasps close) get as many seeds
    as its large faces (normal-space sampling, Rusinkiewicz and Levoy 2001).
    """
    n = min(int(n), len(normals))
    bins = np.argmax(normals @ _NORMAL_BINS.T, axis=1)               # (N,)
    pools = [rng.permutation(np.flatnonzero(bins == b)) for b in range(len(_NORMAL_BINS))]
    pools = [pool for pool in pools if len(pool)]
    picked: list[int] = []
    depth = 0
    while len(picked) < n:
        for pool in pools:
            if depth < len(pool):
                picked.append(int(pool[depth]))
                if len(picked) == n:
                    break
        depth += 1
    return np.array(picked, dtype=np.int64)


def _perpendicular_basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    return u, np.cross(axis, u)


def synthesize_grasps(cloud: FusedCloud, config: GraspConfig = GraspConfig(),
                      approach_hint: np.ndarray | None = None,
                      max_tilt_deg: float = 60.0) -> list[GraspCandidate]:
    """Antipodal parallel-jaw candidates on a fused cloud, best first.

    For each seed point, the closing line runs along its inward normal; the farthest point of
    the cloud on that line whose normal points back along the line is the second contact. For
    ``config.approaches`` directions around that axis and each depth, the gripper frame is
    built, re-centred between the extreme points under the pads, and kept when the width fits
    and the palm and the swept open fingers are free of the cloud.

    With ``approach_hint`` (a unit vector in the object frame, e.g. gravity once the object's
    pose is known), only contact pairs whose closing axis allows an approach within
    ``max_tilt_deg`` of the hint are tried, and the approaches are the one closest to the hint
    and others 15 and 30 degrees from it.

    Returns:
        Up to ``config.max_candidates`` :class:`GraspCandidate`, sorted by score (may be empty:
        e.g. the object is too wide everywhere).
    """
    P, Nrm = cloud.points, cloud.normals
    if len(P) < 10:
        raise InputError(f"cloud: needs at least 10 points, got {len(P)}")
    cfg = config
    max_width = cfg.max_opening_m - 2 * cfg.clearance_m
    cos_pair = np.cos(np.deg2rad(cfg.pair_cone_deg))
    centroid = cloud.centroid
    radius = 0.5 * float(np.linalg.norm(cloud.extent))
    rng = np.random.default_rng(cfg.seed)
    sin_tilt = np.sin(np.deg2rad(max_tilt_deg))
    if approach_hint is None:
        seeds = normal_space_sample(Nrm, cfg.seeds, rng)
        angles = np.arange(cfg.approaches) * (2 * np.pi / cfg.approaches)
    else:
        hint = np.asarray(approach_hint, dtype=np.float64).reshape(3)
        hint = hint / np.linalg.norm(hint)
        pool = np.flatnonzero(np.abs(Nrm @ hint) < sin_tilt)
        seeds = pool[normal_space_sample(Nrm[pool], cfg.seeds, rng)] if len(pool) else pool
        offsets = np.deg2rad([0.0, -15.0, 15.0, -30.0, 30.0])
    depths = np.asarray(cfg.depths_m, dtype=np.float64)

    found: list[GraspCandidate] = []
    seen_pairs: list[tuple[np.ndarray, np.ndarray]] = []
    for i in seeds:
        a = -Nrm[i]                                              # (3,) closing axis, inward
        d = P - P[i]                                             # (N, 3)
        t = d @ a                                                # (N,) along the line
        r = np.linalg.norm(d - t[:, None] * a, axis=1)           # (N,) off the line
        on_line = (r < cfg.line_radius_m) & (t > cfg.min_width_m)
        if not on_line.any():
            continue
        j = np.flatnonzero(on_line)[np.argmax(t[on_line])]       # farthest exit point
        if t[j] > max_width or Nrm[j] @ a < cos_pair:
            continue
        y = (P[j] - P[i]) / np.linalg.norm(P[j] - P[i])          # contact 1 -> contact 2
        cos1, cos2 = float(-Nrm[i] @ y), float(Nrm[j] @ y)
        if min(cos1, cos2) < cos_pair:
            continue
        mid = 0.5 * (P[i] + P[j])
        if any(np.linalg.norm(mid - m) < 0.004 and abs(y @ yy) > 0.98 for m, yy in seen_pairs):
            continue
        seen_pairs.append((mid, y))

        u, w = _perpendicular_basis(y)
        if approach_hint is not None:
            if abs(y @ hint) > sin_tilt:
                continue
            angles = np.arctan2(hint @ w, hint @ u) + offsets
        q = P - mid                                              # (N, 3) centred on the pair
        qy, qu, qw = q @ y, q @ u, q @ w                         # (N,) each
        ny = Nrm @ y                                             # (N,) normals along y
        for theta in angles:
            z_axis = np.cos(theta) * u + np.sin(theta) * w       # approach
            pz = np.cos(theta) * qu + np.sin(theta) * qw         # (N,) along the approach
            px = qu * (-np.sin(theta)) + qw * np.cos(theta)      # (N,) along x = y x z
            for depth in depths:  # shallow to deep
                cand = _evaluate_frame(qy, px, pz, ny, mid, y, z_axis, float(depth),
                                       centroid, radius, depths, cfg)
                if cand is _COLLIDES:
                    break  # a deeper gripper sweeps and covers more: it (almost always) collides too
                if cand is not None:
                    found.append(replace(cand, contacts_obj=np.stack([P[i], P[j]])))
    found.sort(key=lambda g: -g.score)
    return found[:cfg.max_candidates]


#: Returned by :func:`_evaluate_frame` when the gripper collides with the cloud.
_COLLIDES = object()


def _evaluate_frame(qy: np.ndarray, px: np.ndarray, pz: np.ndarray, ny: np.ndarray,
                    center: np.ndarray, y: np.ndarray, z_axis: np.ndarray, depth: float,
                    centroid: np.ndarray, radius: float, depths: np.ndarray,
                    cfg: GraspConfig) -> "GraspCandidate | None":
    """Check and score one gripper frame. ``qy, px, pz`` (N,) are the cloud's coordinates
    along the closing axis ``y``, the gripper x and the approach ``z_axis``, relative to
    ``center``; ``ny`` (N,) the normals' component along ``y``; the gripper origin sits
    ``depth`` beyond ``center`` along the approach. Returns the candidate, None when it is
    unfit, or ``_COLLIDES`` when the palm, wrist or swept fingers touch the cloud."""
    f_z_lo, f_z_hi = FINGER_Z_RANGE
    max_width = cfg.max_opening_m - 2 * cfg.clearance_m
    z = pz - depth                                               # (N,) in the gripper frame
    pads = (np.abs(px) < FINGER_HALF_WIDTH_M) & (z > f_z_lo) & (z < f_z_hi)
    if pads.sum() < 4:
        return None
    y_lo, y_hi = float(qy[pads].min()), float(qy[pads].max())
    width = y_hi - y_lo
    if width > max_width or width < cfg.min_width_m:
        return None
    yc = 0.5 * (y_lo + y_hi)                                     # re-centre between the pads
    preshape = min(cfg.max_opening_m, width + 2 * cfg.preshape_margin_m)
    if _hits_gripper(px, qy - yc, z, preshape / 2.0, cfg.finger_margin_m):
        return _COLLIDES
    patch = float(np.clip(0.1 * width, 0.001, 0.003))            # contact patch depth
    near_lo = pads & (qy < y_lo + patch)                         # contact patch, one side
    near_hi = pads & (qy > y_hi - patch)                         # and the other
    support = min(1.0, min(int(near_lo.sum()), int(near_hi.sum())) / 8.0)
    # The squeeze is balanced only if the two patches face each other along the closing axis.
    patch_offset = np.array([px[near_hi].mean() - px[near_lo].mean(),
                             z[near_hi].mean() - z[near_lo].mean()])
    offset = float(np.hypot(*patch_offset))
    if offset > cfg.max_patch_offset_m:
        return None
    aligned = 1.0 - offset / cfg.max_patch_offset_m
    # Antipodal where the pads actually touch: the normals at the few most extreme points on
    # each side. On a convex surface touched inside the pad they are along the closing axis;
    # when the pad only reaches a slope (a ball above its equator, the edge at the fingertip)
    # they are not, and the squeeze would push the object out.
    cos_fc = np.cos(np.deg2rad(cfg.friction_cone_deg))
    idx = np.flatnonzero(pads)
    order = np.argsort(qy[idx])
    k = min(cfg.contact_points, len(idx))
    lo_pts, hi_pts = idx[order[:k]], idx[order[-k:]]
    facing = min(_median(-ny[lo_pts]), _median(ny[hi_pts]))
    if facing < cos_fc:
        return None
    antipodal = (facing - cos_fc) / (1.0 - cos_fc)
    centre = center + yc * y
    origin = centre + depth * z_axis
    centred = 1.0 - min(1.0, float(np.linalg.norm(origin - centroid)) / radius)
    margin = min(1.0, (max_width - width) / 0.02)
    span = float(depths.max() - depths.min())
    deep = float(np.clip((depth - depths.min()) / span, 0.0, 1.0)) if span > 0 else 1.0
    score = (0.3 * antipodal + 0.2 * centred + 0.15 * support + 0.15 * aligned + 0.1 * margin
             + 0.1 * deep)
    R = np.stack([np.cross(y, z_axis), y, z_axis], axis=1)
    return GraspCandidate(T_obj_grip=make_transform(R, origin), width_m=width,
                          score=float(score), contacts_obj=np.zeros((2, 3)),
                          center_obj=centre, depth_m=depth, antipodal=antipodal,
                          preshape_m=preshape, patch_offset_m=patch_offset)


def evaluate_grasp(cloud: FusedCloud, candidate: GraspCandidate, z_axis: np.ndarray,
                   config: GraspConfig = GraspConfig(), depth_m: float | None = None,
                   y_axis: np.ndarray | None = None) -> GraspCandidate | None:
    """Re-check a candidate re-oriented to a new approach ``z_axis`` (3,) (object frame; made
    perpendicular to the closing axis), optionally with a new closing axis ``y_axis`` (3,) and
    moved to a new depth ``depth_m``, about its pad centre: the width, the pads' contacts
    (friction cone) and the gripper's clearance are recomputed on the cloud.
    Returns the new candidate, or None if invalid."""
    y = candidate.T_obj_grip[:3, 1] if y_axis is None else np.asarray(y_axis, dtype=np.float64)
    y = y.reshape(3) / np.linalg.norm(y)
    z_axis = np.asarray(z_axis, dtype=np.float64).reshape(3)
    z_axis = z_axis - (z_axis @ y) * y
    if np.linalg.norm(z_axis) < 1e-6:
        raise InputError("z_axis: must not be parallel to the closing axis")
    z_axis /= np.linalg.norm(z_axis)
    x_axis = np.cross(y, z_axis)
    q = cloud.points - candidate.center_obj                      # (N, 3)
    depths = np.asarray(config.depths_m, dtype=np.float64)
    cand = _evaluate_frame(q @ y, q @ x_axis, q @ z_axis, cloud.normals @ y,
                           candidate.center_obj, y, z_axis,
                           candidate.depth_m if depth_m is None else float(depth_m),
                           cloud.centroid,
                           0.5 * float(np.linalg.norm(cloud.extent)), depths, config)
    if cand is None or cand is _COLLIDES:
        return None
    return replace(cand, contacts_obj=candidate.contacts_obj)


def square_up(cloud: FusedCloud, candidate: GraspCandidate,
              config: GraspConfig = GraspConfig()) -> GraspCandidate:
    """``candidate`` turned about its approach axis so that the pads lie along the surface
    they squeeze, when that is valid and the contact patches then face each other better.

    A closing axis that crosses an edge or a bar obliquely touches it at opposite ends of the
    pads: the squeeze is a couple that twists the object in the hand by the obliquity (a
    thin bar turns by its full angle), which a reorient task reads as an orientation error.
    The surface's direction under each pad is the line fitted through its outermost cloud
    points per slice across the pad (the pads' profile of the object, seen along the
    approach); the closing axis is turned to be perpendicular to the mean of the two lines
    (or by half that when the full turn is refused), and the turned grasp is re-checked on
    the cloud (:func:`evaluate_grasp`).

    Returns:
        the turned candidate, or ``candidate`` itself when its patches already face each
        other (offset across the pads within ``config.square_tol_m``), when the profile is too
        sparse to fit, or when the turned grasp is invalid or its patches are no closer.
    """
    if not isinstance(candidate, GraspCandidate):
        raise InputError(f"candidate: expected a GraspCandidate, got {type(candidate).__name__}")
    if abs(float(candidate.patch_offset_m[0])) <= config.square_tol_m:
        return candidate
    x_axis, y_axis, z_axis = candidate.T_obj_grip[:3, :3].T
    q = cloud.points - candidate.T_obj_grip[:3, 3]                         # (N, 3) from the origin
    px, py, pz = q @ x_axis, q @ y_axis, q @ z_axis                        # (N,) each
    y_mid = float((candidate.center_obj - candidate.T_obj_grip[:3, 3]) @ y_axis)
    pads = ((np.abs(px) < FINGER_HALF_WIDTH_M) & (pz > FINGER_Z_RANGE[0])
            & (pz < FINGER_Z_RANGE[1]))
    edges = np.linspace(-FINGER_HALF_WIDTH_M, FINGER_HALF_WIDTH_M, 7)      # 6 slices
    slopes = []
    for side in (1.0, -1.0):                                               # +y pad, -y pad
        mine = pads & (side * (py - y_mid) > 0)
        xs, ys = [], []
        for lo, hi in zip(edges[:-1], edges[1:]):
            in_slice = mine & (px >= lo) & (px < hi)
            if in_slice.any():
                xs.append(0.5 * (lo + hi))
                ys.append(side * float(np.max(side * py[in_slice])))     # the outermost point
        if len(xs) < 3:
            return candidate
        slopes.append(np.polyfit(xs, ys, 1)[0])                           # dy/dx of the surface
    slope = float(np.mean(slopes))
    for step in (1.0, 0.5):  # the fit is coarse: when the full turn is refused, half of it
        turned = evaluate_grasp(cloud, candidate, z_axis, config,
                                y_axis=y_axis - step * slope * x_axis)
        if turned is not None and (abs(float(turned.patch_offset_m[0]))
                                   < abs(float(candidate.patch_offset_m[0]))):
            return turned
    return candidate


def _median(values: np.ndarray) -> float:
    """Median of a few values (faster than ``np.median`` for tiny arrays)."""
    v = np.sort(values)
    n = len(v)
    return float(v[n // 2]) if n % 2 else float(0.5 * (v[n // 2 - 1] + v[n // 2]))


def _hits_gripper(px: np.ndarray, py: np.ndarray, pz: np.ndarray, open_half: float,
                  finger_margin: float = 0.0) -> bool:
    """Whether cloud points (gripper-frame coordinates, each (N,)) touch the palm, the wrist or
    the open fingers swept back along the approach, the fingers grown by ``finger_margin``
    (metres) on every side."""
    for lo, hi in (PALM_BOX, WRIST_BOX):
        if np.any((px > lo[0]) & (px < hi[0]) & (py > lo[1]) & (py < hi[1])
                  & (pz > lo[2]) & (pz < hi[2])):
            return True
    ay = np.abs(py)
    m = finger_margin
    for hx, thick, _, z_hi in FINGER_PARTS:
        # anything in front of the palm that a finger part passes on its way in
        if np.any((np.abs(px) < hx + m) & (ay > open_half - m) & (ay < open_half + thick + m)
                  & (pz < z_hi + m)):
            return True
    return False
