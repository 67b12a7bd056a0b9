"""Arm motion for the PR2 stand-in: seeded IK chains, a collision check of joint paths against obstacle bodies (the
planning world's voxels of the collision map) and the perceived cloud, and trajectory following with the position
motors stepped in simulation (ROS-free).

Planning (ArmPlanner: ik_chain, path_clear, plan_path) moves joints with resetJointState to evaluate configurations
and always restores them before returning, with no stepSimulation in between: nothing physical happens while
planning. Give it the planning world's robot copy (planning_world.PlanningWorld), so the simulator keeps running
meanwhile. Execution (ArmMover) only ever sets motor targets and steps the world, as generators that yield the
simulated seconds of each step (the caller decides when the world steps: a node's main loop, a test, a bench).
"""
import math
import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import List, Optional, Sequence

import numpy as np
import pybullet as p

from ..manipulation.grasp import GRIPPER_DOWN
from .robot import FINGER_JOINTS, MAX_GRIPPER_OPENING_M

# The arm as capsules for testing it against the perceived cloud: (from link, to link or None, radius); None: the
# palm's front, 0.13 ahead of the wrist along the approach axis (the fingers are checked by grasp.plan_grasp).
ARM_CAPSULES = (("upper_arm_roll_link", "elbow_flex_link", 0.06),
                ("elbow_flex_link", "wrist_flex_link", 0.05),
                ("wrist_flex_link", None, 0.06))
PALM_FRONT_M = 0.13
WRIST_UNJAM_ROLL_RAD = 0.2       # a wrist roll that frees jammed fingers (ArmMover.open_gripper)
JAMMED_FINGERS_M = 0.003         # fingers told to open that moved less than this are jammed


