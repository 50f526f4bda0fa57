"""The procedural object library: which generated objects form each split, and their files.

Each split is a list of :class:`ProceduralEntry` (family, seed, texture), fixed by construction:

- object ``i`` of a split has seed ``SPLIT_SEED_BASE[split] + i`` (train seeds 0-1999, test seeds
  1,000,000-1,000,199: disjoint), and family ``FAMILY_CYCLE[i % 20]`` (the families in fixed
  proportions, see :data:`FAMILY_COUNTS`);
- its appearance is drawn from its seed alone: a quarter one uniform colour, the rest split
  evenly between the procedural textures and the label-like ones (:data:`TEXTURE_SHARES`).

Meshes are written once as OBJ files (metres; vertices duplicated along sharp edges so that
shading stays crisp; per-corner UVs that wrap a label around the z axis) into :func:`cache_dir`.
A file's bytes are a pure function of (family, seed, :data:`PROCEDURAL_VERSION`), written through
a temporary file and a rename, so worker processes never read half a file. An index per split
keeps each object's diameter, volume and symmetry flag, so that a warm start reads one JSON file
instead of regenerating every mesh.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass

import numpy as np

from coordar.errors import InputError
from sim_scenes.mesh import diameter
from sim_scenes.procedural import (
    FAMILIES, label_uvs, make_object, signed_volume, split_creases,
)
from sim_scenes.textures import write_atomic

#: Bump when a generator or the file format changes: files of another version are never read.
PROCEDURAL_VERSION = "p1"

#: Objects per split.
SPLIT_SIZES = {"train": 2000, "test": 200}

#: First object seed of each split; the ranges never overlap (train needs fewer than 10^6).
SPLIT_SEED_BASE = {"train": 0, "test": 1_000_000}

#: Objects of each family in every run of 20 consecutive objects.
FAMILY_COUNTS = {"box": 2, "cylinder": 1, "cone": 1, "capsule": 1, "ellipsoid": 1,
                 "revolution": 3, "prism": 1, "extrusion": 4, "composite": 4, "flat": 2}

#: Appearance shares: one uniform colour, procedural texture, label-like texture.
TEXTURE_SHARES = (("uniform", 0.25), ("procedural", 0.375), ("label", 0.375))

#: Offset of texture seeds from object seeds (kept apart from the random_urdfs texture seeds).
TEXTURE_SEED_OFFSET = 2_000_000

#: Mass per volume for the physics (the mass is clipped to :data:`MASS_RANGE_KG`), kg/m^3.
DENSITY_KG_M3 = 600.0
MASS_RANGE_KG = (0.03, 1.0)


def _family_cycle() -> tuple[str, ...]:
    names = [f for f in FAMILIES for _ in range(FAMILY_COUNTS[f])]
    order = np.random.default_rng(20).permutation(len(names))
    return tuple(names[k] for k in order)


#: The families of objects i = 0..19 of a split (then repeating).
FAMILY_CYCLE = _family_cycle()


@dataclass(frozen=True)
class ProceduralEntry:
    """One object of a procedural split: what to generate and how it looks."""

    name: str
    family: str
    seed: int
    texture: str  # 'uniform', 'procedural' or 'label'
    texture_seed: int


def cache_dir() -> str:
    """Folder of the procedural meshes: ``$COORDAR_CACHE/procedural/<version>``, by default
    ``~/.cache/coordar/procedural/<version>`` (created)."""
    root = os.environ.get("COORDAR_CACHE") or os.path.join(
        os.path.expanduser("~"), ".cache", "coordar")
    path = os.path.join(root, "procedural", PROCEDURAL_VERSION)
    os.makedirs(path, exist_ok=True)
    return path


def split_plan(split: str, count: int | None = None) -> list[ProceduralEntry]:
    """The objects of ``split`` ('train' or 'test'), first ``count`` of them (default all)."""
    if split not in SPLIT_SIZES:
        raise InputError(f"split: expected one of {', '.join(SPLIT_SIZES)}, got {split!r}")
    n = SPLIT_SIZES[split] if count is None else count
    if not 0 < n <= SPLIT_SIZES[split]:
        raise InputError(f"count: expected 1..{SPLIT_SIZES[split]}, got {count}")
    thresholds = np.cumsum([share for _, share in TEXTURE_SHARES])
    entries = []
    for i in range(n):
        seed = SPLIT_SEED_BASE[split] + i
        family = FAMILY_CYCLE[i % len(FAMILY_CYCLE)]
        draw = np.random.default_rng([7, seed]).random()
        texture = TEXTURE_SHARES[int(np.searchsorted(thresholds, draw, side="right"))][0]
        entries.append(ProceduralEntry(f"procedural/{family}/{seed}", family, seed, texture,
                                       TEXTURE_SEED_OFFSET + seed))
    return entries


def obj_text(vertices: np.ndarray, faces: np.ndarray, corner_uvs: np.ndarray) -> str:
    """OBJ text of a mesh: vertices in metres (1 micrometre resolution), one texture coordinate
    per face corner ((F, 3, 2) ``corner_uvs``), faces counter-clockwise from outside."""
    # corners sharing a texture coordinate share its line (sorted, so the text is reproducible)
    uv, corner_uv = np.unique(np.round(np.asarray(corner_uvs, np.float64).reshape(-1, 2), 5),
                              axis=0, return_inverse=True)
    lines = [f"# coordar procedural mesh {PROCEDURAL_VERSION}, metres"]
    lines += ["v %.6f %.6f %.6f" % tuple(v) for v in vertices]
    lines += ["vt %.5f %.5f" % tuple(t) for t in uv]
    f1 = np.asarray(faces) + 1
    t1 = corner_uv.reshape(-1, 3) + 1
    lines += ["f %d/%d %d/%d %d/%d" % (a, ta, b, tb, c, tc)
              for (a, b, c), (ta, tb, tc) in zip(f1, t1)]
    return "\n".join(lines) + "\n"


def mesh_file(family: str, seed: int) -> tuple[str, dict]:
    """The OBJ file of object (``family``, ``seed``), written on first use, and its facts.

    Returns:
        (path, info) with info ``{"diameter_m", "volume_m3", "symmetric"}``: the largest distance
        between two vertices (metres), the enclosed volume (m^3, parts of a composite summed)
        and the symmetry flag of :func:`~sim_scenes.procedural.make_object`.
    """
    vertices, faces, symmetric = make_object(family, seed)
    path = os.path.join(cache_dir(), f"{family}_{seed}.obj")
    if not os.path.isfile(path):
        uv = label_uvs(vertices, faces)  # per corner, so it survives the crease split
        v_split, f_split = split_creases(vertices, faces)
        write_atomic(path, obj_text(v_split, f_split, uv).encode())
    info = {"diameter_m": diameter(np.round(vertices, 6)),
            "volume_m3": signed_volume(vertices, faces), "symmetric": symmetric}
    return path, info


def mass_kg(volume_m3: float) -> float:
    """Body mass of a procedural object of ``volume_m3``, kg."""
    return float(np.clip(volume_m3 * DENSITY_KG_M3, *MASS_RANGE_KG))


def split_objects(split: str, count: int | None = None
                  ) -> list[tuple[ProceduralEntry, str, dict]]:
    """(entry, OBJ path, info of :func:`mesh_file`) for the first ``count`` objects of
    ``split`` (default all), files written where missing.

    A warm start reads the split's index instead of regenerating the meshes; the index is
    rewritten whenever it is missing or a file had to be made.
    """
    entries = split_plan(split, count)
    folder = cache_dir()
    index_path = os.path.join(folder, f"index_{split}_{len(entries)}.json")
    index: dict = {}
    if os.path.isfile(index_path):
        try:
            with open(index_path) as f:
                index = json.load(f)
        except (OSError, ValueError):  # unreadable: rebuild it
            index = {}
    out, changed = [], False
    for e in entries:
        path = os.path.join(folder, f"{e.family}_{e.seed}.obj")
        info = index.get(e.name)
        if info is None or not os.path.isfile(path):
            path, info = mesh_file(e.family, e.seed)
            info = json.loads(json.dumps(info))  # the values a later warm start reads back
            index[e.name] = info
            changed = True
        out.append((e, path, info))
    if changed:
        write_atomic(index_path, json.dumps(index, sort_keys=True).encode())
    return out
