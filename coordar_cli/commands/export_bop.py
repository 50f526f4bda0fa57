"""``coordar export-bop``: render cluttered tabletop scenes as a BOP-format dataset.

Example::

    coordar export-bop --objects test --scenes 3 --images 5 --seed 0 --out data/sim_bop
    coordar bench --bop data/sim_bop --methods o3d,gt-roc --out runs/bench_bop

Each scene (``SPLIT/000001``, ...) is a settled tabletop scene of one target object with 2-6
distractors (sim_scenes.scene), seen by ``--images`` cameras on a ring around the target
(sim_scenes.scene_frames): full ``--width`` x ``--height`` frames, depth with the sensor noise
model unless ``--noise off``, an occluder in front of the target in a share
``--occlusion-rate`` of the frames. Every object of a frame is annotated (target and
distractors): pose, full and visible masks, gt info. Targets cycle over the library in an
order drawn from the seed, like ``coordar bench``'s; scene ``s`` depends on the seed and ``s``
alone.

Models: ``models/obj_{id:06d}.ply`` with ``id = library index + 1``, in millimetres, in the
library's mesh frame shifted to the centre of its bounding box (the BOP convention; the poses
are written for that frame), with ``symmetries_discrete`` for the objects flagged symmetric
(the box symmetries their meshes have, coordar.bop.models_info). ``dataset_info.json`` maps
ids to library names and records the options.
"""

from __future__ import annotations

import argparse
import sys

from coordar_cli.commands._shared import fraction, load_library, on_off, positive_int


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--objects", required=True,
                        help="'test' (held-out pybullet_data objects), 'train', or a folder of "
                             "OBJ/STL/URDF meshes")
    parser.add_argument("--mm", action="store_true", help="external meshes are in millimetres")
    parser.add_argument("--scenes", type=positive_int, required=True, help="number of scenes")
    parser.add_argument("--images", type=positive_int, default=5, help="images per scene")
    parser.add_argument("--seed", type=int, default=0, help="dataset seed")
    parser.add_argument("--out", required=True, help="dataset folder (created)")
    parser.add_argument("--split", default="test", help="split folder (default test)")
    parser.add_argument("--noise", type=on_off, default=True,
                        help="depth-sensor noise model (on|off, default on)")
    parser.add_argument("--occlusion-rate", type=fraction, default=0.3,
                        help="share of frames with an occluder in front of the target")
    parser.add_argument("--width", type=positive_int, default=640, help="image width (px)")
    parser.add_argument("--height", type=positive_int, default=480, help="image height (px)")
    parser.add_argument("--fov", type=float, default=45.0, help="vertical field of view (deg)")
    parser.add_argument("--depth-scale", type=float, default=0.1,
                        help="millimetres per depth-PNG step (default 0.1: up to 6.5 m)")
    parser.add_argument("--ascii-ply", action="store_true",
                        help="ascii PLY models (default binary little-endian)")


def run(args: argparse.Namespace) -> int:
    import os
    import time

    import numpy as np
    from tqdm import tqdm

    from coordar.bop.writer import BopInstance, BopWriter
    from coordar.geometry.transforms import make_transform
    from sim_scenes.objects import library, load_object_mesh, model_vertices
    from sim_scenes.scene import SceneConfig, TabletopScene
    from sim_scenes.scene_frames import FrameConfig, render_frames

    if os.path.exists(os.path.join(args.out, args.split)):
        print(f"error: {os.path.join(args.out, args.split)} exists; choose another --out or "
              "--split", file=sys.stderr)
        return 2
    lib = load_library(args.objects, millimetres=args.mm)
    if lib is None:
        return 2
    config = FrameConfig(width=args.width, height=args.height, fov_y_deg=args.fov,
                         occlusion_rate=args.occlusion_rate, noise=args.noise)
    objects = lib.objects
    pool = objects if len(objects) >= 5 else objects + library("test").objects[:100]
    order = np.random.default_rng([args.seed, 1]).permutation(len(objects))
    options = {"objects": lib.source, "millimetres": args.mm, "scenes": args.scenes,
               "images": args.images, "seed": args.seed, "split": args.split,
               "noise": args.noise, "occlusion_rate": args.occlusion_rate,
               "image_size": [args.width, args.height], "fov_y_deg": args.fov,
               "depth_scale": args.depth_scale}
    names: dict[str, dict] = {}
    info = {"generator": "coordar export-bop", "options": options, "objects": names,
            "model_frame": "the library mesh frame shifted to the centre of its bounding box",
            "annotated": "every object of a scene (target and distractors); occluders are not"}
    offsets: dict[int, np.ndarray] = {}  # obj_id -> T_obj_model

    def model_of(writer, record) -> int:
        from coordar.bop.models_info import find_discrete_symmetries

        obj_id = record.object_id + 1
        if obj_id not in offsets:
            verts = model_vertices(record)
            faces = load_object_mesh(record.mesh_path).faces
            centre = (verts.min(axis=0) + verts.max(axis=0)) / 2
            offsets[obj_id] = make_transform(np.eye(3), centre)
            verts = verts - centre
            syms = find_discrete_symmetries(verts, faces) if record.symmetric else []
            writer.add_model(obj_id, verts, faces, syms)
            names[str(obj_id)] = {"name": record.name, "symmetric": bool(record.symmetric),
                                  "symmetries_found": len(syms)}
        return obj_id

    t0 = time.perf_counter()
    render_s = 0.0
    scene = TabletopScene(SceneConfig())
    writer = BopWriter(args.out, split=args.split, depth_scale=args.depth_scale, info=info,
                       binary_ply=not args.ascii_ply)
    n_images = 0
    try:
        for s in tqdm(range(args.scenes), unit="scene", desc="export-bop"):
            record = objects[int(order[s % len(objects)])]
            rng = np.random.default_rng([args.seed, 1000 + s])
            distractors = [r for r in pool if r.mesh_path != record.mesh_path]
            for _attempt in range(8):
                scene.build(record, rng, distractors)
                centre = scene.target_center()
                if centre[2] > 0.0 and np.abs(centre[:2]).max() < 0.4:
                    break  # else it fell off the table: build another scene
            t1 = time.perf_counter()
            frames = render_frames(scene, args.images, config, rng, pool)
            render_s += time.perf_counter() - t1
            for im_id, frame in enumerate(frames):
                instances = []
                for o in frame.objects:
                    obj_id = model_of(writer, o.record)
                    instances.append(BopInstance(obj_id, o.T_cam_obj @ offsets[obj_id], o.mask,
                                                 o.mask_visib, o.px_count_all, o.bbox_obj))
                writer.add_image(s + 1, im_id, frame.rgb, frame.depth, frame.K, instances,
                                 T_world_cam=frame.T_world_cam)
                n_images += 1
    finally:
        scene.close()
        writer.close()
    wall = time.perf_counter() - t0
    print(f"wrote {n_images} images of {args.scenes} scenes and {len(offsets)} models to "
          f"{args.out} in {wall:.1f} s ({wall / max(n_images, 1):.2f} s an image, of which "
          f"{render_s / max(n_images, 1):.2f} s rendering and annotating)")
    return 0
