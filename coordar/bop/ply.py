"""Triangle meshes in PLY files: the model format of BOP datasets.

:func:`read_ply` reads what BOP datasets ship: ``ascii``, ``binary_little_endian`` or
``binary_big_endian`` files whose ``vertex`` element has ``x y z`` among any other scalar
properties (normals, colours, texture coordinates are read past), whose ``face`` element has a
``vertex_indices`` (or ``vertex_index``) list, possibly beside other properties (T-LESS and
YCB-V add a ``texcoord`` list), and other elements, which are skipped. Polygons are split into
triangle fans. :func:`write_ply` writes vertices and triangles, binary little-endian by default.

Units are the file's: BOP models are in millimetres, and :mod:`coordar.bop.dataset` converts.
"""

from __future__ import annotations

import os

import numpy as np

from coordar.errors import InputError

#: PLY scalar type names -> numpy dtype codes (both the classic and the sized spellings).
_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2",
          "int16": "i2", "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4",
          "uint": "u4", "uint32": "u4", "float": "f4", "float32": "f4", "double": "f8",
          "float64": "f8"}
_FACE_LISTS = ("vertex_indices", "vertex_index")


class _Element:
    def __init__(self, name: str, count: int):
        self.name, self.count = name, count
        self.props: list[tuple] = []  # ("scalar", name, dtype) or ("list", name, cnt_t, item_t)

    @property
    def all_scalar(self) -> bool:
        return all(p[0] == "scalar" for p in self.props)


def _header(f, path: str) -> tuple[str, list[_Element]]:
    if f.readline().strip() != b"ply":
        raise InputError(f"{path}: not a PLY file (no 'ply' magic line)")
    fmt, elements = None, []
    while True:
        raw = f.readline()
        if not raw:
            raise InputError(f"{path}: PLY header has no 'end_header'")
        words = raw.decode("ascii", errors="replace").split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "end_header":
            break
        try:
            if words[0] == "format":
                fmt = words[1]
            elif words[0] == "element":
                elements.append(_Element(words[1], int(words[2])))
            elif words[0] == "property" and words[1] == "list":
                elements[-1].props.append(("list", words[4], _TYPES[words[2]], _TYPES[words[3]]))
            elif words[0] == "property":
                elements[-1].props.append(("scalar", words[2], _TYPES[words[1]]))
        except (IndexError, KeyError, ValueError):
            raise InputError(f"{path}: cannot parse PLY header line {raw.strip()!r}") from None
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise InputError(f"{path}: unsupported PLY format {fmt!r}")
    return fmt, elements


def _read_binary(f, el: _Element, order: str, path: str) -> dict[str, object]:
    """The element's properties as arrays (scalars) or lists of arrays (lists)."""
    if el.all_scalar:  # one structured read: vertices of every BOP model
        dtype = np.dtype([(p[1], order + p[2]) for p in el.props])
        data = np.frombuffer(f.read(dtype.itemsize * el.count), dtype=dtype)
        if len(data) != el.count:
            raise InputError(f"{path}: truncated PLY ({el.name} element)")
        return {p[1]: data[p[1]] for p in el.props}
    lists_of = {p[1]: [] for p in el.props}
    for _ in range(el.count):
        for p in el.props:
            if p[0] == "scalar":
                item = np.dtype(order + p[2])
                lists_of[p[1]].append(np.frombuffer(f.read(item.itemsize), item)[0])
            else:
                cnt_t, item = np.dtype(order + p[2]), np.dtype(order + p[3])
                buf = f.read(cnt_t.itemsize)
                if len(buf) != cnt_t.itemsize:
                    raise InputError(f"{path}: truncated PLY ({el.name} element)")
                n = int(np.frombuffer(buf, cnt_t)[0])
                lists_of[p[1]].append(np.frombuffer(f.read(item.itemsize * n), item))
    return lists_of


