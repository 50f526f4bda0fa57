"""Cluttered tabletop scenes in a headless PyBullet world.

A :class:`TabletopScene` owns one PyBullet DIRECT client. :meth:`TabletopScene.build` resets
the world and lays out a textured table top (its surface is the world plane z = 0), a target
object and distractors dropped around it, then lets physics settle them. Bodies are created from
:class:`~sim_scenes.objects.ObjectRecord` s with their procedural, uniform or native appearance.

Body frames: PyBullet reports a body's *inertial* frame; :meth:`object_pose` converts it to the
object (mesh) frame, which is what every ``T_cam_obj`` refers to.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass

import numpy as np

from coordar.geometry.transforms import (
    invert, make_transform, pose_to_transform, random_rotation, transform_points,
    transform_to_pose,
)
from coordar.types import RGBDView
from sim_scenes import textures
from sim_scenes.camera import Light, RenderOutput, render
from sim_scenes.objects import ObjectRecord, load_object_mesh, model_vertices


#: Number of distinct table-top and occluder textures (drawn per scene / per occluder).
TABLE_TEXTURES = 256
OCCLUDER_TEXTURES = 512


@dataclass(frozen=True)
class SceneConfig:
    """Layout of a tabletop scene.

    Attributes:
        distractors: (min, max) number of distractor objects around the target.
        distractor_ring: (min, max) distance of distractor centres from the target, in units of
            the sum of the two objects' radii.
        table_half_m: (min, max) half side of the square table top, metres.
        settle_steps: maximum physics steps (240 Hz) to let objects come to rest.
        texture_px: side of generated object textures.
    """

    distractors: tuple[int, int] = (2, 6)
    distractor_ring: tuple[float, float] = (1.05, 2.5)
    table_half_m: tuple[float, float] = (0.6, 1.0)
    settle_steps: int = 240
    texture_px: int = 128


@dataclass
class _VisualData:
    obj_path: str  # OBJ file in metres, object frame, with the UVs to use
    texture_path: str | None
    color: tuple[float, float, float, float]
    centroid: np.ndarray  # (3,) mean vertex, metres, object frame


_VISUAL_CACHE: dict[str, _VisualData] = {}


def _visual_data(record: ObjectRecord, texture_px: int) -> _VisualData:
    """The visual of a record as a cached OBJ file (metres, object frame) plus its texture.

    Procedural UVs are tri-planar: each triangle is projected on the axis plane facing its
    normal and scaled by the object's largest extent, so the texture spans the object about
    once. Native UVs are the mesh's own; label textures use the mesh's own UVs where it has
    them (procedural objects wrap them around the z axis), tri-planar ones otherwise. The OBJ
    goes through a file because PyBullet's ``createVisualShape(vertices=...)`` keeps a
    reference to every list it is given (memory grows with each body); a file is parsed in
    C++ and nothing leaks.
    """
    # keyed by what defines the visual (two folders may both hold a "box.obj")
    key = repr((record.mesh_path, tuple(record.mesh_scale), record.texture, record.texture_seed,
                texture_px))
    data = _VISUAL_CACHE.get(key)
    if data is not None:
        return data
    mesh = load_object_mesh(record.mesh_path)
    scale = np.asarray(record.mesh_scale)
    verts = mesh.vertices * scale
    normals = mesh.vertex_normals() * np.sign(scale)
    texture_path, color = None, mesh.color
    if record.texture == "native" and mesh.corner_uvs is not None:
        uv = mesh.corner_uvs.astype(np.float64)  # (F, 3, 2), OBJ convention
        texture_path, color = mesh.texture_path, (1.0, 1.0, 1.0, 1.0)
    elif record.texture == "label" and mesh.corner_uvs is not None:
        uv = mesh.corner_uvs.astype(np.float64)  # a label wrapped by the mesh's own UVs
        texture_path = textures.texture_file("label", record.texture_seed, texture_px)
        color = (1.0, 1.0, 1.0, 1.0)
    else:
        rng = np.random.default_rng(record.texture_seed)
        tri = verts[mesh.faces]  # (F, 3, 3)
        fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        axis = np.abs(fn).argmax(axis=1)  # (F,) dominant normal axis
        lo, extent = verts.min(axis=0), float((verts.max(axis=0) - verts.min(axis=0)).max())
        repeat = rng.uniform(0.7, 1.6)
        planes = np.array([[1, 2], [0, 2], [0, 1]])[axis]  # (F, 2) the two in-plane axes
        rel = (tri - lo) / max(extent, 1e-9) * repeat  # (F, 3, 3)
        uv = np.take_along_axis(rel, planes[:, None, :].repeat(3, axis=1), axis=2)  # (F, 3, 2)
        uv += rng.random((3, 2))[axis][:, None, :]  # a random offset per projection plane
        if record.texture == "uniform":
            texture_path, color = None, textures.uniform_color(record.texture_seed)
        elif record.texture == "label":
            texture_path = textures.texture_file("label", record.texture_seed, texture_px)
            color = (1.0, 1.0, 1.0, 1.0)
        else:
            texture_path = textures.texture_file("object", record.texture_seed, texture_px)
            color = (1.0, 1.0, 1.0, 1.0)
    digest = hashlib.sha1(repr((record.mesh_path, record.mesh_scale, record.texture,
                                record.texture_seed)).encode()).hexdigest()[:16]
    obj_path = os.path.join(textures.cache_dir(), f"mesh_{digest}.obj")
    if not os.path.exists(obj_path):
        textures.write_atomic(obj_path, _obj_text(verts, normals, mesh.faces, uv).encode())
    data = _VisualData(obj_path=obj_path, texture_path=texture_path, color=color,
                       centroid=verts.mean(axis=0))
    _VISUAL_CACHE[key] = data
    return data


def _obj_text(verts: np.ndarray, normals: np.ndarray, faces: np.ndarray,
              corner_uvs: np.ndarray) -> str:
    """OBJ text: shared vertices and normals, one texture coordinate per face corner."""
    f1 = faces + 1
    t1 = np.arange(1, 3 * len(faces) + 1).reshape(-1, 3)
    lines = ["v %.7g %.7g %.7g" % tuple(v) for v in verts]
    lines += ["vn %.4f %.4f %.4f" % tuple(n) for n in normals]
    lines += ["vt %.5f %.5f" % tuple(t) for t in corner_uvs.reshape(-1, 2)]
    lines += ["f %d/%d/%d %d/%d/%d %d/%d/%d" % (a, ta, a, b, tb, b, c, tc, c)
              for (a, b, c), (ta, tb, tc) in zip(f1, t1)]
    return "\n".join(lines) + "\n"


@dataclass
class Body:
    """A spawned object: PyBullet body id, its record and the object->inertial offset."""

    body_id: int
    record: ObjectRecord
    T_obj_inertial: np.ndarray


class TabletopScene:
    """A PyBullet world holding one tabletop scene (see the module docstring).

    Args:
        config: layout parameters.
        client: an existing PyBullet client id to use; by default a new DIRECT client is made
            (and disconnected by :meth:`close`).
    """

    def __init__(self, config: SceneConfig | None = None, client: int | None = None):
        import pybullet as p

        self.config = config or SceneConfig()
        self._owns_client = client is None
        self.client = p.connect(p.DIRECT) if client is None else client
        self.table_id: int = -1
        self.target: Body | None = None
        self.distractors: list[Body] = []
        self.extras: list[int] = []
        self.light = Light()
        self.background_seed = 0
        self._textures: dict[str, int] = {}

    # -- construction ---------------------------------------------------------------------
    def reset(self) -> None:
        """Empty the world (bodies and textures); gravity on, 240 Hz steps."""
        import pybullet as p

        p.resetSimulation(physicsClientId=self.client)
        p.setGravity(0, 0, -9.81, physicsClientId=self.client)
        p.setPhysicsEngineParameter(fixedTimeStep=1 / 240, numSolverIterations=20,
                                    physicsClientId=self.client)
        self._textures = {}
        self.table_id, self.target, self.distractors, self.extras = -1, None, [], []

    def _texture_id(self, path: str) -> int:
        import pybullet as p

        tex = self._textures.get(path)
        if tex is None:
            tex = p.loadTexture(path, physicsClientId=self.client)
            self._textures[path] = tex
        return tex

    def add_table(self, rng: np.random.Generator) -> int:
        """A static textured table top whose upper surface is z = 0 (texture tiles ~25-60 cm)."""
        import pybullet as p

        half = rng.uniform(*self.config.table_half_m)
        thick = 0.02
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=[half, half, thick],
                                     physicsClientId=self.client)
        tile = rng.uniform(0.25, 0.6)
        n = 2 * half / tile
        v = [[-half, -half, 0], [half, -half, 0], [half, half, 0], [-half, half, 0]]
        off = rng.random(2)
        uv = [[off[0], off[1]], [off[0] + n, off[1]], [off[0] + n, off[1] + n],
              [off[0], off[1] + n]]
        vis = p.createVisualShape(p.GEOM_MESH, vertices=v, indices=[0, 1, 2, 0, 2, 3], uvs=uv,
                                  normals=[[0, 0, 1]] * 4, visualFramePosition=[0, 0, thick],
                                  physicsClientId=self.client)
        yaw = rng.uniform(0, 2 * np.pi)
        self.table_id = p.createMultiBody(
            0, col, vis, basePosition=[0, 0, -thick],
            baseOrientation=p.getQuaternionFromEuler([0, 0, yaw]), physicsClientId=self.client)
        # a finite set of table textures keeps each worker's texture cache bounded
        path = textures.texture_file("table", int(rng.integers(TABLE_TEXTURES)), 256)
        p.changeVisualShape(self.table_id, -1, textureUniqueId=self._texture_id(path),
                            rgbaColor=[1, 1, 1, 1], physicsClientId=self.client)
        p.changeDynamics(self.table_id, -1, lateralFriction=0.8, physicsClientId=self.client)
        return self.table_id

    def spawn(self, record: ObjectRecord, T_world_obj: np.ndarray, static: bool = False) -> Body:
        """Create a body for ``record`` with its object frame at ``T_world_obj``."""
        import pybullet as p

        vd = _visual_data(record, self.config.texture_px)
        vis = p.createVisualShape(p.GEOM_MESH, fileName=vd.obj_path, rgbaColor=list(vd.color),
                                  physicsClientId=self.client)
        col = self._collision_shape(record)
        T_obj_inertial = make_transform(np.eye(3), vd.centroid)
        pos, orn = transform_to_pose(np.asarray(T_world_obj) @ T_obj_inertial)
        body = p.createMultiBody(
            0.0 if static else record.mass_kg, col, vis, basePosition=pos.tolist(),
            baseOrientation=orn.tolist(), baseInertialFramePosition=vd.centroid.tolist(),
            physicsClientId=self.client)
        if vd.texture_path is not None:
            p.changeVisualShape(body, -1, textureUniqueId=self._texture_id(vd.texture_path),
                                physicsClientId=self.client)
        p.changeDynamics(body, -1, lateralFriction=0.9, spinningFriction=0.001,
                         rollingFriction=0.0005, physicsClientId=self.client)
        return Body(body, record, T_obj_inertial)

    def _collision_shape(self, record: ObjectRecord) -> int:
        import pybullet as p

        T = np.asarray(record.T_mesh_collision, dtype=np.float64)
        pos, orn = transform_to_pose(T)
        kw = dict(collisionFramePosition=pos.tolist(), collisionFrameOrientation=orn.tolist(),
                  physicsClientId=self.client)
        spec = record.collision
        if spec and spec[0] == "box":
            return p.createCollisionShape(p.GEOM_BOX, halfExtents=list(spec[1:4]), **kw)
        if spec and spec[0] == "mesh":
            return p.createCollisionShape(p.GEOM_MESH, fileName=spec[1], meshScale=list(spec[2:5]),
                                          **kw)
        return p.createCollisionShape(p.GEOM_MESH, fileName=record.mesh_path,
                                      meshScale=list(record.mesh_scale), **kw)

    def object_pose(self, body: Body) -> np.ndarray:
        """``T_world_obj`` of a body, from the physics state."""
        import pybullet as p

        pos, orn = p.getBasePositionAndOrientation(body.body_id, physicsClientId=self.client)
        return pose_to_transform(pos, orn) @ invert(body.T_obj_inertial)

    def build(self, target: ObjectRecord, rng: np.random.Generator,
              distractor_pool: list[ObjectRecord] = (),
              target_rotation: np.ndarray | None = None) -> None:
        """Reset and lay out a scene: table, target near the origin, distractors, settled.

        Args:
            target: the target object.
            rng: all randomness of the layout comes from it.
            distractor_pool: objects to draw distractors from (excluding the target's name).
            target_rotation: initial 3x3 world rotation of the target before it falls
                (default uniformly random).
        """
        self.reset()
        self.add_table(rng)
        self.light = Light.random(rng)
        self.background_seed = int(rng.integers(1 << 31))
        R = random_rotation(rng) if target_rotation is None else np.asarray(target_rotation)
        xy = rng.uniform(-0.05, 0.05, size=2)
        self.target = self.spawn(target, self._drop_pose(target, R, xy, rng))
        pool = [r for r in distractor_pool if r.name != target.name]
        n = int(rng.integers(self.config.distractors[0], self.config.distractors[1] + 1))
        placed = [(xy, target.diameter_m / 2)]
        for _ in range(n if pool else 0):
            rec = pool[int(rng.integers(len(pool)))]
            r_d = rec.diameter_m / 2
            for _try in range(10):
                dist = rng.uniform(*self.config.distractor_ring) * (target.diameter_m / 2 + r_d)
                ang = rng.uniform(0, 2 * np.pi)
                pxy = xy + dist * np.array([np.cos(ang), np.sin(ang)])
                if all(np.linalg.norm(pxy - q) > 0.9 * (r_d + rq) for q, rq in placed):
                    break
            placed.append((pxy, r_d))
            self.distractors.append(
                self.spawn(rec, self._drop_pose(rec, random_rotation(rng), pxy, rng)))
        self.settle()

    def _drop_pose(self, record: ObjectRecord, R: np.ndarray, xy: np.ndarray,
                   rng: np.random.Generator) -> np.ndarray:
        """Pose with rotation ``R`` whose lowest point is 2-15 mm above the table at ``xy``."""
        verts = model_vertices(record) @ R.T
        z = -verts[:, 2].min() + rng.uniform(0.002, 0.015)
        return make_transform(R, [xy[0], xy[1], z])

    def settle(self) -> int:
        """Step physics until every body rests (or ``settle_steps``); returns the steps taken."""
        import pybullet as p

        bodies = [b.body_id for b in ([self.target] if self.target else []) + self.distractors]
        steps = 0
        while steps < self.config.settle_steps:
            for _ in range(24):
                p.stepSimulation(physicsClientId=self.client)
            steps += 24
            if steps >= 72 and all(
                    max(np.abs(p.getBaseVelocity(b, physicsClientId=self.client)[0]).max(),
                        0.05 * np.abs(p.getBaseVelocity(b, physicsClientId=self.client)[1]).max())
                    < 0.01 for b in bodies):
                break
        return steps

    def target_center(self) -> np.ndarray:
        """(3,) world position of the target mesh's centroid (a good camera look-at point)."""
        assert self.target is not None, "build() a scene first"
        vd = _visual_data(self.target.record, self.config.texture_px)
        return transform_points(self.object_pose(self.target), vd.centroid[None])[0]

    # -- occluders -------------------------------------------------------------------------
    def add_occluder(self, T_world_cam: np.ndarray, rng: np.random.Generator,
                     pool: list[ObjectRecord] = ()) -> int:
        """Stand a static textured box or cylinder on the table between the camera and the
        target, sized to cover part of it from this camera; returns its body id."""
        import pybullet as p

        assert self.target is not None, "build() a scene first"
        rec = self.target.record
        T_world_obj = self.object_pose(self.target)
        c = transform_points(T_world_obj, _visual_data(rec, self.config.texture_px)
                             .centroid[None])[0]
        eye = np.asarray(T_world_cam)[:3, 3]
        to_cam = eye - c
        horiz = np.array([to_cam[0], to_cam[1], 0.0])
        hn = np.linalg.norm(horiz)
        h = horiz / hn if hn > 1e-6 else np.array([1.0, 0, 0])
        side = np.array([-h[1], h[0], 0.0])
        r_t = rec.diameter_m / 2
        width = rng.uniform(0.5, 1.3) * rec.diameter_m
        depth_o = rng.uniform(0.2, 0.8) * rec.diameter_m
        D = min(r_t * 0.8 + depth_o / 2 + rng.uniform(0.005, 0.05), 0.9 * hn)
        lateral = rng.uniform(-0.7, 0.7) * (r_t + width / 2)
        base = c + h * D + side * lateral
        # height of the sight line from the eye to the target centre above `base`
        t = D / max(hn, 1e-6)
        z_line = c[2] + t * to_cam[2]
        height = float(np.clip(z_line + rng.uniform(-0.8, 0.6) * r_t, 0.02, 0.4))
        yaw = np.arctan2(h[1], h[0])
        orn = p.getQuaternionFromEuler([0, 0, yaw])
        if rng.random() < 0.5:
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[depth_o / 2, width / 2, height / 2],
                                      physicsClientId=self.client)
        else:
            vis = p.createVisualShape(p.GEOM_CYLINDER, radius=width / 2, length=height,
                                      physicsClientId=self.client)
        body = p.createMultiBody(0, -1, vis, basePosition=[base[0], base[1], height / 2],
                                 baseOrientation=orn, physicsClientId=self.client)
        path = textures.texture_file("object", 10_000_000 + int(rng.integers(OCCLUDER_TEXTURES)),
                                     64)
        p.changeVisualShape(body, -1, textureUniqueId=self._texture_id(path),
                            rgbaColor=[1, 1, 1, 1], physicsClientId=self.client)
        self.extras.append(body)
        return body

    def remove(self, body_id: int) -> None:
        """Remove a body (e.g. an occluder) from the world."""
        import pybullet as p

        p.removeBody(body_id, physicsClientId=self.client)
        if body_id in self.extras:
            self.extras.remove(body_id)

    # -- rendering -------------------------------------------------------------------------
    def render(self, T_world_cam: np.ndarray, K: np.ndarray, width: int, height: int,
               light: Light | None = None) -> RenderOutput:
        """RGB, z-depth and segmentation; background pixels painted with the scene's random
        backdrop (depth 0 there)."""
        zs = transform_points(invert(T_world_cam), np.zeros((1, 3)))[0, 2]
        dist = float(np.linalg.norm(np.asarray(T_world_cam)[:3, 3]))
        out = render(self.client, T_world_cam, K, width, height, near=0.02,
                     far=max(3.0, dist + 3.0 + abs(zs)), light=light or self.light)
        bg = out.seg < 0
        if bg.any():
            rng = np.random.default_rng(self.background_seed)
            color = textures.random_palette(rng, 2)
            ramp = np.linspace(0, 1, height, dtype=np.float32)[:, None, None]
            back = ((color[0] * (1 - ramp) + color[1] * ramp) * 255).astype(np.uint8)
            out.rgb[bg] = np.broadcast_to(back, (height, width, 3))[bg]
        return out

    def view(self, T_world_cam: np.ndarray, K: np.ndarray, width: int, height: int,
             light: Light | None = None, noise=None, rng: np.random.Generator | None = None
             ) -> RGBDView:
        """A full-frame :class:`~coordar.types.RGBDView` of the target: rgb, z-depth, the
        target's visible mask, ``K``, ``T_cam_obj`` and ``T_world_cam``.

        Args:
            T_world_cam: 4x4 OpenCV camera pose. K: 3x3 intrinsics for ``width`` x ``height``.
            light: lighting (default the scene's random light).
            noise: optional :class:`~sim_scenes.noise.DepthNoise` applied to the depth
                (with ``rng``, default seeded 0).

        Raises:
            coordar.errors.InputError: when the target is not visible from this camera.
        """
        assert self.target is not None, "build() a scene first"
        out = self.render(T_world_cam, K, width, height, light)
        depth = out.depth
        if noise is not None:
            depth = noise.apply(depth, rng if rng is not None else np.random.default_rng(0))
        T_cam_obj = invert(T_world_cam) @ self.object_pose(self.target)
        return RGBDView(rgb=out.rgb, depth=depth, mask=out.seg == self.target.body_id, K=K,
                        T_cam_obj=T_cam_obj, T_world_cam=np.asarray(T_world_cam, dtype=np.float64))

    def close(self) -> None:
        """Disconnect the client if this scene created it."""
        import pybullet as p

        if self._owns_client and self.client is not None and self.client >= 0:
            try:
                p.disconnect(physicsClientId=self.client)
            except Exception:
                pass
            self.client = -1

    def __enter__(self) -> "TabletopScene":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def build_scene(target: ObjectRecord, seed: int = 0, distractors: list[ObjectRecord] = (),
                config: SceneConfig | None = None, client: int | None = None,
                target_rotation: np.ndarray | None = None) -> TabletopScene:
    """A settled cluttered tabletop scene with ``target`` near the world origin.

    Args:
        target: the target object. seed: all layout randomness.
        distractors: pool to draw distractor objects from (none when empty).
        config: layout parameters. client: existing PyBullet client (default: a new one,
            disconnected by ``scene.close()``).
        target_rotation: initial 3x3 rotation of the target before it falls.
    """
    scene = TabletopScene(config, client=client)
    scene.build(target, np.random.default_rng(seed), list(distractors), target_rotation)
    return scene
