"""One benchmark case: a query view with its ground truth, K posed references, and the object
data the metrics need (never given to an estimator).

A :class:`BenchCase` is plain data, so this package does not depend on how cases are made
(``coordar bench`` renders them with sim_scenes; tests build them from analytic meshes). Cases
are saved as one ``.npz`` each (:meth:`BenchCase.save` / :meth:`BenchCase.load`), which is what
makes the command's rendering cache and ``--resume`` cheap.

Conventions: metres, OpenCV cameras, ``T_cam_obj`` maps object-frame points into the camera.
``rot_deg`` is the geodesic angle between the query's and the *single* reference's object
rotation, ``angle(R_ref_obj^T R_query_obj)`` in degrees, the quantity of the rotation bins.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

import numpy as np

from coordar.errors import InputError
from coordar.geometry.transforms import rotation_angle, viewpoint_angles
from coordar.types import RGBDView
from coordar.validation import check_transform


@dataclass(frozen=True)
class BenchCase:
    """A query and its references, with the ground truth used only for scoring.

    Attributes:
        case_id: index of the case in its benchmark (stable for a seed).
        object_name: the object's library name.
        diameter_m: object diameter in metres.
        symmetric: the object counts as symmetric for ADD(-S).
        model_points: (N, 3) object-frame surface points in metres (ADD, ADD-S, MSSD, MSPD).
        mesh_vertices: (V, 3) object-frame mesh vertices in metres (VSD rendering).
        mesh_triangles: (F, 3) int vertex indices.
        query: the query view; its ``T_cam_obj`` is None (estimators must not see the answer).
        T_cam_obj_gt: 4x4 ground-truth object pose in the query camera.
        references: K posed reference views (``T_cam_obj`` set).
        single_ref_index: which reference the single-reference evaluation uses.
        visib_fract: visible / unoccluded silhouette pixels of the query object, in [0, 1].
        occluded: whether an occluder was placed in front of the query object.
        meta: free-form JSON-serialisable facts about how the case was made.
    """

    case_id: int
    object_name: str
    diameter_m: float
    symmetric: bool
    model_points: np.ndarray
    mesh_vertices: np.ndarray
    mesh_triangles: np.ndarray
    query: RGBDView
    T_cam_obj_gt: np.ndarray
    references: tuple[RGBDView, ...]
    single_ref_index: int = 0
    visib_fract: float = 1.0
    occluded: bool = False
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.query, RGBDView):
            raise InputError(f"query: expected an RGBDView, got {type(self.query).__name__}")
        if self.query.T_cam_obj is not None:
            raise InputError("query.T_cam_obj: must be None; pass the answer as T_cam_obj_gt")
        object.__setattr__(self, "T_cam_obj_gt", check_transform(self.T_cam_obj_gt,
                                                                 "T_cam_obj_gt"))
        refs = tuple(self.references)
        if not refs:
            raise InputError("references: need at least one reference view")
        for i, r in enumerate(refs):
            if not isinstance(r, RGBDView) or r.T_cam_obj is None:
                raise InputError(f"references[{i}]: expected a posed RGBDView (T_cam_obj set)")
        object.__setattr__(self, "references", refs)
        if not 0 <= int(self.single_ref_index) < len(refs):
            raise InputError(f"single_ref_index: {self.single_ref_index} not in [0, {len(refs)})")
        if not (np.isfinite(self.diameter_m) and self.diameter_m > 0):
            raise InputError(f"diameter_m: must be positive, got {self.diameter_m}")
        for name in ("model_points", "mesh_vertices"):
            pts = np.asarray(getattr(self, name), dtype=np.float64)
            if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 3:
                raise InputError(f"{name}: expected (N >= 3, 3) metres, got {pts.shape}")
            object.__setattr__(self, name, pts)
        tri = np.asarray(self.mesh_triangles)
        if tri.ndim != 2 or tri.shape[1] != 3 or not np.issubdtype(tri.dtype, np.integer):
            raise InputError(f"mesh_triangles: expected (F, 3) integers, got {tri.shape} "
                             f"{tri.dtype}")
        object.__setattr__(self, "mesh_triangles", tri.astype(np.int64))
        if not 0.0 <= float(self.visib_fract) <= 1.0:
            raise InputError(f"visib_fract: must lie in [0, 1], got {self.visib_fract}")

    # -- derived -------------------------------------------------------------------------
    @property
    def k(self) -> int:
        """Number of references."""
        return len(self.references)

    @property
    def single_reference(self) -> RGBDView:
        return self.references[self.single_ref_index]

    @property
    def rot_deg(self) -> float:
        """Relative rotation (degrees) between the query and the single reference."""
        return self.ref_rot_deg[self.single_ref_index]

    @property
    def view_deg(self) -> float:
        """How far the query camera moved round the object from the single reference's
        (degrees, :func:`~coordar.geometry.transforms.viewpoint_angles`): a roll about the
        viewing direction turns the pose but shows the reference's own surface."""
        return float(np.degrees(viewpoint_angles(self.single_reference.T_cam_obj,
                                                 self.T_cam_obj_gt)))

    @property
    def ref_rot_deg(self) -> tuple[float, ...]:
        """Relative rotation (degrees) between the query and each reference."""
        return tuple(float(np.degrees(rotation_angle(r.T_cam_obj, self.T_cam_obj_gt)))
                     for r in self.references)

    # -- storage -------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> None:
        """Write one compressed ``.npz`` (atomically: a crash never leaves a torn file)."""
        path = os.fspath(path)
        refs = self.references
        arrays = {
            "q_rgb": self.query.rgb, "q_depth": self.query.depth, "q_mask": self.query.mask,
            "q_K": self.query.K, "T_cam_obj_gt": self.T_cam_obj_gt,
            "r_rgb": np.stack([r.rgb for r in refs]), "r_depth": np.stack([r.depth for r in refs]),
            "r_mask": np.stack([r.mask for r in refs]), "r_K": np.stack([r.K for r in refs]),
            "r_T_cam_obj": np.stack([r.T_cam_obj for r in refs]),
            "model_points": self.model_points, "mesh_vertices": self.mesh_vertices,
            "mesh_triangles": self.mesh_triangles,
            "info": np.array(json.dumps({
                "case_id": int(self.case_id), "object_name": self.object_name,
                "diameter_m": float(self.diameter_m), "symmetric": bool(self.symmetric),
                "single_ref_index": int(self.single_ref_index),
                "visib_fract": float(self.visib_fract), "occluded": bool(self.occluded),
                "meta": self.meta})),
        }
        if self.query.T_world_cam is not None:
            arrays["q_T_world_cam"] = self.query.T_world_cam
        tmp = f"{path}.tmp{os.getpid()}.npz"
        np.savez_compressed(tmp, **arrays)
        os.replace(tmp, path)

    @staticmethod
    def load(path: str | os.PathLike) -> "BenchCase":
        """Read a case written by :meth:`save`."""
        if not os.path.isfile(path):
            raise InputError(f"path: no such case file {path}")
        with np.load(path, allow_pickle=False) as d:
            info = json.loads(str(d["info"]))
            query = RGBDView(d["q_rgb"], d["q_depth"], d["q_mask"], d["q_K"],
                             T_world_cam=d["q_T_world_cam"] if "q_T_world_cam" in d.files
                             else None)
            refs = tuple(RGBDView(d["r_rgb"][i], d["r_depth"][i], d["r_mask"][i], d["r_K"][i],
                                  T_cam_obj=d["r_T_cam_obj"][i])
                         for i in range(len(d["r_rgb"])))
            return BenchCase(
                case_id=info["case_id"], object_name=info["object_name"],
                diameter_m=info["diameter_m"], symmetric=info["symmetric"],
                model_points=d["model_points"], mesh_vertices=d["mesh_vertices"],
                mesh_triangles=d["mesh_triangles"], query=query,
                T_cam_obj_gt=d["T_cam_obj_gt"], references=refs,
                single_ref_index=info["single_ref_index"], visib_fract=info["visib_fract"],
                occluded=info["occluded"], meta=info.get("meta", {}))
