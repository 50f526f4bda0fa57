"""Reference/query pair generation for training and evaluation, with worker processes.

Work comes in *groups*: a group picks one target object and builds two independent scenes A
and B of it (different table, clutter, lighting and resting pose). ``views_per_scene`` reference
views are taken in A, each with a query view in B, and as many the other way round, so a group
yields ``2 * views_per_scene`` pairs whose reference and query always come from different scenes.

A query camera is chosen for its reference: the query's object rotation is
``R_qry_obj = Delta @ R_ref_obj`` with ``Delta`` a rotation by an angle drawn in
``rot_deg`` about a random axis, and the camera is accepted only if it lies within the
elevation limits and roll limit (so the recorded ``rot_deg`` of a pair is exactly that angle).
Scene B starts its target from A's resting orientation turned about the vertical with a
probability that falls with the group's angle (:func:`same_face_probability`: small relative
rotations stay reachable from above the table), otherwise from a random orientation.

Everything random in a group comes from ``numpy.random.default_rng([seed, group_index])`` and
each scene is built in a freshly reset world, so the output depends on the seed alone, not on
the number of workers or which worker ran which group.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass
from typing import Iterator

import numpy as np

from coordar.errors import InputError
from coordar.geometry.transforms import (
    axis_angle_to_matrix, make_transform, rotation_angle, transform_points,
)
from sim_scenes.camera import orbit_pose
from sim_scenes.noise import DepthNoise
from sim_scenes.objects import ObjectRecord
from sim_scenes.render import CropView, render_target_crop
from sim_scenes.scene import SceneConfig, TabletopScene, _visual_data


@dataclass(frozen=True)
class PairConfig:
    """Everything that shapes a pair dataset (stored in the manifest).

    Attributes:
        crop_px: crop side R of both views.
        render_px: (min, max) side of the rendered window before cropping; smaller renders
            are upsampled into the crop, as a distant object in a real frame is.
        rot_deg: (min, max) relative rotation between reference and query, degrees.
        elevation_deg: (min, max) camera elevation above the table, degrees.
        distance_m: (min, max) camera distance to the target's centre, metres.
        ref_roll_deg: reference cameras roll uniformly within +- this about their axis.
        max_query_roll_deg: query cameras may roll at most this much (|roll| of world up).
        views_per_scene: reference views per scene (a group yields twice as many pairs).
        occlusion_rate: probability that a query view gets an occluder in front of the target.
        ref_occlusion_rate: same for reference views.
        min_visib_fract: fewest visible fraction of a query (retried below).
        ref_min_visib_fract: same for references.
        noise: apply the depth-sensor noise model (:class:`~sim_scenes.noise.DepthNoise`).
        distractors: (min, max) distractor objects per scene.
    """

    crop_px: int = 128
    render_px: tuple[int, int] = (96, 160)
    rot_deg: tuple[float, float] = (0.0, 90.0)
    elevation_deg: tuple[float, float] = (15.0, 80.0)
    distance_m: tuple[float, float] = (0.35, 0.8)
    ref_roll_deg: float = 10.0
    max_query_roll_deg: float = 60.0
    views_per_scene: int = 4
    occlusion_rate: float = 0.3
    ref_occlusion_rate: float = 0.0
    min_visib_fract: float = 0.3
    ref_min_visib_fract: float = 0.6
    noise: bool = False
    distractors: tuple[int, int] = (2, 6)

    def __post_init__(self) -> None:
        lo, hi = self.rot_deg
        if not 0 <= lo <= hi <= 180:
            raise InputError(f"rot_deg: need 0 <= min <= max <= 180, got {self.rot_deg}")
        lo, hi = self.elevation_deg
        if not -90 < lo <= hi <= 90:
            raise InputError(f"elevation_deg: need -90 < min <= max <= 90, got "
                             f"{self.elevation_deg}")
        if self.crop_px < 8 or self.views_per_scene < 1:
            raise InputError("crop_px must be >= 8 and views_per_scene >= 1")
        if not 0 < self.distance_m[0] <= self.distance_m[1]:
            raise InputError(f"distance_m: need 0 < min <= max, got {self.distance_m}")

    @property
    def pairs_per_group(self) -> int:
        return 2 * self.views_per_scene

    def to_json(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


def _target_center(scene: TabletopScene) -> np.ndarray:
    """World position of the target's mesh centroid."""
    vd = _visual_data(scene.target.record, scene.config.texture_px)
    return transform_points(scene.object_pose(scene.target), vd.centroid[None])[0]


def reference_camera(center: np.ndarray, rng: np.random.Generator, cfg: PairConfig
                     ) -> np.ndarray:
    """A random ``T_world_cam`` on the sphere around ``center`` within the elevation limits."""
    el = np.deg2rad(rng.uniform(*cfg.elevation_deg))
    return orbit_pose(center, rng.uniform(*cfg.distance_m), rng.uniform(0, 2 * np.pi), el,
                      roll=np.deg2rad(rng.uniform(-cfg.ref_roll_deg, cfg.ref_roll_deg)))


