"""Procedural object meshes: seeded, pure generators of closed triangle meshes.

Ten families, each a pure function of an integer seed (numpy only, no file access):

- primitives: ``box``, ``cylinder``, ``cone`` (pointed or truncated), ``capsule``, ``ellipsoid``;
- ``revolution``: surfaces of revolution of a random smooth profile (bottles, vases, cups and
  bowls with a cavity);
- ``prism``: regular 3- to 8-sided prisms;
- ``extrusion``: extruded random polygons, convex and non-convex (random radial outlines,
  irregular stars, L shapes, convex hulls of random points);
- ``composite``: 2-4 closed primitives placed so that they overlap (concatenated, no CSG);
- ``flat``: thin discs, plates with a rim, rounded cards and thin irregular tags, at least
  :data:`MIN_THICKNESS_M` thick.

Every mesh is in metres, centred on its bounding-box centre, its largest extent inside
:data:`SIZE_RANGE_M`. Each closed part is watertight (every edge shared by exactly two faces) and
outward-oriented (faces counter-clockwise seen from outside, positive signed volume); composites
are unions of such parts. Vertices are shared along sharp edges too, so a renderer that averages
normals per vertex smooths the creases; :func:`split_creases` gives a copy for rendering.

A shape is flagged *symmetric* when a non-trivial rotation maps it onto itself (continuous:
cylinders, cones, capsules, spheroids, surfaces of revolution, discs; discrete: boxes, triaxial
ellipsoids and cards, which a half turn about an axis maps onto themselves, and regular prisms),
so that ADD(-S) scores it by ADD-S. Random polygons, stars with jittered tips, L shapes,
composites and tags have no such rotation.
"""

from __future__ import annotations

import numpy as np

from coordar.errors import InputError

FAMILIES = ("box", "cylinder", "cone", "capsule", "ellipsoid", "revolution", "prism",
            "extrusion", "composite", "flat")

#: Bounds of an object's largest extent (axis-aligned bounding box side), metres.
SIZE_RANGE_M = (0.03, 0.25)

#: Thinnest wall or slab any generator makes, metres.
MIN_THICKNESS_M = 0.005

#: Facets around a full turn of a round surface.
SEGMENTS = 40


# -- building blocks ------------------------------------------------------------------------

def lathe(r: np.ndarray, z: np.ndarray, segments: int = SEGMENTS) -> tuple[np.ndarray, np.ndarray]:
    """A closed surface of revolution about the z axis.

    Args:
        r, z: (P,) profile in the (radius, height) half-plane, metres, traversed
            counter-clockwise around the enclosed material (for a solid: up the outside);
            ``r[0] == r[-1] == 0`` (the two poles on the axis), ``r[1:-1] > 0``.
        segments: facets around the axis.

    Returns:
        vertices (2 + (P - 2) * segments, 3) metres, faces (F, 3) int64, outward.
    """
    r, z = np.asarray(r, np.float64), np.asarray(z, np.float64)
    if r.ndim != 1 or r.shape != z.shape or len(r) < 3:
        raise InputError(f"r, z: expected two (P,) profiles with P >= 3, got {r.shape}, {z.shape}")
    if r[0] != 0 or r[-1] != 0 or (r[1:-1] <= 0).any():
        raise InputError("r: the profile must start and end on the axis (r = 0) and stay off it")
    rings = len(r) - 2
    theta = 2 * np.pi * np.arange(segments) / segments
    ring_xyz = np.stack([r[1:-1, None] * np.cos(theta), r[1:-1, None] * np.sin(theta),
                         np.broadcast_to(z[1:-1, None], (rings, segments))], axis=-1)
    vertices = np.concatenate([[[0.0, 0.0, z[0]]], ring_xyz.reshape(-1, 3),
                               [[0.0, 0.0, z[-1]]]])
    top = len(vertices) - 1
    j = np.arange(segments)
    jn = (j + 1) % segments
    faces = [np.stack([np.zeros(segments, np.int64), 1 + jn, 1 + j], axis=1)]  # bottom fan
    for m in range(rings - 1):  # (a, b, c), (a, c, d) per quad; outward for a CCW profile
        a, b = 1 + m * segments + j, 1 + m * segments + jn
        c, d = b + segments, a + segments
        faces += [np.stack([a, b, c], axis=1), np.stack([a, c, d], axis=1)]
    last = 1 + (rings - 1) * segments
    faces.append(np.stack([last + j, last + jn, np.full(segments, top)], axis=1))  # top fan
    return vertices, np.concatenate(faces).astype(np.int64)