def points_near_segment(points, a, b, radius):
    """Mask of points within radius of segment a-b."""
    ab = b - a
    t = np.clip(((points - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    d = points - (a + t[:, None] * ab)
    return np.einsum("ij,ij->i", d, d) < radius * radius


@dataclass(frozen=True)
class Unfold:
    """How an arm leaves its rest pose: with the robot turned by `turn` (rad, relative), rest -> exit (a straight
    joint segment) -> ready along `path` (exit first, ready last), then the robot turns back with the arm at ready
    (tool high over the robot's side). Folding back is the same in reverse. Where it is clear (ArmPlanner
    .turning_clear), the turns overlap the arm's motion: the arm leaves rest once `leave_at` of the turn is done
    (the rest of it made on the way to exit), and the robot turns back from path[turn_at] on.

    Why: tucked, the arm's elbow hangs below the table tops, and lifting it must sweep it through the gap between
    the main table's front corner and the side table, which is narrower than the elbow. Turned by ~0.95 rad towards
    the arm's side, the shoulder's outermost pan points the upper arm backwards, and the elbow swings up behind the
    side table, where nothing stands."""
    turn: float
    exit: tuple
    path: tuple
    turn_at: int = -1        # the robot turns back as the arm goes on from path[turn_at] to ready (-1: at ready)
    leave_at: float = 1.0    # the arm leaves rest for exit once this fraction of the turn is done, as it ends

    @property
    def ready(self):
        return self.path[-1]

    @property
    def turn_index(self):
        """Where along `path` the turn back starts (the last index: once the arm is at ready)."""
        return len(self.path) - 1 if self.turn_at < 0 else self.turn_at


# (turn, pan, lift) candidates for the left arm (mirrored for the right); the other joints stay at rest. Measured
# with the course's fixtures: only turns of ~0.95 rad get the elbow out behind the side table; much further, the
# tucked arm on the other side meets the main table's front edge (at ~1.25 rad). The last: the challenge world's
# left arm facing the right wing, the other wing close behind it (of turns 0-1.1 x pans 1.6-2.2, only this one).
_UNFOLDS = ((0.95, 2.2, -0.3), (0.95, 2.28, -0.3), (1.0, 2.2, -0.3), (0.9, 2.28, -0.3), (0.95, 2.2, -0.45),
            (1.1, 2.2, -0.3))
_READY_TOOL = ((0.25, 0.35, 0.95), (0.1, 0.4, 0.95), (0.2, 0.3, 1.0))
# Where along the unfold's path (fractions of the arm's time on it) the robot may start turning back as the arm goes on
# to ready, earliest first (Unfold.turn_at; checked like the rest): turning only once the arm was at ready had cost
# each pick two turns of ~0.95 rad at 1 rad/s with the arm still (unfolding, and folding the same way in reverse).
_TURN_BACK_FRACTIONS = (0.0, 0.25, 0.5, 0.75)
# ... and how much of the turn away from the table is done before the arm leaves rest (the rest of it made as the arm
# goes to exit: Unfold.leave_at), least first
_LEAVE_FRACTIONS = (0.0, 0.25, 0.5, 0.75)
# When none of those is clear (the challenge world: facing one wing of its table, the other is right behind the
# robot, where the upper arm swings out), the same unfolds with the robot first turned a quarter or half round more,
# so that what is behind it is open floor; it then turns back with the arm at ready, the sweep checked like the rest.
_UNFOLD_OFFSETS = (0.0, -math.pi / 2, math.pi / 2, math.pi)


class PlanningTimeout(Exception):
    """The planning budget ran out (see ArmPlanner.deadline)."""


class ArmPlanner:
    """IK and path checks for one robot in one pybullet client (the planning world's copy).

    deadline: time.monotonic() after which long searches (plan_path, unfold) raise PlanningTimeout; None: no limit.
    ik_random_seeds: random IK restarts per pose (an unreachable pose costs all of them)."""

    def __init__(self, robot, client, ik_random_seeds=8):
        self.robot = robot
        self.client = client
        self.deadline = None
        self.ik_random_seeds = ik_random_seeds

    def check_deadline(self, what="planning"):
        if self.deadline is not None and time.monotonic() > self.deadline:
            raise PlanningTimeout(what)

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

    @contextmanager
    def at_torso(self, height_m):
        """Evaluate with the torso lifted to height_m (joint state restored afterwards, motor untouched)."""
        idx = self.robot.joints["torso_lift_joint"].index
        saved = p.getJointState(self.robot.body, idx, physicsClientId=self.client)[:2]
        p.resetJointState(self.robot.body, idx, float(height_m), 0.0, physicsClientId=self.client)
        try:
            yield
        finally:
            p.resetJointState(self.robot.body, idx, saved[0], saved[1], physicsClientId=self.client)

    @contextmanager
    def at_opening(self, side, opening_m):
        """Evaluate with the gripper of `side` opened to opening_m (finger joints restored afterwards, motors
        untouched)."""
        indices = [self.robot.joints[f"{side}_{f}"].index for f in FINGER_JOINTS]
        saved = [p.getJointState(self.robot.body, i, physicsClientId=self.client)[:2] for i in indices]
        half = min(max(float(opening_m), 0.0), MAX_GRIPPER_OPENING_M) / 2.0
        for i in indices:
            p.resetJointState(self.robot.body, i, half, 0.0, physicsClientId=self.client)
        try:
            yield
        finally:
            for i, (q, v) in zip(indices, saved):
                p.resetJointState(self.robot.body, i, q, v, physicsClientId=self.client)

    def _robot_hits(self, obstacles, links, margin_m):
        """A link (of `links`, default all) within margin_m of the obstacles, or None. obstacles: the planning
        world's voxels (anything with hits(links, margin_m)) or bodies to test one by one."""
        if hasattr(obstacles, "hits"):
            return obstacles.hits(links, margin_m)
        for body in obstacles:
            for c in p.getClosestPoints(self.robot.body, body, margin_m, physicsClientId=self.client):
                if links is None or c[3] in links:
                    return c[3]
        return None

    def arm_links(self, side):
        return {i for n, i in self.robot.links.items() if n.startswith(side + "_")}

    def turn_clear(self, side, q, yaw_from, yaw_to, obstacles, margin_m=0.01, step_rad=0.1):
        """True when the whole robot, with `side`'s arm at q (the other as it is), can turn from yaw_from to yaw_to
        without coming within margin_m of an obstacle body."""
        return self.turning_clear(side, [q, q], yaw_from, yaw_to, obstacles, margin_m, step_rad)

    def unfold(self, side, rest, fixtures, margin_m=0.015) -> Optional[Unfold]:
        """A verified way out of `rest` (see Unfold) among the obstacle bodies `fixtures`, or None. The turns are
        checked for the whole robot (the other arm swings round too), the arm's own moves for its links."""
        sign = 1.0 if side == "left" else -1.0
        hits = self.collision_checker(side, fixtures, margin_m=margin_m)
        yaw0 = self.robot.world_yaw()
        saved = self._save(side)
        try:
            for offset, (turn, pan, lift) in ((o, u) for o in _UNFOLD_OFFSETS for u in _UNFOLDS):
                self.check_deadline("unfolding the arm")
                turn = sign * turn + offset
                exit_q = list(rest)
                exit_q[0], exit_q[1] = sign * pan, lift
                if not self.turn_clear(side, rest, yaw0, yaw0 + turn, fixtures, margin_m):
                    continue
                with self.at_yaw(yaw0 + turn):
                    if hits(exit_q) is not None or self._edge_hits(hits, rest, exit_q, 0.05) is not None:
                        continue
                for tool in _READY_TOOL:
                    with self.at_yaw(yaw0):
                        ready = self.ik_from(side, rest, (tool[0], sign * tool[1], tool[2]), GRIPPER_DOWN,
                                             random_seeds=40)
                    if ready is None or not self.turn_clear(side, ready, yaw0 + turn, yaw0, fixtures, margin_m):
                        continue
                    with self.at_yaw(yaw0 + turn):
                        # of a few seeds' paths, the one whose gripper stays highest: the map holds only what the
                        # camera saw, and it saw nothing under the side tables' tops behind the robot (seed 0's
                        # path hooked a finger under one there in layouts_bench layout 10; the others kept the
                        # gripper 9-15 cm higher)
                        paths = [q for q in (self.plan_path(side, exit_q, ready, fixtures, margin_m=margin_m,
                                                            max_iterations=300, seed=s) for s in range(3))
                                 if q is not None]
                        path = max(paths, key=lambda q: self.tool_positions(side, densify(q, 0.05))[:, 2].min()) \
                            if paths else None
                    if path is not None:
                        path, turn_at = self._turning_back(side, path, yaw0 + turn, yaw0, fixtures, margin_m)
                        leave_at = next((f for f in _LEAVE_FRACTIONS if self.turning_clear(
                            side, [rest, exit_q], yaw0 + f * turn, yaw0 + turn, fixtures, margin_m)), 1.0)
                        return Unfold(turn, tuple(exit_q), tuple(tuple(q) for q in path), turn_at, leave_at)
            return None
        finally:
            self._restore(side, saved)

    def _turning_back(self, side, path, yaw_from, yaw_to, fixtures, margin_m):
        """(path, turn_at) for an Unfold: the path with a configuration added where the robot may start turning
        back (the first of _TURN_BACK_FRACTIONS along it whose turning motion is clear, see turning_clear), or
        the path as it is and -1."""
        times = arm_times(path, arm_velocity_limits(self.robot, side))
        for fraction in _TURN_BACK_FRACTIONS:
            t = fraction * times[-1]
            k = min(int(np.searchsorted(times, t, side="right")) - 1, len(path) - 2)
            span = times[k + 1] - times[k]
            q = np.asarray(path[k]) + (np.asarray(path[k + 1]) - np.asarray(path[k])) * (
                (t - times[k]) / span if span > 0 else 0.0)
            split = [list(c) for c in path[:k + 1]] + ([] if t <= times[k] + 1e-9 else [q.tolist()])
            turn_at = len(split) - 1
            split += [list(c) for c in path[k + 1:]]
            if self.turning_clear(side, split[turn_at:], yaw_from, yaw_to, fixtures, margin_m):
                return split, turn_at
        return path, -1

    def turning_configurations(self, side, qs, yaw_from, yaw_to, step_rad=0.05):
        """[(q, yaw)] every step_rad (of a joint or of the base) along the arm's motion through qs as the robot turns
        from yaw_from to yaw_to at the same time, spread over it as ArmMover.follow_turning spreads it."""
        yaws = turn_schedule(qs, arm_velocity_limits(self.robot, side), yaw_from, yaw_to)
        out = [(np.asarray(qs[0], dtype=np.float64), yaws[0])]
        for a, b, ya, yb in zip(qs[:-1], qs[1:], yaws[:-1], yaws[1:]):
            a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
            n = max(1, int(math.ceil(max(float(np.max(np.abs(b - a))), abs(yb - ya)) / step_rad)))
            out.extend((a + (b - a) * (i / n), ya + (yb - ya) * (i / n)) for i in range(1, n + 1))
        return out

    def turning_clear(self, side, qs, yaw_from, yaw_to, fixtures, margin_m=0.015, step_rad=0.05):
        """True when the whole robot stays margin_m clear of the obstacle bodies as the arm follows qs while it
        turns from yaw_from to yaw_to (turning_configurations)."""
        saved = self._save(side)
        try:
            for q, yaw in self.turning_configurations(side, qs, yaw_from, yaw_to, step_rad):
                self._set(side, q)
                with self.at_yaw(yaw):
                    if self._robot_hits(fixtures, None, margin_m) is not None:
                        return False
            return True
        finally:
            self._restore(side, saved)

    def unfold_clear(self, side, unfold, rest, fixtures, margin_m=0.015):
        """True when a known unfold is still collision-free among `fixtures` (a new map)."""
        yaw0 = self.robot.world_yaw()
        if not (self.turn_clear(side, rest, yaw0, yaw0 + unfold.turn, fixtures, margin_m)
                and self.turn_clear(side, unfold.ready, yaw0 + unfold.turn, yaw0, fixtures, margin_m)
                and self.turning_clear(side, unfold.path[unfold.turn_index:], yaw0 + unfold.turn, yaw0, fixtures,
                                       margin_m)
                and self.turning_clear(side, [rest, unfold.exit], yaw0 + unfold.leave_at * unfold.turn,
                                       yaw0 + unfold.turn, fixtures, margin_m)):
            return False
        with self.at_yaw(yaw0 + unfold.turn):
            return self.path_clear(side, [list(rest), list(unfold.exit)] + [list(q) for q in unfold.path], fixtures,
                                   margin_m=margin_m)[0]

    def ik_from(self, side, seed, position, orientation, random_seeds=None, only_seed=False) -> Optional[List[float]]:
        """solve_ik started from `seed` (the robot tries its current configuration first); only_seed: from the
        seed alone (the next small step of a path: a solution far from it would be a jump anyway)."""
        self.check_deadline("solving inverse kinematics")
        saved = self._save(side)
        try:
            self._set(side, seed)
            if only_seed:
                return self.robot.solve_ik(side, position, orientation, random_seeds=0, fixed_seeds=False)
            return self.robot.solve_ik(side, position, orientation,
                                       random_seeds=self.ik_random_seeds if random_seeds is None else random_seeds)
        finally:
            self._restore(side, saved)

    def ik_chain(self, side, seed, poses, max_joint_step=0.6, partial=False,
                 seed_is_on_path=False) -> Optional[List[List[float]]]:
        """IK for a sequence of (position, orientation) poses, each seeded from the previous solution; None when a
        pose is unreachable or the arm would have to jump (a joint moving > max_joint_step between close poses:
        an elbow or wrist flip, which a straight Cartesian segment must not contain). partial: return the
        solutions up to the first pose that fails instead of None. seed_is_on_path: the seed is the solution
        of the pose just before the first (so the first is a small step too)."""
        out, q = [], list(seed)
        for k, (pos, orn) in enumerate(poses):
            step = k > 0 or seed_is_on_path
            sol = self.ik_from(side, q, pos, orn, only_seed=step)
            for nudge in ((0.05, 1), (0.1, 2)) if sol is None and step else ():
                # stuck at a joint limit: restart from the seed nudged a little (far seeds would give a jump)
                rng = np.random.default_rng(nudge[1])
                sol = self.ik_from(side, [v + rng.uniform(-nudge[0], nudge[0]) for v in q], pos, orn, only_seed=True)
                if sol is not None:
                    break
            if sol is not None and step and max(abs(a - b) for a, b in zip(sol, q)) > max_joint_step:
                sol = None
            if sol is None:
                return out if partial else None
            out.append(sol)
            q = sol
        return out

    def tool_positions(self, side, qs):
        """Forward kinematics of the tool frame for each configuration (restores the arm)."""
        return np.asarray([pose[0] for pose in self.tool_poses(side, qs)]) if len(qs) else np.zeros((0, 3))

    def tool_poses(self, side, qs):
        """(position, orientation) of the tool frame for each configuration (restores the arm)."""
        saved = self._save(side)
        tool = self.robot.links[f"{side}_gripper_tool_frame"]
        out = []
        try:
            for q in qs:
                self._set(side, q)
                state = p.getLinkState(self.robot.body, tool, computeForwardKinematics=True,
                                       physicsClientId=self.client)
                out.append((tuple(state[4]), tuple(state[5])))
        finally:
            self._restore(side, saved)
        return out

    def arm_segments(self, side, capsules=ARM_CAPSULES):
        """The arm's capsules (a, b, radius) at its current joint state (of `capsules`, default all)."""
        out = []
        for a, b, r in capsules:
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
                          ignore_cloud_within=None, min_points=3, links=None, capsules=ARM_CAPSULES):
        """A function q -> None (free) or a description of what the arm at q hits: an arm link (or one of `links`)
        within margin_m of an obstacle body (the planning world's voxels), or cloud points ((N,3), objects seen
        on the table) within cloud_margin_m of the arm's capsules (ARM_CAPSULES; min_points of them: a stray
        speck is not an object). ignore_cloud_within: (centre_xy, radius) of cloud points not to test (the object
        being approached); capsules: which of ARM_CAPSULES are tested against the cloud. The caller restores the
        arm (see path_clear)."""
        arm_links = self.arm_links(side) if links is None else set(links)
        pts = None
        if cloud is not None and len(cloud):
            pts = np.asarray(cloud, dtype=np.float64)[:, :3]
            if ignore_cloud_within is not None:
                c, r = ignore_cloud_within
                pts = pts[np.hypot(pts[:, 0] - c[0], pts[:, 1] - c[1]) > r]
            if not len(pts):
                pts = None
        top = None if pts is None else float(pts[:, 2].max())

        def hits(q):
            self._set(side, q)
            if self._robot_hits(fixtures, arm_links, margin_m) is not None:
                return "an obstacle of the collision map"
            if pts is not None:
                for a, b, r in self.arm_segments(side, capsules):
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
            why = hits(qs[0])                # on its own too: a path of one configuration is that configuration
            for a, b in zip(qs[:-1], qs[1:]):
                if why:
                    break
                why = self._edge_hits(hits, a, b, max_step_rad)
            return (False, why) if why else (True, "")
        finally:
            self._restore(side, saved)

    def plan_path(self, side, q_start, q_goal, fixtures=(), cloud=None, max_step_rad=0.05, seed=0,
                  max_iterations=1500, extend_rad=0.4, **kwargs) -> Optional[List[List[float]]]:
        """A free joint path from q_start to q_goal: the straight one if free, else RRT-Connect in the arm's joint
        limits (continuous joints within half a turn of the start) followed by shortcutting; None if none found.
        The start itself is not tested (the arm is there). Deterministic for a given seed; PlanningTimeout past
        the deadline."""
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
                self.check_deadline("searching a collision-free path")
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
    """Moves the simulator's robot by its position motors (Pr2Standin.command_arm_joints). Every motion is a
    generator: it sets motor targets, steps the world CONTROL_DT at a time and yields the seconds stepped, and
    returns its result when done (drive it with run_steps, or step it from a node's main loop)."""

    CONTROL_DT = 1.0 / 60.0

    def __init__(self, sim, speed_fraction=0.6):
        self.sim = sim
        self.robot = sim.robot
        self.speed_fraction = speed_fraction

    def _vmax(self, side):
        return arm_velocity_limits(self.robot, side)

    def _step(self, seconds):
        self.sim.step(seconds)
        return seconds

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
                yield self._step(self.CONTROL_DT)
                if monitor is not None:
                    reason = monitor()
                    if reason:
                        return reason
            current = target
        yield from self.settle(side, current, settle_tol, settle_max_s)
        return None

    def follow_turning(self, side, qs, yaw_from, yaw_to, speed_fraction=None, max_turn_rad_s=1.0):
        """follow() through qs (the first is where the arm is now) while the robot turns from yaw_from to yaw_to,
        the turn spread over the motion as turn_schedule spreads it (what ArmPlanner.turning_clear checks), no
        faster than max_turn_rad_s (each segment slowed for it when the turn is the longer); then settles both."""
        vmax = self._vmax(side) * (speed_fraction or self.speed_fraction)
        yaws = turn_schedule(qs, vmax, yaw_from, yaw_to)
        current, yaw = np.asarray(qs[0], dtype=np.float64), yaws[0]
        for target, yaw_target in zip(qs[1:], yaws[1:]):
            target = np.asarray(target, dtype=np.float64)
            t = max(float(np.max(np.abs(target - current) / vmax)), abs(yaw_target - yaw) / max_turn_rad_s)
            n = max(1, int(math.ceil(t / self.CONTROL_DT)))
            for i in range(1, n + 1):
                self.robot.command_arm_joints(side, (current + (target - current) * (i / n)).tolist())
                self.robot.command_world_yaw(yaw + (yaw_target - yaw) * (i / n), max_velocity=2 * max_turn_rad_s)
                yield self._step(self.CONTROL_DT)
            current, yaw = target, yaw_target
        yield from self.settle(side, current)
        return (yield from self.turn(yaw_to))

    def settle(self, side, q, tol=0.01, max_s=1.0, stalled_rad_s=0.01, stalled_s=0.1):
        """Step until the arm is within tol of q, max_s has passed, or it has stopped short: every joint slower
        than stalled_rad_s for stalled_s (held by a contact, waiting longer brings it no closer; in
        layouts_bench such waits had taken the whole max_s, 7 s in one layout)."""
        waited, still = 0.0, 0.0
        last = np.asarray(self.robot.arm_joint_values(side))
        while waited < max_s:
            if np.max(np.abs(last - np.asarray(q))) < tol:
                return None
            yield self._step(self.CONTROL_DT)
            waited += self.CONTROL_DT
            now = np.asarray(self.robot.arm_joint_values(side))
            still = still + self.CONTROL_DT if np.max(np.abs(now - last)) < stalled_rad_s * self.CONTROL_DT else 0.0
            last = now
            if still >= stalled_s - 1e-9:
                return None
        return None

    def turn(self, yaw, max_velocity=1.0, tol=0.005, max_s=3.0):
        """Turn the robot in place (world_joint) to `yaw`; returns True when it got there."""
        self.robot.command_world_yaw(yaw, max_velocity=max_velocity)
        waited = 0.0
        while waited < max_s and abs(self.robot.world_yaw() - yaw) > tol:
            yield self._step(self.CONTROL_DT)
            waited += self.CONTROL_DT
        return abs(self.robot.world_yaw() - yaw) <= tol

    def gripper(self, side, opening, max_s=1.0, min_s=0.2):
        """Command an opening and step until the fingers stop (reached or blocked by an object)."""
        self.robot.command_gripper(side, opening)
        waited, last = 0.0, self.robot.gripper_opening(side)
        while waited < max_s:
            yield self._step(self.CONTROL_DT)
            waited += self.CONTROL_DT
            now = self.robot.gripper_opening(side)
            if waited >= min_s and abs(now - last) < 1e-4:
                break
            last = now
        return self.robot.gripper_opening(side)

    def open_gripper(self, side, opening, max_s=1.0, roll_rad=WRIST_UNJAM_ROLL_RAD, always_roll=False):
        """gripper(), for letting go of a held object: fingers that have not moved at all are jammed, and are freed
        by rolling the wrist roll_rad one way, then the other, as they keep opening. A mesh object's edge wedged on
        the pads' edges presses them with 20-45 N across their travel, whose friction outdoes the 40 N finger
        motors: closing again and opening higher up had not freed them (layouts_bench layout 18's glue,
        --course-fixtures layout 3's soap2, both carried out of the box still held); rolling moves the contact,
        and the first roll freed both. always_roll: roll both ways whatever the fingers do (an object left stuck to one
        finger). The wrist stays rolled (the next motion brings it back). Returns the opening."""
        start = self.robot.gripper_opening(side)
        opened = yield from self.gripper(side, opening, max_s=max_s)
        q = list(self.robot.arm_joint_values(side))
        roll = self.robot.arm_joint_names(side).index(f"{side}_wrist_roll_joint")
        for turn in (roll_rad, -roll_rad):
            if not always_roll and (opened >= start + JAMMED_FINGERS_M or opened >= opening - JAMMED_FINGERS_M):
                break
            rolled = list(q)
            rolled[roll] += turn
            yield from self.follow(side, [self.robot.arm_joint_values(side), rolled], settle_max_s=0.3)
            opened = yield from self.gripper(side, opening, max_s=max_s)
        return opened

    def lift_torso(self, height_m, tol=0.003, max_s=8.0):
        """Raise or lower the torso to height_m (the arms held as they are); returns True when it got there."""
        self.robot.command_torso(height_m)
        waited = 0.0
        while waited < max_s and abs(self.robot.torso_height() - height_m) > tol:
            yield self._step(self.CONTROL_DT)
            waited += self.CONTROL_DT
        return abs(self.robot.torso_height() - height_m) <= tol

    def wait(self, seconds):
        """Let the world run for `seconds` (motors holding)."""
        waited = 0.0
        while waited < seconds - 1e-9:
            yield self._step(min(self.CONTROL_DT, seconds - waited))
            waited += self.CONTROL_DT


def arm_velocity_limits(robot, side):
    """The arm's joint velocity limits (rad/s), in arm_joint_names order."""
    return np.array([robot._max_velocity[n] for n in robot.arm_joint_names(side)])


def arm_times(qs, vmax):
    """When the arm reaches each of the joint configurations qs (from the first, each segment timed by its slowest
    joint at the limits vmax, as ArmMover.follow times it): an array, 0 first."""
    return np.concatenate([[0.0], np.cumsum([np.max(np.abs(np.subtract(b, a)) / vmax)
                                             for a, b in zip(qs[:-1], qs[1:])])])


def turn_schedule(qs, vmax, yaw_from, yaw_to):
    """The base yaw at each of the joint configurations qs when the robot turns from yaw_from to yaw_to while the arm
    follows them: spread in proportion to each segment's time at the joint limits vmax (so the turn and the arm
    start and end together, at one rate throughout)."""
    times = arm_times(qs, vmax)
    fractions = times / times[-1] if times[-1] > 0 else np.linspace(0.0, 1.0, len(qs))
    return [float(yaw_from + (yaw_to - yaw_from) * f) for f in fractions]


def run_steps(steps):
    """Drive a motion generator to its end (the world steps as fast as it can); returns its result."""
    try:
        while True:
            next(steps)
    except StopIteration as done:
        return done.value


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


def densify(path, step_rad):
    """The joint path with configurations at most step_rad apart (each segment straight in joint space)."""
    qs = [np.asarray(path[0], dtype=np.float64)]
    for a, b in zip(path[:-1], path[1:]):
        a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
        n = max(1, int(math.ceil(np.max(np.abs(b - a)) / step_rad)))
        qs.extend(a + (b - a) * (k / n) for k in range(1, n + 1))
    return [q.tolist() for q in qs]


def interpolate_poses(start, end, step_m=0.02):
    """Points from start to end (both included) at most step_m apart."""
    start, end = np.asarray(start, dtype=np.float64), np.asarray(end, dtype=np.float64)
    n = max(1, int(math.ceil(np.linalg.norm(end - start) / step_m)))
    return [tuple(start + (end - start) * (i / n)) for i in range(n + 1)]