def query_camera(R_ref_obj: np.ndarray, T_world_obj: np.ndarray, center: np.ndarray,
                 angle_deg: float, rng: np.random.Generator, cfg: PairConfig, tries: int = 48
                 ) -> np.ndarray | None:
    """A query ``T_world_cam`` whose object rotation is ``Delta @ R_ref_obj``, ``Delta`` a
    rotation by ``angle_deg`` about a random axis; looks at ``center`` from within the
    elevation and roll limits of ``cfg``. None when no admissible axis was found."""
    el_lo, el_hi = np.deg2rad(cfg.elevation_deg)
    max_roll = np.deg2rad(cfg.max_query_roll_deg)
    R_world_obj = np.asarray(T_world_obj)[:3, :3]
    for _ in range(tries):
        delta = axis_angle_to_matrix(rng.normal(size=3), np.deg2rad(angle_deg))
        R_world_cam = R_world_obj @ (delta @ R_ref_obj).T
        z = R_world_cam[:, 2]
        elevation = np.arcsin(np.clip(-z[2], -1, 1))
        if not el_lo <= elevation <= el_hi:
            continue
        up = R_world_cam.T @ np.array([0.0, 0.0, 1.0])  # world up in camera coordinates
        if abs(np.arctan2(up[0], -up[1])) > max_roll:
            continue
        eye = center - rng.uniform(*cfg.distance_m) * z
        return make_transform(R_world_cam, eye)
    return None


def same_face_probability(angle_deg: float) -> float:
    """Probability that scene B starts from A's resting orientation, for pairs around
    ``angle_deg``: small relative rotations need the same face up, large ones a different one."""
    return float(np.clip((120.0 - angle_deg) / 90.0, 0.1, 0.9))


def _crop(scene: TabletopScene, T_world_cam: np.ndarray, rng: np.random.Generator,
          cfg: PairConfig, occlusion_rate: float, min_visib: float,
          noise: DepthNoise | None, pool: list[ObjectRecord]) -> CropView | None:
    occluder = None
    if rng.random() < occlusion_rate:
        occluder = scene.add_occluder(T_world_cam, rng, pool)
    try:
        view = render_target_crop(
            scene, T_world_cam, cfg.crop_px, int(rng.integers(cfg.render_px[0],
                                                              cfg.render_px[1] + 1)),
            noise=noise, rng=rng)
    finally:
        if occluder is not None:
            scene.remove(occluder)
    if view is None or view.visib_fract < min_visib:
        return None
    return view


def _pair(ref: CropView, qry: CropView, record: ObjectRecord) -> dict:
    return {
        "ref_rgb": ref.rgb, "ref_depth": ref.depth, "ref_mask": ref.mask, "ref_K": ref.K,
        "ref_T_cam_obj": ref.T_cam_obj,
        "qry_rgb": qry.rgb, "qry_depth": qry.depth, "qry_mask": qry.mask, "qry_K": qry.K,
        "qry_T_cam_obj": qry.T_cam_obj,
        "diameter": record.diameter_m,
        "rot_deg": np.degrees(rotation_angle(ref.T_cam_obj, qry.T_cam_obj)),
        "visib_fract": qry.visib_fract, "object_id": record.object_id,
    }


def _on_table(scene: TabletopScene) -> bool:
    c = _target_center(scene)
    return bool(c[2] > 0.0 and np.abs(c[:2]).max() < 0.4)


