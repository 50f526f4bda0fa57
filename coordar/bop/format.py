"""The BOP dataset layout and the encoding of its JSON fields (one place for both directions).

A BOP dataset (the "scenewise" format of the BOP toolkit's ``docs/bop_datasets_format.md``)::

    DATASET/
      camera.json                  fx, fy, cx, cy, width, height, depth_scale (sensor model)
      dataset_info.json            (optional) free-form facts about the dataset
      test_targets_bop19.json      [{scene_id, im_id, obj_id, inst_count}, ...]
      models/ (and models_eval/)   obj_000001.ply ... in millimetres, models_info.json
      SPLIT/SCENE_ID:06d/
        scene_camera.json          {im_id: {cam_K, depth_scale, [cam_R_w2c, cam_t_w2c]}}
        scene_gt.json              {im_id: [{obj_id, cam_R_m2c, cam_t_m2c}, ...]}
        scene_gt_info.json         {im_id: [{bbox_obj, bbox_visib, px_count_all,
                                             px_count_valid, px_count_visib, visib_fract}, ...]}
        rgb/IM_ID:06d.png          (or .jpg; ``gray/`` in grey-level datasets)
        depth/IM_ID:06d.png        uint16, depth in mm = value * depth_scale
        mask/IM_ID:06d_GT_IDX:06d.png        full silhouette of annotation GT_IDX
        mask_visib/IM_ID:06d_GT_IDX:06d.png  its visible part

Conventions of the format: rotations are 3x3 saved row-wise as 9 numbers; translations and
models are in millimetres; cameras follow OpenCV; ``cam_R_m2c, cam_t_m2c`` is ``T_cam_model``
and ``cam_R_w2c, cam_t_w2c`` is ``T_cam_world``. Boxes are ``[x, y, w, h]`` with ``(x, y)`` the
top-left pixel and ``w = x_max - x_min`` (the toolkit's ``calc_2d_bbox``), ``[-1, -1, -1, -1]``
when nothing is visible. Our side of every function here is metres and ``T_a_b`` matrices.
"""

from __future__ import annotations

import json
import os

import numpy as np

from coordar.errors import InputError
from coordar.geometry.transforms import invert, make_transform

#: Target file of the BOP19 localisation task (one per split, at the dataset root).
TARGETS_BOP19 = "{split}_targets_bop19.json"
#: Folder of the models and of their copies for evaluation.
MODELS_DIR, MODELS_EVAL_DIR = "models", "models_eval"
MODELS_INFO = "models_info.json"
SCENE_CAMERA, SCENE_GT, SCENE_GT_INFO = "scene_camera.json", "scene_gt.json", "scene_gt_info.json"
#: Fewest visible fraction of an instance counted as a test target (the toolkit's default).
TARGET_MIN_VISIB_FRACT = 0.1


# -- paths ------------------------------------------------------------------------------------
def model_path(root: str, obj_id: int, models_dir: str = MODELS_DIR) -> str:
    return os.path.join(root, models_dir, f"obj_{int(obj_id):06d}.ply")


def scene_dir(root: str, split: str, scene_id: int) -> str:
    return os.path.join(root, split, f"{int(scene_id):06d}")


def image_path(scene: str, folder: str, im_id: int, ext: str = ".png") -> str:
    return os.path.join(scene, folder, f"{int(im_id):06d}{ext}")


def mask_path(scene: str, im_id: int, gt_idx: int, visible: bool) -> str:
    folder = "mask_visib" if visible else "mask"
    return os.path.join(scene, folder, f"{int(im_id):06d}_{int(gt_idx):06d}.png")


# -- JSON -------------------------------------------------------------------------------------
def load_json(path: str, what: str):
    """The content of a JSON file; an :class:`InputError` naming ``path`` if it is missing or
    unreadable (``what`` says what the file should hold)."""
    if not os.path.isfile(path):
        raise InputError(f"{path}: missing ({what})")
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: not readable JSON ({exc})") from None


