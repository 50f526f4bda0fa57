"""Point-to-plane ICP of many poses of one cloud at once, in NumPy.

:func:`icp_refine_batch` refines many starting poses of the same two clouds together (the gated
ICP of every hypothesis after RANSAC, and the symmetry flips), looking correspondences up in a
shared :class:`NearestPointGrid` instead of searching a KD-tree per pose and iteration;
:func:`surface_normals` gives the target's normals (Open3D).
"""

from __future__ import annotations

import numpy as np

from coordar.errors import InputError
from coordar.geometry.transforms import axis_angles_to_matrices
from coordar.validation import check_points, check_positive, check_transform


#: :func:`icp_refine_batch`'s defaults, in units of the diameter: the correspondence distance
#: and the side of the nearest-point grid's cells (what a grid shared between calls is built with)
ICP_DISTANCE_FRACTION = 0.05
ICP_CELL_FRACTION = 0.02


def surface_normals(points: np.ndarray, diameter: float) -> np.ndarray:
    """(M, 3) unit normals of a point cloud (M, 3) in metres, each fitted to the neighbours
    within 0.1 x ``diameter`` (at most 30), unoriented (point-to-plane ICP ignores the sign).

    Normals turn with their points, so the normals of a cloud in one frame serve for every
    frame it is moved into (``R @ n``): callers that register onto the same cloud many times
    estimate them once.
    """
    import open3d as o3d

    points = check_points(points, "points", min_count=3)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(
        radius=0.1 * check_positive(diameter, "diameter"), max_nn=30))
    return np.asarray(pcd.normals).copy()


