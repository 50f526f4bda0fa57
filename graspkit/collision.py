"""Collision checks for a grasp: the gripper against point clouds and planes (no simulator
needed), and the whole robot against a PyBullet world (closest-point queries).

Gripper geometry (the Panda hand as boxes, in the gripper frame ``panda_grasptarget``: z the
approach, y the closing axis; measured from the convex hulls of the URDF's collision meshes,
which is what PyBullet collides):

- palm: x +-0.032, y +-0.104, z from -0.131 to -0.039 (the hand body; ``panda_hand`` is at
  z = -0.105);
- each finger, from its inner face at y = opening / 2 outward (mirrored for the other finger):
  the tip x +-0.0088, 0.0143 thick, z from -0.0106 to +0.0072 (the fingertips are 7.2 mm beyond
  the gripper origin); the base x +-0.0105, 0.0264 thick, z from -0.0466 to -0.0106. The inner
  faces are the contact pads, over the whole finger length (z from -0.0466 to +0.0072);
- wrist: x, y +-0.06, z from -0.25 to -0.131 (flange and link 7, behind the palm).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np
import pybullet as p

from coordar.validation import check_points, check_transform
from graspkit.robot import FINGER_JOINTS, MAX_OPENING_M, PandaRobot

PALM_BOX = (np.array([-0.032, -0.104, -0.131]), np.array([0.032, 0.104, -0.039]))
WRIST_BOX = (np.array([-0.06, -0.06, -0.25]), np.array([0.06, 0.06, -0.131]))
#: Finger parts as (half width along x, thickness outward from the inner face, z lo, z hi).
FINGER_PARTS = ((0.0088, 0.0143, -0.0106, 0.0072), (0.0105, 0.0264, -0.0466, -0.0106))
#: Half width (x) of the narrowest part of the pads, the fingertip.
FINGER_HALF_WIDTH_M = 0.0088
#: Contact pad extent along the approach axis (gripper frame z).
FINGER_Z_RANGE = (-0.0466, 0.0072)
#: The fingertips' distance beyond the gripper origin along the approach axis (metres).
FINGERTIP_Z_M = FINGER_Z_RANGE[1]


def finger_boxes(opening_m: float, swept_back_m: float = 0.0
                 ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Boxes (lo (3,), hi (3,)) of both fingers in the gripper frame, the base part extended
    ``swept_back_m`` back along -z (the volume swept during a straight approach)."""
    half = float(np.clip(opening_m, 0.0, MAX_OPENING_M)) / 2.0
    boxes = []
    for k, (hx, thick, z_lo, z_hi) in enumerate(FINGER_PARTS):
        z_lo = z_lo - (swept_back_m if k == len(FINGER_PARTS) - 1 else 0.0)
        boxes.append((np.array([-hx, half, z_lo]), np.array([hx, half + thick, z_hi])))
        boxes.append((np.array([-hx, -half - thick, z_lo]), np.array([hx, -half, z_hi])))
    return boxes


