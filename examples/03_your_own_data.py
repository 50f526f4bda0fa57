"""Example 3: bring your own RGB-D data: file format, units, intrinsics, masks.

    python examples/03_your_own_data.py --data my_capture/     # your files, layout below
    python examples/03_your_own_data.py                        # writes a simulated my_capture/

What the estimator needs, per view (a reference and a query):

    rgb     HxWx3 uint8, RGB order (OpenCV's imread gives BGR: convert it)
    depth   HxW float32 z-depth in METRES, 0 where the sensor has no measurement. Most RGB-D
            cameras save 16-bit PNGs in millimetres: multiply by the depth scale (0.001).
            Depth registered to the colour image (same pixels, same K).
    mask    HxW bool, the object's visible pixels (from any segmenter: SAM, a colour key, ...)
    K       3x3 pinhole intrinsics in pixels of that image, OpenCV convention:
            [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]; undistort the images first
    pose    for each reference only: T_cam_obj, the 4x4 object pose in that camera, in metres.
            It defines the object frame the estimate is returned in (for example, the first
            reference's camera frame: T_cam_obj = identity).

The folder layout this script reads (``--data``)::

    intrinsics.json          {"fx": ..., "fy": ..., "cx": ..., "cy": ..., "depth_scale": 0.001}
    ref_rgb.png  ref_depth.png  ref_mask.png  ref_pose.json   ({"T_cam_obj": [[...], ...]})
    query_rgb.png  query_depth.png  query_mask.png

Depth PNGs are 16-bit (``depth_scale`` metres per unit); masks are 8-bit, object > 127.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import cv2
import numpy as np


def write_simulated_capture(folder: str, quick: bool) -> None:
    """Write the layout above from a simulated camera, just as a real one would store it."""
    from sim_scenes import build_scene, camera_intrinsics, library, orbit_pose

    lib = library("test")
    record = next(r for r in lib.objects if r.name == "teddy")
    scene = build_scene(record, seed=2, distractors=lib.objects)
    try:
        width, height = (320, 240) if quick else (640, 480)
        K = camera_intrinsics(width, height, fov_y_deg=45.0)
        centre = scene.target_center()
        views = {"ref": scene.view(orbit_pose(centre, 0.35, 1.0, 0.8), K, width, height),
                 "query": scene.view(orbit_pose(centre, 0.40, 1.4, 0.6), K, width, height)}
    finally:
        scene.close()
    os.makedirs(folder, exist_ok=True)
    for name, v in views.items():
        cv2.imwrite(os.path.join(folder, f"{name}_rgb.png"), cv2.cvtColor(v.rgb, cv2.COLOR_RGB2BGR))
        depth_mm = np.round(v.depth * 1000.0).astype(np.uint16)        # metres -> 16-bit mm
        cv2.imwrite(os.path.join(folder, f"{name}_depth.png"), depth_mm)
        cv2.imwrite(os.path.join(folder, f"{name}_mask.png"), v.mask.astype(np.uint8) * 255)
    with open(os.path.join(folder, "ref_pose.json"), "w") as f:
        json.dump({"T_cam_obj": views["ref"].T_cam_obj.tolist()}, f)
    with open(os.path.join(folder, "query_truth.json"), "w") as f:   # only for the check below
        json.dump({"T_cam_obj": views["query"].T_cam_obj.tolist()}, f)
    with open(os.path.join(folder, "intrinsics.json"), "w") as f:
        json.dump({"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2],
                   "depth_scale": 0.001}, f)


def load_view(folder: str, name: str, K: np.ndarray, depth_scale: float, pose=None):
    """Read one view of the layout into a coordar.RGBDView."""
    from coordar import RGBDView

    bgr = cv2.imread(os.path.join(folder, f"{name}_rgb.png"), cv2.IMREAD_COLOR)
    raw = cv2.imread(os.path.join(folder, f"{name}_depth.png"), cv2.IMREAD_UNCHANGED)  # uint16
    mask = cv2.imread(os.path.join(folder, f"{name}_mask.png"), cv2.IMREAD_GRAYSCALE) > 127
    if bgr is None or raw is None:
        raise FileNotFoundError(f"{folder}: missing {name}_rgb.png or {name}_depth.png")
    return RGBDView(rgb=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
                    depth=raw.astype(np.float32) * depth_scale,     # -> metres
                    mask=mask, K=K, T_cam_obj=pose)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=None, help="folder in the layout above")
    parser.add_argument("--checkpoint", default=None, help="default: the shipped checkpoint")
    parser.add_argument("--out", default="out/examples/03", help="where files are written")
    parser.add_argument("--quick", action="store_true", help="small images (a smoke test)")
    args = parser.parse_args(argv)

    from coordar import InputError, RGBDView
    from coordar.estimator import PoseEstimator

    folder = args.data
    if folder is None:
        folder = os.path.join(args.out, "my_capture")
        write_simulated_capture(folder, args.quick)
        print(f"no --data given: wrote a simulated capture to {folder}")

    # intrinsics: K from fx, fy, cx, cy of the image the depth is registered to
    with open(os.path.join(folder, "intrinsics.json")) as f:
        cam = json.load(f)
    K = np.array([[cam["fx"], 0.0, cam["cx"]], [0.0, cam["fy"], cam["cy"]], [0.0, 0.0, 1.0]])
    with open(os.path.join(folder, "ref_pose.json")) as f:
        T_cam_obj_ref = np.array(json.load(f)["T_cam_obj"], dtype=np.float64)

    # The most common mistake: depth left in millimetres. RGBDView refuses it and says so.
    raw = cv2.imread(os.path.join(folder, "ref_depth.png"), cv2.IMREAD_UNCHANGED)
    try:
        RGBDView(rgb=np.zeros(raw.shape + (3,), np.uint8), depth=raw.astype(np.float32),
                 mask=raw > 0, K=K)
    except InputError as exc:
        print(f"millimetre depth is refused: {exc}")

    reference = load_view(folder, "ref", K, cam["depth_scale"], pose=T_cam_obj_ref)
    query = load_view(folder, "query", K, cam["depth_scale"])
    print(f"reference: {reference.shape[1]}x{reference.shape[0]}, {int(reference.mask.sum())} "
          f"object pixels, median depth {np.median(reference.depth[reference.mask]):.3f} m")

    # Save and load: the .npz format that `coordar estimate --query q.npz --refs r.npz` reads.
    os.makedirs(args.out, exist_ok=True)
    ref_npz, query_npz = os.path.join(args.out, "ref.npz"), os.path.join(args.out, "query.npz")
    reference.save(ref_npz)
    query.save(query_npz)
    again = RGBDView.load(ref_npz)
    assert np.array_equal(again.depth, reference.depth) and np.allclose(again.K, reference.K)
    print(f"saved {ref_npz} and {query_npz}; try: coordar estimate --query {query_npz} "
          f"--refs {ref_npz}")

    estimator = PoseEstimator.from_pretrained(args.checkpoint)
    result = estimator.estimate(query, [reference])
    print("T_cam_obj of the query (metres):")
    print(np.array2string(result.T_cam_obj, precision=4, suppress_small=True))
    truth = os.path.join(folder, "query_truth.json")
    if os.path.exists(truth):                       # only the simulated capture has one
        from coordar.geometry.transforms import rotation_angle, translation_distance
        with open(truth) as f:
            T_gt = np.array(json.load(f)["T_cam_obj"])
        rot_deg = np.rad2deg(rotation_angle(result.T_cam_obj, T_gt))
        trans_mm = 1e3 * translation_distance(result.T_cam_obj, T_gt)
        print(f"error against the simulator's truth: {rot_deg:.1f} deg, {trans_mm:.1f} mm")
    with open(os.path.join(args.out, "pose.json"), "w") as f:
        json.dump({"T_cam_obj": result.T_cam_obj.tolist(), "confidence": result.confidence}, f,
                  indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