class NearestPointGrid:
    """The nearest point of a fixed cloud for any query point, looked up in a voxel grid.

    Every cell of a grid over the cloud's bounds (plus ``margin_m``) stores the index of the
    cloud point nearest to its centre, so a lookup is one array index per query point, and many
    poses can share one table: what makes :func:`icp_refine_batch` cheap. The point found is
    the one nearest the cell's centre, at most one cell diagonal farther from the query point
    than its true nearest; points outside the grid find none, and neither do cells with no
    cloud point within ``margin_m`` plus one cell diagonal of their centre (no query point in
    them is within ``margin_m`` of the cloud). A cell is filled when a lookup first lands in
    it: an ICP visits a small part of the grid, so the table costs what the search uses.

    Args:
        points: (M, 3) the cloud, metres. cell_m: cell side, metres. margin_m: how far beyond
            the cloud's bounds the grid reaches, and the farthest match that counts (the
            ICP's correspondence distance).
        max_cells: a cloud so spread out (stray points far from the object) that the grid would
            need more cells than this gets coarser cells instead (``cell_m`` then reads the
            side used), so memory stays bounded.
    """

    #: a cell not looked up yet (-1: no cloud point within reach)
    _UNKNOWN = -2

    def __init__(self, points: np.ndarray, cell_m: float, margin_m: float,
                 max_cells: int = 2_000_000):
        from scipy.spatial import cKDTree

        self.points = check_points(points, "points", min_count=1)
        self.cell_m = check_positive(cell_m, "cell_m")
        self.origin = self.points.min(axis=0) - margin_m
        extent = self.points.max(axis=0) + margin_m - self.origin
        self.shape = np.ceil(extent / self.cell_m).astype(np.int64) + 1
        while np.prod(self.shape) > max_cells:
            self.cell_m *= 1.05 * float(np.cbrt(np.prod(self.shape) / max_cells))
            self.shape = np.ceil(extent / self.cell_m).astype(np.int64) + 1
        self.reach = margin_m + np.sqrt(3.0) * self.cell_m
        self.tree = cKDTree(self.points)
        self.nearest = np.full(int(np.prod(self.shape)), self._UNKNOWN, np.int32)

    def _fill(self, flat: np.ndarray) -> None:
        """Look up the cloud point nearest to the centre of each cell ``flat`` (flat indices)."""
        centres = self.origin + self.cell_m * (
            np.stack(np.unravel_index(flat, self.shape), axis=-1) + 0.5)
        nearest = self.tree.query(centres, distance_upper_bound=self.reach)[1]
        self.nearest[flat] = np.where(nearest < len(self.points), nearest, -1)

    def lookup(self, query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest cloud point of each query point (..., 3) metres.

        Returns:
            index: (...) int index into the cloud (0 where none). inside: (...) bool, a point
            was found.
        """
        query = np.asarray(query, np.float64)
        # per axis: a negative cell wraps round to a huge unsigned one, so one comparison
        # with the grid's side tells inside from outside
        flat = np.zeros(query.shape[:-1], np.int64)
        inside = np.ones(query.shape[:-1], bool)
        for axis in range(3):
            cell = np.floor((query[..., axis] - self.origin[axis]) / self.cell_m).astype(np.int64)
            inside &= cell.view(np.uint64) < np.uint64(self.shape[axis])
            flat = flat * self.shape[axis] + cell
        flat = np.where(inside, flat, 0)
        known = np.take(self.nearest, flat)
        new = flat[inside & (known == self._UNKNOWN)]
        if len(new):
            self._fill(np.unique(new))
            known = np.take(self.nearest, flat)
        index = np.where(inside, known, -1)
        return np.maximum(index, 0), index >= 0


def _small_motion(x: np.ndarray) -> np.ndarray:
    """(B, 4, 4) rigid transforms of (B, 6) Gauss-Newton updates ``(rx, ry, rz, tx, ty, tz)``:
    the rotation by the axis-angle ``(rx, ry, rz)`` (Rodrigues, exact), then the translation."""
    T = np.tile(np.eye(4), (len(x), 1, 1))
    T[:, :3, :3] = axis_angles_to_matrices(x[:, :3], np.linalg.norm(x[:, :3], axis=1))
    T[:, :3, 3] = x[:, 3:]
    return T


def icp_refine_batch(src: np.ndarray, dst: np.ndarray, dst_normals: np.ndarray,
                     T_dst_src_inits: np.ndarray, diameter: float,
                     max_distance_fraction: float = ICP_DISTANCE_FRACTION, iterations: int = 30,
                     cell_fraction: float = ICP_CELL_FRACTION, tolerance: float = 1e-6,
                     grid: NearestPointGrid | None = None) -> np.ndarray:
    """Point-to-plane ICP of one cloud ``src`` onto ``dst`` from many starting poses at once.

    Gauss-Newton on the point-to-plane distances of the correspondences closer than
    ``max_distance_fraction`` x ``diameter`` (the objective of Open3D's point-to-plane ICP),
    every start in one array, with the correspondences looked up in a :class:`NearestPointGrid` of ``dst``
    (cells of ``cell_fraction`` x ``diameter``) instead of a KD-tree search per pose. A start
    stops once its update is below ``tolerance`` (radians and metres); one with fewer than six
    correspondences does not move.

    Args:
        src: (N, 3) source points, metres. dst: (M, 3) target points, metres.
        dst_normals: (M, 3) unit normals of ``dst`` (:func:`surface_normals`).
        T_dst_src_inits: (B, 4, 4) starting transforms.
        diameter: object diameter, metres. iterations: Gauss-Newton steps at most.
        grid: the :class:`NearestPointGrid` of ``dst`` (cells of ``cell_fraction`` x
            ``diameter``, margin the correspondence distance) when the caller has it, e.g. to
            share one between several calls on the same cloud.

    Returns:
        (B, 4, 4) refined ``T_dst_src``.
    """
    src = check_points(src, "src", min_count=3)
    dst = check_points(dst, "dst", min_count=3)
    if np.shape(dst_normals) != dst.shape:
        raise InputError(f"dst_normals: expected shape {dst.shape}, got {np.shape(dst_normals)}")
    if np.shape(T_dst_src_inits)[:1] == (0,):
        return np.zeros((0, 4, 4))
    T = np.array([check_transform(T, "T_dst_src_inits") for T in np.asarray(T_dst_src_inits)])
    if T.ndim != 3:
        raise InputError(f"T_dst_src_inits: expected (B, 4, 4), got {np.shape(T_dst_src_inits)}")
    max_distance = max_distance_fraction * check_positive(diameter, "diameter")
    if grid is None:
        grid = NearestPointGrid(dst, cell_fraction * diameter, max_distance)
    # points and normals side by side: one gather per step finds both
    target = np.concatenate([dst, np.asarray(dst_normals, np.float64)], axis=1)   # (M, 6)
    active = np.ones(len(T), bool)
    for _ in range(int(iterations)):
        idx = np.nonzero(active)[0]
        if len(idx) == 0:
            break
        R, t = T[idx, :3, :3], T[idx, None, :3, 3]
        moved = src @ R.transpose(0, 2, 1) + t                                    # (b, N, 3)
        nearest, inside = grid.lookup(moved)
        matched = np.take(target, nearest, axis=0)  # (b, N, 6); take: a third of indexing's time
        offset, n = moved - matched[..., :3], matched[..., 3:]
        use = inside & (np.einsum("bni,bni->bn", offset, offset) < max_distance ** 2)  # (b, N)
        residual = np.einsum("bni,bni->bn", offset, n) * use
        # the Jacobian's rows [p x n, n], written in place (np.cross and a concatenation
        # cost as much again)
        A = np.empty(moved.shape[:2] + (6,))
        m, k = moved.transpose(2, 0, 1), n.transpose(2, 0, 1)                     # (3, b, N)
        A[..., 0] = m[1] * k[2] - m[2] * k[1]
        A[..., 1] = m[2] * k[0] - m[0] * k[2]
        A[..., 2] = m[0] * k[1] - m[1] * k[0]
        A[..., 3:] = n
        A *= use[..., None]                                                        # (b, N, 6)
        At = A.transpose(0, 2, 1)
        H = At @ A + 1e-9 * np.eye(6)  # solvable when the matches pin fewer than six axes
        x = -np.linalg.solve(H, At @ residual[..., None])[..., 0]
        x[use.sum(axis=1) < 6] = 0.0  # too few correspondences to move
        T[idx] = _small_motion(x) @ T[idx]
        active[idx[np.abs(x).max(axis=1) < tolerance]] = False
    return T
