"""Tiny PyBullet worlds made by our own code: a table plane, a Panda and a box (no downloads)."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from coordar.geometry.transforms import invert, look_at, make_transform, pose_to_transform
from coordar.types import RGBDView
from graspkit.robot import PandaRobot, configure_physics
from sim_scenes.camera import render

ROBOT_BASE = make_transform(np.eye(3), [-0.5, 0.0, 0.0])


def box_body(client: int, half_extents, position, yaw: float = 0.0, mass: float = 0.1,
             color=(0.8, 0.3, 0.2, 1.0)) -> int:
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(half_extents),
                                 physicsClientId=client)
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=list(half_extents), rgbaColor=list(color),
                              physicsClientId=client)
    body = p.createMultiBody(mass, col, vis, basePosition=list(position),
                             baseOrientation=p.getQuaternionFromEuler([0, 0, yaw]),
                             physicsClientId=client)
    p.changeDynamics(body, -1, lateralFriction=0.9, spinningFriction=0.001,
                     physicsClientId=client)
    return body


def table_world(client: int) -> int:
    """A static 2 m square table top whose surface is z = 0."""
    return box_body(client, (1.0, 1.0, 0.02), (0, 0, -0.02), mass=0.0, color=(0.6, 0.6, 0.6, 1))


def body_pose(client: int, body: int) -> np.ndarray:
    return pose_to_transform(*p.getBasePositionAndOrientation(body, physicsClientId=client))


def reference_views(half_extents, k: int = 6, size: int = 96) -> list[RGBDView]:
    """``k`` views of a box alone (object frame = box centre) from around a sphere."""
    client = p.connect(p.DIRECT)
    try:
        body = box_body(client, half_extents, (0, 0, 0), mass=0.0)
        T_world_obj = body_pose(client, body)
        f = 0.5 * size / np.tan(np.deg2rad(20.0))
        K = np.array([[f, 0, (size - 1) / 2], [0, f, (size - 1) / 2], [0, 0, 1.0]])
        views = []
        for i in range(k):
            az = 2 * np.pi * i / k
            el = np.deg2rad((50.0, -30.0, 15.0)[i % 3])
            eye = 0.3 * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
            T_world_cam = look_at(eye, np.zeros(3))
            out = render(client, T_world_cam, K, size, size)
            views.append(RGBDView(out.rgb, out.depth, out.seg == body, K,
                                  T_cam_obj=invert(T_world_cam) @ T_world_obj,
                                  T_world_cam=T_world_cam))
        return views
    finally:
        p.disconnect(client)


class BoxWorld:
    """Table + Panda + one box resting at ``xy`` (world), with a camera looking at it."""

    def __init__(self, half_extents=(0.025, 0.02, 0.03), xy=(0.0, 0.0), yaw=0.3):
        self.client = p.connect(p.DIRECT)
        configure_physics(self.client)
        self.table = table_world(self.client)
        self.box = box_body(self.client, half_extents, (xy[0], xy[1], half_extents[2] + 0.001),
                            yaw=yaw)
        for _ in range(60):
            p.stepSimulation(physicsClientId=self.client)
        self.robot = PandaRobot(self.client, ROBOT_BASE)
        self.K = np.array([[200.0, 0, 159.5], [0, 200.0, 119.5], [0, 0, 1]])
        self.T_world_cam = look_at([0.35, 0.1, 0.45], [xy[0], xy[1], 0.02])

    def query(self) -> RGBDView:
        out = render(self.client, self.T_world_cam, self.K, 320, 240)
        T_cam_obj = invert(self.T_world_cam) @ body_pose(self.client, self.box)
        return RGBDView(out.rgb, out.depth, out.seg == self.box, self.K, T_cam_obj=T_cam_obj,
                        T_world_cam=self.T_world_cam)

    def close(self) -> None:
        p.disconnect(self.client)


@pytest.fixture
def box_world():
    world = BoxWorld()
    yield world
    world.close()
