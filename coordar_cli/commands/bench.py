"""``coordar bench``: CoordAR, its ceilings and the classical baseline side by side on the same
rendered cases (the protocol: docs/architecture.md, "Evaluation").

Example::

    coordar bench --objects test --pairs 100 --refs 1 --seed 0 --methods o3d,gt-roc --out runs/b
    coordar bench --bop data/lm --split test --refs 1 --methods default,o3d --out runs/lm
    coordar bench --objects test --pairs 100 --refs 8 --seed 0 --steps 1,4,16 \\
        --methods coordar,fast,o3d,tokenizer-oracle,gt-roc --checkpoint runs/est/model \\
        --ablation coordar-rgb=runs/est_rgb/model --out runs/bench8

How a case is made (everything from ``numpy.random.default_rng([seed, case_id])``, so case
``i`` depends on the seed and the case-shaping options alone, not on ``--pairs``):

1. the object: the held-out objects in a seeded order, cycled;
2. ``--refs`` K reference views at the registration station (sim_scenes.station: the object
   alone, cameras spread over the upper hemisphere), with depth noise when ``--noise on``; all
   with the object in one resting pose, or split over ``--resting-poses`` resting poses;
3. the single reference: one of the K drawn by the case's generator, and a target relative
   rotation drawn uniformly inside a rotation bin, bins 0-30, 30-60, 60-90, 90-180 degrees taken
   in turn (so every bin gets a quarter of the cases);
4. the query: a cluttered tabletop scene (2-6 distractors) of the same object, resting on the
   station's face with a probability that falls with the angle (small rotations stay reachable
   from above the table); a camera whose object rotation is exactly the target angle away from
   the single reference (sim_scenes.pairs.query_camera; elevation 15-80 deg, the object's
   diameter spanning 12-25 % of the image height); an occluder in front of the object with
   probability ``--occlusion-rate``; the full ``--width`` x ``--height`` frame, depth noise on by
   default; rejected and redrawn below ``--min-visib`` visible fraction.

With ``--bop DIR`` the cases come from a BOP-format dataset instead (the format of LINEMOD,
YCB-V and the other BOP datasets, or one written by ``coordar export-bop``): each object's first
annotated instance of the split is its reference (``--refs K``: K instances spread over its
sequence), every other instance a query (the protocol in full: coordar.bench.bop_cases);
``--min-visib``, ``--pairs`` and the ``--visib-masks``/``--full-masks`` choice apply. Beside the usual outputs, ``OUT/bop19/`` holds
one BOP19 results CSV per results row, named ``METHOD_DATASET-SPLIT.csv`` for the BOP toolkit.

Rendered cases are cached as ``.npz`` under ``OUT/cases/<hash of the case options>/``; per-case
results are appended to ``OUT/cases.jsonl`` as they come (``--resume`` continues from it).
Outputs: ``OUT/results.json``, ``OUT/results.md``, ``OUT/recall_vs_threshold.png``,
``OUT/accuracy_by_rotation.png``, ``OUT/speed_accuracy.png`` (ADD(-S) against ms per query, a
point per method: the presets beside Open3D), ``OUT/worst_cases.png``.
"""

from __future__ import annotations

import argparse

from coordar_cli.commands._shared import fraction, load_library, on_off, positive_int
import sys

#: the estimator's presets (coordar.estimator.PRESETS), each exactly what
#: ``PoseEstimator.from_pretrained(preset=NAME)`` does: ``default`` is ``estimate()`` with no
#: arguments, whatever it is
PRESET_METHODS = ("fast", "default", "thorough")
METHODS = ("coordar", *PRESET_METHODS, "o3d", "tokenizer-oracle", "gt-roc")
#: ``coordar`` is the network alone: its ROC map, RANSAC, nothing else (every K-reference
#: selector); the presets run their own selector (and the ground-truth ``oracle`` over the same
#: hypotheses, with K references)
DEFAULT_METHODS = ",".join(METHODS)


