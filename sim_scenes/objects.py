"""The object library: which meshes exist, how they look, and their metric model points.

Sources, each a list of :class:`ObjectRecord`:

- ``library("train")`` / ``library("test")``: pybullet_data's 1000 ``random_urdfs`` meshes with a
  fixed split (folder number ending in 0 -> test, the rest train), scaled by
  :data:`RANDOM_URDF_SCALE` on top of the URDF's own mesh scale, each with a deterministic
  procedural texture. The test split adds pybullet_data's named objects (duck, teddy, mug,
  jenga, lego, domino, cube_small) and uniform-colour (texture-less) variants of every fourth
  test mesh.
- ``library("train:uniform")``: the train meshes, each in one colour (texture-less) instead of
  its procedural texture: a development set shaped like the test split's texture-less variants.
  Training never uses it.
- ``library("procedural:train")`` / ``library("procedural:test")``: seeded procedural objects
  (primitives, surfaces of revolution, prisms, extruded polygons, composites, thin flat
  objects; :mod:`sim_scenes.procedural`) in a fixed split of 2000 and 200 with disjoint seeds,
  a quarter in one colour, the rest with procedural or label-like textures
  (:mod:`sim_scenes.procedural_library`). Their meshes are cached as OBJ files (about 90 MB
  for both splits; ``$COORDAR_CACHE``, by default ``~/.cache/coordar``).
- ``library("A+B")``: the objects of several built-in sources above, in that order, renumbered
  (e.g. ``train+procedural:train``).
- ``library(PATH)``: every OBJ (with its MTL and texture), STL or single-link URDF under a folder;
  metres unless ``millimetres=True``. A file that cannot load is reported by name in
  ``skipped`` and left out.

The object frame is the mesh file's own frame scaled to metres by ``ObjectRecord.mesh_scale``
(per axis); every pose ``T_cam_obj`` and every model point is in that frame.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass, field, replace
from functools import lru_cache

import numpy as np

from coordar.errors import InputError
from sim_scenes.mesh import Mesh, MeshLoadError, diameter, load_mesh

#: Global scale applied to random_urdfs (on top of their URDF scale 0.015) so that most fit
#: the Panda's 8 cm gripper.
RANDOM_URDF_SCALE = 0.6

#: pybullet_data named objects in the test split: name -> (URDF path, symmetric flag).
NAMED_OBJECTS: dict[str, tuple[str, bool]] = {
    "duck": ("duck_vhacd.urdf", False),
    "teddy": ("teddy_vhacd.urdf", False),
    "mug": ("objects/mug.urdf", False),
    "jenga": ("jenga/jenga.urdf", True),
    "lego": ("lego/lego.urdf", False),
    "domino": ("domino/domino.urdf", True),
    "cube_small": ("cube_small.urdf", True),
}

TEXTURE_MODES = ("procedural", "uniform", "native", "label")

#: The built-in sources of :func:`library` (besides folders and their '+' combinations).
BUILTIN_SOURCES = ("train", "test", "train:uniform", "procedural:train", "procedural:test")

#: Built-in sources made of training objects: data generation keeps their depth clean by
#: default, and the benchmark reads them only as a development set.
TRAINING_SOURCES = ("train", "train:uniform", "procedural:train")

#: random_urdfs smaller than this (after scaling) are left out of the built-in libraries.
MIN_DIAMETER_M = 0.02


@dataclass(frozen=True)
class ObjectRecord:
    """One object of the library.

    Attributes:
        object_id: index of the object in its library (stable for a given source).
        name: readable unique name, e.g. ``random_urdfs/123`` or ``duck``.
        mesh_path: visual mesh file (OBJ/STL); with ``mesh_scale`` it defines the object frame
            and the model used for metrics.
        mesh_scale: (3,) file units -> metres, per axis (includes ``scale``).
        scale: the global scale factor applied on top of the source's own units (recorded).
        diameter_m: largest distance between two mesh points, metres.
        symmetric: whether the object counts as symmetric for ADD(-S).
        texture: 'procedural' (generated UVs and image), 'uniform' (one colour), 'native'
            (the OBJ's own UVs and texture) or 'label' (a label-like image on the OBJ's own UVs,
            generated UVs when it has none).
        texture_seed: seed of the procedural texture or uniform colour.
        split: 'train', 'test' or 'external'.
        collision: how to build the collision shape: ('mesh', path, sx, sy, sz) or
            ('box', hx, hy, hz); empty = the visual mesh itself.
        T_mesh_collision: 4x4 pose (nested tuples) of the collision geometry in the object frame.
        mass_kg: body mass.
    """

    object_id: int
    name: str
    mesh_path: str
    mesh_scale: tuple[float, float, float]
    scale: float
    diameter_m: float
    symmetric: bool = False
    texture: str = "procedural"
    texture_seed: int = 0
    split: str = "train"
    collision: tuple = ()
    T_mesh_collision: tuple = ((1.0, 0, 0, 0), (0, 1.0, 0, 0), (0, 0, 1.0, 0), (0, 0, 0, 1.0))
    mass_kg: float = 0.1

    def to_json(self) -> dict:
        """A JSON-serialisable dict (the manifest's object table entry)."""
        d = asdict(self)
        d["collision"] = list(self.collision)
        d["T_mesh_collision"] = [list(r) for r in self.T_mesh_collision]
        d["mesh_scale"] = list(self.mesh_scale)
        return d

    @staticmethod
    def from_json(d: dict) -> "ObjectRecord":
        d = dict(d)
        d["collision"] = tuple(d.get("collision", ()))
        d["T_mesh_collision"] = tuple(tuple(r) for r in d.get(
            "T_mesh_collision", np.eye(4).tolist()))
        d["mesh_scale"] = tuple(d["mesh_scale"])
        return ObjectRecord(**d)


@dataclass
class Library:
    """A list of objects plus the files that could not be loaded (path -> reason)."""

    objects: list[ObjectRecord]
    source: str
    skipped: dict[str, str] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.objects)

    def __getitem__(self, i: int) -> ObjectRecord:
        return self.objects[i]


