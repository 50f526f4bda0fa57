"""The trial tasks and their success criteria: ``pick`` and ``reorient``.

- ``pick``: pick the object and put it down over a spot on the table, in any orientation
  (judged by :class:`graspkit.execution.Executor`: released within 3 cm of the spot in the
  table plane). A top-down pick of a compact object survives a wrong orientation estimate, so
  this task barely tests the pose.
- ``reorient``: pick the object and put it down at a target pose ``T_world_obj_target``: the
  resting pose it was found in, turned by a yaw drawn per trial about the vertical through its
  centre and moved so that its centre stands over the spot (:func:`target_pose`; the same face
  stays up, at the same height). The robot places from its ESTIMATED pose: the gripper goes
  to ``T_world_obj_target @ inv(T_world_obj_est) @ T_world_grip`` (:func:`place_pose`), where
  ``T_world_grip`` is the grasp it executed, so the grasp-in-object transform is the
  estimated one and an orientation error of the estimate turns the object by that error.

Success of ``reorient`` (:func:`reorient_error`, :func:`reorient_success`): after release the
object's TRUE pose (from the simulator) must have

- its centre (the area centroid of the mesh surface, :func:`surface_centroid`) within
  ``position_tol_m`` (1.5 cm) of the target's centre, measured in 3D;
- a rotation angle to the target within ``rotation_tol_deg`` (15 degrees). For objects flagged
  symmetric (``ObjectRecord.symmetric``) the angle is the smallest over the object's
  symmetries ``S``: ``min_S angle(R_target^T R_final R_S)``, the ``S`` being the rotations about
  the centre that map the mesh onto itself (found from the mesh by :func:`mesh_symmetries`), so
  a box put down turned by a half turn, which looks exactly like the target, succeeds. Every
  symmetry fixes the centre, so the position error needs none.

The mesh serves the judging only; the robot never sees it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Sequence

import numpy as np

from coordar.errors import InputError
from coordar.geometry.transforms import axis_angle_to_matrix, invert, make_transform
from coordar.validation import check_transform

PICK = "pick"
REORIENT = "reorient"
#: The tasks a trial can run.
TASKS = (PICK, REORIENT)


@dataclass(frozen=True)
class ReorientConfig:
    """Target and success settings of the ``reorient`` task.

    Attributes:
        position_tol_m: largest 3D distance (metres) between the final and the target centre.
        rotation_tol_deg: largest rotation angle (degrees) between the final and the target
            orientation (up to the object's symmetries when it is flagged symmetric).
        yaw_deg: (min, max) range of the target's yaw about the vertical, relative to the pose
            the object was found in (degrees; drawn uniformly per trial).
        symmetry_tol: a rotation counts as a symmetry of the mesh when every surface sample
            it moves stays within this fraction of the diameter of the surface.
    """

    position_tol_m: float = 0.015
    rotation_tol_deg: float = 15.0
    yaw_deg: tuple[float, float] = (-180.0, 180.0)
    symmetry_tol: float = 0.01

    def __post_init__(self) -> None:
        if not self.position_tol_m > 0:
            raise InputError(f"position_tol_m: must be positive, got {self.position_tol_m}")
        if not 0 < self.rotation_tol_deg <= 180:
            raise InputError(
                f"rotation_tol_deg: must be in (0, 180], got {self.rotation_tol_deg}")
        lo, hi = self.yaw_deg
        if not -360 <= lo <= hi <= 360:
            raise InputError(f"yaw_deg: expected MIN <= MAX within +-360, got {self.yaw_deg}")
        if not self.symmetry_tol > 0:
            raise InputError(f"symmetry_tol: must be positive, got {self.symmetry_tol}")


def check_task(task: str, name: str = "task") -> str:
    """``task`` if it is one of :data:`TASKS`, else :class:`InputError`."""
    if task not in TASKS:
        raise InputError(f"{name}: expected one of {', '.join(TASKS)}, got {task!r}")
    return task


# -------------------------------------------------------------------------------- geometry
def target_pose(T_world_obj: np.ndarray, center_obj: np.ndarray, spot_xy: np.ndarray,
                yaw_rad: float) -> np.ndarray:
    """The reorient target: ``T_world_obj`` turned by ``yaw_rad`` about the world vertical
    through the object's centre, then moved horizontally so the centre is over ``spot_xy``.

    Args:
        T_world_obj: 4x4 resting pose of the object (world, metres).
        center_obj: (3,) the object's centre in its own frame (metres).
        spot_xy: (2,) where the centre goes in the table plane (world, metres).
        yaw_rad: the turn about +z (radians, counter-clockwise seen from above).

    Returns:
        4x4 ``T_world_obj_target``; its centre is at the same height as before.
    """
    T_world_obj = check_transform(T_world_obj, "T_world_obj")
    center_obj = _vector(center_obj, 3, "center_obj")
    spot_xy = _vector(spot_xy, 2, "spot_xy")
    if not np.isfinite(yaw_rad):
        raise InputError(f"yaw_rad: must be finite, got {yaw_rad}")
    center_world = T_world_obj[:3, :3] @ center_obj + T_world_obj[:3, 3]
    R_z = axis_angle_to_matrix(np.array([0.0, 0.0, 1.0]), float(yaw_rad))
    R = R_z @ T_world_obj[:3, :3]
    center_new = np.array([spot_xy[0], spot_xy[1], center_world[2]])
    return make_transform(R, center_new - R @ center_obj)


def place_pose(T_world_obj_target: np.ndarray, T_world_obj_est: np.ndarray,
               T_world_grip: np.ndarray) -> np.ndarray:
    """Where the gripper must be for the held object to stand at ``T_world_obj_target``,
    believing the object was at ``T_world_obj_est`` when grasped at ``T_world_grip``:
    ``T_world_obj_target @ inv(T_world_obj_est) @ T_world_grip`` (all 4x4, world, metres).

    With an exact estimate the object lands on the target; with ``T_world_obj_est =
    T_world_obj_true @ E`` it lands at ``T_world_obj_target @ inv(E)``.
    """
    T_t = check_transform(T_world_obj_target, "T_world_obj_target")
    T_e = check_transform(T_world_obj_est, "T_world_obj_est")
    T_g = check_transform(T_world_grip, "T_world_grip")
    return T_t @ invert(T_e) @ T_g


@dataclass(frozen=True)
class PoseError:
    """Distance of a final object pose to its target.

    Attributes:
        position_m: 3D distance between the two centres (metres).
        planar_m: the same in the table plane (metres), for reference.
        rotation_rad: rotation angle between them, up to the symmetries given (radians).
    """

    position_m: float
    planar_m: float
    rotation_rad: float

    @property
    def position_cm(self) -> float:
        return 100.0 * self.position_m

    @property
    def rotation_deg(self) -> float:
        return float(np.rad2deg(self.rotation_rad))


def reorient_error(T_world_obj_final: np.ndarray, T_world_obj_target: np.ndarray,
                   center_obj: np.ndarray,
                   symmetries: Sequence[np.ndarray] | None = None) -> PoseError:
    """The final pose's error to the target (see the module docstring).

    Args:
        T_world_obj_final, T_world_obj_target: 4x4 object poses (world, metres).
        center_obj: (3,) the object's centre in its own frame (metres); every symmetry must
            fix it.
        symmetries: 4x4 object-frame transforms ``S`` that leave the object unchanged
            (None = the identity only, an object not flagged symmetric).
    """
    T_f = check_transform(T_world_obj_final, "T_world_obj_final")
    T_t = check_transform(T_world_obj_target, "T_world_obj_target")
    center_obj = _vector(center_obj, 3, "center_obj")
    S = [np.eye(4)] if symmetries is None else [check_transform(s, f"symmetries[{i}]")
                                                for i, s in enumerate(symmetries)]
    if not S:
        raise InputError("symmetries: give at least the identity, or None")
    delta = (T_f[:3, :3] @ center_obj + T_f[:3, 3]) - (T_t[:3, :3] @ center_obj + T_t[:3, 3])
    R_rel = T_t[:3, :3].T @ T_f[:3, :3]                                      # (3, 3)
    R_s = np.stack([s[:3, :3] for s in S])                                   # (G, 3, 3)
    traces = np.einsum("ij,gji->g", R_rel, R_s)                              # tr(R_rel R_s)
    cos = np.clip((traces - 1.0) / 2.0, -1.0, 1.0)
    return PoseError(position_m=float(np.linalg.norm(delta)),
                     planar_m=float(np.linalg.norm(delta[:2])),
                     rotation_rad=float(np.arccos(cos.max())))


def reorient_success(error: PoseError, config: ReorientConfig = ReorientConfig()) -> bool:
    """Whether ``error`` is within both tolerances of ``config``."""
    return bool(error.position_m <= config.position_tol_m
                and error.rotation_rad <= np.deg2rad(config.rotation_tol_deg))


# ------------------------------------------------------------------------------ symmetries
def surface_centroid(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(3,) area-weighted centroid of a triangle surface (vertices (V, 3), faces (F, 3))."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise InputError(f"vertices: expected (V, 3), got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise InputError(f"faces: expected (F, 3) with F > 0, got {faces.shape}")
    tri = vertices[faces]                                                    # (F, 3, 3)
    areas = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    if areas.sum() <= 0:
        raise InputError("faces: the surface has zero area")
    return (areas[:, None] * tri.mean(axis=1)).sum(axis=0) / areas.sum()


#: Rotation orders tried about each candidate axis, largest first (36 stands for a
#: continuous symmetry, to within 5 degrees).
_ORDERS = (36, 12, 8, 6, 5, 4, 3, 2)


def mesh_symmetries(vertices: np.ndarray, faces: np.ndarray, tol: float = 0.01,
                    samples: int = 2000, max_group: int = 512, seed: int = 0,
                    ) -> list[np.ndarray]:
    """The rotations about the surface centroid that map a mesh onto itself, as 4x4
    object-frame transforms (the identity first).

    Candidate axes are the frame's own axes and the principal axes of the surface; about each,
    the largest order ``n`` of :data:`_ORDERS` whose turn by ``2 pi / n`` keeps ``samples``
    surface points on the surface (every one within ``tol`` times the diameter) makes a
    generator; the group is their closure (at most ``max_group`` elements).

    Args:
        vertices: (V, 3) metres, in the object frame. faces: (F, 3) vertex indices.
        tol: the largest point-to-surface distance allowed, as a fraction of the diameter.
        samples: surface points tested (drawn with ``seed``).
    """
    import open3d as o3d

    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    c = surface_centroid(vertices, faces)
    if not tol > 0:
        raise InputError(f"tol: must be positive, got {tol}")
    tri = vertices[faces]
    areas = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    rng = np.random.default_rng(seed)
    idx = rng.choice(len(faces), size=int(samples), p=areas / areas.sum())
    r1, r2 = rng.random(len(idx)), rng.random(len(idx))
    s = np.sqrt(r1)
    w = np.stack([1 - s, s * (1 - r2), s * r2], axis=1)                     # barycentric
    points = np.einsum("nk,nkd->nd", w, tri[idx]) - c                        # (n, 3) centred
    diameter = 2.0 * float(np.linalg.norm(points, axis=1).max())
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor((vertices - c).astype(np.float32)),
                        o3d.core.Tensor(faces.astype(np.uint32)))

    def invariant(R: np.ndarray) -> bool:
        moved = o3d.core.Tensor((points @ R.T).astype(np.float32))
        return float(scene.compute_distance(moved).numpy().max()) <= tol * diameter

    cov = (points.T @ points) / len(points)
    axes: list[np.ndarray] = []
    for a in list(np.eye(3)) + list(np.linalg.eigh(cov)[1].T):
        if all(abs(a @ b) < 0.99 for b in axes):
            axes.append(a / np.linalg.norm(a))
    generators = []
    for a in axes:
        for n in _ORDERS:
            R = axis_angle_to_matrix(a, 2 * np.pi / n)
            if invariant(R):
                generators.append(R)
                break
    group = [np.eye(3)]
    frontier = [np.eye(3)]
    while frontier and len(group) < max_group:
        new = []
        for g in frontier:
            for h in generators:
                r = g @ h
                if all(np.abs(r - e).max() > 1e-4 for e in group):
                    group.append(r)
                    new.append(r)
                    if len(group) >= max_group:
                        break
        frontier = new
    return [make_transform(R, c - R @ c) for R in group]


@lru_cache(maxsize=64)
def _record_symmetries(mesh_path: str, mesh_scale: tuple, tol: float) -> tuple:
    from sim_scenes.objects import load_object_mesh

    mesh = load_object_mesh(mesh_path)
    return tuple(mesh_symmetries(mesh.vertices * np.asarray(mesh_scale), mesh.faces, tol=tol))


def object_center(record) -> np.ndarray:
    """(3,) the centre of an :class:`sim_scenes.objects.ObjectRecord` in its object frame: the
    area centroid of its mesh surface (metres)."""
    from sim_scenes.objects import load_object_mesh

    mesh = load_object_mesh(record.mesh_path)
    return surface_centroid(mesh.vertices * np.asarray(record.mesh_scale), mesh.faces)


def object_symmetries(record, tol: float = 0.01) -> list[np.ndarray]:
    """The symmetries used to judge ``record``: those of its mesh (:func:`mesh_symmetries`)
    when it is flagged symmetric, else the identity alone."""
    if not record.symmetric:
        return [np.eye(4)]
    return [s.copy() for s in _record_symmetries(record.mesh_path, tuple(record.mesh_scale),
                                                 float(tol))]


def _vector(value, n: int, name: str) -> np.ndarray:
    v = np.asarray(value, dtype=np.float64).reshape(-1)
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise InputError(f"{name}: expected {n} finite values, got {value!r}")
    return v