def _csv(text: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise argparse.ArgumentTypeError("expected a comma-separated list")
    return items


def _steps(text: str) -> list[int]:
    try:
        steps = [int(t) for t in _csv(text)]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected integers like 1,4,16, got {text!r}") from None
    if any(s < 1 for s in steps):
        raise argparse.ArgumentTypeError("steps must be >= 1")
    return sorted(set(steps))


def _ablation(text: str) -> tuple[str, str]:
    name, sep, path = text.partition("=")
    if not sep or not name.strip() or not path.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=CHECKPOINT, got {text!r}")
    return name.strip(), path.strip()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--objects", default=None,
                        help="'test' (held-out pybullet_data objects), 'procedural:test' (held-out "
                             "procedural objects) or a folder of OBJ/STL/URDF; 'train', "
                             "'train:uniform' (its meshes texture-less) or 'procedural:train' only "
                             "with --dev (or --bop instead)")
    parser.add_argument("--dev", action="store_true",
                        help="allow training objects (--objects train, train:uniform, "
                             "procedural:train): a development set for "
                             "choosing inference settings without looking at the test split "
                             "(its figures flatter the network, which trained on these "
                             "objects; never report them)")
    parser.add_argument("--mm", action="store_true", help="external meshes are in millimetres")
    parser.add_argument("--pairs", type=positive_int, default=None,
                        help="number of query cases (with --bop: at most this many, spread "
                             "evenly over the protocol's; default all)")
    parser.add_argument("--refs", type=positive_int, default=1,
                        help="references per case, K (K > 1 adds the K-reference rows with each "
                             "selector)")
    parser.add_argument("--resting-poses", type=positive_int, default=1,
                        help="the K references split over this many resting poses of the object "
                             "at the registration station, the object dropped anew for each, so "
                             "the face it rested on in one can be seen in another (default 1)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the cases and estimators")
    parser.add_argument("--methods", type=_csv, default=_csv(DEFAULT_METHODS),
                        help=f"comma-separated, from {', '.join(METHODS)} (default all)")
    parser.add_argument("--steps", type=_steps, default=[1],
                        help="generation steps of the coordar methods, e.g. 1,4,16")
    parser.add_argument("--checkpoint", default=None,
                        help="CoordAR checkpoint (default: the shipped coordar_small)")
    parser.add_argument("--ablation", type=_ablation, action="append", default=[],
                        metavar="NAME=CKPT",
                        help="also run the checkpoint CKPT as method NAME (repeatable), e.g. "
                             "coordar-rgb=runs/rgb/model")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--noise", type=on_off, default=True,
                        help="depth-sensor noise model on query and reference depth (on|off, "
                             "default on)")
    parser.add_argument("--occlusion-rate", type=fraction, default=0.3,
                        help="probability that a query gets an occluder in front of the object")
    parser.add_argument("--min-visib", type=fraction, default=0.3,
                        help="fewest visible fraction of the query object")
    parser.add_argument("--width", type=positive_int, default=640, help="image width (px)")
    parser.add_argument("--height", type=positive_int, default=480, help="image height (px)")
    parser.add_argument("--fov", type=float, default=45.0, help="vertical field of view (deg)")
    parser.add_argument("--device", default="cpu", help="torch device of the networks")
    parser.add_argument("--gallery", type=int, default=5,
                        help="worst cases per method in worst_cases.png (0 = none)")
    parser.add_argument("--resume", action="store_true",
                        help="keep OUT/cases.jsonl and run only what it lacks")
    bop = parser.add_argument_group(
        "BOP-format datasets", "cases read from a BOP dataset instead of rendered (protocol in "
        "coordar.bench.bop_cases: each object's first instance is its reference, K references "
        "spread over its instances, every other instance a query); --refs, --min-visib, --pairs "
        "and --methods apply, the rendering options do not")
    bop.add_argument("--bop", default=None, metavar="DIR",
                     help="a BOP-format dataset folder (models/, SPLIT/SCENE_ID/...)")
    bop.add_argument("--split", default="test", help="split folder (default test)")
    bop.add_argument("--bop-models", default="models",
                     help="model folder (default models; e.g. models_cad for T-LESS)")
    masks = bop.add_mutually_exclusive_group()
    masks.add_argument("--visib-masks", dest="full_masks", action="store_false", default=False,
                       help="views carry the visible masks, mask_visib/ (default)")
    masks.add_argument("--full-masks", dest="full_masks", action="store_true",
                       help="views carry the full silhouettes, mask/ (occluded parts included)")
    bop.add_argument("--bop-name", default=None,
                     help="dataset name in the BOP19 results file names (default: the folder's "
                          "name, e.g. lm)")