def pybullet_data_path() -> str:
    import pybullet_data
    return pybullet_data.getDataPath()


@lru_cache(maxsize=4096)
def load_object_mesh(mesh_path: str) -> Mesh:
    """The (cached) mesh of a record's ``mesh_path``."""
    return load_mesh(mesh_path)


def load_model_points(record: ObjectRecord, n: int = 2048, seed: int = 0) -> np.ndarray:
    """(n, 3) float64 points on the object's surface, object frame, metres (for metrics).

    Deterministic for a given ``seed``; uniform by area over the mesh triangles.
    """
    if n <= 0:
        raise InputError(f"n: must be positive, got {n}")
    mesh = load_object_mesh(record.mesh_path)
    pts = mesh.sample_surface(n, np.random.default_rng(seed))
    return pts * np.asarray(record.mesh_scale)


def model_vertices(record: ObjectRecord) -> np.ndarray:
    """(V, 3) mesh vertices in the object frame, metres."""
    return load_object_mesh(record.mesh_path).vertices * np.asarray(record.mesh_scale)


def _record_from_mesh(object_id: int, name: str, path: str, mesh_scale, scale: float,
                      split: str, **kw) -> ObjectRecord:
    mesh = load_object_mesh(path)
    verts = mesh.vertices * np.asarray(mesh_scale)
    return ObjectRecord(object_id=object_id, name=name, mesh_path=path,
                        mesh_scale=tuple(float(s) for s in mesh_scale), scale=float(scale),
                        diameter_m=diameter(verts), split=split, **kw)


def random_urdf_is_test(number: int) -> bool:
    """The fixed split: random_urdfs folders whose number ends in 0 are test objects."""
    return number % 10 == 0


@lru_cache(maxsize=8)
def library(source: str, millimetres: bool = False, scale: float | None = None) -> Library:
    """The objects of ``source``: a built-in source, a '+' combination of them, or a folder.

    Args:
        source: 'train', 'test', 'train:uniform' (the train meshes texture-less),
            'procedural:train', 'procedural:test', several of these joined by '+' (objects
            renumbered in that order), or a folder of OBJ/STL/URDF files (searched
            recursively).
        millimetres: external meshes are in millimetres (default metres).
        scale: extra global scale for external meshes (default 1).
    """
    if source in ("train", "test"):
        return _builtin_library(source)
    if source == "train:uniform":
        return _uniform_variants(_builtin_library("train"))
    if source in ("procedural:train", "procedural:test"):
        return _procedural_library(source.split(":")[1])
    parts = source_parts(source)
    if len(parts) > 1:
        return _combined_library(source, [library(p) for p in parts])
    if not os.path.isdir(source):
        raise InputError(f"objects: expected one of {', '.join(BUILTIN_SOURCES)}, several "
                         f"joined by '+', or a folder, got {source!r}")
    return _folder_library(source, millimetres, 1.0 if scale is None else scale)


