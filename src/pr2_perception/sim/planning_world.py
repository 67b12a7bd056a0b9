"""The motion planner's own world: a private pybullet client holding a copy of the PR2 stand-in and what the robot
perceived (the collision map) as obstacles, and nothing else.

Why a world of its own: planning (IK, collision checks, RRT) moves the copy's joints freely while the simulator
keeps stepping and publishing clouds, and the planner cannot see anything the robot has not perceived (no fixture
geometry from the world file, no ground truth).

The map's points become occupied voxels: a leaf_size_m cube round the first point of each leaf_size_m cell, grown
by margin_m each side and extended below_m downwards (a camera sees a table's top surface, not the slab under
it). Each voxel is a body of its own (pybullet's compound shapes hold at most 16 children, measured), and a query
asks Bullet's broadphase which voxels overlap a link's bounding box before computing any distance, so thousands
of voxels cost little. Voxels the robot's copy touches in the configuration it was synced to are dropped (a self
filter, as robot_self_filter does on a PR2: the robot is there, so what the map shows there is the robot itself,
its shadow in the sensor noise, or a voxel grown into it), and so are the voxels in the cylinder the base sweeps
turning in place (clouds taken turned show the base's front edge there).
"""
import math
from typing import Dict, Iterable, Optional

import numpy as np
import pybullet as p

from .robot import Pr2Standin


