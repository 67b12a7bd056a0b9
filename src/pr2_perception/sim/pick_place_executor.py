"""The pick_place_routine without ROS: pick an object at a perceived position with one arm of the PR2 stand-in and
drop it into a dropbox, in the pybullet world (the lead's ROS service wraps PickPlaceExecutor.execute).

What the executor knows about the object comes from perception only: the requested pick position (the cluster
centroid), the caller's grasp yaw if given, and a fresh camera frame cut around the pick position (grasp.py): the
object's footprint, top and grasp axis there, and everything else on the table as obstacles. The static map
(tables, dropboxes: the scene's fixtures) is known, as a robot knows its workcell. Ground truth (object_states,
contact points with the held body) is read for the outcome only: which body was picked, where it ended, what moved.

A pick: plan everything first (IK chains, collision checks; motion.py), so an unreachable pose fails before the
arm moves; then turn and unfold the arm out of its rest pose (motion.Unfold), approach high above the object, open,
come down, close, lift, carry round the shoulder to a free slot of the dropbox (placement.drop_slots), lower, open,
and go back to rest the way it came. Every motion is position-motor targets stepped in simulation.

Grasping is by contact and friction: the stepped fingers (grasp.py) close on the object under their motors' force;
no constraint attaches it. A grasp counts only if both fingers touch the same body; the fingers closing fully or
touching nothing ends the pick cleanly.

Keep one executor per simulator: it remembers where it dropped earlier items (the camera cannot see the boxes).
"""
import itertools
import logging
import math
from collections import defaultdict
from dataclasses import dataclass, field
from typing import List, Optional, Sequence, Tuple

import numpy as np
import pybullet as p

from ..evaluation.outcomes import in_dropbox, knocked_objects
from ..manipulation import grasp as G
from ..manipulation.collision_map import thin
from ..manipulation.placement import SLOT_RANGE, drop_slots
from .motion import ArmMover, ArmPlanner, interpolate_poses, polar_route
from .robot import REST, SIDES

APPROACH_ABOVE_M = 0.08          # slow final descent over this height
RELEASE_ABOVE_RIM_M = 0.04       # the held object's bottom this far above the dropbox rim when let go
CARRY_HIT_TOLERANCE = 15       # perceived points a carry route may sweep (stray noise cells) and still count as free
CARRY_HEIGHTS = (0.95, 0.92, 0.89, 0.86, 0.83)


@dataclass
class PickPlaceOutcome:
    success: bool
    message: str
    sim_time_s: float
    placed_body: Optional[int] = None
    object_name: str = ""
    arm: str = ""
    picked_name: Optional[str] = None        # the body the fingers held (simulator state, evaluation only)
    grasped: bool = False
    dropped: bool = False                    # held, then lost before the dropbox (or bounced out)
    knocked: List[str] = field(default_factory=list)
    grasp: Optional[G.GraspPlan] = None
    phases: dict = field(default_factory=dict)   # phase -> simulated seconds


class _Abort(Exception):
    pass