def source_parts(source: str) -> list[str]:
    """The built-in sources of a '+' combination (``[source]`` for anything else, folders
    included)."""
    parts = source.split("+")
    if len(parts) > 1 and all(p in BUILTIN_SOURCES for p in parts):
        return parts
    return [source]


def uses_training_objects(source: str) -> bool:
    """Whether ``source`` (or a part of its '+' combination) is one of :data:`TRAINING_SOURCES`."""
    return any(p in TRAINING_SOURCES for p in source_parts(source))


def procedural_objects(split: str, count: int | None = None) -> list[ObjectRecord]:
    """The first ``count`` (default all) procedural objects of ``split`` ('train' or 'test') as
    records, their meshes written to the cache where missing. The collision shape is the
    visual mesh (PyBullet simulates its convex hull, as for random_urdfs)."""
    from sim_scenes.procedural_library import mass_kg, split_objects

    return [ObjectRecord(
        object_id=i, name=e.name, mesh_path=path, mesh_scale=(1.0, 1.0, 1.0), scale=1.0,
        diameter_m=float(info["diameter_m"]), symmetric=bool(info["symmetric"]),
        texture=e.texture, texture_seed=e.texture_seed, split=split,
        mass_kg=mass_kg(info["volume_m3"]))
        for i, (e, path, info) in enumerate(split_objects(split, count))]


def _procedural_library(split: str) -> Library:
    return Library(procedural_objects(split), f"procedural:{split}")


def _combined_library(source: str, parts: list[Library]) -> Library:
    """The objects of ``parts`` in order, ``object_id`` renumbered."""
    objects = [replace(o, object_id=i)
               for i, o in enumerate(o for lib in parts for o in lib.objects)]
    names = [o.name for o in objects]
    if len(set(names)) != len(names):
        raise InputError(f"objects: {source!r} names an object twice (a source repeated?)")
    skipped = {k: v for lib in parts for k, v in lib.skipped.items()}
    return Library(objects, source, skipped)


def _builtin_library(split: str) -> Library:
    root = pybullet_data_path()
    objects: list[ObjectRecord] = []
    skipped: dict[str, str] = {}
    base = 0.015 * RANDOM_URDF_SCALE
    numbers = [n for n in range(1000) if random_urdf_is_test(n) == (split == "test")]
    for number in numbers:
        path = os.path.join(root, "random_urdfs", f"{number:03d}", f"{number:03d}.obj")
        try:
            rec = _record_from_mesh(
                len(objects), f"random_urdfs/{number:03d}", path, (base,) * 3, RANDOM_URDF_SCALE,
                split, texture="procedural", texture_seed=1000 + number)
        except MeshLoadError as exc:
            skipped[path] = str(exc)
            continue
        if rec.diameter_m < MIN_DIAMETER_M:
            skipped[path] = f"diameter {rec.diameter_m * 100:.1f} cm is below the minimum"
            continue
        objects.append(rec)
    if split == "test":
        for name, (urdf, symmetric) in NAMED_OBJECTS.items():
            path = os.path.join(root, urdf)
            try:
                objects.append(_record_from_urdf(len(objects), name, path, RANDOM_URDF_SCALE,
                                                 split, symmetric=symmetric))
            except (MeshLoadError, InputError) as exc:
                skipped[path] = str(exc)
        for number in numbers[::4]:  # texture-less variants
            path = os.path.join(root, "random_urdfs", f"{number:03d}", f"{number:03d}.obj")
            if os.path.isfile(path):
                objects.append(_record_from_mesh(
                    len(objects), f"random_urdfs/{number:03d}:uniform", path, (base,) * 3,
                    RANDOM_URDF_SCALE, split, texture="uniform", texture_seed=5000 + number))
    return Library(objects, split, skipped)


def _uniform_variants(lib: Library) -> Library:
    """Every object of ``lib`` in one colour (``name:uniform``, colour seed 5000 + id)."""
    objects = [replace(o, name=f"{o.name}:uniform", texture="uniform",
                       texture_seed=5000 + o.object_id) for o in lib.objects]
    return Library(objects, f"{lib.source}:uniform", lib.skipped)