def _parked(body):
    """Where an unused voxel body waits: far below the world, each on its own spot. Piled on one point, their
    identical boxes make pybullet's broadphase tree degenerate: creating 8000 took 3.9 s instead of 0.15, and the
    challenge world's first map (both wings of its table) 42 s."""
    return (0.1 * (body % 256), 0.1 * (body // 256), -100.0)


class VoxelObstacles:
    """The voxel bodies of a planning world; hits() is the collision query ArmPlanner uses."""

    def __init__(self, world):
        self.world = world

    def __len__(self):
        return len(self.world.voxels)

    def __iter__(self):                 # the bodies, for callers that test each one
        return iter(self.world._bodies[:len(self.world.voxels)])

    def hits(self, links: Optional[Iterable[int]] = None, margin_m=0.0) -> Optional[int]:
        return self.world.robot_hits(links, margin_m)


class PlanningWorld:
    def __init__(self, leaf_size_m=0.02, margin_m=0.005, below_m=0.02):
        self.leaf_size_m = float(leaf_size_m)
        self.margin_m = float(margin_m)
        self.below_m = float(below_m)
        self.client = p.connect(p.DIRECT)
        try:
            self.robot = Pr2Standin(self.client)
        except Exception:
            p.disconnect(self.client)
            raise
        self._all_links = list(range(-1, p.getNumJoints(self.robot.body, physicsClientId=self.client)))
        half_xy = self.leaf_size_m / 2 + self.margin_m
        self._half = (half_xy, half_xy, (self.leaf_size_m + self.below_m) / 2 + self.margin_m)
        self._shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(self._half), physicsClientId=self.client)
        self._bodies = []                    # voxel bodies, in use first, parked after
        self._voxel_bodies = set()
        self._in_use = 0                     # bodies placed at voxels (the first ones)
        self.voxels = np.zeros((0, 3))       # the points of the voxels kept
        self.obstacles = VoxelObstacles(self)
        self.removed_by_self_filter = 0
        self._map_key = None

    def close(self):
        if self.client is not None:
            p.disconnect(self.client)
            self.client = None

    # --- the robot's state ---------------------------------------------------------------------------------------
    def sync(self, joint_positions: Dict[str, float]):
        """Put the copy in the robot's configuration (a dict as Pr2Standin.joint_positions() gives)."""
        for name, value in joint_positions.items():
            joint = self.robot.joints.get(name)
            if joint is not None and math.isfinite(value):
                p.resetJointState(self.robot.body, joint.index, float(value), 0.0, physicsClientId=self.client)

    # --- the map ---------------------------------------------------------------------------------------------------
    def set_map(self, points, key=None):
        """Replace the obstacles by the voxels of `points` ((N,3+) world frame), then self-filter them against the
        copy's current configuration (sync first). `key`: an identity of the map; the same key keeps the
        obstacles already built."""
        if key is not None and key == self._map_key:
            return
        self._map_key = key
        pts = np.asarray(points, dtype=np.float64)
        pts = pts[:, :3][np.all(np.isfinite(pts[:, :3]), axis=1)] if pts.ndim == 2 and pts.shape[1] >= 3 \
            else np.zeros((0, 3))
        if len(pts):
            # one voxel per occupied cell, centred on its first point (not the cell's centre: no quantisation)
            _, first = np.unique(np.floor(pts / self.leaf_size_m).astype(np.int64), axis=0, return_index=True)
            pts = pts[np.sort(first)]
        keep = self._off_the_base(pts)
        centres = pts[keep] + (0.0, 0.0, -self.below_m / 2)
        self._place(centres)
        touching = self._touching_robot(centres)
        self.removed_by_self_filter = int((~keep).sum() + touching.sum())
        self.voxels = pts[keep][~touching]
        if touching.any():                   # the kept ones first, the touching ones parked after them
            order = np.concatenate([np.flatnonzero(~touching), np.flatnonzero(touching)])
            self._bodies[:len(order)] = [self._bodies[k] for k in order]
            for body in self._bodies[len(self.voxels):len(order)]:
                p.resetBasePositionAndOrientation(body, _parked(body), (0, 0, 0, 1), physicsClientId=self.client)
            self._in_use = len(self.voxels)

    def _place(self, centres):
        """Voxel bodies at `centres` (reusing the existing ones), the rest parked out of the way."""
        missing = len(centres) - len(self._bodies)
        if missing > 0:
            first = p.getNumBodies(physicsClientId=self.client)   # the ids the batch gets, in order
            made = p.createMultiBody(0, self._shape, batchPositions=[_parked(first + k) for k in range(missing)],
                                     physicsClientId=self.client)
            made = list(made) if isinstance(made, (list, tuple)) else [made]
            self._bodies += made
            self._voxel_bodies.update(made)
        for body, c in zip(self._bodies, centres):
            p.resetBasePositionAndOrientation(body, c.tolist(), (0, 0, 0, 1), physicsClientId=self.client)
        for body in self._bodies[len(centres):self._in_use]:
            p.resetBasePositionAndOrientation(body, _parked(body), (0, 0, 0, 1), physicsClientId=self.client)
        self._in_use = len(centres)

    def _base_cylinder(self):
        """(radius, top z) of what the base sweeps turning about the world joint's axis (the world origin)."""
        lo, hi = p.getAABB(self.robot.body, self.robot.links["base_link"], physicsClientId=self.client)
        yaw = self.robot.world_yaw()
        c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
        # the AABB of a square turned by yaw is (c + s) times its half size: undo that for the true half size
        half = max(abs(v) for v in (lo[0], hi[0], lo[1], hi[1])) / max(c + s, 1.0)
        return math.sqrt(2.0) * half, hi[2]

    def _off_the_base(self, pts):
        """Mask of points outside the base's turning cylinder."""
        if not len(pts):
            return np.zeros(0, dtype=bool)
        radius, top = self._base_cylinder()
        reach = radius + self.leaf_size_m / 2 + self.margin_m
        return ~((np.hypot(pts[:, 0], pts[:, 1]) < reach) & (pts[:, 2] < top + self.leaf_size_m))

    def _touching_robot(self, centres):
        """Mask of the placed voxels that touch the robot copy as it stands."""
        touching = np.zeros(len(centres), dtype=bool)
        index = {b: k for k, b in enumerate(self._bodies[:len(centres)])}
        for link in self._all_links:
            for body in self._overlapping(link, 0.0):
                k = index.get(body)
                if k is not None and not touching[k] and p.getClosestPoints(
                        self.robot.body, body, 0.0, linkIndexA=link, physicsClientId=self.client):
                    touching[k] = True
        return touching

    # --- queries ---------------------------------------------------------------------------------------------------
    def _overlapping(self, link, margin_m):
        lo, hi = p.getAABB(self.robot.body, link, physicsClientId=self.client)
        found = p.getOverlappingObjects([v - margin_m for v in lo], [v + margin_m for v in hi],
                                        physicsClientId=self.client) or ()
        return {b for b, _ in found if b in self._voxel_bodies}

    def robot_hits(self, links=None, margin_m=0.0) -> Optional[int]:
        """The first robot link (index) within margin_m of a voxel in the copy's current configuration, or None.
        links: the link indices to test (default every link)."""
        for link in self._all_links if links is None else links:
            for body in self._overlapping(link, margin_m):
                if p.getClosestPoints(self.robot.body, body, margin_m, linkIndexA=link, physicsClientId=self.client):
                    return link
        return None


__all__ = ["PlanningWorld", "VoxelObstacles"]