# -- cases (sim_scenes) -------------------------------------------------------------------------
#: rotation bins the target angles are drawn from, in turn
_ANGLE_BINS = ((0.0, 30.0), (30.0, 60.0), (60.0, 90.0), (90.0, 180.0))
#: the object's diameter spans this fraction of the query image height
_QUERY_FILL = (0.12, 0.25)


def case_options(args: argparse.Namespace, source: str) -> dict:
    """Everything that shapes the rendered cases (their cache key); not ``--pairs``."""
    options = {"objects": source, "millimetres": bool(args.mm), "refs": args.refs,
               "seed": args.seed, "noise": bool(args.noise),
               "occlusion_rate": args.occlusion_rate, "min_visib_fract": args.min_visib,
               "width": args.width, "height": args.height, "fov_y_deg": args.fov,
               "query_fill": list(_QUERY_FILL), "distractors": [2, 6], "elevation_deg": [15, 80],
               "version": 2}
    if args.resting_poses > 1:  # only then, so the one-pose cases keep their cache key
        options["resting_poses"] = args.resting_poses
    return options


class RenderError(RuntimeError):
    """A case that cannot be rendered (no admissible, visible query in any scene tried)."""


class CaseBuilder:
    """Renders :class:`~coordar.bench.BenchCase` s with sim_scenes (see the module docstring)."""

    def __init__(self, objects: list, pool: list, options: dict):
        import numpy as np

        from sim_scenes.scene import SceneConfig, TabletopScene

        self.objects, self.pool, self.opt = objects, pool, options
        self.order = np.random.default_rng([options["seed"], 1]).permutation(len(objects))
        self.bin_offset = int(np.random.default_rng([options["seed"], 2]).integers(4))
        self.scene = TabletopScene(SceneConfig(distractors=tuple(options["distractors"])))

    def close(self) -> None:
        self.scene.close()

    def build(self, case_id: int):
        import numpy as np

        from coordar.bench.cases import BenchCase
        from coordar.errors import InputError
        from coordar.geometry.camera import intrinsics_from_fov
        from coordar.geometry.transforms import axis_angle_to_matrix, transform_points
        from coordar.types import RGBDView
        from sim_scenes.noise import DepthNoise
        from sim_scenes.objects import load_model_points, load_object_mesh, model_vertices
        from sim_scenes.pairs import PairConfig, query_camera, same_face_probability
        from sim_scenes.render import silhouette_mask
        from sim_scenes.station import capture_references

        o = self.opt
        rng = np.random.default_rng([o["seed"], 1000 + case_id])
        record = self.objects[int(self.order[case_id % len(self.objects)])]
        W, H = o["width"], o["height"]
        K = intrinsics_from_fov(W, H, o["fov_y_deg"])
        noise = DepthNoise() if o["noise"] else None
        refs = capture_references(record, k=o["refs"], seed=int(rng.integers(1 << 31)),
                                  width=W, height=H, fov_y_deg=o["fov_y_deg"], noise=noise,
                                  resting_poses=o.get("resting_poses", 1))
        lo, hi = _ANGLE_BINS[(case_id + self.bin_offset) % len(_ANGLE_BINS)]
        angle = requested = float(rng.uniform(lo, hi))
        j0 = int(rng.integers(len(refs)))
        ref_order = [j0] + [int(j) for j in rng.permutation(len(refs)) if j != j0]
        R_world_obj_station = (refs[0].T_world_cam @ refs[0].T_cam_obj)[:3, :3]
        d = record.diameter_m
        cfg = PairConfig(distance_m=(d * K[1, 1] / (_QUERY_FILL[1] * H),
                                     d * K[1, 1] / (_QUERY_FILL[0] * H)),
                         elevation_deg=tuple(o["elevation_deg"]))
        mesh = load_object_mesh(record.mesh_path)
        verts = model_vertices(record)
        scene = self.scene
        # no twin of the target (the same mesh in another texture) among the distractors
        pool = [r for r in self.pool if r.mesh_path != record.mesh_path]
        for attempt in range(16):
            if attempt == 8:  # this angle keeps failing for this object: any angle will do
                angle = float(rng.uniform(0.0, 180.0))
            if rng.random() < same_face_probability(angle):
                yaw = axis_angle_to_matrix([0, 0, 1], rng.uniform(0, 2 * np.pi))
                scene.build(record, rng, pool, target_rotation=yaw @ R_world_obj_station)
            else:
                scene.build(record, rng, pool)
            center = scene.target_center()
            if not (center[2] > 0.0 and np.abs(center[:2]).max() < 0.4):
                continue  # fell off the table
            T_world_obj = scene.object_pose(scene.target)
            for j in ref_order:
                T_world_cam = query_camera(refs[j].T_cam_obj[:3, :3], T_world_obj, center,
                                           angle, rng, cfg)
                if T_world_cam is None:
                    continue
                occluded = bool(rng.random() < o["occlusion_rate"])
                occluder = scene.add_occluder(T_world_cam, rng, pool) if occluded else None
                try:
                    view = scene.view(T_world_cam, K, W, H)
                except InputError:
                    view = None
                finally:
                    if occluder is not None:
                        scene.remove(occluder)
                if view is None:
                    continue
                verts_cam = transform_points(view.T_cam_obj, verts)
                silhouette = silhouette_mask(verts_cam, mesh.faces, K, W, H)
                visib = float(view.mask.sum()) / float(max((silhouette | view.mask).sum(), 1))
                if view.mask.sum() < 100 or visib < o["min_visib_fract"]:
                    continue
                depth = noise.apply(view.depth, rng) if noise is not None else view.depth
                try:
                    query = RGBDView(view.rgb, depth, view.mask, K, T_world_cam=T_world_cam)
                except InputError:
                    continue
                return BenchCase(
                    case_id=case_id, object_name=record.name, diameter_m=record.diameter_m,
                    symmetric=record.symmetric, model_points=load_model_points(record, 2048),
                    mesh_vertices=verts, mesh_triangles=mesh.faces, query=query,
                    T_cam_obj_gt=view.T_cam_obj, references=tuple(refs), single_ref_index=j,
                    visib_fract=min(visib, 1.0), occluded=occluded,
                    meta={"requested_rot_deg": requested, "target_rot_deg": angle,
                          "attempts": attempt + 1,
                          "distance_m": float(np.linalg.norm(T_world_cam[:3, 3] - center))})
        raise RenderError(f"case {case_id}: could not render a visible query of "
                          f"{record.name} in 16 scenes")