def _folder_library(folder: str, millimetres: bool, scale: float) -> Library:
    unit = (1e-3 if millimetres else 1.0) * scale
    files = []
    for dirpath, dirnames, filenames in os.walk(folder):
        dirnames.sort()
        files += [os.path.join(dirpath, f) for f in sorted(filenames)
                  if f.lower().endswith((".obj", ".stl", ".urdf"))]
    used_by_urdf = set()
    for f in files:
        if f.lower().endswith(".urdf"):
            try:
                used_by_urdf |= set(_urdf_mesh_files(f))
            except Exception:
                pass
    objects: list[ObjectRecord] = []
    skipped: dict[str, str] = {}
    for f in files:
        if os.path.abspath(f) in used_by_urdf:
            continue
        name = os.path.relpath(f, folder)
        try:
            if f.lower().endswith(".urdf"):
                rec = _record_from_urdf(len(objects), name, f, scale, "external")
            else:
                mesh = load_object_mesh(f)
                rec = _record_from_mesh(
                    len(objects), name, f, (unit,) * 3, scale, "external",
                    texture="native" if mesh.texture_path else "procedural",
                    texture_seed=_name_seed(name))
            if not rec.diameter_m > 0:
                raise MeshLoadError(f"mesh: degenerate (zero diameter) {f}")
            if rec.diameter_m > 3.0:
                raise MeshLoadError(
                    f"mesh: diameter {rec.diameter_m:.1f} m is implausible for a tabletop object "
                    f"(millimetres? pass the millimetre flag) {f}")
            objects.append(rec)
        except Exception as exc:  # report and skip: one bad file never stops a run
            skipped[f] = str(exc)
    return Library(objects, os.path.abspath(folder), skipped)


def _name_seed(name: str) -> int:
    import zlib
    return zlib.crc32(name.encode()) & 0x7FFFFFFF


def _origin(elem) -> np.ndarray:
    """4x4 transform of a URDF <origin xyz rpy> child (identity when absent)."""
    from coordar.geometry.transforms import make_transform
    o = elem.find("origin") if elem is not None else None
    xyz = [float(x) for x in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
    rpy = [float(x) for x in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
    r, p, y = rpy
    Rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    Ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    Rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    return make_transform(Rz @ Ry @ Rx, xyz)


def _urdf_mesh_files(path: str) -> list[str]:
    root = ET.parse(path).getroot()
    return [os.path.abspath(os.path.join(os.path.dirname(path), m.get("filename")))
            for m in root.iter("mesh") if m.get("filename")]


def _record_from_urdf(object_id: int, name: str, path: str, scale: float, split: str,
                      symmetric: bool = False) -> ObjectRecord:
    """A single-link URDF whose visual is a mesh; its collision geometry (mesh or box) is
    re-expressed in the visual mesh frame."""
    root = ET.parse(path).getroot()
    links = root.findall("link")
    if len(links) != 1:
        raise InputError(f"urdf: only single-link URDFs are supported ({len(links)} links) {path}")
    link = links[0]
    visual = link.find("visual")
    vmesh = visual.find("geometry/mesh") if visual is not None else None
    if vmesh is None or not vmesh.get("filename"):
        raise InputError(f"urdf: the visual geometry is not a mesh in {path}")
    mesh_path = os.path.join(os.path.dirname(path), vmesh.get("filename"))
    vscale = np.array([float(s) for s in vmesh.get("scale", "1 1 1").split()]) * scale
    T_link_mesh = _origin(visual)
    T_link_mesh[:3, 3] *= scale
    collision_spec: tuple = ()
    T_mesh_coll = np.eye(4)
    coll = link.find("collision")
    if coll is not None:
        T_link_coll = _origin(coll)
        T_link_coll[:3, 3] *= scale
        T_mesh_coll = np.linalg.inv(T_link_mesh) @ T_link_coll
        cmesh, cbox = coll.find("geometry/mesh"), coll.find("geometry/box")
        if cmesh is not None and cmesh.get("filename"):
            cs = np.array([float(s) for s in cmesh.get("scale", "1 1 1").split()]) * scale
            cpath = os.path.join(os.path.dirname(path), cmesh.get("filename"))
            collision_spec = ("mesh", cpath, *map(float, cs))
        elif cbox is not None:
            half = np.array([float(s) for s in cbox.get("size").split()]) * scale / 2
            collision_spec = ("box", *map(float, half))
    mass_elem = link.find("inertial/mass")
    mass = float(mass_elem.get("value")) if mass_elem is not None else 0.1
    mesh = load_object_mesh(mesh_path)
    return _record_from_mesh(
        object_id, name, mesh_path, vscale, scale, split, symmetric=symmetric,
        texture="native" if mesh.texture_path else "procedural", texture_seed=_name_seed(name),
        collision=collision_spec, T_mesh_collision=tuple(tuple(map(float, r)) for r in T_mesh_coll),
        mass_kg=min(max(mass, 0.02), 1.0))