class PickPlaceExecutor:
    def __init__(self, sim, logger=None, speed_fraction=0.6, free_speed_fraction=0.8, descend_speed=0.25,
                 approach_speed=0.08, lift_speed=0.2, carry_speed=0.35, release_speed=0.3):
        """speed_fraction: of each joint's velocity limit while holding an object; free_speed_fraction: with
        empty hands. *_speed: tool speeds (m/s) of the Cartesian segments."""
        self.sim = sim
        self.robot = sim.robot
        self.log = logger or logging.getLogger(__name__)
        self.planner = ArmPlanner(sim.robot, sim.client)
        self.mover = ArmMover(sim, speed_fraction)
        self.descend_speed, self.approach_speed = descend_speed, approach_speed
        self.lift_speed, self.carry_speed, self.release_speed = lift_speed, carry_speed, release_speed
        self.free_speed_fraction = free_speed_fraction
        self._placed = defaultdict(list)         # dropbox name -> [(offset, half length, height)] dropped there
        self._unfolds = {}                       # (arm, heading) -> motion.Unfold (the static map is fixed)
        self._scene_obstacles = np.zeros((0, 3))

    # --- the static map ---------------------------------------------------------------------------------------
    def _fixtures(self):
        objects = set(self.sim.object_names())
        return {n: s for n, s in self.sim.object_states().items() if n not in objects}

    def dropbox_at(self, position):
        """(name, aabb_min, aabb_max) of the dropbox fixture under `position` (nearest in x-y), or None."""
        boxes = [s for s in self._fixtures().values() if s.model == "dropbox"]
        if not boxes:
            return None
        best = min(boxes, key=lambda s: math.hypot((s.aabb_min[0] + s.aabb_max[0]) / 2 - position[0],
                                                   (s.aabb_min[1] + s.aabb_max[1]) / 2 - position[1]))
        return best.name, np.asarray(best.aabb_min), np.asarray(best.aabb_max)

    # --- the routine ------------------------------------------------------------------------------------------
    def execute(self, object_name, arm, pick_position, place_position, grasp_yaw=None) -> PickPlaceOutcome:
        start = self.sim.sim_time_s
        out = PickPlaceOutcome(False, "", 0.0, object_name=str(object_name), arm=str(arm))
        if arm not in SIDES:
            out.message = f"arm must be one of {SIDES}, got {arm!r}"
            return out
        box = self.dropbox_at(place_position)
        if box is None:
            out.message = "no dropbox in the world"
            return out
        before = self.sim.object_states()
        try:
            self._run(out, arm, np.asarray(pick_position, dtype=np.float64), np.asarray(place_position, float),
                      grasp_yaw, box)
        except _Abort as exc:
            out.message = str(exc)
            self._go_home(arm, out)
        self.sim.settle(max_time_s=2.0)
        self._evaluate(out, before, box)
        out.sim_time_s = self.sim.sim_time_s - start
        self.log.info("pick %s (%s arm): %s in %.1f s sim", object_name, arm, out.message, out.sim_time_s)
        return out

    def _run(self, out, arm, pick, place, grasp_yaw, box):
        frame = self.sim.capture()
        cloud = frame.points[:, :3].astype(np.float64)
        table_z = G.estimate_table_z(cloud, pick, default=float(pick[2]) - 0.05)
        est = G.estimate_object(cloud, pick, table_z=table_z)
        table = self._fixtures().get("table")
        self._scene_obstacles = self._table_obstacles(cloud, table_z, table, est)
        if est.found:
            plan = G.plan_grasp(est, grasp_yaw)
            if plan is None:
                raise _Abort(f"the object at the pick position is {min(est.width, est.length):.3f} m across its "
                             f"narrow side: too wide for the gripper")
        else:
            plan = G.blind_grasp(pick, table_z, grasp_yaw)
        out.grasp = plan
        length = est.length if est.found else 0.05
        motion = self._plan_motion(arm, plan, table_z, box, length)
        unfold = motion["unfold"]

        t = self.sim.sim_time_s
        self._leave_rest(arm, unfold)
        self.robot.command_gripper(arm, plan.opening)
        self._follow(arm, motion["approach"], self.descend_speed, free=True)
        self._follow(arm, motion["descend"], self.approach_speed, free=True)
        out.phases["reach"] = self.sim.sim_time_s - t

        t = self.sim.sim_time_s
        opening = self.mover.gripper(arm, 0.0, max_s=1.0)
        held = self._held_body(arm)
        out.phases["close"] = self.sim.sim_time_s - t
        if held is None or opening < 0.003:
            self.mover.gripper(arm, plan.opening, max_s=0.5)
            self._follow(arm, motion["descend"][::-1], self.lift_speed)
            self._follow(arm, [motion["descend"][0], motion["approach"][-1]], self.lift_speed)
            raise _Abort("nothing grasped at the pick position (the fingers closed fully)"
                         if opening < 0.003 else "nothing grasped at the pick position (no contact on both fingers)")
        out.grasped, out.placed_body = True, held
        out.picked_name = self.sim.body_names().get(held)

        t = self.sim.sim_time_s
        lost = self._follow(arm, motion["lift"] + motion["carry"][1:], self.carry_speed,
                            monitor=lambda: None if self._holding(arm, held) else "lost the object")
        out.phases["carry"] = self.sim.sim_time_s - t
        if lost:
            out.dropped = True
            raise _Abort(f"dropped the object while carrying it ({lost})")
        t = self.sim.sim_time_s
        self._follow(arm, motion["lower"], self.release_speed)
        self.mover.gripper(arm, G.FINGER_TRAVEL * 2, max_s=0.6)
        self.sim.step(0.2)
        self._follow(arm, motion["lower"][::-1], self.release_speed, free=True)
        out.phases["release"] = self.sim.sim_time_s - t
        self._placed[box[0]].append(motion["slot"])
        out.message = "placed"
        self._go_home(arm, out, motion["home"])

    def _carry_routes(self, arm, above, over, hang, length):
        """Tool paths from above the object to over the dropbox, round the shoulder (polar_route), straight or
        bulging out or in to pass round things, ranked by how many perceived points the held object would sweep
        through (a few stray ones count as none), then by length."""
        radius = 0.5 * length
        shoulder = self.robot.link_pose(f"{arm}_shoulder_pan_link").position[:2]
        ranked = []
        c = np.asarray(shoulder, dtype=np.float64)
        for reach, bump in ((None, 0.0), (0.55, 0.0), (0.45, 0.0), (0.55, 0.12), (0.45, -0.08), (None, 0.12)):
            route = [tuple(above)]
            r0 = float(np.hypot(*(np.asarray(above[:2]) - c)))
            if reach is not None and r0 > reach:          # first draw the object in towards the shoulder
                inner = c + (np.asarray(above[:2]) - c) * (reach / r0)
                route = interpolate_poses(above, (inner[0], inner[1], above[2]), 0.05)
            route = route[:-1] + polar_route(shoulder, route[-1], over, bump)
            length_m = float(np.sum(np.linalg.norm(np.diff(np.asarray(route), axis=0), axis=1)))
            hits = G.held_object_hits(route, hang, radius, self._scene_obstacles)
            blocked = hits > CARRY_HIT_TOLERANCE
            ranked.append((blocked, hits if blocked else 0, length_m, hits, route))
        ranked.sort(key=lambda r: r[:3])
        return [(r[3], r[2], r[4]) for r in ranked]

    def _table_obstacles(self, cloud, table_z, table, est):
        """Perceived points of everything on the table but the object to pick (dense cells only)."""
        pts = cloud[(cloud[:, 2] > table_z + 0.01) & (cloud[:, 2] < table_z + 0.6)]
        if table is not None:
            pts = pts[(pts[:, 0] > table.aabb_min[0] - 0.02) & (pts[:, 0] < table.aabb_max[0] + 0.02)
                      & (pts[:, 1] > table.aabb_min[1] - 0.02) & (pts[:, 1] < table.aabb_max[1] + 0.02)]
        pts = G.dense_points(pts)
        if est.found:
            r = 0.5 * math.hypot(est.width, est.length) + 0.01
            pts = pts[np.hypot(pts[:, 0] - est.centre[0], pts[:, 1] - est.centre[1]) > r]
        return thin(pts, 0.01)

    def _unfold(self, arm):
        key = (arm, round(self.robot.world_yaw(), 3))
        if key not in self._unfolds:
            self._unfolds[key] = self.planner.unfold(arm, list(REST[arm]), self._fixture_bodies())
        return self._unfolds[key]

    def _fixture_bodies(self):
        return [s.body for s in self._fixtures().values()]

    def _leave_rest(self, arm, unfold):
        yaw0 = self.robot.world_yaw()
        self.mover.turn(yaw0 + unfold.turn)
        self.mover.follow(arm, [self.robot.arm_joint_values(arm), list(unfold.exit), list(unfold.ready)],
                          speed_fraction=self.free_speed_fraction)
        self.mover.turn(yaw0)

    def _plan_motion(self, arm, plan, table_z, box, length):
        """Every joint path of the pick, planned before anything moves; raises _Abort when there is none."""
        fixtures = self._fixture_bodies()
        unfold = self._unfold(arm)
        if unfold is None:
            raise _Abort(f"the {arm} arm has no collision-free way out of its rest pose")
        ready = list(unfold.ready)
        obstacles = self._scene_obstacles
        gx, gy, gz = plan.position
        hang = gz - table_z                              # the held object's bottom is this far below the tool
        candidates = []
        # IK seeds: the ready pose, and with the upper arm rolled either way (the elbow higher or lower: a 7-DOF
        # arm reaches the same gripper pose with its elbow anywhere on a circle)
        seeds = [ready] + [[v + (d if k == 2 else 0.0) for k, v in enumerate(ready)] for d in (0.8, -0.8)]
        for flip, seed in itertools.product((0.0, math.pi), seeds):   # flip: the wrist turned half a turn
            orn = G.closing_yaw_orientation(plan.yaw + flip)
            for carry_z in CARRY_HEIGHTS:
                if carry_z < gz + APPROACH_ABOVE_M + 0.005:
                    break
                above = (gx, gy, carry_z)
                pre = (gx, gy, gz + APPROACH_ABOVE_M)
                q_above = self.planner.ik_from(arm, seed, above, orn)
                if q_above is None:
                    continue
                down = self.planner.ik_chain(arm, q_above, [(w, orn) for w in interpolate_poses(above, pre, 0.03)])
                final = down and self.planner.ik_chain(arm, down[-1], [(w, orn) for w in
                                                                       interpolate_poses(pre, plan.position, 0.02)])
                if not final:
                    continue
                # configurations of the way down that would put the arm into a neighbour seen on the table
                hits = self.planner.cloud_hits(arm, down + final, obstacles)
                cost = float(np.sum(np.abs(np.subtract(q_above, ready))))
                candidates.append((hits, cost, flip, carry_z, q_above, down, final))
                break
        if not candidates:
            raise _Abort(f"pick position ({gx:.3f}, {gy:.3f}, {gz:.3f}) is out of reach of the {arm} arm "
                         f"(no inverse-kinematics solution with the gripper down)")
        failures = []
        candidates.sort(key=lambda c: c[:2])
        if candidates[0][0]:
            self.log.warning("%s arm: every way down to (%.3f, %.3f, %.3f) passes close to an object seen next to it",
                             arm, gx, gy, gz)
        for _, _, flip, carry_z, q_above, down, final in candidates[:3]:
            approach = self.planner.plan_path(arm, ready, q_above, fixtures, obstacles, max_iterations=300)
            if approach is None:                         # the cloud is only a sensor's view: go straight if the
                if not self.planner.path_clear(arm, [ready, q_above], fixtures)[0]:      # static map allows it
                    failures.append("no collision-free approach")
                    continue
                self.log.warning("%s arm: the approach passes close to objects seen on the table", arm)
                approach = [ready, q_above]
            carry = self._plan_carry(arm, down[0], (gx, gy, carry_z), plan.yaw + flip, box, hang, length)
            if carry is None:
                failures.append("no path to the dropbox")
                continue
            over_box, lower, slot, bad = carry
            if bad:
                self.log.warning("%s arm: carrying passes close to objects seen on the table", arm)
            home = self.planner.plan_path(arm, lower[0], ready, fixtures)
            if home is None:
                failures.append("no collision-free way back from the dropbox")
                continue
            return {"unfold": unfold, "approach": approach + down[1:], "descend": [down[-1]] + final[1:],
                    "lift": [final[-1]] + final[::-1][1:] + down[::-1][1:],
                    "carry": over_box, "lower": lower, "home": home, "slot": slot}
        raise _Abort("no collision-free motion: " + "; ".join(failures))

    def _plan_carry(self, arm, q_start, above, yaw, box, hang, length, budget=6):
        """Joint paths from above the object to above a free slot of the dropbox and down to the release height:
        (carry, lower, (slot offset, half length, height), arm configurations close to perceived objects), the
        first whose arm and held object keep clear of what the camera saw on the table, else the least bad of
        `budget` IK-feasible tries; None if none is feasible."""
        name, lo, hi = box
        long_axis = 0 if (hi[0] - lo[0]) >= (hi[1] - lo[1]) else 1
        centre = (lo + hi) / 2
        rim = float(hi[2])
        half_interior = (hi[long_axis] - lo[long_axis]) / 2 - 0.015
        # the object's long side along the box's long side: fingers closing across the box
        yaw_box = 0.0 if long_axis == 1 else math.pi / 2
        best, tries = None, 0
        for offset, under_top in drop_slots(self._placed[name], length / 2, SLOT_RANGE, half_interior)[:3]:
            drop = centre.copy()
            drop[long_axis] += offset
            release_z = max(rim, float(lo[2]) + under_top) + RELEASE_ABOVE_RIM_M + hang
            over = (float(drop[0]), float(drop[1]), max(above[2], release_z + 0.02))
            for (swept, _, path), drop_yaw in itertools.product(self._carry_routes(arm, above, over, hang, length)[:2],
                                                                 (yaw_box, yaw_box + math.pi, yaw)):
                turn = math.remainder(drop_yaw - yaw, 2 * math.pi)
                poses = [(w, G.closing_yaw_orientation(yaw + turn * i / max(len(path) - 1, 1)))
                         for i, w in enumerate(path)]
                chain = self.planner.ik_chain(arm, q_start, poses, max_joint_step=0.5)
                if chain is None:
                    continue
                down = self.planner.ik_chain(arm, chain[-1], [(w, poses[-1][1]) for w in
                                                               interpolate_poses(over, (over[0], over[1], release_z),
                                                                                 0.03)])
                if down is None:
                    continue
                tries += 1
                bad = self.planner.cloud_hits(arm, chain, self._scene_obstacles) + int(swept > CARRY_HIT_TOLERANCE)
                if best is None or bad < best[3]:
                    best = (chain, down, (offset, length / 2, hang), bad)
                if bad == 0 or tries >= budget:
                    return best
        return best

    def _follow(self, arm, qs, speed, monitor=None, free=False):
        tool = self.planner.tool_positions(arm, qs) if speed else None
        return self.mover.follow(arm, qs, cartesian_speed=speed, tool_path=tool, monitor=monitor,
                                 speed_fraction=self.free_speed_fraction if free else None)

    def _go_home(self, arm, out, to_ready=None):
        """Back to the rest pose the way the arm left it (ready, turn, exit, rest, turn back)."""
        t = self.sim.sim_time_s
        here = self.robot.arm_joint_values(arm)
        rest = list(REST[arm])
        unfold = self._unfold(arm)
        if max(abs(a - b) for a, b in zip(here, rest)) > 0.02:
            if unfold is None:
                self.mover.follow(arm, [here, rest], speed_fraction=self.free_speed_fraction)
            else:
                path = to_ready or self.planner.plan_path(arm, here, list(unfold.ready), self._fixture_bodies())
                self.mover.follow(arm, [here] + list((path or [here, list(unfold.ready)])[1:]),
                                  speed_fraction=self.free_speed_fraction)
                yaw0 = self.robot.world_yaw()
                self.mover.turn(yaw0 + unfold.turn)
                self.mover.follow(arm, [self.robot.arm_joint_values(arm), list(unfold.exit), rest],
                                  speed_fraction=self.free_speed_fraction)
                self.mover.turn(yaw0)
        self.robot.command_gripper(arm, 0.0)
        out.phases["home"] = self.sim.sim_time_s - t

    def _finger_bodies(self, arm, finger):
        link = self.robot.links[f"{arm}_gripper_{finger}_finger_link"]
        return {c[2] for c in p.getContactPoints(bodyA=self.robot.body, linkIndexA=link,
                                                 physicsClientId=self.sim.client) if c[2] != self.robot.body}

    def _held_body(self, arm):
        """The dynamic body both fingers touch (finger contact sensing), else None."""
        both = self._finger_bodies(arm, "l") & self._finger_bodies(arm, "r")
        dynamic = [b for b in both if p.getDynamicsInfo(b, -1, physicsClientId=self.sim.client)[0] > 0]
        return dynamic[0] if dynamic else None

    def _holding(self, arm, body):
        return body in self._finger_bodies(arm, "l") or body in self._finger_bodies(arm, "r")

    # --- evaluation (simulator state) ----------------------------------------------------------------------------
    def _evaluate(self, out, before, box):
        after = self.sim.object_states()
        table = before.get("table")
        out.knocked = knocked_objects(before, after, self.sim.object_names(), table,
                                      exclude={out.picked_name} if out.picked_name else set())
        if out.placed_body is None:
            out.success = False
            return
        state = next((s for s in after.values() if s.body == out.placed_body), None)
        inside = state is not None and in_dropbox(state.aabb_min, state.aabb_max, box[1], box[2])
        out.success = inside
        if out.message == "placed":
            if inside:
                out.message = f"placed {out.picked_name} in dropbox {box[0]}"
            else:
                out.dropped = True
                out.message = f"released {out.picked_name} but it is not inside dropbox {box[0]}"
        if out.picked_name and out.picked_name != out.object_name:
            out.message += f" (asked for {out.object_name})"


def run_scene(sim, requests: Sequence[Tuple], logger=None, executor=None) -> List[PickPlaceOutcome]:
    """Execute (object_name, arm, pick_position, place_position[, grasp_yaw]) requests in order."""
    executor = executor or PickPlaceExecutor(sim, logger=logger)
    return [executor.execute(*r) for r in requests]