class CaseStore:
    """The rendering cache: ``<root>/case_00000.npz``, ... built on first use."""

    def __init__(self, root, builder_factory):
        import os

        self.root = root
        os.makedirs(root, exist_ok=True)
        self._factory, self._builder = builder_factory, None

    def path(self, case_id: int) -> str:
        import os
        return os.path.join(self.root, f"case_{case_id:05d}.npz")

    def get(self, case_id: int):
        import os

        from coordar.bench.cases import BenchCase

        path = self.path(case_id)
        if os.path.isfile(path):
            try:
                return BenchCase.load(path)
            except Exception as exc:  # a torn or stale file: render it again
                print(f"re-rendering case {case_id} ({exc})", file=sys.stderr)
        if self._builder is None:
            self._builder = self._factory()
        case = self._builder.build(case_id)
        case.save(path)
        return case

    def close(self) -> None:
        if self._builder is not None:
            self._builder.close()


# -- methods ------------------------------------------------------------------------------------
def uses_network(methods) -> bool:
    """Whether any of ``methods`` (names of :data:`METHODS`) runs the CoordAR network."""
    return any(m in methods for m in ("coordar", *PRESET_METHODS, "tokenizer-oracle"))


def build_methods(args: argparse.Namespace):
    """The runners, in row order; raises CheckpointError / InputError on a bad request."""
    from dataclasses import replace

    from coordar.bench.runner import O3D_SELECTORS, MethodRunner
    from coordar.errors import InputError
    from coordar.estimator import NETWORK_ALONE, PoseEstimator, preset_config

    unknown = [m for m in args.methods if m not in METHODS]
    if unknown:
        raise InputError(f"--methods: unknown {unknown}; choose from {', '.join(METHODS)} "
                         "(checkpoints of ablations go through --ablation NAME=CKPT)")
    ablation_names = [n for n, _ in args.ablation]
    clash = set(ablation_names) & set(METHODS) or (
        {n for n in ablation_names if ablation_names.count(n) > 1})
    if clash:
        raise InputError(f"--ablation: name(s) {sorted(clash)} are taken")
    # ceilings and ablations are solved by RANSAC alone, like the plain ``coordar`` rows
    base_cfg = replace(NETWORK_ALONE, seed=args.seed)
    needs_net = uses_network(args.methods)
    main = (PoseEstimator.from_pretrained(args.checkpoint, device=args.device, seed=args.seed)
            if needs_net else None)
    runners = []
    for m in args.methods:
        if m == "coordar":
            for s in args.steps:
                runners.append(MethodRunner(m, PoseEstimator(main.net, replace(base_cfg, steps=s)),
                                            steps=s))
        elif m in PRESET_METHODS:
            for s in args.steps:
                est = PoseEstimator(main.net, preset_config(m, seed=args.seed, steps=s))
                selector = est.config.selector
                runners.append(MethodRunner(m, est, steps=s, selectors=(selector, "oracle"),
                                            cheap_selector=selector, single_selector=selector))
        elif m == "o3d":
            from coordar.baselines.o3d_registration import (
                O3DRegistration, O3DRegistrationConfig,
            )
            runners.append(MethodRunner("o3d", O3DRegistration(O3DRegistrationConfig(
                seed=args.seed)), selectors=O3D_SELECTORS, cheap_selector="fitness"))
        else:  # the ceilings: the same pipeline with the true ROC map
            from coordar.bench.oracles import GroundTruthRocNet

            resolution = main.net.config.resolution if main is not None else 128
            tokenizer = main.net.tokenizer if m == "tokenizer-oracle" else None
            net = GroundTruthRocNet(resolution, tokenizer=tokenizer)
            runners.append(MethodRunner(m, PoseEstimator(net, replace(base_cfg)),
                                        ground_truth_net=net))
    for name, path in args.ablation:
        est = PoseEstimator.from_pretrained(path, device=args.device, seed=args.seed)
        for s in args.steps:
            runners.append(MethodRunner(name, PoseEstimator(est.net, replace(base_cfg, steps=s)),
                                        steps=s))
    return runners


