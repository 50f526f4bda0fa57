"""Rigid transforms as 4x4 homogeneous matrices.

Convention: ``T_a_b`` maps points from frame b into frame a, ``p_a = T_a_b @ p_b``; so
``T_a_c = T_a_b @ T_b_c``. Quaternions are stored xyzw (the PyBullet and Pinocchio order); this
module is the one place that converts them.
"""

from __future__ import annotations

import numpy as np

from coordar.validation import check_points, check_transform


def make_transform(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Build a 4x4 transform from a 3x3 rotation and a 3-vector translation (metres)."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(R, dtype=np.float64)
    T[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
    return T


def invert(T_a_b: np.ndarray) -> np.ndarray:
    """Invert a rigid transform exactly: returns ``T_b_a``."""
    T_a_b = check_transform(T_a_b, "T_a_b")
    R, t = T_a_b[:3, :3], T_a_b[:3, 3]
    return make_transform(R.T, -R.T @ t)


def compose(*transforms: np.ndarray) -> np.ndarray:
    """Chain transforms left to right: ``compose(T_a_b, T_b_c) == T_a_c``."""
    out = np.eye(4)
    for i, T in enumerate(transforms):
        out = out @ check_transform(T, f"transforms[{i}]")
    return out


def transform_points(T_a_b: np.ndarray, points_b: np.ndarray) -> np.ndarray:
    """Map (N, 3) points from frame b into frame a; returns (N, 3) float64."""
    T_a_b = np.asarray(T_a_b, dtype=np.float64)
    points_b = check_points(points_b, "points_b", min_count=0)
    return points_b @ T_a_b[:3, :3].T + T_a_b[:3, 3]


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray | None = None) -> float:
    """Geodesic angle in radians of ``R_a`` (or of ``R_a^T R_b`` when ``R_b`` is given).

    Accepts 3x3 rotations or 4x4 transforms (their rotation block is used).
    """
    R_a = np.asarray(R_a, dtype=np.float64)[:3, :3]
    R = R_a if R_b is None else R_a.T @ np.asarray(R_b, dtype=np.float64)[:3, :3]
    cos = (np.trace(R) - 1.0) / 2.0
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))


def viewpoint_angles(T_a_obj: np.ndarray, T_b_obj: np.ndarray) -> np.ndarray:
    """Radians between the directions from the object's origin to two cameras, in the object
    frame: how far the viewpoint moved round the object.

    A camera turned about its own viewing direction changes the relative rotation by up to
    pi and this angle not at all (the same surface is seen, rolled in the image); for cameras
    that look at the object it is never more than the relative rotation's angle.

    Args:
        T_a_obj, T_b_obj: (..., 4, 4) the object's pose in each camera.

    Returns:
        (...) angles in [0, pi].
    """
    def centre(T):  # the camera's centre in the object frame (..., 3)
        T = np.asarray(T, dtype=np.float64)
        return -np.einsum("...ji,...j->...i", T[..., :3, :3], T[..., :3, 3])

    a, b = centre(T_a_obj), centre(T_b_obj)
    norm = np.maximum(np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1), 1e-12)
    return np.arccos(np.clip(np.einsum("...i,...i->...", a, b) / norm, -1.0, 1.0))


def translation_distance(T_a: np.ndarray, T_b: np.ndarray) -> float:
    """Euclidean distance in metres between the translations of two transforms."""
    return float(np.linalg.norm(np.asarray(T_a)[:3, 3] - np.asarray(T_b)[:3, 3]))


def axis_angle_to_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' formula: rotation by ``angle`` radians about the (normalised) ``axis``."""
    return axis_angles_to_matrices(np.asarray(axis, dtype=np.float64).reshape(1, 3),
                                   np.array([angle], dtype=np.float64))[0]


def axis_angles_to_matrices(axes: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rodrigues' formula for many rotations: (B, 3, 3), row b the rotation by ``angles[b]``
    radians about the (normalised) ``axes[b]``; an axis of zero length gives the identity.

    Args:
        axes: (B, 3) rotation axes, any length. angles: (B,) radians.
    """
    axes = np.asarray(axes, dtype=np.float64).reshape(-1, 3)
    angles = np.asarray(angles, dtype=np.float64).reshape(len(axes))
    norm = np.linalg.norm(axes, axis=1)
    zero = norm < 1e-12
    x, y, z = (axes / np.where(zero, 1.0, norm)[:, None]).T
    Kx = np.zeros((len(axes), 3, 3))
    Kx[:, 0, 1], Kx[:, 0, 2], Kx[:, 1, 0] = -z, y, z
    Kx[:, 1, 2], Kx[:, 2, 0], Kx[:, 2, 1] = -x, -y, x
    R = (np.eye(3) + np.sin(angles)[:, None, None] * Kx
         + (1 - np.cos(angles))[:, None, None] * (Kx @ Kx))
    R[zero] = np.eye(3)
    return R


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A rotation drawn uniformly from SO(3) (Shoemake's method via a unit quaternion)."""
    u1, u2, u3 = rng.random(3)
    q = np.array([
        np.sqrt(1 - u1) * np.sin(2 * np.pi * u2),
        np.sqrt(1 - u1) * np.cos(2 * np.pi * u2),
        np.sqrt(u1) * np.sin(2 * np.pi * u3),
        np.sqrt(u1) * np.cos(2 * np.pi * u3),
    ])  # xyzw
    return quaternion_xyzw_to_matrix(q)


def quaternion_xyzw_to_matrix(q_xyzw: np.ndarray) -> np.ndarray:
    """Unit quaternion in xyzw order (PyBullet, Pinocchio) to a 3x3 rotation matrix."""
    x, y, z, w = np.asarray(q_xyzw, dtype=np.float64).reshape(4) / np.linalg.norm(q_xyzw)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quaternion_xyzw(R: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix to a unit quaternion in xyzw order with w >= 0."""
    R = np.asarray(R, dtype=np.float64)[:3, :3]
    trace = np.trace(R)
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s]
    q = np.asarray(q)
    q /= np.linalg.norm(q)
    return q if q[3] >= 0 else -q


def pose_to_transform(position: np.ndarray, quaternion_xyzw: np.ndarray) -> np.ndarray:
    """PyBullet-style (position, xyzw quaternion) to a 4x4 transform."""
    return make_transform(quaternion_xyzw_to_matrix(quaternion_xyzw), position)


def transform_to_pose(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """4x4 transform to PyBullet-style (position (3,), xyzw quaternion (4,))."""
    T = np.asarray(T, dtype=np.float64)
    return T[:3, 3].copy(), matrix_to_quaternion_xyzw(T[:3, :3])


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 0.0, 1.0)) -> np.ndarray:
    """``T_world_cam`` of an OpenCV camera (x right, y down, z forward) at ``eye`` facing ``target``.

    Raises:
        ValueError: if eye and target coincide.
    """
    eye = np.asarray(eye, dtype=np.float64)
    forward = np.asarray(target, dtype=np.float64) - eye
    if np.linalg.norm(forward) < 1e-9:
        raise ValueError("look_at: eye and target coincide")
    z = forward / np.linalg.norm(forward)
    up = np.asarray(up, dtype=np.float64)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-6:  # looking straight along up: pick any perpendicular
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_transform(np.stack([x, y, z], axis=1), eye)