def triangulate_polygon(poly: np.ndarray) -> np.ndarray:
    """(N - 2, 3) int64 triangles of a simple counter-clockwise polygon (ear clipping), each
    counter-clockwise.

    Args:
        poly: (N, 2) x/y vertices in any unit, N >= 3, counter-clockwise, no repeated closing
            vertex.
    """
    poly = np.asarray(poly, np.float64)
    if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3:
        raise InputError(f"poly: expected (N, 2) with N >= 3, got {poly.shape}")
    if polygon_area(poly) <= 0:
        raise InputError("poly: expected a counter-clockwise polygon (positive area)")
    idx = list(range(len(poly)))
    tris = []
    scale = float(np.abs(poly).max()) or 1.0
    eps = 1e-12 * scale * scale
    while len(idx) > 3:
        n = len(idx)
        best, best_cross = None, -np.inf
        for k in range(n):
            p, i, q = idx[k - 1], idx[k], idx[(k + 1) % n]
            cross = _cross2(poly[i] - poly[p], poly[q] - poly[i])
            if cross <= eps:
                continue  # reflex or flat corner: not an ear
            others = [o for o in idx if o not in (p, i, q)]
            if others and _inside_triangle(poly[others], poly[p], poly[i], poly[q]).any():
                continue
            best = k
            break
        if best is None:  # numerically stuck (nearly collinear run): clip the most convex corner
            for k in range(n):
                p, i, q = idx[k - 1], idx[k], idx[(k + 1) % n]
                cross = _cross2(poly[i] - poly[p], poly[q] - poly[i])
                if cross > best_cross:
                    best, best_cross = k, cross
        tris.append((idx[best - 1], idx[best], idx[(best + 1) % n]))
        del idx[best]
    tris.append(tuple(idx))
    return np.asarray(tris, np.int64)