# -- the command --------------------------------------------------------------------------------
def _hash(d: dict) -> str:
    import hashlib
    import json
    return hashlib.sha1(json.dumps(d, sort_keys=True).encode()).hexdigest()[:12]


def _read_jsonl(path: str) -> list[dict]:
    import json
    import os

    out = []
    if not os.path.isfile(path):
        return out
    with open(path) as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:  # a line torn by a crash
                continue
    return out


def run(args: argparse.Namespace) -> int:
    import json
    import os
    import time
    from dataclasses import asdict, replace

    from tqdm import tqdm

    from coordar.bench.report import latest_records, write_report
    from coordar.bench.runner import CaseEvaluator, run_cases
    from coordar.errors import CoordARError
    from coordar.estimator import PRESETS
    from sim_scenes.objects import library, uses_training_objects

    t_start = time.perf_counter()
    if (args.bop is None) == (args.objects is None):
        print("error: give --objects (rendered cases) or --bop DIR (a BOP-format dataset)",
              file=sys.stderr)
        return 2
    if args.bop is None and args.pairs is None:
        print("error: --pairs: required with --objects", file=sys.stderr)
        return 2
    if args.objects is not None and uses_training_objects(args.objects) and not args.dev:
        print(f"error: --objects {args.objects}: benchmark the held-out objects ('test') or a "
              "folder (--dev allows the training objects as a development set)", file=sys.stderr)
        return 2
    args.methods = list(dict.fromkeys(args.methods))
    if args.bop is not None:
        source = _bop_source(args)
    else:
        lib = load_library(args.objects, millimetres=args.mm)
        if lib is None:
            return 2
    try:
        methods = build_methods(args)
    except CoordARError as exc:
        hint = ("" if args.checkpoint else " (no --checkpoint given and the shipped checkpoint "
                "is missing? o3d and gt-roc need none)")
        print(f"error: {exc}{hint}", file=sys.stderr)
        return 2
    from coordar.checkpoint import weights_sha256
    from coordar.estimator import SHIPPED_CHECKPOINT

    common = {"methods": args.methods, "steps": args.steps,
              "checkpoint": None if args.checkpoint is None else os.path.abspath(args.checkpoint),
              # the weights themselves: a resumed run on a replaced checkpoint would mix two
              "weights_sha256": (weights_sha256(args.checkpoint or SHIPPED_CHECKPOINT)
                                 if uses_network(args.methods) else None),
              "ablations": {n: os.path.abspath(p) for n, p in args.ablation},
              # the presets' settings, so that runs of different estimator defaults can be
              # told apart and are not resumed
              "estimator": {name: asdict(replace(cfg, seed=args.seed))
                            for name, cfg in PRESETS.items()},
              "rotation_bins_deg": ["0-30", "30-60", "60-90", "90-180"],
              "rotation_of": "the single reference (case.single_ref_index)",
              "metrics": "ADD/ADD-S recall at 0.1 d, AUC 0-10 cm (exact), BOP19 AR "
                         "(VSD tau 0.05-0.5 d, delta 15 mm; MSSD; MSPD 5-50 px x W/640), no "
                         "symmetries"}
    if args.bop is not None:
        case_ids = source.case_ids
        run_config = {**source.config(), "pairs": len(case_ids), "refs": args.refs,
                      "seed": args.seed, **common}
        get_case, case_error, load_case = source.get, CoordARError, source.get
    else:
        source_name = lib.source  # the built-in names as given, a folder as its absolute path
        options = case_options(args, source_name)
        run_config = {
            **{k: options[k] for k in ("objects", "refs", "resting_poses", "seed", "noise",
                                       "occlusion_rate", "min_visib_fract") if k in options},
            "pairs": args.pairs, "image_size": [args.width, args.height],
            "fov_y_deg": args.fov, **common,
            "cases_hash": _hash(options), "case_options": options,
        }
        objects = lib.objects
        pool = objects if len(objects) >= 5 else objects + library("test").objects[:100]
        store = CaseStore(os.path.join(args.out, "cases", run_config["cases_hash"]),
                          lambda: CaseBuilder(objects, pool, options))
        case_ids = list(range(args.pairs))
        get_case, case_error, load_case = store.get, RenderError, _cached_only(store)
    os.makedirs(args.out, exist_ok=True)
    jsonl = os.path.join(args.out, "cases.jsonl")
    state_path = os.path.join(args.out, "run_config.json")
    comparable = {k: v for k, v in run_config.items() if k != "pairs"}
    done_records: list[dict] = []
    if args.resume and os.path.isfile(state_path):
        with open(state_path) as f:
            previous = json.load(f)
        if {k: v for k, v in previous.items() if k != "pairs"} != comparable:
            print(f"error: --resume: {state_path} was written with other options; use another "
                  "--out or drop --resume", file=sys.stderr)
            return 2
        done_records = latest_records(_read_jsonl(jsonl))
    elif os.path.exists(jsonl):
        os.remove(jsonl)
    with open(state_path, "w") as f:
        json.dump(run_config, f, indent=2)
    done = {(r["case_id"], r["method"], r["steps"], r["refs"], r["selector"])
            for r in done_records}

    evaluator = CaseEvaluator()
    bar = tqdm(total=len(case_ids), unit="case", desc="bench", smoothing=0.1)
    wanted = set(case_ids)
    records = [r for r in done_records if r["case_id"] in wanted]
    failures: dict[str, int] = {}
    out_f = open(jsonl, "a")

    def on_record(rec: dict) -> None:
        out_f.write(json.dumps(rec, allow_nan=False) + "\n")
        out_f.flush()
        records.append(rec)
        if rec["error"]:
            failures[rec["method"]] = failures.get(rec["method"], 0) + 1

    unrenderable: list[int] = []

    def cases():
        for i in case_ids:
            try:
                case = get_case(i)
            except case_error as exc:  # deterministic: a resumed run would fail again
                print(f"skipping case {i}: {exc}", file=sys.stderr)
                unrenderable.append(i)
                bar.update(1)
                continue
            yield case
            bar.update(1)
            first = [r for r in records if r["refs"] == 1 and r["method"] == methods[0].name]
            if first:
                hits = sum(r["add_m"] is not None and r["add_m"] < 0.1 * r["diameter_m"]
                           for r in first)
                bar.set_postfix({f"{methods[0].name} ADD": f"{100 * hits / len(first):.0f}%"})

    interrupted = False
    try:
        run_cases(cases(), methods, on_record=on_record, done=done, evaluator=evaluator)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
        out_f.close()
        if args.bop is None:
            store.close()
    run_config["wall_s"] = round(time.perf_counter() - t_start, 1)
    run_config["interrupted"] = interrupted
    run_config["unrenderable_cases"] = unrenderable
    write_report(args.out, run_config, latest_records(records), load_case=load_case,
                 gallery=args.gallery)
    if args.bop is not None:
        csvs = _write_bop19(args, source, latest_records(records))
        print(f"wrote {len(csvs)} BOP19 results files under {os.path.dirname(csvs[0])}"
              if csvs else "no BOP19 results file (no estimate)")
    for name, n in failures.items():
        print(f"{name}: {n} failed estimates (counted as misses; reasons in {jsonl})",
              file=sys.stderr)
    print(f"wrote {os.path.join(args.out, 'results.json')} and results.md "
          f"({run_config['wall_s']:.0f} s)")
    return 130 if interrupted else 0


