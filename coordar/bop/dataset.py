"""Reading one split of a BOP-format dataset (layout and fields in :mod:`coordar.bop.format`).

:class:`BopDataset` reads every JSON file of the split when it is opened and checks them, so a
broken folder fails at once with an :class:`~coordar.errors.InputError` that names the file:
a missing ``models_info.json`` or ``scene_gt.json``, a ground truth for an ``obj_id`` that
``models_info.json`` lacks, an image without its ``scene_camera.json`` entry or without a
``depth_scale`` while the scene has depth images, a ``scene_gt_info.json`` that does not match
``scene_gt.json``. Images, masks and models are read on demand.

Units on our side: models and poses in metres (the files' millimetres divided by 1000), depth
in metres (``value * depth_scale / 1000``), ``T_cam_model`` 4x4.

Example::

    ds = BopDataset("data/lm", split="test")
    ann = ds.annotations[0]                      # scene 1, image 0, first ground truth
    frame = ds.frame(ann.scene_id, ann.im_id)    # rgb, depth_m, K, T_world_cam
    mask = ds.mask(ann, visible=True)
    model = ds.model(ann.obj_id)                 # vertices_m, faces, diameter_m, symmetries
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from coordar.bop import format as bop
from coordar.bop.images import read_depth, read_mask, read_rgb
from coordar.bop.models_info import symmetries_of
from coordar.bop.ply import read_ply
from coordar.errors import InputError


@dataclass(frozen=True)
class BopModel:
    """An object model, in metres.

    Attributes:
        obj_id: its id. vertices_m: (V, 3) model frame. faces: (F, 3) int64.
        diameter_m: ``models_info.json``'s diameter / 1000.
        symmetries: discrete symmetries, 4x4 in metres (identity excluded).
        continuous_symmetry: ``models_info.json`` lists a continuous symmetry.
    """

    obj_id: int
    vertices_m: np.ndarray
    faces: np.ndarray
    diameter_m: float
    symmetries: tuple[np.ndarray, ...] = ()
    continuous_symmetry: bool = False

    @property
    def symmetric(self) -> bool:
        """Has any symmetry (ADD-S instead of ADD for ADD(-S))."""
        return bool(self.symmetries) or self.continuous_symmetry


@dataclass(frozen=True)
class BopAnnotation:
    """One ground-truth instance: entry ``gt_idx`` of image ``im_id`` in ``scene_gt.json``.

    Attributes:
        T_cam_model: 4x4 pose of the model in the camera, metres.
        visib_fract: from ``scene_gt_info.json`` (None when the scene has no such file).
    """

    scene_id: int
    im_id: int
    gt_idx: int
    obj_id: int
    T_cam_model: np.ndarray = field(repr=False)
    visib_fract: float | None = None

    @property
    def key(self) -> tuple[int, int, int]:
        return (self.scene_id, self.im_id, self.gt_idx)


@dataclass(frozen=True)
class BopFrame:
    """One image: rgb HxWx3 uint8, depth_m HxW float32 metres (0 = invalid), K 3x3,
    T_world_cam 4x4 or None."""

    scene_id: int
    im_id: int
    rgb: np.ndarray
    depth_m: np.ndarray
    K: np.ndarray
    T_world_cam: np.ndarray | None


@dataclass(frozen=True)
class _Camera:
    K: np.ndarray
    depth_scale: float | None
    T_world_cam: np.ndarray | None


class BopDataset:
    """One split of a BOP dataset (see the module docstring).

    Args:
        root: the dataset folder (holding ``models/`` and the split folder).
        split: split folder name, e.g. ``test``, ``val``, ``test_primesense``.
        models_dir: model folder, ``models`` or e.g. ``models_eval``, ``models_cad``.
    """

    def __init__(self, root: str, split: str = "test", models_dir: str = bop.MODELS_DIR):
        self.root, self.split = os.fspath(root), split
        if not os.path.isdir(self.root):
            raise InputError(f"{self.root}: no such BOP dataset folder")
        self.models_dir = os.path.join(self.root, models_dir)
        info_path = os.path.join(self.models_dir, bop.MODELS_INFO)
        self.models_info: dict[int, dict] = bop.int_keys(
            bop.load_json(info_path, "diameter and extents of every model"), info_path)
        self._models_info_path = info_path
        split_dir = os.path.join(self.root, split)
        if not os.path.isdir(split_dir):
            raise InputError(f"{split_dir}: no such split folder")
        self.scene_ids = sorted(int(d) for d in os.listdir(split_dir)
                                if d.isdigit() and os.path.isdir(os.path.join(split_dir, d)))
        if not self.scene_ids:
            raise InputError(f"{split_dir}: holds no scene folder (000000, 000001, ...)")
        self._cameras: dict[tuple[int, int], _Camera] = {}
        self.annotations: list[BopAnnotation] = []
        for scene_id in self.scene_ids:
            self._load_scene(scene_id)
        self.names = self._object_names()
        self._models: dict[int, BopModel] = {}

    # -- the JSON files -----------------------------------------------------------------
    def _load_scene(self, scene_id: int) -> None:
        scene = bop.scene_dir(self.root, self.split, scene_id)
        gt_path = os.path.join(scene, bop.SCENE_GT)
        cam_path = os.path.join(scene, bop.SCENE_CAMERA)
        info_path = os.path.join(scene, bop.SCENE_GT_INFO)
        gt = bop.int_keys(bop.load_json(gt_path, "the ground-truth poses of the scene"), gt_path)
        cams = bop.int_keys(bop.load_json(cam_path, "the cameras of the scene"), cam_path)
        infos = (bop.int_keys(bop.load_json(info_path, "visible fractions"), info_path)
                 if os.path.isfile(info_path) else None)
        has_depth = os.path.isdir(os.path.join(scene, "depth"))
        for im_id in sorted(gt):
            if im_id not in cams:
                raise InputError(f"{cam_path}: no entry for image {im_id} of {gt_path}")
            K, scale, T_world_cam = bop.fields_to_camera(cams[im_id], f"{cam_path} image {im_id}")
            if has_depth and scale is None:
                raise InputError(f"{cam_path}: image {im_id} has no depth_scale, so its depth "
                                 "image cannot be read in millimetres")
            self._cameras[(scene_id, im_id)] = _Camera(K, scale, T_world_cam)
            entries = gt[im_id]
            if not isinstance(entries, list):
                raise InputError(f"{gt_path}: image {im_id} must hold a list of annotations")
            im_infos = None
            if infos is not None:
                im_infos = infos.get(im_id)
                if not isinstance(im_infos, list) or len(im_infos) != len(entries):
                    raise InputError(f"{info_path}: image {im_id} does not have one entry per "
                                     f"annotation of {gt_path}")
            for gt_idx, entry in enumerate(entries):
                where = f"{gt_path} image {im_id} annotation {gt_idx}"
                try:
                    obj_id = int(entry["obj_id"])
                except (KeyError, TypeError, ValueError):
                    raise InputError(f"{where}: no integer obj_id") from None
                if obj_id not in self.models_info:
                    raise InputError(f"{gt_path}: image {im_id} annotates obj_id {obj_id}, "
                                     f"which {self._models_info_path} does not list")
                T = bop.fields_to_pose(entry, "cam_R_m2c", "cam_t_m2c", where)
                visib = None if im_infos is None else float(im_infos[gt_idx]["visib_fract"])
                self.annotations.append(BopAnnotation(scene_id, im_id, gt_idx, obj_id, T, visib))

    def _object_names(self) -> dict[int, str]:
        """Readable names from ``dataset_info.json`` (ours) when present, else ``obj_000001``."""
        names = {i: f"obj_{i:06d}" for i in self.models_info}
        path = os.path.join(self.root, "dataset_info.json")
        if os.path.isfile(path):
            objects = bop.load_json(path, "dataset facts").get("objects", {})
            for k, v in objects.items() if isinstance(objects, dict) else ():
                if str(k).isdigit() and int(k) in names and isinstance(v, dict) and "name" in v:
                    names[int(k)] = str(v["name"])
        return names

    def targets(self) -> list[dict] | None:
        """The split's ``{split}_targets_bop19.json`` (scene_id, im_id, obj_id, inst_count),
        or None when the dataset has none."""
        path = os.path.join(self.root, bop.TARGETS_BOP19.format(split=self.split))
        if not os.path.isfile(path):
            return None
        targets = bop.load_json(path, "test targets")
        if not isinstance(targets, list) or not all(
                isinstance(t, dict) and {"scene_id", "im_id", "obj_id"} <= set(t)
                for t in targets):
            raise InputError(f"{path}: expected a list of {{scene_id, im_id, obj_id, "
                             "inst_count}}")
        return targets

    # -- files read on demand -----------------------------------------------------------
    def model(self, obj_id: int) -> BopModel:
        """The model of ``obj_id`` (its PLY read once, millimetres -> metres)."""
        if obj_id not in self._models:
            self._models[obj_id] = self._load_model(obj_id)
        return self._models[obj_id]

    def _load_model(self, obj_id: int) -> BopModel:
        if obj_id not in self.models_info:
            raise InputError(f"obj_id: {obj_id} is not in {self._models_info_path}")
        info = self.models_info[obj_id]
        where = f"{self._models_info_path} obj_id {obj_id}"
        if "diameter" not in info or not float(info["diameter"]) > 0:
            raise InputError(f"{where}: no positive diameter")
        vertices_mm, faces = read_ply(bop.model_path(self.root, obj_id,
                                                     os.path.basename(self.models_dir)))
        return BopModel(obj_id, vertices_mm / 1000.0, faces, float(info["diameter"]) / 1000.0,
                        tuple(symmetries_of(info, where)),
                        bool(info.get("symmetries_continuous")))

    def camera(self, scene_id: int, im_id: int) -> tuple[np.ndarray, float | None,
                                                         np.ndarray | None]:
        """``(K, depth_scale, T_world_cam)`` of an image."""
        cam = self._cameras.get((scene_id, im_id))
        if cam is None:
            raise InputError(f"scene_id, im_id: no annotated image {im_id} in scene {scene_id}")
        return cam.K.copy(), cam.depth_scale, cam.T_world_cam

    def frame(self, scene_id: int, im_id: int) -> BopFrame:
        """The image's RGB (``rgb/`` PNG or JPEG, or ``gray/``), depth in metres and camera."""
        K, scale, T_world_cam = self.camera(scene_id, im_id)
        scene = bop.scene_dir(self.root, self.split, scene_id)
        candidates = [bop.image_path(scene, folder, im_id, ext) for folder in ("rgb", "gray")
                      for ext in (".png", ".jpg", ".jpeg", ".tif")]
        rgb_path = next((p for p in candidates if os.path.isfile(p)), None)
        if rgb_path is None:
            raise InputError(f"{candidates[0]}: missing (no rgb/ or gray/ image {im_id:06d})")
        depth_path = bop.image_path(scene, "depth", im_id)
        if scale is None or not os.path.isfile(depth_path):
            raise InputError(f"{depth_path}: missing depth image (the benchmark needs RGB-D)")
        rgb, depth = read_rgb(rgb_path), read_depth(depth_path, scale)
        if depth.shape != rgb.shape[:2]:
            raise InputError(f"{depth_path}: {depth.shape} does not match {rgb_path} "
                             f"{rgb.shape[:2]}")
        return BopFrame(scene_id, im_id, rgb, depth, K, T_world_cam)

    def mask(self, annotation: BopAnnotation, visible: bool = True) -> np.ndarray:
        """HxW bool: ``mask_visib/`` (default) or ``mask/`` of an annotation."""
        scene = bop.scene_dir(self.root, self.split, annotation.scene_id)
        return read_mask(bop.mask_path(scene, annotation.im_id, annotation.gt_idx, visible))