def save_json(path: str, content) -> None:
    """Write JSON atomically, one entry per line for dicts keyed by id (as the toolkit does)."""
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w") as f:
        if isinstance(content, dict):
            items = sorted(content.items(), key=lambda kv: (len(str(kv[0])), str(kv[0])))
            body = ",\n".join(f"  {json.dumps(str(k))}: {json.dumps(v, sort_keys=True)}"
                              for k, v in items)
            f.write("{\n" + body + ("\n" if body else "") + "}\n")
        elif isinstance(content, list):
            body = ",\n".join(f"  {json.dumps(v, sort_keys=True)}" for v in content)
            f.write("[\n" + body + ("\n" if body else "") + "]\n")
        else:
            json.dump(content, f)
    os.replace(tmp, path)


def int_keys(content: dict, path: str) -> dict[int, object]:
    """``{"0": x}`` -> ``{0: x}``; an :class:`InputError` naming ``path`` on a non-integer key."""
    if not isinstance(content, dict):
        raise InputError(f"{path}: expected an object keyed by image id")
    try:
        return {int(k): v for k, v in content.items()}
    except ValueError:
        raise InputError(f"{path}: keys must be integer image ids") from None


# -- fields -----------------------------------------------------------------------------------
def _numbers(entry: dict, key: str, n: int, where: str) -> np.ndarray:
    if key not in entry:
        raise InputError(f"{where}: no {key}")
    values = np.asarray(entry[key], dtype=np.float64).reshape(-1)
    if values.size != n or not np.isfinite(values).all():
        raise InputError(f"{where}: {key} must hold {n} finite numbers, got {entry[key]!r}")
    return values


def pose_to_fields(T_cam_model: np.ndarray, rot: str, trans: str) -> dict:
    """``{rot: 9 numbers row-major, trans: 3 numbers in mm}`` of a 4x4 pose in metres."""
    T = np.asarray(T_cam_model, dtype=np.float64)
    return {rot: T[:3, :3].reshape(-1).tolist(), trans: (T[:3, 3] * 1000.0).tolist()}


def fields_to_pose(entry: dict, rot: str, trans: str, where: str) -> np.ndarray:
    """The 4x4 pose in metres of ``entry[rot]`` (row-major) and ``entry[trans]`` (mm)."""
    R = _numbers(entry, rot, 9, where).reshape(3, 3)
    t = _numbers(entry, trans, 3, where) / 1000.0
    if not (np.allclose(R.T @ R, np.eye(3), atol=1e-4) and np.linalg.det(R) > 0):
        raise InputError(f"{where}: {rot} is not a rotation matrix")
    return make_transform(R, t)


def camera_to_fields(K: np.ndarray, depth_scale: float,
                     T_world_cam: np.ndarray | None = None) -> dict:
    """A ``scene_camera.json`` entry: ``cam_K``, ``depth_scale`` and, given the camera pose,
    ``cam_R_w2c``/``cam_t_w2c`` (the world -> camera transform)."""
    out = {"cam_K": np.asarray(K, dtype=np.float64).reshape(-1).tolist(),
           "depth_scale": float(depth_scale)}
    if T_world_cam is not None:
        out.update(pose_to_fields(invert(T_world_cam), "cam_R_w2c", "cam_t_w2c"))
    return out


def fields_to_camera(entry: dict, where: str
                     ) -> tuple[np.ndarray, float | None, np.ndarray | None]:
    """``(K, depth_scale or None, T_world_cam or None)`` of a ``scene_camera.json`` entry."""
    K = _numbers(entry, "cam_K", 9, where).reshape(3, 3)
    scale = entry.get("depth_scale")
    if scale is not None and not (np.isfinite(float(scale)) and float(scale) > 0):
        raise InputError(f"{where}: depth_scale must be positive, got {scale!r}")
    T_world_cam = None
    if "cam_R_w2c" in entry and "cam_t_w2c" in entry:
        T_world_cam = invert(fields_to_pose(entry, "cam_R_w2c", "cam_t_w2c", where))
    return K, None if scale is None else float(scale), T_world_cam


def bbox_of(mask: np.ndarray) -> list[int]:
    """``[x, y, w, h]`` of a bool mask in the toolkit's convention (``w = x_max - x_min``),
    ``[-1, -1, -1, -1]`` when it is empty."""
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return [-1, -1, -1, -1]
    return [int(xs.min()), int(ys.min()), int(xs.max() - xs.min()), int(ys.max() - ys.min())]