def _read_ascii(lines, el: _Element, path: str) -> dict[str, object]:
    out = {p[1]: [] for p in el.props}
    for _ in range(el.count):
        try:
            words = next(lines).split()
        except StopIteration:
            raise InputError(f"{path}: truncated PLY ({el.name} element)") from None
        i = 0
        for p in el.props:
            if p[0] == "scalar":
                out[p[1]].append(float(words[i]))
                i += 1
            else:
                n = int(words[i])
                out[p[1]].append(np.array(words[i + 1:i + 1 + n], dtype=np.float64))
                i += 1 + n
    return out


def read_ply(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangles of a PLY mesh.

    Returns:
        vertices: (V, 3) float64 in the file's units.
        faces: (F, 3) int64 vertex indices (polygons split into fans).

    Raises:
        InputError: a missing or malformed file, no ``x y z`` vertices, no faces, or face
            indices out of range; the message names the file.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(f"{path}: no such PLY file")
    with open(path, "rb") as f:
        fmt, elements = _header(f, path)
        data: dict[str, dict] = {}
        if fmt == "ascii":
            lines = iter(line for line in f.read().decode("ascii", "replace").splitlines()
                         if line.strip())
            for el in elements:
                data[el.name] = _read_ascii(lines, el, path)
        else:
            order = "<" if fmt == "binary_little_endian" else ">"
            for el in elements:
                data[el.name] = _read_binary(f, el, order, path)
    vert = data.get("vertex", {})
    if not all(k in vert for k in "xyz"):
        raise InputError(f"{path}: PLY has no vertex element with x, y, z")
    vertices = np.stack([np.asarray(vert[k], dtype=np.float64) for k in "xyz"], axis=1)
    face = data.get("face", {})
    polygons = next((face[k] for k in _FACE_LISTS if k in face), None)
    if not polygons:
        raise InputError(f"{path}: PLY has no faces (a 'face' element with vertex_indices)")
    tris = [np.asarray(poly, dtype=np.int64) for poly in polygons]
    if all(len(t) == 3 for t in tris):
        faces = np.stack(tris)
    else:  # fans: (v0, v_i, v_i+1)
        faces = np.array([(t[0], t[i], t[i + 1]) for t in tris for i in range(1, len(t) - 1)],
                         dtype=np.int64).reshape(-1, 3)
    if len(faces) == 0:
        raise InputError(f"{path}: PLY has no triangles")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise InputError(f"{path}: face indices outside [0, {len(vertices) - 1}]")
    return vertices, faces


def write_ply(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray,
              binary: bool = True, comments: tuple[str, ...] = ()) -> None:
    """Write a triangle mesh (vertices as float32, faces as ``uchar int`` lists).

    Args:
        path: output file.
        vertices: (V, 3) positions in the units the file should have (BOP: millimetres).
        faces: (F, 3) integer vertex indices.
        binary: binary little-endian (default) or ascii.
        comments: header comment lines.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or not np.isfinite(vertices).all():
        raise InputError(f"vertices: expected finite (V, 3), got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3 or not np.issubdtype(faces.dtype, np.integer):
        raise InputError(f"faces: expected (F, 3) integers, got {faces.shape} {faces.dtype}")
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise InputError(f"faces: indices outside [0, {len(vertices) - 1}]")
    head = ["ply", f"format {'binary_little_endian' if binary else 'ascii'} 1.0"]
    head += [f"comment {c}" for c in comments]
    head += [f"element vertex {len(vertices)}", "property float x", "property float y",
             "property float z", f"element face {len(faces)}",
             "property list uchar int vertex_indices", "end_header"]
    tmp = f"{os.fspath(path)}.tmp{os.getpid()}"
    with open(tmp, "wb") as f:
        f.write(("\n".join(head) + "\n").encode("ascii"))
        if binary:
            f.write(vertices.astype("<f4").tobytes())
            rec = np.empty(len(faces), dtype=[("n", "u1"), ("v", "<i4", (3,))])
            rec["n"], rec["v"] = 3, faces
            f.write(rec.tobytes())
        else:
            v32 = vertices.astype(np.float32)
            f.write("".join(f"{x!r} {y!r} {z!r}\n" for x, y, z in v32.tolist()).encode())
            f.write("".join(f"3 {a} {b} {c}\n" for a, b, c in faces.tolist()).encode())
    os.replace(tmp, path)