class GroupGenerator:
    """Builds groups of pairs; holds two PyBullet worlds (scenes A and B).

    Args:
        objects: target objects. distractors: distractor pool. cfg: the pair config.
        seed: dataset seed.
    """

    def __init__(self, objects: list[ObjectRecord], distractors: list[ObjectRecord],
                 cfg: PairConfig, seed: int):
        if not objects:
            raise InputError("objects: no objects to generate pairs from")
        self.objects, self.distractors, self.cfg, self.seed = objects, distractors, cfg, seed
        scfg = SceneConfig(distractors=cfg.distractors)
        self.scenes = (TabletopScene(scfg), TabletopScene(scfg))
        self.noise = DepthNoise() if cfg.noise else None

    def close(self) -> None:
        for s in self.scenes:
            s.close()

    def group(self, group_index: int) -> list[dict]:
        """Exactly ``cfg.pairs_per_group`` pairs (dicts of shard fields) for this group.

        The group draws a 30-degree bin of ``cfg.rot_deg`` uniformly and a target angle per
        pair uniformly inside it; pairs whose angle no camera could realise in this scene pair
        are retried in a rebuilt one, so the recorded angles stay close to uniform.
        """
        cfg = self.cfg
        rng = np.random.default_rng([self.seed, group_index])
        lo, hi = cfg.rot_deg
        n_bins = max(1, int(np.ceil((hi - lo) / 30.0 - 1e-9)))
        width = (hi - lo) / n_bins
        b_lo = lo + width * int(rng.integers(n_bins))
        pending = list(rng.uniform(b_lo, b_lo + width, size=cfg.pairs_per_group))
        record = self.objects[int(rng.integers(len(self.objects)))]
        pairs: list[dict] = []
        for attempt in range(30):
            if attempt and attempt % 6 == 0:  # this object keeps failing: take another
                record = self.objects[int(rng.integers(len(self.objects)))]
            if attempt >= 12:  # give up the exact angles still missing
                pending = list(rng.uniform(lo, hi, size=len(pending)))
            a, b = self.scenes
            a.build(record, rng, self.distractors)
            if not _on_table(a):
                continue
            R_a = a.object_pose(a.target)[:3, :3]
            if rng.random() < same_face_probability(float(np.median(pending))):
                yaw = axis_angle_to_matrix([0, 0, 1], rng.uniform(0, 2 * np.pi))
                b.build(record, rng, self.distractors, target_rotation=yaw @ R_a)
            else:
                b.build(record, rng, self.distractors)
            if not _on_table(b):
                continue
            half = (len(pending) + 1) // 2
            failed: list[float] = []
            for (ref_scene, qry_scene), angles in (((a, b), pending[:half]),
                                                   ((b, a), pending[half:])):
                made, missed = self._pairs_between(ref_scene, qry_scene, record, rng, angles)
                pairs += made
                failed += missed
            pending = failed
            if not pending:
                return pairs
        raise RuntimeError(f"group {group_index}: could not produce {cfg.pairs_per_group} pairs")

    def _pairs_between(self, ref_scene: TabletopScene, qry_scene: TabletopScene,
                       record: ObjectRecord, rng: np.random.Generator, angles: list[float]
                       ) -> tuple[list[dict], list[float]]:
        """One pair per angle (reference in ``ref_scene``, query in ``qry_scene``); returns the
        pairs and the angles that could not be realised."""
        cfg = self.cfg
        made: list[dict] = []
        missed: list[float] = []
        if not angles:
            return made, missed
        c_ref, c_qry = _target_center(ref_scene), _target_center(qry_scene)
        T_world_obj_q = qry_scene.object_pose(qry_scene.target)
        for angle in angles:
            pair = None
            for _ref_try in range(3):
                ref = _crop(ref_scene, reference_camera(c_ref, rng, cfg), rng, cfg,
                            cfg.ref_occlusion_rate, cfg.ref_min_visib_fract, self.noise,
                            self.distractors)
                if ref is None:
                    continue
                for _try in range(2):
                    cam = query_camera(ref.T_cam_obj[:3, :3], T_world_obj_q, c_qry, angle, rng,
                                       cfg)
                    if cam is None:
                        break
                    qry = _crop(qry_scene, cam, rng, cfg, cfg.occlusion_rate,
                                cfg.min_visib_fract, self.noise, self.distractors)
                    if qry is not None:
                        pair = _pair(ref, qry, record)
                        break
                if pair is not None:
                    break
            if pair is None:
                missed.append(angle)
            else:
                made.append(pair)
        return made, missed


# -- worker processes --------------------------------------------------------------------------
_WORKER: GroupGenerator | None = None


def _init_worker(objects, distractors, cfg, seed) -> None:
    global _WORKER
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _WORKER = GroupGenerator(objects, distractors, cfg, seed)


def _run_group(group_index: int) -> tuple[int, list[dict]]:
    return group_index, _WORKER.group(group_index)


def generate_pairs(objects: list[ObjectRecord], distractors: list[ObjectRecord],
                   cfg: PairConfig, seed: int, num_pairs: int, start_pair: int = 0,
                   workers: int = 1) -> Iterator[dict]:
    """Yield pairs ``start_pair .. num_pairs - 1`` in order (``start_pair`` must be a multiple
    of ``cfg.pairs_per_group``); ``workers`` > 1 uses that many processes. Same output for any
    number of workers."""
    per = cfg.pairs_per_group
    if start_pair % per:
        raise InputError(f"start_pair: must be a multiple of {per}, got {start_pair}")
    groups = range(start_pair // per, (num_pairs + per - 1) // per)
    emitted = start_pair

    def emit(pairs: list[dict]):
        nonlocal emitted
        for p in pairs:
            if emitted < num_pairs:
                emitted += 1
                yield p

    if workers <= 1:
        gen = GroupGenerator(objects, distractors, cfg, seed)
        try:
            for g in groups:
                yield from emit(gen.group(g))
        finally:
            gen.close()
        return
    import multiprocessing as mp

    ctx = mp.get_context("fork") if hasattr(os, "fork") else mp.get_context("spawn")
    with ctx.Pool(workers, initializer=_init_worker,
                  initargs=(objects, distractors, cfg, seed)) as pool:
        for _, pairs in pool.imap(_run_group, groups, chunksize=1):
            yield from emit(pairs)