def _bop_source(args: argparse.Namespace):
    """The BOP split's cases under the stated protocol (coordar.bench.bop_cases)."""
    from coordar.bench.bop_cases import BopCaseSource, BopProtocol
    from coordar.bop.dataset import BopDataset

    dataset = BopDataset(args.bop, split=args.split, models_dir=args.bop_models)
    protocol = BopProtocol(refs=args.refs, min_visib_fract=args.min_visib,
                           visible_masks=not args.full_masks)
    return BopCaseSource(dataset, protocol, pairs=args.pairs)


def _write_bop19(args: argparse.Namespace, source, records: list[dict]) -> list[str]:
    """``OUT/bop19/METHOD_DATASET-SPLIT.csv``, one file per results row (variant)."""
    import os

    from coordar.bench.bop_cases import bop_estimates
    from coordar.bop.results import results_filename, write_bop19_csv

    folder = os.path.join(args.out, "bop19")
    os.makedirs(folder, exist_ok=True)
    name = args.bop_name or os.path.basename(os.path.normpath(args.bop))
    paths = []
    for (method, steps, refs, selector), ests in bop_estimates(records, source.plans).items():
        label = "-".join([method] + ([f"s{steps}"] if steps is not None else [])
                         + [f"k{refs}"] + ([] if selector == "single" else [selector]))
        path = os.path.join(folder, results_filename(label, name, args.split))
        write_bop19_csv(path, ests)
        paths.append(path)
    return sorted(paths)


def _cached_only(store: CaseStore):
    """``case_id -> BenchCase`` from the cache (every case with a record was saved first)."""
    from coordar.bench.cases import BenchCase

    return lambda case_id: BenchCase.load(store.path(case_id))
