"""Arm motion for the PR2 stand-in: seeded IK chains, a collision check of joint paths against the static map and
the perceived cloud, and trajectory following with the position motors stepped in simulation (ROS-free).

Planning (ik_chain, path_clear) moves joints with resetJointState to evaluate configurations and always restores
the arm before returning, with no stepSimulation in between: nothing physical happens while planning. Execution
(ArmMover.follow) only ever sets motor targets and steps the world.
"""
import math
from contextlib import contextmanager
from dataclasses import dataclass
from typing import List, Optional, Sequence

import numpy as np
import pybullet as p

from ..manipulation.grasp import GRIPPER_DOWN

# The arm as capsules for testing it against the perceived cloud: (from link, to link or None, radius); None: the
# palm's front, 0.13 ahead of the wrist along the approach axis (the fingers are checked by grasp.plan_grasp).
ARM_CAPSULES = (("upper_arm_roll_link", "elbow_flex_link", 0.06),
                ("elbow_flex_link", "wrist_flex_link", 0.05),
                ("wrist_flex_link", None, 0.06))
PALM_FRONT_M = 0.13


def points_near_segment(points, a, b, radius):
    """Mask of points within radius of segment a-b."""
    ab = b - a
    t = np.clip(((points - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    d = points - (a + t[:, None] * ab)
    return np.einsum("ij,ij->i", d, d) < radius * radius


@dataclass(frozen=True)
class Unfold:
    """How an arm leaves its rest pose: with the robot turned by `turn` (rad, relative), rest -> exit -> ready
    (straight joint segments), then the robot turns back with the arm at ready (tool high over the robot's side).

    Why: tucked, the arm's elbow hangs below the table and dropbox rims, and lifting it must sweep it through the
    gap between the main table's front corner and the dropbox, which is narrower than the elbow. Turned by ~0.45
    rad towards the dropbox side, the shoulder's outermost pan swings the elbow up behind the dropbox instead."""
    turn: float
    exit: tuple
    ready: tuple


# (turn, pan, lift) candidates for the left arm (mirrored for the right); the other joints stay at rest
_UNFOLDS = ((0.45, 2.2, -0.3), (0.3, 2.2, -0.3), (0.45, 2.2, 0.0), (0.6, 2.2, -0.3))
_READY_TOOL = ((0.25, 0.35, 0.95), (0.1, 0.4, 0.95))


class ArmPlanner:
    """IK and path checks for one robot in one simulator (sim.robot, sim.client)."""

    def __init__(self, robot, client):
        self.robot = robot
        self.client = client

    def _arm_indices(self, side):
        return [self.robot.joints[n].index for n in self.robot.arm_joint_names(side)]

    def _set(self, side, q):
        for i, v in zip(self._arm_indices(side), q):
            p.resetJointState(self.robot.body, i, float(v), 0.0, physicsClientId=self.client)

    def _save(self, side):
        return [p.getJointState(self.robot.body, i, physicsClientId=self.client)[:2] for i in self._arm_indices(side)]

    def _restore(self, side, saved):
        for i, (q, v) in zip(self._arm_indices(side), saved):
            p.resetJointState(self.robot.body, i, q, v, physicsClientId=self.client)

    @contextmanager
    def at_yaw(self, yaw):
        """Evaluate with the robot turned to world yaw `yaw` (joint state restored afterwards, motor untouched)."""
        idx = self.robot.joints["world_joint"].index
        saved = p.getJointState(self.robot.body, idx, physicsClientId=self.client)[:2]
        p.resetJointState(self.robot.body, idx, float(yaw), 0.0, physicsClientId=self.client)
        try:
            yield
        finally:
            p.resetJointState(self.robot.body, idx, saved[0], saved[1], physicsClientId=self.client)

    def unfold(self, side, rest, fixtures, margin_m=0.015) -> Optional[Unfold]:
        """A verified way out of `rest` (see Unfold), or None."""
        sign = 1.0 if side == "left" else -1.0
        hits = self.collision_checker(side, fixtures, margin_m=margin_m)
        yaw0 = self.robot.world_yaw()
        saved = self._save(side)
        try:
            for turn, pan, lift in _UNFOLDS:
                exit_q = list(rest)
                exit_q[0], exit_q[1] = sign * pan, lift
                for tool in _READY_TOOL:
                    with self.at_yaw(yaw0):
                        ready = self.ik_from(side, rest, (tool[0], sign * tool[1], tool[2]), GRIPPER_DOWN)
                    if ready is None:
                        continue
                    ok = True
                    self._set(side, rest)
                    for y in np.linspace(yaw0, yaw0 + sign * turn, 7):      # turning with the arm tucked
                        with self.at_yaw(y):
                            ok = ok and hits(rest) is None
                    with self.at_yaw(yaw0 + sign * turn):
                        ok = ok and hits(exit_q) is None and self._edge_hits(hits, rest, exit_q, 0.05) is None \
                            and self._edge_hits(hits, exit_q, ready, 0.05) is None
                    for y in np.linspace(yaw0 + sign * turn, yaw0, 7):      # turning back with the arm up
                        with self.at_yaw(y):
                            ok = ok and hits(ready) is None
                    if ok:
                        return Unfold(sign * turn, tuple(exit_q), tuple(ready))
            return None
        finally:
            self._restore(side, saved)

    def ik_from(self, side, seed, position, orientation) -> Optional[List[float]]:
        """solve_ik started from `seed` (the robot tries its current configuration first)."""
        saved = self._save(side)
        try:
            self._set(side, seed)
            return self.robot.solve_ik(side, position, orientation)
        finally:
            self._restore(side, saved)

    def ik_chain(self, side, seed, poses, max_joint_step=0.6) -> Optional[List[List[float]]]:
        """IK for a sequence of (position, orientation) poses, each seeded from the previous solution; None when a
        pose is unreachable or the arm would have to jump (a joint moving > max_joint_step between close poses:
        an elbow or wrist flip, which a straight Cartesian segment must not contain)."""
        out, q = [], list(seed)
        for k, (pos, orn) in enumerate(poses):
            sol = self.ik_from(side, q, pos, orn)
            if sol is None:
                return None
            if k > 0 and max(abs(a - b) for a, b in zip(sol, q)) > max_joint_step:
                return None
            out.append(sol)
            q = sol
        return out

    def tool_positions(self, side, qs):
        """Forward kinematics of the tool frame for each configuration (restores the arm)."""
        saved = self._save(side)
        tool = self.robot.links[f"{side}_gripper_tool_frame"]
        out = []
        try:
            for q in qs:
                self._set(side, q)
                out.append(p.getLinkState(self.robot.body, tool, computeForwardKinematics=True,
                                          physicsClientId=self.client)[4])
        finally:
            self._restore(side, saved)
        return np.asarray(out)

    def arm_segments(self, side):
        """The arm's capsules (a, b, radius) at its current joint state."""
        out = []
        for a, b, r in ARM_CAPSULES:
            sa = p.getLinkState(self.robot.body, self.robot.links[f"{side}_{a}"], computeForwardKinematics=True,
                                physicsClientId=self.client)
            pa = np.asarray(sa[4])
            if b is None:
                rot = np.asarray(p.getMatrixFromQuaternion(sa[5])).reshape(3, 3)
                pb = pa + rot[:, 0] * PALM_FRONT_M
            else:
                pb = np.asarray(p.getLinkState(self.robot.body, self.robot.links[f"{side}_{b}"],
                                               computeForwardKinematics=True, physicsClientId=self.client)[4])
            out.append((pa, pb, r))
        return out

    def collision_checker(self, side, fixtures=(), cloud=None, margin_m=0.015, cloud_margin_m=0.01,
                          ignore_cloud_within=None, min_points=3):
        """A function q -> None (free) or a description of what the arm at q hits: any arm link within margin_m
        of a fixture body (the static map), or cloud points ((N,3), objects seen on the table) within
        cloud_margin_m of the arm's capsules (ARM_CAPSULES; min_points of them: a stray speck is not an object).
        ignore_cloud_within: (centre_xy, radius) of cloud
        points not to test (the object being approached). The caller restores the arm (see path_clear)."""
        arm_links = {i for n, i in self.robot.links.items() if n.startswith(side + "_")}
        pts = None
        if cloud is not None and len(cloud):
            pts = np.asarray(cloud, dtype=np.float64)[:, :3]
            if ignore_cloud_within is not None:
                c, r = ignore_cloud_within
                pts = pts[np.hypot(pts[:, 0] - c[0], pts[:, 1] - c[1]) > r]
            if not len(pts):
                pts = None
        body = self.robot.body
        top = None if pts is None else float(pts[:, 2].max())

        def hits(q):
            self._set(side, q)
            for fixture in fixtures:
                for c in p.getClosestPoints(body, fixture, margin_m, physicsClientId=self.client):
                    if c[3] in arm_links:
                        return f"fixture body {fixture}"
            if pts is not None:
                for a, b, r in self.arm_segments(side):
                    if min(a[2], b[2]) - r - cloud_margin_m > top:
                        continue                              # above everything seen
                    if np.count_nonzero(points_near_segment(pts, a, b, r + cloud_margin_m)) >= min_points:
                        return "perceived object"
            return None
        return hits

    def cloud_hits(self, side, qs, cloud, **kwargs):
        """How many of the configurations qs put the arm into the cloud (see collision_checker)."""
        hits = self.collision_checker(side, (), cloud, **kwargs)
        saved = self._save(side)
        try:
            return sum(1 for q in qs if hits(q))
        finally:
            self._restore(side, saved)

    @staticmethod
    def _edge_hits(hits, a, b, max_step_rad):
        a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
        n = max(1, int(math.ceil(np.max(np.abs(b - a)) / max_step_rad)))
        for s in np.linspace(0.0, 1.0, n + 1)[1:]:
            why = hits(a + s * (b - a))
            if why:
                return why
        return None

    def path_clear(self, side, qs, fixtures=(), cloud=None, max_step_rad=0.05, **kwargs):
        """(True, "") when the joint path (linear between the configurations, sampled every max_step_rad) is free
        (see collision_checker), else (False, what was hit). The arm is restored."""
        hits = self.collision_checker(side, fixtures, cloud, **kwargs)
        saved = self._save(side)
        try:
            why = hits(qs[0])
            for a, b in zip(qs[:-1], qs[1:]):
                why = why or self._edge_hits(hits, a, b, max_step_rad)
                if why:
                    return False, why
            return True, ""
        finally:
            self._restore(side, saved)

    def plan_path(self, side, q_start, q_goal, fixtures=(), cloud=None, max_step_rad=0.05, seed=0,
                  max_iterations=1500, extend_rad=0.4, **kwargs) -> Optional[List[List[float]]]:
        """A free joint path from q_start to q_goal: the straight one if free, else RRT-Connect in the arm's joint
        limits (continuous joints within half a turn of the start) followed by shortcutting; None if none found.
        Deterministic for a given seed."""
        hits = self.collision_checker(side, fixtures, cloud, **kwargs)
        saved = self._save(side)
        try:
            a, b = np.asarray(q_start, dtype=np.float64), np.asarray(q_goal, dtype=np.float64)
            if hits(b) or self._edge_hits(hits, a, b, max_step_rad) is None:
                return None if hits(b) else [a.tolist(), b.tolist()]
            names = self.robot.arm_joint_names(side)
            lo = np.array([self.robot.joints[n].lower if math.isfinite(self.robot.joints[n].lower) else v - math.pi
                           for n, v in zip(names, a)])
            hi = np.array([self.robot.joints[n].upper if math.isfinite(self.robot.joints[n].upper) else v + math.pi
                           for n, v in zip(names, a)])
            rng = np.random.default_rng(seed)
            trees = [([a], [-1]), ([b], [-1])]

            def extend(tree, target):
                nodes, parents = tree
                k = int(np.argmin([np.max(np.abs(n - target)) for n in nodes]))
                d = target - nodes[k]
                step = np.max(np.abs(d))
                new = target if step <= extend_rad else nodes[k] + d * (extend_rad / step)
                if self._edge_hits(hits, nodes[k], new, max_step_rad):
                    return None
                nodes.append(new)
                parents.append(k)
                return len(nodes) - 1

            def branch(tree, k):
                nodes, parents = tree
                out = []
                while k >= 0:
                    out.append(nodes[k])
                    k = parents[k]
                return out

            for it in range(max_iterations):
                target = b if it % 10 == 0 else rng.uniform(lo, hi)
                grow, other = trees[it % 2], trees[(it + 1) % 2]
                k = extend(grow, target)
                if k is None:
                    continue
                new = grow[0][k]
                while True:                              # connect the other tree towards the new node
                    j = extend(other, new)
                    if j is None:
                        break
                    if np.max(np.abs(other[0][j] - new)) < 1e-9:
                        first, second = (grow, other) if it % 2 == 0 else (other, grow)
                        ka, kb = (k, j) if it % 2 == 0 else (j, k)
                        path = branch(first, ka)[::-1] + branch(second, kb)[1:]
                        return [q.tolist() for q in self._shortcut(hits, path, max_step_rad, rng)]
            return None
        finally:
            self._restore(side, saved)

    def _shortcut(self, hits, path, max_step_rad, rng, rounds=60):
        path = list(path)
        for _ in range(rounds):
            if len(path) <= 2:
                break
            i, j = sorted(rng.choice(len(path), size=2, replace=False))
            if j - i < 2:
                continue
            if self._edge_hits(hits, path[i], path[j], max_step_rad) is None:
                path = path[:i + 1] + path[j:]
        return path


class ArmMover:
    """Moves an arm by its position motors (Pr2Standin.command_arm_joints) while stepping the simulator."""

    CONTROL_DT = 1.0 / 60.0

    def __init__(self, sim, speed_fraction=0.6):
        self.sim = sim
        self.robot = sim.robot
        self.speed_fraction = speed_fraction

    def _vmax(self, side):
        return np.array([self.robot._max_velocity[n] for n in self.robot.arm_joint_names(side)])

    def follow(self, side, qs: Sequence[Sequence[float]], cartesian_speed=None, tool_path=None, settle_tol=0.01,
               settle_max_s=1.0, monitor=None, speed_fraction=None):
        """Drive through the joint configurations qs (the first is where the arm is now), each segment timed by
        the slowest joint at speed_fraction (default: the mover's) of its limit, or by cartesian_speed (m/s) along
        tool_path when that is slower.
        monitor(): called every control tick; returning a string aborts the motion with that reason.
        Returns None, or the abort reason."""
        vmax = self._vmax(side) * (speed_fraction or self.speed_fraction)
        current = np.asarray(qs[0], dtype=np.float64)
        for k, target in enumerate(qs[1:], start=1):
            target = np.asarray(target, dtype=np.float64)
            t = float(np.max(np.abs(target - current) / vmax))
            if cartesian_speed and tool_path is not None:
                t = max(t, float(np.linalg.norm(np.subtract(tool_path[k], tool_path[k - 1]))) / cartesian_speed)
            n = max(1, int(math.ceil(t / self.CONTROL_DT)))
            for i in range(1, n + 1):
                self.robot.command_arm_joints(side, (current + (target - current) * (i / n)).tolist())
                self.sim.step(self.CONTROL_DT)
                if monitor is not None:
                    reason = monitor()
                    if reason:
                        return reason
            current = target
        return self.settle(side, current, settle_tol, settle_max_s)

    def settle(self, side, q, tol=0.01, max_s=1.0):
        waited = 0.0
        while waited < max_s:
            err = np.max(np.abs(np.asarray(self.robot.arm_joint_values(side)) - np.asarray(q)))
            if err < tol:
                return None
            self.sim.step(self.CONTROL_DT)
            waited += self.CONTROL_DT
        return None

    def turn(self, yaw, max_velocity=1.0, tol=0.005, max_s=3.0):
        """Turn the robot in place (world_joint) to `yaw` under stepSimulation."""
        self.robot.command_world_yaw(yaw, max_velocity=max_velocity)
        waited = 0.0
        while waited < max_s and abs(self.robot.world_yaw() - yaw) > tol:
            self.sim.step(self.CONTROL_DT)
            waited += self.CONTROL_DT

    def gripper(self, side, opening, max_s=1.0, min_s=0.2):
        """Command an opening and step until the fingers stop (reached or blocked by an object)."""
        self.robot.command_gripper(side, opening)
        waited, last = 0.0, self.robot.gripper_opening(side)
        while waited < max_s:
            self.sim.step(self.CONTROL_DT)
            waited += self.CONTROL_DT
            now = self.robot.gripper_opening(side)
            if waited >= min_s and abs(now - last) < 1e-4:
                break
            last = now
        return self.robot.gripper_opening(side)


def polar_route(centre_xy, start, end, bump_m=0.0, step_m=0.05):
    """Points from start to end (constant-height moves) interpolating the angle and the distance around centre_xy
    (the shoulder's pan axis): the arm sweeps round the shoulder instead of folding in towards it. bump_m pushes
    the middle of the route out (> 0) or in (< 0) by that much, to pass round something."""
    c = np.asarray(centre_xy, dtype=np.float64)
    a, b = np.asarray(start, dtype=np.float64), np.asarray(end, dtype=np.float64)
    ra, rb = np.hypot(*(a[:2] - c)), np.hypot(*(b[:2] - c))
    ta = math.atan2(a[1] - c[1], a[0] - c[0])
    dt = math.remainder(math.atan2(b[1] - c[1], b[0] - c[0]) - ta, 2 * math.pi)
    length = abs(dt) * max(ra, rb) + abs(rb - ra) + abs(b[2] - a[2]) + 2 * abs(bump_m)
    n = max(1, int(math.ceil(length / step_m)))
    out = []
    for i in range(n + 1):
        s = i / n
        r = ra + (rb - ra) * s + bump_m * math.sin(math.pi * s)
        t = ta + dt * s
        out.append((c[0] + r * math.cos(t), c[1] + r * math.sin(t), a[2] + (b[2] - a[2]) * s))
    out[0], out[-1] = tuple(a), tuple(b)
    return out


def interpolate_poses(start, end, step_m=0.02):
    """Points from start to end (both included) at most step_m apart."""
    start, end = np.asarray(start, dtype=np.float64), np.asarray(end, dtype=np.float64)
    n = max(1, int(math.ceil(np.linalg.norm(end - start) / step_m)))
    return [tuple(start + (end - start) * (i / n)) for i in range(n + 1)]
