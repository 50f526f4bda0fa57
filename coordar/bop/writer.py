"""Writing a BOP-format dataset (layout and fields in :mod:`coordar.bop.format`).

A :class:`BopWriter` takes models and annotated images in our units (metres, ``T_cam_model``
4x4) and writes every file of the format: each image's RGB, depth and masks at once, and the
JSON files (``scene_camera``, ``scene_gt``, ``scene_gt_info``, ``models_info``, the BOP19 test
targets, ``camera.json``) on :meth:`BopWriter.close`. ``scene_gt_info`` is computed here from
what the caller gives: ``px_count_visib`` from the visible mask, ``px_count_valid`` from the
full mask and the depth, ``px_count_all`` and ``bbox_obj`` from the full silhouette (which may
reach past the image border; the caller counts it, see :class:`BopInstance`).

Example::

    with BopWriter("out/mydata", split="test") as w:
        w.add_model(1, vertices_m, faces)
        w.add_image(1, 0, rgb, depth_m, K, [BopInstance(1, T_cam_model, mask, mask_visib)])
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass

import numpy as np

from coordar.bop import format as bop
from coordar.bop.images import write_depth, write_mask, write_rgb
from coordar.bop.models_info import model_info
from coordar.bop.ply import write_ply
from coordar.errors import InputError
from coordar.validation import check_depth, check_intrinsics, check_rgb, check_transform

#: Default depth step: 0.1 mm, so depth up to 6.5 m fits a 16-bit PNG.
DEPTH_SCALE_MM = 0.1


@dataclass(frozen=True)
class BopInstance:
    """One annotated object instance in an image.

    Attributes:
        obj_id: the model's id (>= 1), added with :meth:`BopWriter.add_model`.
        T_cam_model: 4x4 pose of the model frame in the camera, metres.
        mask: HxW bool, the full (unoccluded) silhouette inside the image.
        mask_visib: HxW bool, its visible part (a subset of ``mask``).
        px_count_all: silhouette pixels counted past the image border too (None: those of
            ``mask``).
        bbox_obj: ``[x, y, w, h]`` of that whole silhouette, which may start at negative
            coordinates or end past the border (None: the box of ``mask``).
    """

    obj_id: int
    T_cam_model: np.ndarray
    mask: np.ndarray
    mask_visib: np.ndarray
    px_count_all: int | None = None
    bbox_obj: tuple[int, int, int, int] | None = None


class BopWriter:
    """Writes one split of a BOP dataset under ``root`` (see the module docstring).

    Args:
        root: dataset folder (created).
        split: split folder, e.g. ``test`` or ``train_pbr``.
        depth_scale: mm per depth-PNG step, stored per image in ``scene_camera.json``.
        info: JSON-safe facts written to ``dataset_info.json`` (None: no such file).
        binary_ply: binary little-endian PLY models (default) or ascii.
    """

    def __init__(self, root: str, split: str = "test", depth_scale: float = DEPTH_SCALE_MM,
                 info: dict | None = None, binary_ply: bool = True):
        if not split or os.sep in split:
            raise InputError(f"split: expected a folder name, got {split!r}")
        if not (np.isfinite(depth_scale) and depth_scale > 0):
            raise InputError(f"depth_scale: must be positive, got {depth_scale}")
        self.root, self.split, self.depth_scale = os.fspath(root), split, float(depth_scale)
        self.info, self.binary_ply = info, binary_ply
        self.models_info: dict[int, dict] = {}
        self._camera: dict[int, dict[int, dict]] = {}
        self._gt: dict[int, dict[int, list]] = {}
        self._gt_info: dict[int, dict[int, list]] = {}
        self._sizes: set[tuple] = set()
        os.makedirs(self.root, exist_ok=True)

    # -- models -------------------------------------------------------------------------
    def add_model(self, obj_id: int, vertices_m: np.ndarray, faces: np.ndarray,
                  symmetries_discrete: list[np.ndarray] = ()) -> dict:
        """Write ``models/obj_{obj_id:06d}.ply`` (and its ``models_eval`` copy) in millimetres.

        Args:
            obj_id: integer >= 1.
            vertices_m: (V, 3) model-frame vertices, metres.
            faces: (F, 3) triangle vertex indices.
            symmetries_discrete: 4x4 model-frame symmetry transforms (translation in metres),
                identity excluded.

        Returns:
            The ``models_info.json`` entry (millimetres).
        """
        obj_id = _obj_id(obj_id)
        if obj_id in self.models_info:
            raise InputError(f"obj_id: model {obj_id} was added already")
        vertices_mm = np.asarray(vertices_m, dtype=np.float64) * 1000.0
        syms = []
        for S in symmetries_discrete:
            S = check_transform(S, "symmetries_discrete").copy()
            S[:3, 3] *= 1000.0
            syms.append(S)
        for folder in (bop.MODELS_DIR, bop.MODELS_EVAL_DIR):
            os.makedirs(os.path.join(self.root, folder), exist_ok=True)
            write_ply(bop.model_path(self.root, obj_id, folder), vertices_mm, faces,
                      binary=self.binary_ply, comments=("units: millimetres",))
        # the entry describes the vertices as stored (float32), so a reader recomputing it
        # from the file gets the same numbers
        self.models_info[obj_id] = model_info(vertices_mm.astype(np.float32), syms)
        return self.models_info[obj_id]

    # -- images -------------------------------------------------------------------------
    def add_image(self, scene_id: int, im_id: int, rgb: np.ndarray, depth_m: np.ndarray,
                  K: np.ndarray, instances: list[BopInstance],
                  T_world_cam: np.ndarray | None = None) -> list[dict]:
        """Write one image's ``rgb/``, ``depth/``, ``mask/`` and ``mask_visib/`` files and
        record its camera, ground truth and gt info.

        Args:
            scene_id, im_id: integers >= 0.
            rgb: HxWx3 uint8. depth_m: HxW float32 metres (0 = invalid). K: 3x3 intrinsics.
            instances: the annotated objects, in the order of ``scene_gt.json``.
            T_world_cam: 4x4 camera pose, stored as ``cam_R_w2c``/``cam_t_w2c`` (optional).

        Returns:
            The image's ``scene_gt_info.json`` entries.
        """
        scene_id, im_id = _non_negative(scene_id, "scene_id"), _non_negative(im_id, "im_id")
        if im_id in self._gt.get(scene_id, {}):
            raise InputError(f"im_id: image {im_id} of scene {scene_id} was added already")
        rgb = check_rgb(rgb)
        depth = check_depth(depth_m, require_valid=False)
        if depth.shape != rgb.shape[:2]:
            raise InputError(f"depth_m: shape {depth.shape} does not match rgb {rgb.shape[:2]}")
        K = check_intrinsics(K)
        scene = bop.scene_dir(self.root, self.split, scene_id)
        write_rgb(bop.image_path(scene, "rgb", im_id), rgb)
        write_depth(bop.image_path(scene, "depth", im_id), depth, self.depth_scale)
        gts, infos = [], []
        for i, inst in enumerate(instances):
            where = f"instances[{i}]"
            obj_id = _obj_id(inst.obj_id)
            if obj_id not in self.models_info:
                raise InputError(f"{where}.obj_id: no model {obj_id} (add_model it first)")
            T = check_transform(inst.T_cam_model, f"{where}.T_cam_model")
            mask, visib = (np.asarray(inst.mask, dtype=bool), np.asarray(inst.mask_visib,
                                                                         dtype=bool))
            if mask.shape != depth.shape or visib.shape != depth.shape:
                raise InputError(f"{where}: masks must be {depth.shape}, got {mask.shape} and "
                                 f"{visib.shape}")
            if (visib & ~mask).any():
                raise InputError(f"{where}.mask_visib: must lie inside mask")
            write_mask(bop.mask_path(scene, im_id, i, visible=False), mask)
            write_mask(bop.mask_path(scene, im_id, i, visible=True), visib)
            gts.append({"obj_id": obj_id, **bop.pose_to_fields(T, "cam_R_m2c", "cam_t_m2c")})
            infos.append(_gt_info(inst, mask, visib, depth, where))
        self._camera.setdefault(scene_id, {})[im_id] = bop.camera_to_fields(
            K, self.depth_scale, T_world_cam)
        self._gt.setdefault(scene_id, {})[im_id] = gts
        self._gt_info.setdefault(scene_id, {})[im_id] = infos
        self._sizes.add((rgb.shape[1], rgb.shape[0], *K.reshape(-1).tolist()))
        return infos

    # -- the JSON files -----------------------------------------------------------------
    def close(self) -> None:
        """Write the JSON files of every scene and of the dataset."""
        root = self.root
        bop.save_json(os.path.join(root, bop.MODELS_DIR, bop.MODELS_INFO), self.models_info)
        if os.path.isdir(os.path.join(root, bop.MODELS_EVAL_DIR)):
            bop.save_json(os.path.join(root, bop.MODELS_EVAL_DIR, bop.MODELS_INFO),
                          self.models_info)
        targets = []
        for scene_id in sorted(self._gt):
            scene = bop.scene_dir(root, self.split, scene_id)
            bop.save_json(os.path.join(scene, bop.SCENE_CAMERA), self._camera[scene_id])
            bop.save_json(os.path.join(scene, bop.SCENE_GT), self._gt[scene_id])
            bop.save_json(os.path.join(scene, bop.SCENE_GT_INFO), self._gt_info[scene_id])
            for im_id in sorted(self._gt[scene_id]):
                counts: dict[int, int] = {}
                for gt, info in zip(self._gt[scene_id][im_id], self._gt_info[scene_id][im_id]):
                    if info["visib_fract"] >= bop.TARGET_MIN_VISIB_FRACT:
                        counts[gt["obj_id"]] = counts.get(gt["obj_id"], 0) + 1
                targets += [{"scene_id": scene_id, "im_id": im_id, "obj_id": obj_id,
                             "inst_count": n} for obj_id, n in sorted(counts.items())]
        bop.save_json(os.path.join(root, bop.TARGETS_BOP19.format(split=self.split)), targets)
        if len(self._sizes) == 1:  # one sensor: its model, as the toolkit's camera.json has it
            w, h, *k = next(iter(self._sizes))
            fx, cx, fy, cy = k[0], k[2], k[4], k[5]
            _dump(os.path.join(root, "camera.json"),
                  {"cx": cx, "cy": cy, "depth_scale": self.depth_scale, "fx": fx, "fy": fy,
                   "height": h, "width": w})
        if self.info is not None:
            _dump(os.path.join(root, "dataset_info.json"), self.info)

    def __enter__(self) -> "BopWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _dump(path: str, content: dict) -> None:
    with open(path, "w") as f:
        json.dump(content, f, indent=2, sort_keys=True)


def _gt_info(inst: BopInstance, mask: np.ndarray, visib: np.ndarray, depth: np.ndarray,
             where: str) -> dict:
    px_all = int(mask.sum()) if inst.px_count_all is None else int(inst.px_count_all)
    if px_all < int(mask.sum()):
        raise InputError(f"{where}.px_count_all: {px_all} is below the {int(mask.sum())} "
                         "pixels of mask")
    px_visib = int(visib.sum())
    bbox_obj = bop.bbox_of(mask) if inst.bbox_obj is None else [int(b) for b in inst.bbox_obj]
    return {"bbox_obj": bbox_obj if px_visib > 0 else [-1, -1, -1, -1],
            "bbox_visib": bop.bbox_of(visib), "px_count_all": px_all,
            "px_count_valid": int((mask & (depth > 0)).sum()), "px_count_visib": px_visib,
            "visib_fract": px_visib / px_all if px_all > 0 else 0.0}


def _obj_id(obj_id) -> int:
    if isinstance(obj_id, bool) or int(obj_id) != obj_id or int(obj_id) < 1:
        raise InputError(f"obj_id: expected an integer >= 1, got {obj_id!r}")
    return int(obj_id)


def _non_negative(value, name: str) -> int:
    if isinstance(value, bool) or int(value) != value or int(value) < 0:
        raise InputError(f"{name}: expected an integer >= 0, got {value!r}")
    return int(value)