def _cross2(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _inside_triangle(pts: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(M,) bool: which of the (M, 2) points lie inside or on the CCW triangle a, b, c."""
    def side(p, q):
        return (q[0] - p[0]) * (pts[:, 1] - p[1]) - (q[1] - p[1]) * (pts[:, 0] - p[0])
    return (side(a, b) >= 0) & (side(b, c) >= 0) & (side(c, a) >= 0)


def polygon_area(poly: np.ndarray) -> float:
    """Signed area of an (N, 2) polygon (positive when counter-clockwise)."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def extrude(poly: np.ndarray, z0: float, z1: float) -> tuple[np.ndarray, np.ndarray]:
    """A closed prism: the (N, 2) counter-clockwise polygon (metres) swept from ``z0`` to ``z1``.

    Returns:
        vertices (2N, 3) metres (bottom ring then top ring), faces (F, 3) int64, outward.
    """
    poly = np.asarray(poly, np.float64)
    if not z1 > z0:
        raise InputError(f"z1: must be above z0, got {z0} and {z1}")
    n = len(poly)
    tri = triangulate_polygon(poly)
    vertices = np.concatenate([np.column_stack([poly, np.full(n, z0)]),
                               np.column_stack([poly, np.full(n, z1)])])
    a = np.arange(n)
    b = (a + 1) % n
    sides = np.concatenate([np.stack([a, b, b + n], 1), np.stack([a, b + n, a + n], 1)])
    faces = np.concatenate([tri[:, ::-1], tri + n, sides])
    return vertices, faces.astype(np.int64)


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Signed volume (cubic metres) enclosed by a closed mesh: positive when outward."""
    tri = np.asarray(vertices, np.float64)[np.asarray(faces)]
    return float(np.einsum("fi,fi->f", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


def concatenate(parts: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """One mesh of several (vertices (V_i, 3), faces (F_i, 3)) parts, indices offset."""
    vs, fs, offset = [], [], 0
    for v, f in parts:
        vs.append(np.asarray(v, np.float64))
        fs.append(np.asarray(f, np.int64) + offset)
        offset += len(v)
    return np.concatenate(vs), np.concatenate(fs)


def split_creases(vertices: np.ndarray, faces: np.ndarray,
                  angle_deg: float = 35.0) -> tuple[np.ndarray, np.ndarray]:
    """A copy of the mesh whose vertices are duplicated along sharp edges, so that normals
    averaged per vertex stay crisp there (the same surface, for rendering).

    Two faces sharing an edge keep sharing its vertices when their normals differ by less than
    ``angle_deg``; corners of one vertex are merged across such edges only.

    Args:
        vertices: (V, 3). faces: (F, 3) int64. angle_deg: crease angle in degrees.

    Returns:
        vertices (V', 3) with V' >= V, faces (F, 3) into them (same order and orientation).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    vertices, faces = np.asarray(vertices, np.float64), np.asarray(faces, np.int64)
    tri = vertices[faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
    nf = len(faces)
    # each directed edge (corner k -> k+1) with its face and corner numbers (corner = 3 f + k)
    e_from, e_to = faces.reshape(-1), np.roll(faces, -1, axis=1).reshape(-1)
    corner = np.arange(3 * nf)
    corner_next = (corner // 3) * 3 + (corner % 3 + 1) % 3
    key = np.minimum(e_from, e_to) * (len(vertices) + 1) + np.maximum(e_from, e_to)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    same = np.flatnonzero(ks[1:] == ks[:-1])  # consecutive pairs sharing an undirected edge
    i, j = order[same], order[same + 1]
    smooth = np.einsum("ij,ij->i", fn[i // 3], fn[j // 3]) > np.cos(np.radians(angle_deg))
    i, j = i[smooth], j[smooth]
    # half-edge i runs from corner i (vertex e_from[i]) to corner_next[i] (vertex e_to[i]); join
    # each with the corner of the same vertex in the other face
    cu = np.where(e_from[j] == e_from[i], j, corner_next[j])
    cw = np.where(e_from[j] == e_to[i], j, corner_next[j])
    join_u, join_v = np.concatenate([i, corner_next[i]]), np.concatenate([cu, cw])
    graph = coo_matrix((np.ones(len(join_u)), (join_u, join_v)), shape=(3 * nf, 3 * nf))
    _, label = connected_components(graph, directed=False)
    # number the groups in order of first use, so the output is a pure function of the input
    _, first, inverse = np.unique(label, return_index=True, return_inverse=True)
    rank = np.empty(len(first), np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    new_index = rank[inverse]
    new_vertices = np.empty((len(first), 3))
    new_vertices[new_index] = vertices[faces.reshape(-1)]
    return new_vertices, new_index.reshape(-1, 3)


def label_uvs(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3, 2) texture coordinates per face corner that wrap a label around the z axis.

    Side faces (normal within 60 degrees of horizontal) get u = azimuth / 2 pi (one turn = one
    texture width, unwrapped per face across the seam, so u may exceed 1) and v = height over
    the object's height; top and bottom faces a planar x/y projection. The texture repeats.
    """
    vertices, faces = np.asarray(vertices, np.float64), np.asarray(faces, np.int64)
    tri = vertices[faces]  # (F, 3, 3)
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    centre = 0.5 * (lo + hi)
    height = max(hi[2] - lo[2], 1e-9)
    extent = max(float((hi - lo)[:2].max()), 1e-9)
    rel = tri - centre
    az = np.arctan2(rel[..., 1], rel[..., 0]) / (2 * np.pi)  # (F, 3) in (-0.5, 0.5]
    on_axis = np.hypot(rel[..., 0], rel[..., 1]) < 1e-9 * extent
    face_az = np.arctan2(rel[..., 1].mean(1), rel[..., 0].mean(1)) / (2 * np.pi)
    az = np.where(on_axis, face_az[:, None], az)
    az = np.where(az - az.min(axis=1, keepdims=True) > 0.5, az - 1.0, az)  # unwrap the seam
    az = az - np.floor(az.min(axis=1, keepdims=True))  # into [0, 1) at its smallest corner
    side = np.column_stack([az.ravel(), ((tri[..., 2] - lo[2]) / height).ravel()]).reshape(
        -1, 3, 2)
    planar = (rel[..., :2] / extent + 0.5)  # (F, 3, 2)
    is_side = np.abs(fn[:, 2]) < np.cos(np.radians(30.0))
    return np.where(is_side[:, None, None], side, planar).astype(np.float32)


# -- shapes (metres, axis z, not yet centred) ------------------------------------------------

def _box(dx: float, dy: float, dz: float):
    rect = np.array([[-dx, -dy], [dx, -dy], [dx, dy], [-dx, dy]]) / 2
    return extrude(rect, -dz / 2, dz / 2)


def _cylinder(radius: float, height: float, segments: int = SEGMENTS):
    return lathe([0, radius, radius, 0], [0, 0, height, height], segments)


def _cone(r_bottom: float, r_top: float, height: float, segments: int = SEGMENTS):
    if r_top <= 0:
        return lathe([0, r_bottom, 0], [0, 0, height], segments)
    return lathe([0, r_bottom, r_top, 0], [0, 0, height, height], segments)


def _capsule(radius: float, length: float, rings: int = 8, segments: int = SEGMENTS):
    """Cylinder of ``length`` between two hemispheres of ``radius`` (total length + 2 r)."""
    a = np.linspace(-np.pi / 2, 0, rings + 1)
    r = np.concatenate([radius * np.cos(a), radius * np.cos(a[::-1])])
    z = np.concatenate([radius * np.sin(a), length + radius * np.sin(-a[::-1])])
    r[0] = r[-1] = 0.0  # exactly on the axis (cos(pi / 2) is not 0 in floating point)
    return lathe(r, z, segments)


def _ellipsoid(ax: float, ay: float, az: float, rings: int = 16, segments: int = SEGMENTS):
    a = np.linspace(-np.pi / 2, np.pi / 2, rings + 1)
    r, z = np.cos(a), np.sin(a)
    r[0] = r[-1] = 0.0
    v, f = lathe(r, z, segments)
    return v * np.array([ax, ay, az]), f


def _regular_polygon(n: int, radius: float, phase: float = 0.0) -> np.ndarray:
    t = phase + 2 * np.pi * np.arange(n) / n
    return radius * np.column_stack([np.cos(t), np.sin(t)])


def _rounded_rectangle(w: float, h: float, radius: float, per_corner: int = 6) -> np.ndarray:
    centres = np.array([[w / 2 - radius, h / 2 - radius], [-w / 2 + radius, h / 2 - radius],
                        [-w / 2 + radius, -h / 2 + radius], [w / 2 - radius, -h / 2 + radius]])
    pts = []
    for k, c in enumerate(centres):
        t = np.linspace(k * np.pi / 2, (k + 1) * np.pi / 2, per_corner + 1)
        pts.append(c + radius * np.column_stack([np.cos(t), np.sin(t)]))
    return np.concatenate(pts)


def _convex_hull_2d(pts: np.ndarray) -> np.ndarray:
    """(H, 2) counter-clockwise convex hull of (N, 2) points (monotone chain)."""
    pts = pts[np.lexsort((pts[:, 1], pts[:, 0]))]

    def half(points):
        out = []
        for p in points:
            while len(out) >= 2 and _cross2(out[-1] - out[-2], p - out[-2]) <= 0:
                out.pop()
            out.append(p)
        return out
    lower, upper = half(pts), half(pts[::-1])
    return np.asarray(lower[:-1] + upper[:-1])


def _random_outline(rng: np.random.Generator, size: float) -> np.ndarray:
    """(N, 2) counter-clockwise random simple polygon about ``size`` across: a radial outline
    (often non-convex), an irregular star, an L shape or the convex hull of random points."""
    kind = int(rng.integers(4))
    if kind == 0:  # radial: sorted random angles, random radii
        n = int(rng.integers(5, 13))
        t = (np.arange(n) + rng.uniform(-0.35, 0.35, n)) * 2 * np.pi / n  # increasing
        rad = rng.uniform(0.45, 1.0, n) * size / 2
        poly = np.column_stack([rad * np.cos(t), rad * np.sin(t)])
    elif kind == 1:  # star with jittered tips (no rotational symmetry)
        n = int(rng.integers(4, 9))
        t = (np.arange(2 * n) + rng.uniform(-0.25, 0.25, 2 * n)) * np.pi / n
        inner = rng.uniform(0.35, 0.65)
        rad = np.where(np.arange(2 * n) % 2 == 0, 1.0, inner) * rng.uniform(0.8, 1.0, 2 * n)
        poly = size / 2 * np.column_stack([rad * np.cos(t), rad * np.sin(t)])
    elif kind == 2:  # L: two arms of different lengths and widths
        a, b = size * rng.uniform(0.7, 1.0), size * rng.uniform(0.4, 0.8)
        wa, wb = size * rng.uniform(0.2, 0.4), size * rng.uniform(0.15, 0.35)
        poly = np.array([[0, 0], [a, 0], [a, wa], [wb, wa], [wb, b], [0, b]])
    else:  # convex hull of random points
        pts = rng.normal(size=(int(rng.integers(6, 16)), 2)) * rng.uniform(0.5, 1.0, 2)
        poly = _convex_hull_2d(pts)
        poly *= size / max(float(np.ptp(poly, axis=0).max()), 1e-9)
    if polygon_area(poly) < 0:
        poly = poly[::-1]
    return poly - poly.mean(axis=0)


def _smooth_curve(rng: np.random.Generator, t: np.ndarray, terms: int, amplitude: float):
    """(len(t),) smooth random function of t in [0, 1]: a few low-frequency sinusoids."""
    out = np.zeros_like(t)
    for k in range(1, terms + 1):
        out += rng.normal(0, amplitude / k) * np.sin(k * np.pi * t + rng.uniform(0, 2 * np.pi))
    return out


def _revolution_profile(rng: np.random.Generator, height: float, radius: float):
    """(r, z) profile of a bottle, vase (solid) or cup/bowl (with a cavity), metres."""
    kind = int(rng.integers(4))
    n = 24
    t = np.linspace(0, 1, n)
    if kind == 0:  # bottle: body, smooth shoulder, neck
        neck = radius * rng.uniform(0.25, 0.5)
        t1, t2 = rng.uniform(0.4, 0.65), rng.uniform(0.7, 0.85)
        s = np.clip((t - t1) / (t2 - t1), 0, 1)
        r = radius + (neck - radius) * (0.5 - 0.5 * np.cos(np.pi * s))
        r = r * (1 + 0.06 * _smooth_curve(rng, t, 2, 1.0) * (1 - s))  # a gently waisted body
        return np.concatenate([[0], r, [0]]), np.concatenate([[0], t * height, [height]])
    if kind == 1:  # vase: random smooth radius
        r = radius * np.clip(0.75 + _smooth_curve(rng, t, 3, 0.25), 0.3, 1.0)
        return np.concatenate([[0], r, [0]]), np.concatenate([[0], t * height, [height]])
    # cup (kind 2) or bowl (kind 3): outer wall, rim, inner wall, cavity floor
    wall = max(MIN_THICKNESS_M, radius * rng.uniform(0.06, 0.15))
    floor = max(MIN_THICKNESS_M, height * rng.uniform(0.08, 0.2))
    if kind == 2:
        outer = radius * (rng.uniform(0.7, 1.0) + (1 - 0.85) * t + 0.03 * _smooth_curve(
            rng, t, 2, 1.0))
    else:
        outer = radius * (rng.uniform(0.35, 0.55) + (1 - 0.45) * np.sin(0.5 * np.pi * t))
    outer = np.maximum(outer, wall + 2 * MIN_THICKNESS_M)
    z_out = t * height
    inner_t = t[t * height > floor][::-1]  # from the rim down to just above the floor
    inner = np.interp(inner_t, t, outer) - wall
    r = np.concatenate([[0], outer, inner, [inner[-1] * 0.5, 0]])
    z = np.concatenate([[0], z_out, inner_t * height, [floor, floor]])
    return r, z


def _place(v: np.ndarray, rng: np.random.Generator, centre: np.ndarray) -> np.ndarray:
    """Vertices turned by a random rotation about their bounding-box centre, moved to centre."""
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    c = 0.5 * (v.min(axis=0) + v.max(axis=0))
    return (v - c) @ R.T + centre


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


# -- families --------------------------------------------------------------------------------

def _family_box(rng):
    size = _log_uniform(rng, 0.04, 0.2)
    sides = size * np.concatenate([[1.0], rng.uniform(0.3, 1.0, 2)])
    sides = np.maximum(sides[rng.permutation(3)], 0.012)
    return _box(*sides), True


def _family_cylinder(rng):
    size = _log_uniform(rng, 0.04, 0.2)
    aspect = _log_uniform(rng, 0.35, 3.0)  # height / diameter
    d, h = (size, size * aspect) if aspect < 1 else (size / aspect, size)
    return _cylinder(max(d, 0.012) / 2, max(h, 0.012)), True


def _family_cone(rng):
    size = _log_uniform(rng, 0.04, 0.2)
    r0 = size / 2 * rng.uniform(0.4, 1.0)
    r1 = 0.0 if rng.random() < 0.4 else r0 * rng.uniform(0.2, 0.8)
    return _cone(r0, r1, max(size * rng.uniform(0.5, 1.0), 0.015)), True


def _family_capsule(rng):
    size = _log_uniform(rng, 0.04, 0.2)
    radius = size * rng.uniform(0.12, 0.35)
    return _capsule(max(radius, 0.006), size - 2 * radius), True


def _family_ellipsoid(rng):
    size = _log_uniform(rng, 0.04, 0.18)
    kind = rng.random()
    if kind < 0.15:
        axes = np.full(3, size / 2)  # sphere
    elif kind < 0.5:
        a, c = size / 2, size / 2 * rng.uniform(0.3, 0.9)
        axes = np.array([a, a, c]) if rng.random() < 0.5 else np.array([c, c, a])  # spheroid
    else:
        axes = size / 2 * np.concatenate([[1.0], rng.uniform(0.35, 0.95, 2)])
    return _ellipsoid(*np.maximum(axes, 0.006)), True


def _family_revolution(rng):
    height = _log_uniform(rng, 0.05, 0.22)
    radius = height / 2 * _log_uniform(rng, 0.35, 1.6)
    radius = float(np.clip(radius, 0.015, 0.11))
    return lathe(*_revolution_profile(rng, height, radius)), True


def _family_prism(rng):
    size = _log_uniform(rng, 0.04, 0.2)
    n = int(rng.integers(3, 9))
    h = max(size * rng.uniform(0.2, 1.2), 0.012)
    return extrude(_regular_polygon(n, size / 2, rng.uniform(0, np.pi)), 0.0, h), True


def _family_extrusion(rng):
    size = _log_uniform(rng, 0.05, 0.2)
    poly = _random_outline(rng, size)
    h = max(size * rng.uniform(0.15, 0.7), 0.01)
    return extrude(poly, 0.0, h), False


_PARTS = ("box", "cylinder", "ellipsoid", "cone", "capsule")


def _part(rng, kind: str, size: float):
    if kind == "box":
        return _box(*(size * rng.uniform(0.35, 1.0, 3)))
    if kind == "cylinder":
        return _cylinder(size / 2 * rng.uniform(0.3, 1.0), size * rng.uniform(0.4, 1.0))
    if kind == "ellipsoid":
        return _ellipsoid(*(size / 2 * rng.uniform(0.4, 1.0, 3)), rings=12, segments=24)
    if kind == "cone":
        return _cone(size / 2 * rng.uniform(0.4, 1.0), 0.0, size * rng.uniform(0.5, 1.0))
    radius = size * rng.uniform(0.15, 0.3)
    return _capsule(radius, size - 2 * radius, rings=6, segments=24)


def _family_composite(rng):
    base_size = 1.0  # unit sizes, scaled to the drawn size at the end
    base_kind = _PARTS[int(rng.integers(len(_PARTS)))]
    bv, bf = _part(rng, base_kind, base_size)
    bv = _place(bv, rng, np.zeros(3))
    half = 0.5 * (bv.max(axis=0) - bv.min(axis=0))
    parts = [(bv, bf)]
    for _ in range(int(rng.integers(1, 4))):
        kind = _PARTS[int(rng.integers(len(_PARTS)))]
        size = base_size * rng.uniform(0.35, 0.8)
        v, f = _part(rng, kind, size)
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        # the part's centre on the base's bounding ellipsoid: the two overlap, the part sticks out
        centre = d * half * rng.uniform(0.6, 0.95)
        parts.append((_place(v, rng, centre), f))
    v, f = concatenate(parts)
    target = _log_uniform(rng, 0.05, 0.22)
    return (v * target / float(np.ptp(v, axis=0).max()), f), False


def _family_flat(rng):
    kind = int(rng.integers(4))
    size = _log_uniform(rng, 0.05, 0.22)
    thick = rng.uniform(MIN_THICKNESS_M, 0.012)
    if kind == 0:  # thin disc
        return _cylinder(size / 2, thick), True
    if kind == 1:  # plate: a flat foot, a sloped wall of constant thickness, a rim
        radius = size / 2
        foot = radius * rng.uniform(0.45, 0.75)
        rise = thick + rng.uniform(0.004, 0.02)
        slope = np.arctan2(rise, radius - foot)
        lift = thick / np.cos(slope)  # vertical offset giving the wall ``thick`` across
        inner_foot = foot - (lift - thick) / np.tan(slope)
        r = [0, foot, radius, radius, inner_foot, 0]
        z = [0, 0, rise, rise + lift, thick, thick]
        return lathe(r, z), True
    if kind == 2:  # card with rounded corners
        w, h = size, size * rng.uniform(0.45, 0.85)
        corner = min(w, h) * rng.uniform(0.03, 0.15)
        return extrude(_rounded_rectangle(w, h, corner), 0.0, thick), True
    return extrude(_random_outline(rng, size), 0.0, thick), False  # irregular tag


_GENERATORS = {
    "box": _family_box, "cylinder": _family_cylinder, "cone": _family_cone,
    "capsule": _family_capsule, "ellipsoid": _family_ellipsoid,
    "revolution": _family_revolution, "prism": _family_prism, "extrusion": _family_extrusion,
    "composite": _family_composite, "flat": _family_flat,
}


def make_object(family: str, seed: int) -> tuple[np.ndarray, np.ndarray, bool]:
    """The mesh of object ``seed`` of ``family`` (a pure function of both).

    Args:
        family: one of :data:`FAMILIES`.
        seed: integer >= 0.

    Returns:
        vertices (V, 3) float64 metres, centred on the bounding-box centre, largest extent in
        :data:`SIZE_RANGE_M`; faces (F, 3) int64, counter-clockwise seen from outside;
        symmetric: whether a non-trivial rotation maps the shape onto itself (module docstring).

    Raises:
        InputError: unknown family, or a seed that is not a non-negative integer.
    """
    if family not in _GENERATORS:
        raise InputError(f"family: expected one of {', '.join(FAMILIES)}, got {family!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed: expected an integer >= 0, got {seed!r}")
    rng = np.random.default_rng([FAMILIES.index(family), int(seed)])
    (vertices, faces), symmetric = _GENERATORS[family](rng)
    vertices = vertices - 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    largest = float(np.ptp(vertices, axis=0).max())
    lo, hi = SIZE_RANGE_M
    if not lo <= largest <= hi:  # a rare draw at the edge of a range: shrink or grow it
        vertices = vertices * (np.clip(largest, lo * 1.05, hi * 0.95) / largest)
    return vertices, faces, bool(symmetric)