def gripper_boxes(opening_m: float, swept_back_m: float = 0.0,
                  padding_m: float = 0.0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Axis-aligned boxes (lo (3,), hi (3,)) of the gripper in its own frame.

    Args:
        opening_m: distance between the finger pads (metres, 0 to 0.08).
        swept_back_m: extend the finger boxes this far back along -z, to cover the volume the
            fingers sweep during a straight approach of that length.
        padding_m: grow every box by this much on every side.
    """
    boxes = [PALM_BOX, WRIST_BOX] + finger_boxes(opening_m, swept_back_m)
    pad = np.full(3, padding_m)
    return [(lo - pad, hi + pad) for lo, hi in boxes]


def points_in_gripper(points_grip: np.ndarray, opening_m: float, swept_back_m: float = 0.0,
                      padding_m: float = 0.0) -> np.ndarray:
    """Boolean (N,) mask of the points (N, 3), given in the gripper frame, inside any gripper box."""
    pts = check_points(points_grip, "points_grip", min_count=0)
    inside = np.zeros(len(pts), dtype=bool)
    for lo, hi in gripper_boxes(opening_m, swept_back_m, padding_m):
        inside |= np.all((pts >= lo) & (pts <= hi), axis=1)
    return inside


def gripper_corners(opening_m: float) -> np.ndarray:
    """(8 * boxes, 3) corners of the gripper boxes in the gripper frame (metres)."""
    return np.array([[x, y, z] for lo, hi in gripper_boxes(opening_m) for x in (lo[0], hi[0])
                     for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def gripper_min_heights(T_world_grips: np.ndarray, opening_m) -> np.ndarray:
    """Lowest world z (metres) of the gripper boxes, for (M, 4, 4) poses with one opening or
    (M,) openings (metres); returns (M,)."""
    T = np.asarray(T_world_grips, dtype=np.float64).reshape(-1, 4, 4)
    openings = np.broadcast_to(np.asarray(opening_m, dtype=np.float64), (len(T),))
    out = np.empty(len(T))
    for value in np.unique(openings):
        sel = openings == value
        corners = gripper_corners(float(value))                              # (C, 3)
        z = np.einsum("mj,cj->mc", T[sel, 2, :3], corners) + T[sel, 2, 3:4]  # (m, C)
        out[sel] = z.min(axis=1)
    return out


def gripper_min_height(T_world_grip: np.ndarray, opening_m: float) -> float:
    """Lowest world z (metres) of any gripper box corner at ``T_world_grip``."""
    T = check_transform(T_world_grip, "T_world_grip")
    return float(gripper_min_heights(T[None], opening_m)[0])


@dataclass(frozen=True)
class PlaneCheck:
    """A support plane z = ``height_m`` (world) the gripper must stay ``clearance_m`` above."""

    height_m: float
    clearance_m: float = 0.003

    def gripper_clear(self, T_world_grip: np.ndarray, opening_m: float) -> bool:
        """Whether the gripper at ``T_world_grip`` stays above the plane."""
        return gripper_min_height(T_world_grip, opening_m) >= self.height_m + self.clearance_m


class PyBulletCollisionChecker:
    """Checks robot configurations against obstacle bodies of a PyBullet world.

    A configuration is teleported onto the robot, every robot link is queried with
    ``getClosestPoints`` against every obstacle, and the robot state is restored exactly
    afterwards (positions and velocities), so the check has no effect on the simulation. Call it
    only between simulation steps.

    Args:
        robot: the robot in the world.
        obstacle_bodies: body ids to avoid (table, distractors, tray; not the target object).
        margin_m: a link closer than this to an obstacle counts as a collision.
        ignore_links: robot links never counted (default the base, which rests on its table).
    """

    def __init__(self, robot: PandaRobot, obstacle_bodies: Iterable[int],
                 margin_m: float = 0.001, ignore_links: Iterable[int] = (-1,)) -> None:
        self.robot = robot
        self.obstacles = [int(b) for b in obstacle_bodies]
        self.margin_m = float(margin_m)
        self.ignore_links = frozenset(int(i) for i in ignore_links)

    def collides(self, q_arm: np.ndarray, opening_m: float = MAX_OPENING_M) -> list[tuple[int, int]]:
        """The (robot link, obstacle body) pairs in contact at arm configuration ``q_arm`` (7,)
        with the fingers ``opening_m`` apart; empty when collision-free."""
        client, body = self.robot.client, self.robot.body
        n_joints = p.getNumJoints(body, physicsClientId=client)
        saved = p.getJointStates(body, range(n_joints), physicsClientId=client)
        try:
            for j, qj in enumerate(np.asarray(q_arm, dtype=np.float64)):
                p.resetJointState(body, j, float(qj), 0.0, physicsClientId=client)
            for j in FINGER_JOINTS:
                p.resetJointState(body, j, float(opening_m) / 2.0, 0.0, physicsClientId=client)
            hits = []
            for obstacle in self.obstacles:
                for c in p.getClosestPoints(body, obstacle, self.margin_m,
                                            physicsClientId=client):
                    if int(c[3]) not in self.ignore_links:
                        hits.append((int(c[3]), obstacle))
            return sorted(set(hits))
        finally:
            for j, state in enumerate(saved):
                p.resetJointState(body, j, state[0], state[1], physicsClientId=client)
