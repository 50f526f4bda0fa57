"""Study: does a TSDF surface fused from the references tell the hypotheses apart?

Offline, not shipped. The ceiling study (``study_selector_ceiling.py``) found that the object's TRUE mesh, ray-cast at
each hypothesis into the query camera, separates the selector's misses by the query's depth,
and that neither the references' fused points nor a carved hull could stand in for it. This
study tries the stand-in that lead named: the references' depth integrated into a truncated
signed distance volume in the object frame (Open3D's ``UniformTSDFVolume``, a cube 1.6 d wide
about the references' points, each reference's masked depth at its known ``T_cam_obj``; the
scalable volume returned empty meshes for these masked views) and meshed by marching cubes.
The mesh then scores the distinct hypotheses with the ceiling study's ``depth_explained``
(share of masked query pixels within ``tol`` of the diameter, times one minus the share of
rendered pixels the query saw past). Rows, ADD(-S) right at 0.1 d:

- ``tsdf``: the best by that score alone;
- ``tsdf x shipped``: the shipped ``fused+color`` score times it (one more factor);
- ``tsdf+ICP`` and ``tsdf+ICP x shipped``: every distinct hypothesis first refined by
  point-to-plane ICP of the query's points onto the mesh's vertices (5 %, 2 %, 1 % of d).

No pose ground truth is used to choose; the oracle row is the pool's ceiling. As in the ceiling
study, the voxel size and the depth tolerance are scaled by the case's true diameter (a shipped
selector would have to take it from the references' extent)::

    python benchmarks/study_tsdf_model.py bench_out/dev7/cases/<hash> --refs 8
"""

from __future__ import annotations

import sys

import numpy as np
import open3d as o3d
from _study import case_paths, distinct_pool, error_d, print_recall_rows, study_parser
from study_selector_ceiling import depth_explained, refine_onto
from tqdm import tqdm

from coordar.bench.cases import BenchCase
from coordar.estimator import PoseEstimator
from coordar.geometry.camera import backproject
from coordar.geometry.transforms import invert, transform_points
from coordar.metrics.render import MeshDepthRenderer
from coordar.types import RGBDView


def tsdf_mesh(references: list[RGBDView], diameter_m: float, voxels_per_diameter: int,
              trunc_voxels: float) -> tuple[np.ndarray, np.ndarray]:
    """Object-frame mesh (vertices (N, 3) m, triangles (M, 3)) of the references' masked depth
    fused in a TSDF volume of voxel ``diameter / voxels_per_diameter``."""
    voxel = diameter_m / voxels_per_diameter
    centre = np.mean([transform_points(invert(ref.T_cam_obj),
                                       backproject(ref.depth, ref.K, ref.mask)[0]).mean(0)
                      for ref in references], axis=0)
    length = 1.6 * diameter_m
    volume = o3d.pipelines.integration.UniformTSDFVolume(
        length=length, resolution=int(round(1.6 * voxels_per_diameter)),
        sdf_trunc=trunc_voxels * voxel,
        color_type=o3d.pipelines.integration.TSDFVolumeColorType.NoColor,
        origin=(centre - length / 2).reshape(3, 1))
    for ref in references:
        H, W = ref.shape
        depth = np.where(ref.mask, ref.depth, 0).astype(np.float32)
        # Depth only: the volume keeps no colour, so the colour image is a placeholder.
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(np.zeros((H, W), np.uint8)), o3d.geometry.Image(depth),
            depth_scale=1.0, depth_trunc=10.0)
        K = ref.K
        intrinsic = o3d.camera.PinholeCameraIntrinsic(W, H, K[0, 0], K[1, 1], K[0, 2], K[1, 2])
        volume.integrate(rgbd, intrinsic, ref.T_cam_obj)  # extrinsic: object (world) -> camera
    mesh = volume.extract_triangle_mesh()
    return np.asarray(mesh.vertices), np.asarray(mesh.triangles)


def main() -> int:
    parser = study_parser(__doc__)
    parser.add_argument("--tol", type=float, default=0.05, help="depth tolerance, x diameter")
    parser.add_argument("--voxels", type=int, default=100, help="TSDF voxels per diameter")
    parser.add_argument("--trunc", type=float, default=4.0, help="truncation, in voxels")
    parser.add_argument("--verbose", action="store_true",
                        help="print the cases where the TSDF choice and the shipped one differ")
    args = parser.parse_args()
    est = PoseEstimator.from_pretrained(args.checkpoint)
    names = ("shipped fused+color", "oracle", "tsdf", "tsdf x shipped", "tsdf+ICP",
             "tsdf+ICP x shipped")
    rows: dict[str, list[bool]] = {name: [] for name in names}
    truth_above: list[bool] = []
    for p in tqdm(case_paths(args), desc="cases"):
        case = BenchCase.load(p)
        query, refs = case.query, list(case.references[:args.refs])

        def right(T: np.ndarray) -> bool:
            return error_d(case, T) < 0.1

        pool = distinct_pool(est, case, args.refs)
        if pool is None:
            for name in names:
                rows[name].append(False)
            continue
        poses, shipped, d = pool  # poses[0]: the shipped choice
        ok = [right(T) for T in poses]
        vertices, triangles = tsdf_mesh(refs, case.diameter_m, args.voxels, args.trunc)
        renderer = MeshDepthRenderer(vertices, triangles)
        tol = args.tol * case.diameter_m
        scores = np.array([depth_explained(renderer, T, query, tol) for T in poses])
        refined = refine_onto(vertices, poses, query, d)
        refined_scores = np.array([depth_explained(renderer, T, query, tol) for T in refined])
        pick = int(np.argmax(scores))
        rows["shipped fused+color"].append(ok[0])
        rows["oracle"].append(any(ok))
        rows["tsdf"].append(ok[pick])
        rows["tsdf x shipped"].append(ok[int(np.argmax(scores * shipped))])
        rows["tsdf+ICP"].append(right(refined[int(np.argmax(refined_scores))]))
        rows["tsdf+ICP x shipped"].append(right(refined[int(np.argmax(refined_scores * shipped))]))
        if args.verbose and ok[pick] != ok[0]:
            truth = depth_explained(renderer, case.T_cam_obj_gt, query, tol)
            tqdm.write(f"{p}: shipped {'right' if ok[0] else 'wrong'}; TSDF score of the truth "
                       f"{truth:.3f}, of the shipped pick {scores[0]:.3f}, of its own pick "
                       f"{scores[pick]:.3f} (error {error_d(case, poses[pick]):.2f} d)")
        if any(ok) and not ok[0]:
            truth_above.append(depth_explained(renderer, case.T_cam_obj_gt, query, tol) > scores[0])
    print_recall_rows(rows, f"{len(rows['oracle'])} cases, {args.refs} refs, "
                            f"{args.voxels} voxels/d, trunc {args.trunc}")
    print(f"shipped misses with a right pose on offer: {len(truth_above)}; the true pose scores "
          f"above the chosen one on the TSDF mesh in {sum(truth_above)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
