"""The pick_place_routine without ROS: pick an object at a perceived position with one arm of the PR2 stand-in and
drop it into a dropbox, in the pybullet world (pr2_sim's service drives PickPlaceExecutor.steps from its main loop;
benches and tests call execute()).

What the executor knows of the world comes from perception only: the request (object name, arm, the pick position
= the cluster's centroid, the place position = the dropbox's origin), the collision map pr2_mover publishes (the
perceived table, the side tables and dropboxes seen while turned, the objects but the target) and a fresh head-camera
frame taken at the start of the pick (grasp.py: the object's footprint, top and grasp axis there, and the neighbours
as obstacles). It never reads a fixture's geometry from the world file. Planning runs in a world of its own
(planning_world.PlanningWorld: a copy of the robot and the map as voxels). Ground truth (object_states, which body
the fingers touch) is read for the outcome only: which body was picked, where it ended, what moved.

A pick: plan everything first (IK chains, collision checks: motion.py), within a wall-time budget, so an unreachable
pose fails before the arm moves; then unfold the arm out of its rest pose (motion.Unfold), turn the base when the
object is out of the arm's reach from where the robot stands (the PR2 turns in place on its world joint), approach
high above the object, open, come down, close, lift, turn back, carry round the shoulder to a free slot of the
dropbox (placement.drop_slots; for a slot beyond the arm's reach from where the robot stands, the base turns towards
the box first; a held object that would sweep its neighbours as the base turns goes up with the torso first), lower,
feeling for the object to touch down (the fingers' load: what a wrist force sensor reads), open, and go back to rest
the way it came. Touching down on something the executor does not know is in the box, where the object would stand
out of it, it backs up and tries another slot (none left: it puts the object back where it was picked). An arm that
stops short of where leaving its rest pose should bring it (held by something the map does not show) ends the pick
there. When the fingers close on nothing, the arm comes back up and tries the next grasp (the other axis of the
footprint, or the other jaw). Every motion is position-motor targets stepped in simulation.

Grasping is by contact and friction: the stepped fingers (grasp.py) close on the object under their motors' force;
no constraint attaches it. The gripper holds something when its fingers stopped apart with both touching it (what a
gripper's encoders and finger pads tell).

steps() is a generator: it yields the simulated seconds of each control step, or a PlanCall (a piece of planning
that must not run on the simulator's thread: run it anywhere and send its result back); it returns the outcome.
Keep one executor per simulator: it remembers where it dropped earlier items (the camera cannot see into the boxes),
and what the held objects touched down on there.

A pick is planned in the frame of the robot standing at its home yaw (the heading it starts from and comes back to;
0 unless the request says otherwise: the challenge world picks facing either side): every perceived input is turned
into that frame once, so the planner's "straight ahead", base turns and carry round the shoulder are the same at any
heading.
"""
import hashlib
import itertools
import logging
import math
import time
from collections import defaultdict
from dataclasses import dataclass, field, replace
from typing import List, Optional, Sequence, Tuple

import numpy as np
import pybullet as p

from ..evaluation.outcomes import in_dropbox, knocked_objects
from ..manipulation import grasp as G
from ..manipulation.collision_map import thin
from ..manipulation.placement import SLOT_RANGE, drop_slots, estimate_dropbox, is_slender, placed_tops
from ..perception.views import to_heading_frame
from .motion import ARM_CAPSULES, ArmMover, ArmPlanner, PlanningTimeout, densify, interpolate_poses, polar_route
from .planning_world import PlanningWorld
from .robot import REST, SIDES

APPROACH_ABOVE_M = 0.08          # slow final descent over this height
RELEASE_ABOVE_RIM_M = 0.04       # the held object's bottom this far above the dropbox rim when let go high
RELEASE_GAP_M = 0.05             # ... or this far above what is under it in the box when let go low (preferred)
MAX_FALL_M = 0.12                # a release from higher (more than two release steps) is taken only when
#                                  no slot lets the item down further,
MAX_HIGH_RELEASE_PLANS = 6       # and at most this many such plans are made before the best of them is taken
CARRY_CLEARANCE_M = 0.03         # the held object's bottom at least this far above the rim while carried in
PLACED_TOP_SLACK_M = 0.02        # ... and above an item let go earlier, whose top may rest higher than its height
#                                  over the floor: tilted against a wall or another item (a snack box let go upright
#                                  stood 1.6 cm higher; a soap carried over it met it: --course-fixtures layout 29)
CARRY_HIT_TOLERANCE = 15       # perceived points a carry route may sweep (stray noise cells) and still count as free
MAP_HIT_TOLERANCE = 2          # collision-map points (2 cm cells, noise filtered) a held object may sweep
RELEASE_MARGIN_M = 0.005        # the held object and the opened fingers this far clear of the map at a release
CARRY_HEIGHTS = (0.95, 0.92, 0.89, 0.86, 0.83)
# Base turns tried when the pick is out of the arm's reach from where the robot stands (smallest first). Up to
# 1.0 rad: further, the other arm (tucked) would sweep the main table's front edge if the turn went wrong.
BASE_YAWS = (0.0, 0.35, 0.7, 1.0)
# The base turn (towards the box) a carry is made at when its slot is beyond placement.SLOT_RANGE: turned 0.35 rad,
# the gripper pointing down reaches the whole of a course box at y +-0.71, 0.88-0.95 m high (IK over a grid of slots).
CARRY_TURN_RAD = 0.35
# Torso lifts a turn holding the object may be made at, the torso rising first (the held object rising straight up
# from where it was lifted to): a snack box 0.95 m up hangs 0.25 m, into its neighbours' tops.
TURN_TORSO_LIFTS = (0.1, 0.15, 0.2)
MAX_GRASP_ATTEMPTS = 3
DRAW_IN_RADIUS_M = 0.55          # a turned pick draws the object in to this far from the robot's axis first
DESCENT_CHECKED_LINKS = ("shoulder_lift_link", "upper_arm_link", "elbow_flex_link", "forearm_link",
                         "wrist_flex_link")
# The gripper pointing down reaches no higher than ~1.0 m over the dropboxes with the torso down: a tall object must
# come over the rim (0.805 m) higher than that, so the torso lifts for the carry, by as little as it takes and at
# most this much (the tucked arm's elbow rises past the side table's front edge with it: 2.3 cm clear at 0.2 m;
# see _torso_clear).
COMFORTABLE_OVER_BOX_Z = 0.93
MAX_TORSO_LIFT_M = 0.2
IDLE_ARM_VOXEL_GIVE_M = 0.01     # how far the tucked arm may go into the map's voxels while the torso rises
# Lowering into a box beside the robot, the upper arm passes over the box's near wall a cm or two above its rim,
# inside the wall's voxels: the torso lifts this much more when that keeps an item from being let go high.
RELEASE_TORSO_EXTRA_M = 0.05
HOLD_MIN_OPENING_M = 0.003       # fingers closed further than this hold nothing
UNWEDGE_ROLL_RAD = 0.6           # the wrist roll for an object still held at the top of the release (motion's
#                                  own 0.2 rad had not freed a wedged glue bottle)
RELEASED_GAP_M = 0.008           # fingers opened this much wider than they held the object have let it go
TOUCH_LOAD_N = 1.0               # the fingers pushed up this hard: the held object rests on something
STUCK_LOAD_N = 0.5               # ... pulled down this hard, rising after letting go: it still hangs on them
MAX_RELEASE_SLOTS = 3            # slots tried in a box where the object touches down on the unexpected
REPLAN_BUDGET_S = 2.0            # planning wall time another slot may take, whatever the pick has spent
TOUCH_SLACK_M = 0.02             # touching down this much higher than planned (over the release gap) is unexpected
BLOCKED_RAD = 0.15               # an arm this far from where a motion should have brought it was held up
DEFAULT_PLANNING_BUDGET_S = 6.0
# The arm behind the wrist stays this far from the top of an item it has let go, on the way back to rest, as from
# the objects on the table (motion.collision_checker); its capsules are 0.5 cm wider than its links
REST_WAY_CLEARANCE_M = 0.01
NO_ROOM = "no room in the box"   # a planning rejection: placement.drop_slots offered no slot at all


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
    failure: str = ""                        # "", bad request, not perceived, unreachable, no path, planning time,
    #                                          grasp, dropped, wrong object, not in box
    base_yaw: float = 0.0                    # the base turn the pick used
    carry_yaw: float = 0.0                   # ... and the carry to the box
    attempts: int = 0                        # grasps tried
    planning_wall_s: float = 0.0             # wall time spent planning (all calls)
    phases: dict = field(default_factory=dict)   # phase -> simulated seconds
    rejections: dict = field(default_factory=dict)   # planning candidates rejected, by why (for the log)

    def rejections_text(self):
        """'why n, why n' (sorted), or '' when planning rejected nothing."""
        return ", ".join(f"{why} {n}" for why, n in sorted(self.rejections.items()))


class PlanCall:
    """A piece of planning (fn(*args)) that a driver runs off the simulator's thread; its result goes back into
    the generator that yielded it."""

    def __init__(self, fn, *args):
        self.fn, self.args = fn, args

    def __call__(self):
        return self.fn(*self.args)


def drive(steps):
    """Run an executor generator to its end in this thread (PlanCalls inline); returns its result."""
    try:
        value = next(steps)
        while True:
            value = steps.send(value() if isinstance(value, PlanCall) else None)
    except StopIteration as done:
        return done.value


class _Abort(Exception):
    def __init__(self, message, failure):
        super().__init__(message)
        self.failure = failure


def _worst(failures):
    """The failure to report of a pick's grasps: "unreachable" before "no path" before the rest."""
    order = ["unreachable", "no path"]
    return min(failures, key=lambda e: order.index(e.failure) if e.failure in order else len(order))


@dataclass
class _Perceived:
    table_z: float
    estimate: G.ObjectEstimate
    obstacles: np.ndarray                    # dense points of everything on the table but the target (fresh frame)
    grasps: list                             # GraspPlan candidates, best first


@dataclass
class _Plan:
    grasp: G.GraspPlan
    base_yaw: float
    unfold: object
    approach: list
    descend: list
    lift: list
    carry: list
    lower: list
    home: list
    slot: tuple
    box_key: tuple
    torso: float = 0.0                     # torso lift for the carry (0: down)
    carry_yaw: float = 0.0                 # base yaw (relative to home) the carry and the release are made at
    transit: int = 0                       # approach[:transit]: the planned path from ready to over the object
    box: object = None                     # placement.DropboxEstimate the release is planned in
    release_yaw: float = 0.0               # the fingers' closing yaw at the release (base at carry_yaw)
    support_z: float = 0.0                 # top of what the held object should come to rest on
    torso_first: bool = False              # the torso rises before the base turns to carry_yaw (_turn_lift)
    open_in_transit: bool = True           # the fingers open on the way over the object (else once above it)


class PickPlaceExecutor:
    def __init__(self, sim, logger=None, planning_budget_s=DEFAULT_PLANNING_BUDGET_S, speed_fraction=0.7,
                 free_speed_fraction=1.0, transit_speed=0.5, descend_speed=0.25, approach_speed=0.08, lift_speed=0.2,
                 carry_speed=0.35, release_speed=0.3):
        """planning_budget_s: wall time a request may spend planning its pick (None: unlimited); speed_fraction:
        of each joint's velocity limit while holding an object; free_speed_fraction: with empty hands.
        *_speed: tool speeds (m/s) of the Cartesian segments."""
        self.sim = sim
        self.robot = sim.robot
        self.log = logger or logging.getLogger(__name__)
        self.planning_budget_s = planning_budget_s
        self.world = PlanningWorld()
        self.planner = ArmPlanner(self.world.robot, self.world.client)
        self.mover = ArmMover(sim, speed_fraction)
        self.transit_speed, self.descend_speed, self.approach_speed = transit_speed, descend_speed, approach_speed
        self.lift_speed, self.carry_speed, self.release_speed = lift_speed, carry_speed, release_speed
        self.free_speed_fraction = free_speed_fraction
        self._placed = defaultdict(list)         # dropbox (rounded place x, y) -> [drop_slots' placed items]
        self._map_points = np.zeros((0, 3))
        self._scene_obstacles = np.zeros((0, 3))
        self._unfolds = {}                       # arm -> the last motion.Unfold found
        self._box_reach = {}                     # (arm, box) -> some slot in reach
        self._heights, self._heights_key = G.HeightMap(np.zeros((0, 3))), None
        self._why = defaultdict(int)             # planning failures by kind, for the log
        self._home_yaw = 0.0                     # world yaw the current pick is planned from and returns to

    def close(self):
        self.world.close()

    # --- the routine ------------------------------------------------------------------------------------------
    def execute(self, object_name, arm, pick_position, place_position, collision_map=None, grasp_yaw=None,
                target_points=None, home_yaw=0.0) -> PickPlaceOutcome:
        """One pick and place, start to end (the world steps as fast as it can; planning inline)."""
        return drive(self.steps(object_name, arm, pick_position, place_position, collision_map, grasp_yaw,
                                target_points, home_yaw))

    def steps(self, object_name, arm, pick_position, place_position, collision_map=None, grasp_yaw=None,
              target_points=None, home_yaw=0.0):
        """The pick as a generator (see the module docstring). collision_map: (N,3+) perceived points, the target
        removed (what /pr2/3d_map/points carries); target_points: the target's cluster as perception segmented
        it, when known (grasp.estimate_object); everything in the world frame. home_yaw: the world yaw (rad) the
        robot turns to first, plans from and comes back to."""
        start = self.sim.sim_time_s
        out = PickPlaceOutcome(False, "", 0.0, object_name=str(object_name), arm=str(arm))
        self._why.clear()
        try:
            pick, place = self._checked_request(object_name, arm, pick_position, place_position, collision_map)
        except _Abort as exc:
            out.message, out.failure = str(exc), exc.failure
            self.log.warning("pick %r (%s arm): %s", object_name, arm, out.message)
            return out
        try:
            self._home_yaw = float(home_yaw)
            if not math.isfinite(self._home_yaw):
                raise ValueError
        except (TypeError, ValueError):
            out.message, out.failure = f"home_yaw {home_yaw!r} is not a finite angle", "bad request"
            self.log.warning("pick %r (%s arm): %s", object_name, arm, out.message)
            return out
        before = self.sim.object_states()                  # evaluation only
        if abs(self.robot.world_yaw() - self._home_yaw) > 0.005:
            yield from self.mover.turn(self._home_yaw)
        frame = self._homed(self.sim.capture().points[:, :3])   # the head camera, now
        state = self._planning_state()
        target = None if target_points is None or not len(target_points) else self._homed(target_points)
        pick_h, place_h = self._homed(pick), self._homed(place)
        planned = yield PlanCall(self._timed, out, self._plan_pick, arm, pick_h, place_h, (frame, target), state,
                                 self._homed(collision_map), _minus(grasp_yaw, home_yaw), 0, None, None)
        moved = False
        try:
            if isinstance(planned, _Abort):
                raise planned
            perceived, plan = planned
            moved = True
            yield from self._run(out, arm, pick_h, place_h, perceived, plan, state)
        except _Abort as exc:
            out.message, out.failure = str(exc), exc.failure
            if moved:
                yield from self._go_home(arm, out)
        yield from self._settle(2.0)
        self._evaluate(out, before, place)
        out.sim_time_s = self.sim.sim_time_s - start
        out.rejections = {why: n for why, n in self._why.items() if n}
        (self.log.info if out.success else self.log.warning)("pick %s (%s arm): %s in %.1f s sim", object_name, arm,
                                                             out.message, out.sim_time_s)
        return out

    def _homed(self, points):
        """World-frame point(s) (N,3+) or (3,) -> float64 x, y, z in the home frame (the robot at its home yaw)."""
        pts = np.asarray(points, dtype=np.float64)
        one = pts.ndim == 1
        out = to_heading_frame(pts.reshape(-1, pts.shape[-1])[:, :3], self._home_yaw)
        return out[0] if one else out

    def _planning_state(self):
        """The robot's joint positions with the world joint relative to the home yaw (what the planner plans in)."""
        state = self.robot.joint_positions()
        state["world_joint"] = state.get("world_joint", 0.0) - self._home_yaw
        return state

    def _checked_request(self, object_name, arm, pick_position, place_position, collision_map):
        if not isinstance(object_name, str) or not object_name.strip():
            raise _Abort(f"object_name must name the object to pick, got {object_name!r}", "bad request")
        if arm not in SIDES:
            raise _Abort(f"arm must be one of {SIDES}, got {arm!r}", "bad request")
        poses = []
        for what, value in (("pick", pick_position), ("place", place_position)):
            try:
                v = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError):
                raise _Abort(f"{what} position {value!r} is not three numbers", "bad request") from None
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise _Abort(f"{what} position {value!r} is not three finite numbers", "bad request")
            poses.append(v)
        cmap = None if collision_map is None else np.asarray(collision_map)
        if cmap is None or cmap.ndim != 2 or cmap.shape[1] < 3 or not len(cmap):
            raise _Abort("the collision map is empty: the planner has no perceived world to plan in", "bad request")
        return poses

    def _timed(self, out, fn, *args):
        """Run a planning function with the budget's deadline; returns its result, or the _Abort it raised."""
        return self._timed_at_least(out, 0.0, fn, *args)

    def _timed_at_least(self, out, at_least_s, fn, *args):
        """_timed, with at least at_least_s of planning time left for it whatever the pick has spent (a plan the
        arm holding an object over a box needs now)."""
        t0 = time.monotonic()
        budget = self.planning_budget_s
        remaining = None if budget is None else max(budget - out.planning_wall_s, at_least_s)
        self.planner.deadline = None if remaining is None else t0 + max(remaining, 0.0)
        try:
            return fn(*args)
        except _Abort as exc:
            return exc
        except PlanningTimeout as exc:
            return _Abort(f"planning took longer than the {budget:.1f} s budget (while {exc})", "planning time")
        finally:
            self.planner.deadline = None
            out.planning_wall_s += time.monotonic() - t0

    # --- planning (runs in the planning world only) ---------------------------------------------------------------
    def _load_world(self, state, cmap):
        self.world.sync(state)
        key = hashlib.blake2b(np.ascontiguousarray(cmap).tobytes(), digest_size=16).hexdigest()
        self.world.set_map(cmap, key=key)
        if key != self._heights_key:
            self._map_points, self._heights, self._heights_key = cmap, G.HeightMap(cmap), key

    def _perceive(self, seen, pick, grasp_yaw):
        frame, target = seen
        table_z = G.estimate_table_z(frame, pick, default=None)
        if table_z is None:
            raise _Abort(f"no table seen under the pick position ({pick[0]:.3f}, {pick[1]:.3f}, {pick[2]:.3f})",
                         "not perceived")
        est = G.estimate_object(frame, pick, table_z=table_z, target=target)
        if not est.found:
            raise _Abort(f"nothing seen at the pick position ({pick[0]:.3f}, {pick[1]:.3f}, {pick[2]:.3f})",
                         "not perceived")
        grasps = G.grasp_candidates(est, grasp_yaw)
        if not grasps:
            raise _Abort(f"the object at the pick position is {min(est.width, est.length):.3f} m across its "
                         f"narrow side: too wide for the gripper", "unreachable")
        return _Perceived(table_z, est, self._table_obstacles(frame, table_z, est), grasps)

    def _plan_pick(self, arm, pick, place, frame, state, cmap, grasp_yaw, attempt, perceived, unfold):
        """(perceived, _Plan) for grasp candidate `attempt`, or raises _Abort. The first call (unfold None) starts
        from the rest pose; a retry (the first plan's unfold) from where the arm is (above the object, the base
        turned as planned)."""
        if perceived is None:
            perceived = self._perceive(frame, pick, grasp_yaw)
        self._load_world(state, _solid_to_table(_without_target(cmap, perceived), perceived.table_z))
        box = estimate_dropbox(cmap, place)
        if box is None:
            raise _Abort(f"no dropbox seen at the place position ({place[0]:.3f}, {place[1]:.3f}, {place[2]:.3f}) "
                         "in the collision map", "unreachable")
        if not self._box_reachable(arm, box):
            raise _Abort(f"the dropbox at ({place[0]:.3f}, {place[1]:.3f}) is out of reach of the {arm} arm",
                         "unreachable")
        failures = []
        for grasp in perceived.grasps[attempt:]:
            if failures and grasp.collisions >= G.CROWDED_MIN_POINTS:
                # a grasp sweeping fewer of the neighbours' points has no motion: the item waits for its neighbours
                # to go rather than have the jaws come down on one (with the clear grasp of the sticky notes out of
                # reach, the other's finger landed on soap2 and pushed it over: layouts_bench layout 73)
                worst = _worst(failures)
                raise _Abort(f"{worst}; the other grasp would push a neighbour ({grasp.collisions} of its points in "
                             "the open fingers' way)", worst.failure)
            self.planner.check_deadline("choosing a grasp")
            try:
                return perceived, self._plan_motion(arm, grasp, perceived, box, state, unfold)
            except _Abort as exc:
                failures.append(exc)
                if unfold is not None:
                    break
        raise _worst(failures)

    def _plan_motion(self, arm, plan, perceived, box, state, unfold=None):
        """Every joint path of the pick, planned before anything moves; raises _Abort when there is none. With
        `unfold` (a retry), from the arm's configuration in `state` at the base yaw there."""
        obstacles = self.world.obstacles
        cloud = perceived.obstacles
        table_z = perceived.table_z
        gx, gy, gz = plan.position
        hang = gz - table_z                              # the held object's bottom is this far below the tool
        span = _held_span(perceived.estimate)
        heights = CARRY_HEIGHTS                          # over the table; the carry rises to the box's
        retry = unfold is not None
        if retry:
            ready = [state[n] for n in self.robot.arm_joint_names(arm)]
            yaws = [float(state.get("world_joint", 0.0))]
        else:
            unfold = self._unfold_for(arm)
            if unfold is None:
                other = next(s for s in SIDES if s != arm)
                off = max(abs(state[n] - v) for n, v in zip(self.robot.arm_joint_names(other), REST[other]))
                why = f": the {other} arm is {off:.2f} rad from its rest pose" if off > BLOCKED_RAD else ""
                raise _Abort(f"the {arm} arm has no collision-free way out of its rest pose in the collision map{why}",
                             "no path")
            ready = list(unfold.ready)
            with self.planner.at_yaw(0.0):            # turn towards the object's side of the shoulder first
                sign = 1.0 if gy > self._shoulder_xy(arm)[1] else -1.0
            yaws = [sign * y for y in BASE_YAWS] + [-sign * y for y in BASE_YAWS[1:]]
        reach_failures = []
        blocked = self._why["descent hits map"]      # IK solutions whose way down the map blocks (see below)
        for yaw in yaws:
            self.planner.check_deadline("reaching for the object")
            with self.planner.at_yaw(yaw):
                if not self._within_reach(arm, (gx, gy, gz)):
                    reach_failures.append(yaw)
                    continue
                candidates = self._grasp_configurations(arm, plan, ready, heights, cloud)
            if not candidates:
                reach_failures.append(yaw)
                continue
            if not retry and yaw and not self.planner.turn_clear(arm, ready, 0.0, yaw, obstacles):
                continue
            result = self._plan_from(arm, plan, perceived, box, yaw, ready, candidates, hang, span, unfold, retry)
            if result is not None:
                return result
        if len(reach_failures) == len(yaws) and self._why["descent hits map"] > blocked:
            # the gripper gets there, but the arm behind it would pass through something perceived: not "out of
            # reach" (a neighbour in the way may be picked first, and the item tried again)
            raise _Abort(f"no collision-free way down to ({gx:.3f}, {gy:.3f}, {gz:.3f}) for the {arm} arm, even with "
                         f"the base turned by up to {max(BASE_YAWS):.1f} rad: the arm behind the gripper would pass "
                         "through what the collision map shows", "no path")
        if len(reach_failures) == len(yaws):
            raise _Abort(f"pick position ({gx:.3f}, {gy:.3f}, {gz:.3f}) is out of reach of the {arm} arm, even with "
                         f"the base turned by up to {max(BASE_YAWS):.1f} rad (no inverse-kinematics solution with "
                         "the gripper down)", "unreachable")
        if self._why[NO_ROOM]:            # drop_slots gives every grasp's footprint both ways round: none fits
            raise _Abort(f"the dropbox has no room left for the object at ({gx:.3f}, {gy:.3f}): every slot is on "
                         "what reaches the rim", "box full")
        raise _Abort(f"no collision-free motion for the {arm} arm to ({gx:.3f}, {gy:.3f}) and on to the dropbox",
                     "no path")

    def _box_reachable(self, arm, box):
        """Some slot of the box reachable with the gripper down, the robot standing (a cheap reach test first)."""
        key = (arm, _box_key(box), round(box.rim_z, 2))
        if key not in self._box_reach:
            ok = False
            with self.planner.at_yaw(0.0):
                for torso, offset, z in itertools.product((0.0, MAX_TORSO_LIFT_M), (0.0, *SLOT_RANGE), (0.9, 1.0)):
                    x, y = box.point_at(offset)
                    with self.planner.at_torso(torso):
                        if not self._within_reach(arm, (x, y, z + torso)):
                            continue
                        if self.planner.ik_from(arm, list(REST[arm]), (x, y, z + torso), G.GRIPPER_DOWN,
                                                random_seeds=30) is not None:
                            ok = True
                            break
            self._box_reach[key] = ok
        return self._box_reach[key]

    def _unfold_for(self, arm):
        """The way out of the rest pose: the last one found if the new map still allows it, else a new search."""
        with self.planner.at_yaw(0.0), self.planner.at_torso(0.0):
            known = self._unfolds.get(arm)
            if known is not None and self.planner.unfold_clear(arm, known, list(REST[arm]), self.world.obstacles):
                return known
            self._unfolds[arm] = self.planner.unfold(arm, list(REST[arm]), self.world.obstacles)
            return self._unfolds[arm]

    def _shoulder_xy(self, arm):
        return self.planner.robot.link_pose(f"{arm}_shoulder_pan_link").position[:2]

    def _within_reach(self, arm, tool):
        """Cheap test before any IK: the wrist (0.18 above a downward tool) within the arm's length of the
        shoulder."""
        shoulder = np.asarray(self.planner.robot.link_pose(f"{arm}_shoulder_pan_link").position)
        wrist = np.asarray(tool) + (0.0, 0.0, 0.18)
        return float(np.linalg.norm(wrist - shoulder)) < 0.1 + 0.4 + 0.321 + 0.02

    def _grasp_configurations(self, arm, plan, ready, heights, cloud):
        """The ways down to the grasp, per wrist flip and IK seed: IK at the grasp, then straight up through the
        approach point to as high as the arm reaches (up to the highest carry height). Each is (cloud hits, cost,
        flip, carry height, q_above, down [above .. pre], final [pre .. grasp]), ranked by how many of its
        configurations come close to a neighbour the camera sees, then by how far from the ready pose."""
        gx, gy, gz = plan.position
        pre = (gx, gy, gz + APPROACH_ABOVE_M)
        lowest = gz + APPROACH_ABOVE_M + 0.01
        top = max(max(heights), lowest)
        candidates = []
        seeds = [ready] + [[v + (d if k == 2 else 0.0) for k, v in enumerate(ready)] for d in (0.8, -0.8)]
        # the way down must keep the arm behind the gripper (upper arm to wrist) clear of the map: the gripper
        # itself comes close to the target and its neighbours by design (plan_grasp checked its fingers)
        arm_only = {self.planner.robot.links[f"{arm}_{n}"] for n in DESCENT_CHECKED_LINKS}
        up = interpolate_poses(plan.position, pre, 0.02) + interpolate_poses(pre, (gx, gy, top), 0.03)[1:]
        n_final = len(interpolate_poses(plan.position, pre, 0.02))
        for flip in (0.0, math.pi):                      # flip: the wrist turned half a turn
            orn = G.closing_yaw_orientation(plan.yaw + flip)
            for seed in seeds:
                self.planner.check_deadline("reaching for the object")
                q_grasp = self.planner.ik_from(arm, seed, plan.position, orn)
                if q_grasp is None:
                    if seed is ready:
                        break                            # the grasp pose itself is out of reach this way
                    continue
                # small joint steps only: the arm moves straight in joint space between these configurations
                chain = self.planner.ik_chain(arm, q_grasp, [(w, orn) for w in up[1:]], partial=True,
                                              seed_is_on_path=True, max_joint_step=0.25)
                qs = [q_grasp] + chain
                if len(qs) < len(up) and up[len(qs) - 1][2] < lowest:
                    continue                             # cannot rise high enough above the object
                final, down = qs[:n_final][::-1], qs[n_final - 1:][::-1]
                if not self.planner.path_clear(arm, qs, self.world.obstacles, margin_m=0.0, links=arm_only)[0]:
                    self._why["descent hits map"] += 1
                    continue
                hits = self.planner.cloud_hits(arm, qs, cloud)
                cost = float(np.sum(np.abs(np.subtract(down[0], ready))))
                candidates.append((hits, cost, flip, up[len(qs) - 1][2], down[0], down, final))
                break
            if candidates and candidates[-1][0] == 0:
                break                                        # a clean one: good enough
        candidates.sort(key=lambda c: c[:2])
        return candidates

    def _plan_from(self, arm, plan, perceived, box, yaw, ready, candidates, hang, span, unfold, retry):
        obstacles = self.world.obstacles
        cloud = perceived.obstacles
        for _, _, flip, _, q_above, down, final in candidates[:3]:
            self.planner.check_deadline("planning the approach")
            with self.planner.at_yaw(yaw):
                # the fingers open on the way over (no time lost to opening them), when the open fingers clear
                # the map: fully open they reach 4.5 cm each side of the tool, and a transit planned for closed
                # fingers, 1.5 cm over a standing book's top, swept it off the table as they opened (layouts_bench
                # layout 46)
                with self.planner.at_opening(arm, plan.opening):
                    approach = self.planner.plan_path(arm, ready, q_above, obstacles, cloud, max_iterations=300)
                open_in_transit = approach is not None
                if approach is None:                     # else closed over, opened above the object
                    approach = self.planner.plan_path(arm, ready, q_above, obstacles, cloud, max_iterations=300)
                    self.log.debug("approach: no way over with the fingers open; opening them above the object")
                if approach is None:
                    continue
                lift = [final[-1]] + final[::-1][1:] + down[::-1][1:]
                above = self.planner.tool_positions(arm, [q_above])[0]
                if yaw:                                  # draw the object in before the base turns back with it
                    drawn = self._draw_in(arm, q_above, above, plan.yaw + flip, hang, span)
                    lift, q_above, above = lift + drawn[1:], drawn[-1], self.planner.tool_positions(arm,
                                                                                                   [drawn[-1]])[0]
            carry = self._plan_carry(arm, q_above, above, plan.yaw + flip, yaw, box, hang, span,
                                     perceived.estimate.height, unfold, _footprint(perceived.estimate, plan),
                                     G.opening_for(plan.mode, plan.expected_width))
            if carry is None:
                continue
            over_box, lower, slot, torso, home, carry_yaw, release_yaw, support_z, torso_first = carry
            return _Plan(plan, yaw, unfold, approach + down[1:], [down[-1]] + final[1:], lift, over_box, lower, home,
                         slot, _box_key(box), torso, carry_yaw, len(approach), box, release_yaw, support_z,
                         torso_first, open_in_transit)
        return None

    def _draw_in(self, arm, q_above, above, yaw, hang, span, radius_m=DRAW_IN_RADIUS_M):
        """Joint path from above the object towards the robot's axis (same height, same gripper yaw) until
        radius_m from it, clear of the map, the held object sweeping nothing: what a turned pick does before the
        base turns back, so the carry starts within easy reach. When something stands in the way, less far in (10
        cm short of that, else not at all: the turn back and the carry are checked from wherever it ends; measured
        on layouts_bench, where requiring it rejected picks the carry could make). [q_above] when already that close
        or when no way in is clear."""
        r = float(np.hypot(above[0], above[1]))
        orn = G.closing_yaw_orientation(yaw)
        for radius in (radius_m, radius_m + 0.1):
            if r <= radius:
                return [q_above]
            end = (above[0] * radius / r, above[1] * radius / r, above[2])
            path = interpolate_poses(above, end, 0.04)
            if self._heights.sweep_top(np.asarray(path)[:, :2], 0.5 * span) > above[2] - hang - CARRY_CLEARANCE_M:
                continue
            chain = self.planner.ik_chain(arm, q_above, [(w, orn) for w in path[1:]], max_joint_step=0.4,
                                          seed_is_on_path=True)
            if chain is not None and self.planner.path_clear(arm, [q_above] + chain, self.world.obstacles,
                                                             margin_m=0.005)[0]:
                return [q_above] + chain
        return [q_above]

    @staticmethod
    def _torso_for(carry_z):
        """The torso lift that brings a carry at tool height carry_z within comfortable reach (0 for most), in cm
        steps; None when even the highest lift does not."""
        need = math.ceil(max(carry_z - COMFORTABLE_OVER_BOX_Z, 0.0) * 100) / 100
        return need if need <= MAX_TORSO_LIFT_M + 1e-9 else None

    def _torso_clear(self, arm, q, height_m, yaw=0.0, step_m=0.02):
        """The whole robot (the arm at q, the base at yaw) clear of the map while the torso rises to height_m.

        The other arm, tucked, is let into the voxels by IDLE_ARM_VOXEL_GIVE_M: its elbow rises past the side
        table's front edge 2.3 cm from it at a 0.2 m lift (the simulator's geometry), a gap the edge's voxels
        (2 cm cells round points with 1 cm of noise, grown 0.5 cm, extended 2 cm down) fill: every torso lift
        over 0.13 m was refused for it (layouts_bench layouts 0 and 13), so tall objects could not be carried."""
        heights = np.linspace(0.0, height_m, max(2, int(math.ceil(height_m / step_m)) + 1))
        return self._robot_clear(arm, q, [yaw], heights, margin_m=0.0)

    def _robot_clear(self, arm, q, yaws, heights, margin_m):
        """The whole robot (the arm at q) clear of the map by margin_m at every base yaw and torso height given,
        the other arm, tucked, let into the voxels by IDLE_ARM_VOXEL_GIVE_M (see _torso_clear)."""
        other = next(s for s in SIDES if s != arm)
        idle = [i for name, i in self.planner.robot.links.items() if name.startswith(other + "_")]
        rest = [i for i in self.world._all_links if i not in set(idle)]
        saved = self.planner._save(arm)
        try:
            self.planner._set(arm, q)
            for yaw, h in itertools.product(yaws, heights):
                with self.planner.at_yaw(yaw), self.planner.at_torso(h):
                    if (self.world.robot_hits(rest, margin_m=margin_m) is not None
                            or self.world.robot_hits(idle, margin_m=margin_m - IDLE_ARM_VOXEL_GIVE_M) is not None):
                        return False
            return True
        finally:
            self.planner._restore(arm, saved)

    def _turn_lift(self, arm, q, tool, yaw_from, yaw_to, hang, span):
        """The torso lift (0, or of TURN_TORSO_LIFTS, smallest first) at which the robot can turn from yaw_from to
        yaw_to holding the object at q (_turn_clear_holding), the torso rising first where it holds it: None when
        none is clear. A tall object held over the table sweeps its neighbours as the base turns, at any height the
        arm reaches (layouts_bench: 30 of 79 failed picks had carries refused for it, and the snack boxes retried
        last were let go on piles); 15 cm higher it clears them. The torso rises at yaw_from and the robot turns
        with it there as _torso_clear checks a rise (the tucked arm's elbow passes the side table's front edge)."""
        if self._turn_clear_holding(arm, q, tool, yaw_from, yaw_to, hang, span):
            return 0.0
        yaws = np.linspace(yaw_from, yaw_to, max(2, int(math.ceil(abs(yaw_to - yaw_from) / 0.1)) + 1))
        for lift in TURN_TORSO_LIFTS:
            arc = [_rotate_xy((tool[0], tool[1], tool[2] + lift), a - yaw_from) for a in yaws]
            # the turn checked as turn_clear does, the tucked arm let into the voxels as while the torso rises
            if (G.held_object_hits(arc, hang, 0.5 * span, self._map_points) <= MAP_HIT_TOLERANCE
                    and self._torso_clear(arm, q, lift, yaw_from)
                    and self._robot_clear(arm, q, yaws, [lift], margin_m=0.01)):
                return lift
        return None

    def _turn_clear_holding(self, arm, q, tool, yaw_from, yaw_to, hang, span):
        """The robot turning from yaw_from to yaw_to holding the object at q (the tool at `tool` at yaw_from): the
        arm clear of the map, the object's arc clear of what is on the table and in the map."""
        if not self.planner.turn_clear(arm, q, yaw_from, yaw_to, self.world.obstacles):
            return False
        arc = [_rotate_xy(tool, a - yaw_from)
               for a in np.linspace(yaw_from, yaw_to, max(2, int(abs(yaw_to - yaw_from) / 0.05)))]
        hits = G.held_object_hits(arc, hang, 0.5 * span, self._map_points)
        return hits <= MAP_HIT_TOLERANCE

    def _route_shapes(self, arm, start_xy, end_xy):
        """x-y paths from above the object to over the dropbox round the shoulder (polar_route): straight, drawn in
        towards the shoulder first, or bulging out or in to pass round things; with their lengths."""
        shoulder = self._shoulder_xy(arm)
        c = np.asarray(shoulder, dtype=np.float64)
        a = (float(start_xy[0]), float(start_xy[1]), 0.0)
        b = (float(end_xy[0]), float(end_xy[1]), 0.0)
        shapes = []
        for reach, bump in ((None, 0.0), (0.55, 0.0), (0.45, 0.0), (0.55, 0.12), (0.45, -0.08), (None, 0.12)):
            route = [a]
            r0 = float(np.hypot(*(np.asarray(a[:2]) - c)))
            if reach is not None:
                if r0 <= reach:
                    continue
                inner = c + (np.asarray(a[:2]) - c) * (reach / r0)     # first draw the object in
                route = interpolate_poses(a, (inner[0], inner[1], 0.0), 0.05)
            route = route[:-1] + polar_route(shoulder, route[-1], b, bump)
            xy = np.asarray(route)[:, :2]
            shapes.append((xy, float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)))))
        return shapes

    def _plan_carry(self, arm, q_start, above, yaw, pick_yaw, box, hang, span, height, unfold, footprint, opening,
                    budget=8, in_box_only=False):
        """From above the object (the arm at q_start, the tool at `above` with the gripper at `yaw`, the base turned
        to pick_yaw, torso down) to a free slot of the dropbox and down into it, and back to the ready pose:
        (carry, lower, slot, torso lift, home, carry yaw, the fingers' yaw there, the top of what is under the
        slot), or None. footprint: the held object's (half along, half
        across) the box when the fingers close across it; slot: what it leaves in the box (along, across, half
        along, half across, height: placement.drop_slots); in_box_only: no slot where it would stand out of the box.

        The object goes in with the fingers closing across the box or, a quarter turn round, along it (the gripper
        pointing down reaches higher and further over a box beside the robot that way). The carry is made with the
        base at yaw 0 or, for a slot beyond SLOT_RANGE, turned CARRY_TURN_RAD towards the box: the base turns there
        from pick_yaw holding the object over the pick. Carry routes are ranked by slot, then no turn first, then
        by the height the held object must be carried at to pass over everything the map shows along them (and the
        rim) with CARRY_CLEARANCE_M to spare, then by length: straight up to that height, then round at it, the
        torso lifted when that is out of the arm's comfortable reach. The object goes down into the box to just
        above what is under it (a short drop cannot bounce out), or, when the arm, the held object or the fingers
        opening (to `opening`) would meet a wall there, less far; it is let go from more than MAX_FALL_M above what
        is under it only when no slot lets it down further."""
        key = _box_key(box)
        across_box = G.wrap_half_turn(box.long_yaw + math.pi / 2)   # fingers closing across the box
        along_box = G.wrap_half_turn(box.long_yaw)
        turn = math.copysign(CARRY_TURN_RAD, box.centre[1])
        radius = 0.5 * span
        half_along, half_across = footprint
        ranked = drop_slots(self._placed[key], half_along, half_across, (-1.0, 1.0), box.inner_half_long(),
                            box.inner_half_short(), min_apart_m=0.03, turnable=True, reach_first=SLOT_RANGE,
                            height_m=height, in_box_only=in_box_only)
        if not ranked:
            self._why[NO_ROOM] += 1
            return None
        # the best six, then the best on the centre line (the easiest reach: in the challenge world's boxes the
        # best six were all out of reach), then the best within SLOT_RANGE (no turn)
        near = [s for s in ranked if SLOT_RANGE[0] - 1e-9 <= s[0] <= SLOT_RANGE[1] + 1e-9]
        slots = list(dict.fromkeys(ranked[:6] + [s for s in ranked if s[1] == 0.0][:6] + near[:6]))
        pts = self._map_points
        # what earlier releases left standing out of this box, as remembered: the map was made before them (a
        # biscuit box carried at the map's height met a snack box standing 4 cm over the rim, was let go on it and
        # fell onto the robot's base: layouts_bench --course-fixtures layout 47)
        placed = G.HeightMap(placed_tops(box, self._placed[key]) + (0.0, 0.0, PLACED_TOP_SLACK_M))
        near_box = pts[np.hypot(pts[:, 0] - box.centre[0], pts[:, 1] - box.centre[1]) < box.half_long + 0.2]
        options, turn_ok, box_lets_down = [], {}, {}
        slender = is_slender(*footprint, height)
        for rank, (offset, side, under_top, turned) in enumerate(slots):
            drop = box.point_at(offset, side)
            for carry_yaw in ((0.0, turn) if (offset, side, under_top, turned) in near else (turn,)):
                if carry_yaw not in turn_ok:
                    turn_ok[carry_yaw] = 0.0 if carry_yaw == pick_yaw else self._turn_lift(
                        arm, q_start, above, pick_yaw, carry_yaw, hang, span)
                if turn_ok[carry_yaw] is None:
                    self._why["turn holding the object"] += 1
                    continue
                start = _rotate_xy(above, carry_yaw - pick_yaw)      # the tool once the base has turned
                with self.planner.at_yaw(carry_yaw):
                    shapes = self._route_shapes(arm, start[:2], drop)
                for xy, route_length in shapes:
                    top = max(self._heights.sweep_top(xy[:-1], radius), placed.sweep_top(xy[:-1], radius))
                    carry_z = max(start[2], box.rim_z + CARRY_CLEARANCE_M + hang, top + CARRY_CLEARANCE_M + hang)
                    key = (offset, side, turned, carry_yaw, round(carry_z, 3))
                    if key not in box_lets_down:
                        box_lets_down[key] = not slender or any(
                            not self._release_blocked(near_box, drop, drop_yaw, footprint, opening, z, hang, carry_z)
                            for drop_yaw in _drop_yaws(turned, along_box, across_box, yaw + carry_yaw - pick_yaw)
                            for z in _release_heights(box, under_top, hang, carry_z)
                            if z - hang - (box.inner_floor_z + under_top) <= MAX_FALL_M)
                    for extra in (0.0, RELEASE_TORSO_EXTRA_M):
                        options.append(((not box_lets_down[key], rank, carry_yaw != 0.0, extra, round(carry_z, 2),
                                         route_length),
                                        (offset, side, turned), under_top, carry_yaw, extra, start, xy, carry_z,
                                        turn_ok[carry_yaw]))
        # a slender item (it tips when let go high) first where the box lets it down low enough (the walls and what
        # is in the box, not the arm: the high-release plans' budget had gone on two slots by a wall, where the open
        # fingers met it, and a glue bottle was let go 0.2 m up and tipped onto a book, with slots free on the centre
        # line: layouts_bench layout 85; for every item, a soap let down low a slot further on met an earlier item
        # not where remembered, where the high release at the best slot had landed: layouts 5, 17, 24); then the
        # best slot, no turn, the torso no higher than the carry needs, the lowest carry, the shortest
        options.sort(key=lambda o: o[0])
        tries, torso_ok, reach, out_of_reach, best_high = defaultdict(int), {}, {}, set(), None
        let_go_high = set()                              # slots (and base yaws) already planned with a high release
        for (offset, side, turned), under_top, carry_yaw, extra, start, xy, carry_z, turn_lift in (
                o[1:] for o in options):
            # this option's slot (the release checks had looked at the last slot enumerated above, wherever this
            # one was: a snack box let down at the box's end caught its rim, layouts_bench layout 25)
            drop = box.point_at(offset, side)
            if (offset, side, turned, carry_yaw, extra) in let_go_high or (
                    extra and (offset, side, turned, carry_yaw, 0.0) not in let_go_high):
                continue                 # another route would end the same; the torso higher only to let go lower
            self.planner.check_deadline("planning the carry to the dropbox")
            torso = self._torso_for(carry_z)
            if torso is not None and extra:
                torso = round(torso + extra, 2) if torso + extra <= MAX_TORSO_LIFT_M + 1e-9 else None
            if torso is None:
                self._why["carry too high"] += 1
                continue
            torso = max(torso, turn_lift)            # the torso rose before the turn (checked by _turn_lift)
            rise_yaw = pick_yaw if turn_lift else carry_yaw
            if (torso, carry_yaw, rise_yaw) not in torso_ok:
                torso_ok[torso, carry_yaw, rise_yaw] = not torso or (
                    self._torso_clear(arm, q_start, torso, rise_yaw)
                    and self._torso_clear(arm, unfold.ready, torso, carry_yaw))
            if not torso_ok[torso, carry_yaw, rise_yaw]:
                self._why["torso lift"] += 1
                continue
            lifted = (start[0], start[1], start[2] + torso)
            path = interpolate_poses(lifted, (lifted[0], lifted[1], carry_z), 0.05) + [
                (float(x), float(y), carry_z) for x, y in xy[1:]]
            over = path[-1]
            releases = _release_heights(box, under_top, hang, carry_z)
            grip_yaw = yaw + carry_yaw - pick_yaw          # the gripper's yaw once the base has turned
            drop_yaws = _drop_yaws(turned, along_box, across_box, grip_yaw)
            with self.planner.at_yaw(carry_yaw), self.planner.at_torso(torso):
                for drop_yaw in drop_yaws:
                    if tries[carry_yaw] >= budget:      # a budget each way, so one cannot starve the other
                        break
                    wrist = math.remainder(drop_yaw - grip_yaw, 2 * math.pi)
                    poses = [(w, G.closing_yaw_orientation(grip_yaw + wrist * i / max(len(path) - 1, 1)))
                             for i, w in enumerate(path)]
                    end = (round(offset, 2), round(side, 2), round(carry_z, 2), round(drop_yaw % math.pi, 2),
                           torso, carry_yaw)
                    slot_key = end[:2] + end[3:]
                    if end not in reach:                 # cheap first: can the arm be over the box at all?
                        # not where it was not at a lower carry (options come lowest first; higher is further
                        # from the shoulder): with slots in two dimensions, retrying each at every height had
                        # cost 360 failed IK searches and a 40 s budget in the challenge world
                        reach[end] = None if slot_key in out_of_reach or not self._within_reach(arm, over) else \
                            self.planner.ik_from(arm, q_start, over, poses[-1][1], random_seeds=20)
                        if reach[end] is None:
                            out_of_reach.add(slot_key)
                    if reach[end] is None:
                        self._why["over the box out of reach"] += 1
                        continue
                    tries[carry_yaw] += 1
                    chain = self.planner.ik_chain(arm, q_start, poses, max_joint_step=0.5)
                    if chain is not None and not self.planner.path_clear(arm, chain, self.world.obstacles,
                                                                         margin_m=0.005)[0]:
                        self._why["carry hits map"] += 1
                        chain = None
                    if chain is None:                    # the straight-in-joint-space way, checked as it goes
                        chain = self._joint_carry(arm, q_start, reach[end], hang, radius, placed)
                    if chain is None:
                        self._why["carry ik"] += 1
                        continue
                    lowered, fall = None, None
                    for release_z in releases:
                        if self._release_blocked(near_box, drop, drop_yaw, footprint, opening, release_z, hang,
                                                 carry_z):
                            self._why["held object or fingers meet the box"] += 1
                            continue
                        down = self.planner.ik_chain(arm, chain[-1], [(w, poses[-1][1]) for w in interpolate_poses(
                            over, (over[0], over[1], release_z), 0.03)], seed_is_on_path=True)
                        if down is not None and self.planner.path_clear(arm, down, self.world.obstacles,
                                                                        margin_m=0.005)[0]:
                            lowered, fall = down, release_z - hang - (box.inner_floor_z + under_top)
                            break
                    if lowered is None:                  # let go where the carry ended, over the rim
                        self._why["lowering"] += 1
                        if self._release_blocked(near_box, drop, drop_yaw, footprint, opening, carry_z, hang,
                                                 carry_z):
                            continue
                        lowered, fall = [chain[-1]], carry_z - hang - (box.inner_floor_z + under_top)
                    home = self.planner.plan_path(arm, lowered[0], list(unfold.ready), self.world.obstacles,
                                                  max_iterations=300)
                    if home is not None and carry_yaw and not self.planner.turn_clear(
                            arm, list(unfold.ready), carry_yaw, unfold.turn, self.world.obstacles):
                        home = None                      # folding starts with the base turning from here
                    if home is None:
                        self._why["home"] += 1
                        continue
                    # what it leaves in the box: its footprint there (either way round when let go at the
                    # gripper's own yaw) and the top of it (on whatever was under it)
                    sides = footprint[::-1] if turned else footprint if drop_yaw != grip_yaw else (max(footprint),) * 2
                    slot = (offset, side, *sides, under_top + height)
                    if self._way_to_rest_meets(arm, home, torso, carry_yaw, unfold, placed_tops(box, [slot])):
                        self._why["the way back to rest meets it"] += 1
                        continue
                    plan = (chain, lowered, slot, torso, home, carry_yaw, drop_yaw, box.inner_floor_z + under_top,
                            bool(turn_lift))
                    self.log.debug("carry plan: slot (%.2f, %.2f)%s, base at %.2f rad, let go %.2f m above what is "
                                   "under it", offset, side, " turned" if turned else "", carry_yaw, fall)
                    if fall <= MAX_FALL_M:
                        return plan
                    # let go from higher only when no other slot lets it down: dropped from over the rim, a snack
                    # box bounced out of the box off earlier items, and an eraser off the box's floor (layouts_bench
                    # layouts 0 and 10)
                    self._why["high release"] += 1
                    let_go_high.add((offset, side, turned, carry_yaw, extra))
                    # the better slot (no turn first) unless another is clear of earlier items where it is not,
                    # or lets go a release step lower
                    if best_high is None or (under_top > 0, fall) < (best_high[0], best_high[1] - 0.045):
                        best_high = (under_top > 0, fall, plan)
                    if len(let_go_high) >= MAX_HIGH_RELEASE_PLANS:
                        return best_high[2]      # planning time: each costs a carry, a lowering and a way home
                    break
        return None if best_high is None else best_high[2]

    def _way_to_rest_meets(self, arm, home, torso, carry_yaw, unfold, points):
        """Whether the arm behind the wrist, on its way back to rest after a release (along `home` to the ready
        pose at the torso lift and base yaw of the carry, the torso coming down, the base turning to the unfold's
        yaw, the unfold in reverse, with the turns where the fold makes them: _fold), or leaving rest for the next
        pick (the tucked arm turning with the base: it had swept a snack box standing on an eraser out of the box,
        layouts_bench --course-fixtures layout 25), comes within REST_WAY_CLEARANCE_M of `points`: the top of the
        item it has let go, which the map does not show. A snack box let go on two earlier items stood 0.23 m out
        of the box, where the elbow, turning the base for the fold, swept it out (layouts_bench --course-fixtures
        layouts 0, 8 and 25). The gripper itself starts right over the item by design, so its capsule is left out."""
        ready = list(unfold.ready)

        def clear(qs, yaw, torso_m):
            with self.planner.at_yaw(yaw), self.planner.at_torso(torso_m):
                return self.planner.path_clear(arm, qs, cloud=points, capsules=ARM_CAPSULES[:2],
                                               cloud_margin_m=REST_WAY_CLEARANCE_M)[0]

        downs = np.linspace(torso, 0.0, max(2, int(math.ceil(torso / 0.02)) + 1))
        if not (clear(home, carry_yaw, torso) and all(clear([ready], carry_yaw, h) for h in downs)):
            return True
        # from the home yaw the fold turns as the arm goes back along the unfold (and every later unfold turns
        # back that way); from a turned carry, with the arm at ready, and along all of the path
        k = unfold.turn_index
        turning = (self.planner.turning_configurations(arm, unfold.path[k:], unfold.turn, 0.0)
                   + self.planner.turning_configurations(arm, [list(REST[arm]), list(unfold.exit)],
                                                         unfold.leave_at * unfold.turn, unfold.turn)
                   + [(list(REST[arm]), yaw) for yaw in np.linspace(0.0, unfold.leave_at * unfold.turn, 10)])
        if not (clear([list(q) for q in unfold.path[:k + 1]], unfold.turn, 0.0)
                and all(clear([list(q)], yaw, 0.0) for q, yaw in turning)):
            return True
        if not carry_yaw and k < len(unfold.path) - 1:
            return False
        turns = np.linspace(carry_yaw, unfold.turn, max(2, int(math.ceil(abs(unfold.turn - carry_yaw) / 0.1)) + 1))
        return not (all(clear([ready], y, 0.0) for y in turns)
                    and clear([list(q) for q in unfold.path], unfold.turn, 0.0))

    @staticmethod
    def _release_blocked(points, drop_xy, drop_yaw, footprint, opening, release_z, hang, carry_z):
        """True when the held object going straight down from carry_z to a release at tool height release_z, or
        the fingers opening there, would meet the collision map (the box's walls; the arm is checked apart): let
        down beside a wall, a biscuit box had caught the rim and was let go on it, outside the box (layouts_bench
        layout 3). The fingers are checked all the way down as well as opened: beside an end wall, a slot whose
        fingers close along the box lets the object down clear of the wall while the jaw outside it, 4-5 cm past
        the object, comes down on the rim (--course-fixtures layouts 3 and 25). footprint: the held object's (half
        across, half along) its fingers' closing direction; opening: the fingers' at the release."""
        half_v, half_u = footprint
        held = [((-half_u, half_u), (-half_v, half_v), (release_z - hang, carry_z))]
        hits = G.count_in_boxes(points, drop_xy, drop_yaw, held, margin_m=RELEASE_MARGIN_M)
        hits += G.count_in_boxes(points, drop_xy, drop_yaw, G.finger_boxes(release_z, opening),
                                 margin_m=RELEASE_MARGIN_M, sweep_up_m=carry_z - release_z)
        return hits > MAP_HIT_TOLERANCE

    def _joint_carry(self, arm, q_start, q_over, hang, radius, placed, max_tilt_rad=0.5, step_rad=0.05):
        """A joint path from q_start to q_over (straight, else RRT round the map's obstacles) along which the
        gripper stays within max_tilt_rad of pointing down and the held object passes over everything the map
        shows, and the `placed` HeightMap, with CARRY_CLEARANCE_M to spare; its configurations every step_rad, or
        None."""
        path = self.planner.plan_path(arm, q_start, q_over, self.world.obstacles, margin_m=0.005, max_iterations=150)
        if path is None:
            return None
        qs = densify(path, step_rad)
        for (x, y, z), orn in self.planner.tool_poses(arm, qs):
            approach = np.asarray(p.getMatrixFromQuaternion(orn)).reshape(3, 3)[:, 0]
            if math.acos(max(-1.0, min(1.0, -approach[2]))) > max_tilt_rad:
                return None
            if max(self._heights.sweep_top([(x, y)], radius), placed.sweep_top([(x, y)], radius)) > \
                    z - hang - CARRY_CLEARANCE_M:
                return None
        return qs

    def _table_obstacles(self, cloud, table_z, est):
        """Perceived points of everything on the table but the object to pick (dense cells only)."""
        pts = cloud[(cloud[:, 2] > table_z + 0.01) & (cloud[:, 2] < table_z + 0.6)
                    & (np.hypot(cloud[:, 0] - est.centre[0], cloud[:, 1] - est.centre[1]) < 0.6)]
        pts = G.dense_points(pts)
        r = 0.5 * math.hypot(est.width, est.length) + 0.01
        pts = pts[np.hypot(pts[:, 0] - est.centre[0], pts[:, 1] - est.centre[1]) > r]
        self._scene_obstacles = thin(pts, 0.01)
        return self._scene_obstacles

    # --- execution (the simulator) ------------------------------------------------------------------------------
    def _follow(self, arm, qs, speed, monitor=None, free=False):
        tool = self.planner.tool_positions(arm, qs) if speed else None
        return (yield from self.mover.follow(arm, qs, cartesian_speed=speed, tool_path=tool, monitor=monitor,
                                             speed_fraction=self.free_speed_fraction if free else None))

    def _leave_rest(self, arm, unfold):
        """Turn, out of rest to the unfold's exit and along its path to ready, the robot turning back from where
        the unfold says (Unfold.turn_at) as the arm goes on."""
        yaw0 = self.robot.world_yaw()
        k = unfold.turn_index
        yield from self.mover.turn(yaw0 + unfold.leave_at * unfold.turn)
        yield from self.mover.follow_turning(arm, [self.robot.arm_joint_values(arm), list(unfold.exit)],
                                             self.robot.world_yaw(), yaw0 + unfold.turn,
                                             speed_fraction=self.free_speed_fraction)
        yield from self.mover.follow(arm, [self.robot.arm_joint_values(arm)] + [list(q) for q in unfold.path[1:k + 1]],
                                     speed_fraction=self.free_speed_fraction)
        if k < len(unfold.path) - 1:
            yield from self.mover.follow_turning(arm, [self.robot.arm_joint_values(arm)]
                                                 + [list(q) for q in unfold.path[k + 1:]], yaw0 + unfold.turn, yaw0,
                                                 speed_fraction=self.free_speed_fraction)
        self._arrived(arm, unfold.ready, "leaving its rest pose")
        yield from self.mover.turn(yaw0)

    def _arrived(self, arm, q, doing, tol_rad=BLOCKED_RAD):
        """Raise _Abort when the arm stopped short of q: something the map does not show held it (a finger under a
        side table the camera never saw had held one arm 1.9 rad short of its ready pose, and every later motion
        was planned from where it was not). Checked where a motion must end where planned; not over the object,
        where a finger brushing a neighbour's top had stopped the approach 0.33 rad short and the way down still
        got there (scene 3 reversed, seed 1: 8 of 8 placed without the check there, 5 with it)."""
        off = float(np.max(np.abs(np.subtract(self.robot.arm_joint_values(arm), q))))
        if off > tol_rad:
            raise _Abort(f"the {arm} arm was blocked while {doing} ({off:.2f} rad short): something the collision "
                         "map does not show is in the way", "no path")

    def _run(self, out, arm, pick, place, perceived, plan, state):
        t = self.sim.sim_time_s
        yield from self._leave_rest(arm, plan.unfold)
        if plan.base_yaw:
            yield from self.mover.turn(self._home_yaw + plan.base_yaw)
        out.base_yaw, out.carry_yaw = plan.base_yaw, plan.carry_yaw
        attempt = 0
        while True:
            out.grasp, out.attempts = plan.grasp, attempt + 1
            used = next(k for k, g in enumerate(perceived.grasps) if g is plan.grasp)
            if plan.open_in_transit:
                self.robot.command_gripper(arm, plan.grasp.opening)
            # over the object along the planned path (high above the table: the way down to it starts as high as
            # the arm reaches), then straight down to just above it
            transit = plan.approach[:plan.transit]
            yield from self._follow(arm, [self.robot.arm_joint_values(arm)] + transit[1:], self.transit_speed,
                                    free=True)
            if not plan.open_in_transit:
                yield from self.mover.gripper(arm, plan.grasp.opening, max_s=1.0)
            yield from self._follow(arm, [self.robot.arm_joint_values(arm)] + plan.approach[len(transit):],
                                    self.descend_speed, free=True)
            yield from self._follow(arm, plan.descend, self.approach_speed, free=True)
            out.phases["reach"] = out.phases.get("reach", 0.0) + self.sim.sim_time_s - t
            t = self.sim.sim_time_s
            opening = yield from self.mover.gripper(arm, 0.0, max_s=1.0)
            out.phases["close"] = out.phases.get("close", 0.0) + self.sim.sim_time_s - t
            if self._holding(arm, opening):
                break
            why = ("the fingers closed fully" if opening < HOLD_MIN_OPENING_M else "no contact on both fingers")
            yield from self.mover.gripper(arm, plan.grasp.opening, max_s=0.5)
            yield from self._follow(arm, plan.lift, self.lift_speed)
            attempt += 1
            if attempt >= MAX_GRASP_ATTEMPTS or used + 1 >= len(perceived.grasps):
                raise _Abort(f"nothing grasped at the pick position ({why}; {attempt} grasps tried)", "grasp")
            self.log.info("%s arm: nothing grasped (%s); trying grasp %d of %d", arm, why, used + 2,
                          len(perceived.grasps))
            # the next grasp after the one that closed on nothing (the first plan may have skipped some)
            retry = yield PlanCall(self._timed, out, self._plan_pick, arm, pick, place, None,
                                   self._planning_state(), self._map_points, None, used + 1, perceived,
                                   plan.unfold)
            if isinstance(retry, _Abort):
                raise _Abort(f"nothing grasped at the pick position ({why}), and no other grasp: {retry}", "grasp")
            _, plan = retry
            if plan.grasp.collisions >= G.CROWDED_MIN_POINTS:
                # the grasp left would push a neighbour (the sticky notes' jaws, with 113 of soap2's points in their
                # way, came down on it and pushed it over: layouts_bench layout 73). The session tries the item
                # again later, its neighbours perhaps picked by then, as it holds back a crowded item
                raise _Abort(f"nothing grasped at the pick position ({why}), and the other grasp would push a "
                             f"neighbour ({plan.grasp.collisions} of its points in the open fingers' way)", "grasp")
            t = self.sim.sim_time_s
        out.grasped = True
        held = self._held_body(arm)                       # evaluation: which body it is
        out.placed_body = held
        out.picked_name = self.sim.body_names().get(held) if held is not None else None

        t = self.sim.sim_time_s
        turn = plan.carry_yaw != plan.base_yaw
        if plan.torso and not turn:                      # the torso rises as the arm lifts the object straight up
            self.robot.command_torso(plan.torso)
        lost = yield from self._follow(arm, plan.lift, self.lift_speed, monitor=self._grip_monitor(arm))
        if lost:
            # lost going straight up from the grasp: the object falls back where it stood, so the grasp did not
            # hold rather than the object being dropped (the jaws had closed on an eraser's corner, layouts_bench
            # layout 16); the pick can be tried again from a fresh look. The fingers stay as they are: opened
            # there, the wide jaws had pushed a neighbour 2 cm (the same layout)
            out.phases["carry"] = self.sim.sim_time_s - t
            raise _Abort(f"the grasp did not hold: the object slipped from the fingers as the arm lifted it "
                         f"({lost}), back onto the table at the pick position", "grasp")
        lost = yield from self._turn_and_lift(arm, plan.carry_yaw, plan.torso, plan.torso_first)
        if not lost:
            lost = yield from self._follow(arm, [self.robot.arm_joint_values(arm)] + plan.carry[1:], self.carry_speed,
                                           monitor=self._grip_monitor(arm))
        out.phases["carry"] = self.sim.sim_time_s - t
        if lost:
            out.dropped = True
            raise _Abort(f"dropped the object while carrying it ({lost})", "dropped")
        t = self.sim.sim_time_s
        plan, up = yield from self._lower_feeling(out, arm, plan, perceived)
        k = 0
        # open no wider than it takes to let go (CLEARANCE_M each side), as planned (_release_blocked): fully open,
        # the fingers reach 9.4 cm from the tool, into a course box's end wall from a slot at its end
        held = self.robot.gripper_opening(arm)
        release = min(2 * G.FINGER_TRAVEL, held + 2 * G.CLEARANCE_M)
        while True:
            opened = yield from self.mover.open_gripper(arm, release, max_s=0.6)
            # let go once the fingers have opened past the object's sides and do not both touch something: counting
            # only the full opening asked for as let go had closed them on it again, and let it go higher up, from
            # where a biscuit box fell out (layouts_bench --course-fixtures layout 17: the fingers stopped 0.065 m
            # apart)
            free = opened >= held + RELEASED_GAP_M and not self._holding(arm, opened)
            if opened >= release - 0.004 or free or k >= len(up) - 1:
                break
            # a finger met something (an item already in the box, the object turned in the grip): close again,
            # a little higher, and open again
            self.log.info("%s arm: the fingers did not open (%.3f m); releasing a little higher", arm, opened)
            yield from self.mover.gripper(arm, 0.0, max_s=0.3)
            nxt = min(k + 2, len(up) - 1)
            yield from self._follow(arm, [self.robot.arm_joint_values(arm)] + up[k + 1:nxt + 1], self.release_speed)
            k = nxt
        if not free and opened < release - 0.004 and self._holding(arm, opened):
            # held between the fingers all the way up: a glue bottle wedged on a pad's edge (39 N on it) kept the
            # fingers where they had closed, through every 0.2 rad roll, rose with them and, carried home, fell
            # onto the base (layouts_bench layout 89). Back down to where it was first let go, the fingers fully
            # open, the wrist rolled UNWEDGE_ROLL_RAD both ways (that freed the bottle)
            self.log.info("%s arm: the fingers still hold the object over the box; back down, opening fully", arm)
            yield from self._follow(arm, [self.robot.arm_joint_values(arm)] + up[:k][::-1], self.release_speed,
                                    monitor=self._touch_monitor(arm))
            up, k, release = self._way_up(arm, plan.lower), 0, 2 * G.FINGER_TRAVEL
            yield from self.mover.open_gripper(arm, release, max_s=0.8, always_roll=True, roll_rad=UNWEDGE_ROLL_RAD)
        yield from self.mover.wait(0.2)
        yield from self._rise_letting_go(arm, up, k, release)
        out.phases["release"] = self.sim.sim_time_s - t
        self._placed[plan.box_key].append(plan.slot)
        out.message = "placed"
        t = self.sim.sim_time_s
        yield from self.mover.follow(arm, [self.robot.arm_joint_values(arm)] + plan.home[1:],
                                     speed_fraction=self.free_speed_fraction)
        if plan.torso:
            yield from self.mover.lift_torso(0.0)
        yield from self._fold(arm, plan.unfold)
        out.phases["home"] = self.sim.sim_time_s - t

    def _rise_letting_go(self, arm, up, k, opening):
        """Up from a release at up[k] to the end of `up`, feeling for the object still hanging on a finger
        (_stuck_monitor): then back down, where what is under it takes its weight, the wrist rolled both ways with
        the fingers opening, and up again (once). Let go with one finger still on it, a soap had risen with that
        finger and been carried out of the box (layouts_bench layout 5)."""
        for last in (False, True):
            stuck = yield from self._follow(arm, [self.robot.arm_joint_values(arm)] + up[k + 1:], self.release_speed,
                                            monitor=None if last else self._stuck_monitor(arm), free=True)
            if not stuck:
                return
            self.log.info("%s arm: %s after letting go; back down to free the fingers", arm, stuck)
            yield from self._follow(arm, [self.robot.arm_joint_values(arm), up[k]], self.release_speed, free=True)
            yield from self.mover.open_gripper(arm, opening, max_s=0.6, always_roll=True)

    def _lower_feeling(self, out, arm, plan, perceived):
        """Lower the held object into the box along plan.lower, feeling for it to touch down (_touch_monitor).
        Touching down well above what the plan expected it to rest on, standing out of the box there, means the
        box holds something the executor's memory of it does not (an item that toppled after it was let go: in
        layouts_bench layout 26 a snack box came down on a book fallen over into its slot, and fell out): that is
        remembered, the arm goes back up and another slot is planned (up to MAX_RELEASE_SLOTS in all); when none
        lets it down, the object is let go where it last touched if its bottom was below the rim there, and
        otherwise put back where it was picked (_put_back) and the pick fails. Otherwise, and
        when only one finger still touches it once back up (it is no longer held between them), the object is let
        go where it touched. Returns (the plan released by, the way back up from where the arm is)."""
        height = perceived.estimate.height
        hang = plan.grasp.position[2] - perceived.table_z
        carried = [(plan.carry, plan.torso, plan.carry_yaw, plan.torso_first)]
        while True:
            touched = yield from self._follow(arm, plan.lower, self.release_speed, monitor=self._touch_monitor(arm))
            up = self._way_up(arm, plan.lower)
            if not touched:
                return plan, up
            bottom = self.robot.tool_pose(arm).position[2] - hang
            let_go_here = replace(plan, slot=plan.slot[:4] + (bottom - plan.box.inner_floor_z + height,))
            if bottom <= plan.support_z + RELEASE_GAP_M + TOUCH_SLACK_M or bottom + 0.5 * height <= plan.box.rim_z:
                self.log.info("%s arm: the object touched down %.2f m above the box's floor; letting go there", arm,
                              bottom - plan.box.inner_floor_z)
                return let_go_here, up
            self.log.info("%s arm: the object touched something %.2f m above the box's floor, where it should have "
                          "come to rest %.2f m above it", arm, bottom - plan.box.inner_floor_z,
                          plan.support_z - plan.box.inner_floor_z)
            yield from self._follow(arm, up, self.release_speed)
            if not self._holding(arm):
                # still only one finger on it, clear of what it touched: the object has turned out of the grip and
                # hangs from a jaw (a biscuit box held by its top, --course-fixtures layout 7). Carried on to
                # another slot it had fallen outside the box; over the box, it is let go where it touched. One
                # finger off it at the touch alone is the object tilting in the jaws as it meets something: let go
                # there, a biscuit box on a book's top slid onto the rim (layouts_bench layout 10)
                self.log.info("%s arm: the object hangs from one finger over the box; letting go where it touched",
                              arm)
                yield from self._follow(arm, up[::-1], self.release_speed, monitor=self._touch_monitor(arm))
                return plan, self._way_up(arm, plan.lower)
            self._placed[plan.box_key].append(plan.slot[:4] + (bottom - plan.box.inner_floor_z,))
            new = None
            if len(carried) < MAX_RELEASE_SLOTS:
                new = yield PlanCall(self._timed_at_least, out, REPLAN_BUDGET_S, self._plan_release_again, arm,
                                     plan, perceived, self._planning_state())
            if (isinstance(new, _Abort) or new is None) and bottom < plan.box.rim_z:
                # no other slot, and what it touched is inside the box's walls: let go there rather than put it
                # back. A soap pushed up in the jaws by a book standing in the box slipped out of them on the long
                # way back to the table (--course-fixtures layout 70); its bottom was below the rim, where it
                # stays in the box
                self.log.info("%s arm: no other slot; what the object touched is inside the box's walls, %.2f m "
                              "above its floor: letting go there", arm, bottom - plan.box.inner_floor_z)
                yield from self._follow(arm, up[::-1], self.release_speed, monitor=self._touch_monitor(arm))
                return let_go_here, self._way_up(arm, plan.lower)
            if isinstance(new, _Abort) or new is None:
                yield from self._put_back(out, arm, carried, plan)
                raise _Abort(f"no slot of the box lets {out.object_name} down without it standing out of the box on "
                             f"what is there ({len(carried)} tried): put back where it was picked", "box full")
            lost = yield from self._turn_and_lift(arm, new.carry_yaw, new.torso, new.torso_first)
            if not lost:
                lost = yield from self._follow(arm, [self.robot.arm_joint_values(arm)] + new.carry[1:],
                                               self.carry_speed, monitor=self._grip_monitor(arm))
            if lost:
                out.dropped = True
                raise _Abort(f"dropped the object while carrying it to another slot ({lost})", "dropped")
            plan = new
            carried.append((plan.carry, plan.torso, plan.carry_yaw, plan.torso_first))

    def _way_up(self, arm, lower):
        """From where the arm is on its way down `lower` back up it: the arm's joints, then the waypoints of
        `lower` from the nearest one up."""
        here = self.robot.arm_joint_values(arm)
        k = int(np.argmin([np.max(np.abs(np.subtract(q, here))) for q in lower]))
        return [here] + lower[:k + 1][::-1]

    def _put_back(self, out, arm, carried, plan):
        """From over the box back the way the object came (each carry in `carried` reversed, the torso and the
        base as they were before it), down to where it was grasped, open and up: a pick whose object the box has
        no room for leaves it on the table rather than dropping it."""
        self.log.info("%s arm: putting %s back where it was picked", arm, out.object_name)
        for k in range(len(carried) - 1, -1, -1):
            path, _, _, torso_first = carried[k]
            torso, yaw = carried[k - 1][1:3] if k else (0.0, plan.base_yaw)
            lost = yield from self._follow(arm, [self.robot.arm_joint_values(arm)] + path[::-1][1:],
                                           self.carry_speed, monitor=self._grip_monitor(arm))
            if not lost:                         # undone in the reverse order: turned high, turned back high
                lost = yield from self._turn_and_lift(arm, yaw, torso, not torso_first)
            if lost:
                out.dropped = True
                raise _Abort(f"dropped the object while putting it back ({lost})", "dropped")
        yield from self._follow(arm, [self.robot.arm_joint_values(arm)] + plan.lift[::-1][1:], self.lift_speed)
        yield from self.mover.open_gripper(arm, plan.grasp.opening, max_s=0.5)
        yield from self._follow(arm, plan.lift, self.lift_speed, free=True)

    def _plan_release_again(self, arm, plan, perceived, state):
        """A carry from where the arm holds the object over the box (state) to another slot, as _plan_carry
        plans the first but none where it would stand out of the box (it has just touched down doing that): the
        plan with it, or None."""
        self.world.sync(state)
        q = [state[n] for n in self.robot.arm_joint_names(arm)]
        with self.planner.at_yaw(plan.carry_yaw), self.planner.at_torso(0.0):
            above = self.planner.tool_positions(arm, [q])[0]
        carry = self._plan_carry(arm, q, above, plan.release_yaw, plan.carry_yaw, plan.box,
                                 plan.grasp.position[2] - perceived.table_z, _held_span(perceived.estimate),
                                 perceived.estimate.height, plan.unfold, _footprint(perceived.estimate, plan.grasp),
                                 G.opening_for(plan.grasp.mode, plan.grasp.expected_width), in_box_only=True)
        if carry is None:
            return None
        carry_path, lower, slot, torso, home, carry_yaw, release_yaw, support_z, torso_first = carry
        return replace(plan, carry=carry_path, lower=lower, slot=slot, torso=torso, home=home, carry_yaw=carry_yaw,
                       release_yaw=release_yaw, support_z=support_z, torso_first=torso_first)

    def _turn_and_lift(self, arm, yaw, torso_m, torso_first):
        """Turn the base to `yaw` (relative to home) and move the torso to torso_m holding the object, the torso
        first when torso_first (the turn planned with it there), each only when it is not there already: the reason
        the object was lost, or None."""
        def turn():
            if abs(self.robot.world_yaw() - (self._home_yaw + yaw)) <= 0.005:
                return None
            return (yield from self._turn_holding(arm, self._home_yaw + yaw))

        def lift():
            if abs(self.robot.torso_height() - torso_m) <= 0.003:
                return None
            return (yield from self._torso_holding(arm, torso_m))

        for move in ((lift, turn) if torso_first else (turn, lift)):
            lost = yield from move()
            if lost:
                return lost
        return None

    def _torso_holding(self, arm, height_m):
        self.robot.command_torso(height_m)
        return (yield from self._holding_until(arm, lambda: abs(self.robot.torso_height() - height_m) <= 0.003,
                                               6.0))

    def _turn_holding(self, arm, yaw):
        self.robot.command_world_yaw(yaw, max_velocity=0.6)
        return (yield from self._holding_until(arm, lambda: abs(self.robot.world_yaw() - yaw) <= 0.005, 4.0))

    def _holding_until(self, arm, reached, max_s):
        """Step until reached() or max_s, watching the grip: the reason the object was lost, or None."""
        monitor = self._grip_monitor(arm)
        waited = 0.0
        while waited < max_s and not reached():
            yield from self.mover.wait(self.mover.CONTROL_DT)
            waited += self.mover.CONTROL_DT
            why = monitor()
            if why:
                return why
        return None

    def _fold(self, arm, unfold):
        """From the ready pose back to rest the way the arm left it (turn, exit, rest, turn back): from the home
        yaw, the robot turns as the arm goes back along the unfold's path to where the unfold turned back
        (Unfold.turn_at)."""
        yaw0 = self._home_yaw
        k = unfold.turn_index
        back = [list(q) for q in reversed(unfold.path[:k])]
        if k < len(unfold.path) - 1 and abs(self.robot.world_yaw() - yaw0) <= 0.005:
            yield from self.mover.follow_turning(arm, [self.robot.arm_joint_values(arm)]
                                                 + [list(q) for q in reversed(unfold.path[k:-1])], yaw0,
                                                 yaw0 + unfold.turn, speed_fraction=self.free_speed_fraction)
        else:
            yield from self.mover.turn(yaw0 + unfold.turn)
            back = [list(q) for q in reversed(unfold.path[:-1])]
        yield from self.mover.follow(arm, [self.robot.arm_joint_values(arm)] + back,
                                     speed_fraction=self.free_speed_fraction)
        yield from self.mover.follow_turning(arm, [self.robot.arm_joint_values(arm), list(REST[arm])],
                                             self.robot.world_yaw(), yaw0 + unfold.leave_at * unfold.turn,
                                             speed_fraction=self.free_speed_fraction)
        off = float(np.max(np.abs(np.subtract(self.robot.arm_joint_values(arm), REST[arm]))))
        if off > BLOCKED_RAD:
            # something the map does not show held it (an item swept out of the box, --course-fixtures layout
            # 29): the other arm's picks are planned with this one where it is
            self.log.warning("%s arm: held %.2f rad short of its rest pose while folding: something the collision "
                             "map does not show is in the way", arm, off)
        yield from self.mover.turn(yaw0)
        self.robot.command_gripper(arm, 0.0)

    def _go_home(self, arm, out):
        """After a failure: open, back up above whatever the arm was at, to the ready pose, and fold to rest."""
        t = self.sim.sim_time_s
        rest = list(REST[arm])
        here = self.robot.arm_joint_values(arm)
        home = self._home_yaw
        if max(abs(a - b) for a, b in zip(here, rest)) > 0.02 or abs(self.robot.world_yaw() - home) > 0.01:
            path = yield PlanCall(self._plan_home, arm, self._planning_state(), self._map_points)
            if path is None:
                self.log.warning("%s arm: no planned way home; going straight back", arm)
                path = ("straight", None)
            kind, data = path
            if kind == "fold":
                unfold, rise, to_ready = data
                if len(rise) > 1:
                    yield from self._follow(arm, [self.robot.arm_joint_values(arm)] + rise[1:], self.lift_speed)
                if abs(self.robot.world_yaw() - home) > 0.005:
                    yield from self._turn_holding(arm, home)
                yield from self.mover.follow(arm, [self.robot.arm_joint_values(arm)] + to_ready[1:],
                                             speed_fraction=self.free_speed_fraction)
                if self.robot.torso_height() > 0.003:
                    yield from self.mover.lift_torso(0.0)
                yield from self._fold(arm, unfold)
            else:
                yield from self.mover.turn(home)
                yield from self.mover.lift_torso(0.0)
                yield from self.mover.follow(arm, [self.robot.arm_joint_values(arm), rest],
                                             speed_fraction=self.free_speed_fraction)
        self.robot.command_gripper(arm, 0.0)
        yield from self.mover.gripper(arm, 0.0, max_s=0.5)
        out.phases["home"] = out.phases.get("home", 0.0) + self.sim.sim_time_s - t

    def _plan_home(self, arm, state, cmap):
        """("fold", (unfold, rise, path to its ready pose at yaw 0)) or None; never fails for lack of time. rise:
        straight up from where the arm is (at the base yaw it is at) when it is in the map's margin there, as at a
        grasp that did not hold (the fingers beside the table's voxels): planned from there, every way home had
        left the start and the arm went straight back, sweeping a standing book off the table
        (--course-fixtures layout 50)."""
        self._load_world(state, cmap)
        here = [state[n] for n in self.robot.arm_joint_names(arm)]
        rise = self._rise_clear(arm, here, state.get("world_joint", 0.0))
        here = rise[-1]
        with self.planner.at_yaw(0.0):
            saved = self.planner._save(arm)
            self.planner._set(arm, REST[arm])
            try:
                unfold = self._unfold_for(arm)
            finally:
                self.planner._restore(arm, saved)
            if unfold is None:
                return None
            path = self.planner.plan_path(arm, here, list(unfold.ready), self.world.obstacles, max_iterations=400)
        if path is None:
            self.log.debug("%s arm: no planned way to the ready pose; going straight there", arm)
        return ("fold", (unfold, rise, path or [here, list(unfold.ready)]))

    def _rise_clear(self, arm, q, yaw, step_m=0.03):
        """q and the configurations straight up from it (the gripper as it is), up to the first that is clear of
        the map and from which the base turns home clear of it (the map, the arm there, at every yaw on the way):
        [q] when q is; the whole way up to the highest carry height (or as high as the arm gets) when none is. yaw:
        the base's, relative to the home yaw (the planner's world is loaded there)."""
        obstacles = self.world.obstacles

        def clear(c):
            return (self.planner.path_clear(arm, [c], obstacles)[0]
                    and self.planner.turn_clear(arm, c, yaw, 0.0, obstacles, margin_m=0.015))

        if clear(q):
            return [q]
        position, orientation = self.planner.tool_poses(arm, [q])[0]
        top = max(max(CARRY_HEIGHTS), position[2])
        up = interpolate_poses(position, (position[0], position[1], top), step_m)[1:]
        chain = [q] + self.planner.ik_chain(arm, q, [(w, orientation) for w in up], partial=True,
                                            seed_is_on_path=True, max_joint_step=0.25)
        return next((chain[:k + 1] for k in range(1, len(chain)) if clear(chain[k])), chain)

    def _settle(self, max_time_s):
        waited = 0.0
        while waited < max_time_s:
            yield from self.mover.wait(0.05)
            waited += 0.05
            if waited >= 0.3 and self._at_rest():
                break

    def _at_rest(self):
        for name in self.sim.object_names():
            body = self.sim._body_models[name][0]
            lin, ang = p.getBaseVelocity(body, physicsClientId=self.sim.client)
            if np.linalg.norm(lin) > 2e-3 or np.linalg.norm(ang) > 2e-2:
                return False
        return True

    # --- the gripper's senses --------------------------------------------------------------------------------------
    def _finger_contacts(self, arm, finger):
        """The finger's contact points with anything but the robot (pybullet's tuples)."""
        link = self.robot.links[f"{arm}_gripper_{finger}_finger_link"]
        return [c for c in p.getContactPoints(bodyA=self.robot.body, linkIndexA=link, physicsClientId=self.sim.client)
                if c[2] != self.robot.body]

    def _finger_bodies(self, arm, finger):
        return {c[2] for c in self._finger_contacts(arm, finger)}

    def _holding(self, arm, opening=None):
        """The fingers stopped apart and both touch something (encoders and finger pads; no body identity)."""
        opening = self.robot.gripper_opening(arm) if opening is None else opening
        return opening >= HOLD_MIN_OPENING_M and bool(self._finger_bodies(arm, "l")) \
            and bool(self._finger_bodies(arm, "r"))

    def _finger_load(self, arm):
        """The vertical force (N, up > 0) on the fingers from what they touch: what a force sensor at the wrist
        reads of a held object, less the gripper. Holding, its weight pulls them down (-1 to -3 N for the course's
        objects); resting on something, it pushes them up (tens of N)."""
        # each contact's normal force along its normal, then its two friction forces along theirs
        return float(sum(c[9] * c[7][2] + c[10] * c[11][2] + c[12] * c[13][2]
                         for finger in ("l", "r") for c in self._finger_contacts(arm, finger)))

    def _touch_monitor(self, arm):
        def touched():
            return "touched down" if self._finger_load(arm) > TOUCH_LOAD_N else None
        return touched

    def _stuck_monitor(self, arm):
        def stuck():
            return "the object still hangs on the fingers" if self._finger_load(arm) < -STUCK_LOAD_N else None
        return stuck

    def _grip_monitor(self, arm):
        def lost():
            if self.robot.gripper_opening(arm) < HOLD_MIN_OPENING_M:
                return "the fingers closed: it slipped out"
            if not (self._finger_bodies(arm, "l") or self._finger_bodies(arm, "r")):
                return "the fingers touch nothing"
            return None
        return lost

    def _held_body(self, arm):
        """Evaluation: the dynamic body both fingers touch (simulator state), else None."""
        both = self._finger_bodies(arm, "l") & self._finger_bodies(arm, "r")
        dynamic = [b for b in both if p.getDynamicsInfo(b, -1, physicsClientId=self.sim.client)[0] > 0]
        return dynamic[0] if dynamic else None

    # --- evaluation (simulator state) ----------------------------------------------------------------------------
    def dropbox_at(self, position):
        """(name, aabb_min, aabb_max) of the dropbox fixture nearest `position` in x-y (simulator truth), or None."""
        objects = set(self.sim.object_names())
        boxes = [s for n, s in self.sim.object_states().items() if n not in objects and s.model == "dropbox"]
        if not boxes:
            return None
        best = min(boxes, key=lambda s: math.hypot((s.aabb_min[0] + s.aabb_max[0]) / 2 - position[0],
                                                   (s.aabb_min[1] + s.aabb_max[1]) / 2 - position[1]))
        return best.name, np.asarray(best.aabb_min), np.asarray(best.aabb_max)

    def _evaluate(self, out, before, place):
        after = self.sim.object_states()
        table = before.get("table")
        out.knocked = knocked_objects(before, after, self.sim.object_names(), table,
                                      exclude={out.picked_name} if out.picked_name else set())
        box = self.dropbox_at(place)
        if out.placed_body is None or box is None:
            out.success = False
            return
        state = next((s for s in after.values() if s.body == out.placed_body), None)
        inside = state is not None and in_dropbox(state.aabb_min, state.aabb_max, box[1], box[2])
        right_object = out.picked_name is not None and (out.picked_name == out.object_name
                                                        or (state is not None and state.model == out.object_name))
        out.success = inside and right_object
        if out.message == "placed":
            if not inside:
                out.dropped = True
                out.failure = "not in box"
                out.message = f"released {out.picked_name} but it is not inside dropbox {box[0]}"
            elif not right_object:
                out.failure = "wrong object"
                out.message = f"placed {out.picked_name} in dropbox {box[0]}, but the request was for " \
                              f"{out.object_name}: failure"
            else:
                out.message = f"placed {out.picked_name} in dropbox {box[0]}"
        elif out.success:          # the grip was lost on the way, but the object fell where it should be
            out.dropped, out.failure = False, ""
            out.message = f"placed {out.picked_name} in dropbox {box[0]} (it left the fingers early: {out.message})"
        elif out.picked_name and not right_object:
            out.message += f" (held {out.picked_name}, asked for {out.object_name})"


def _without_target(cmap, perceived, grow_m=0.03, cell_m=0.01):
    """The map without what stands where the target is (its footprint grown by grow_m, from just above the table to
    just above its top): the planner may touch the object it picks, whatever the map's maker left of it (a
    cluster split in two, a neighbour's label on a part of it)."""
    est = perceived.estimate
    if not len(est.points) or not len(cmap):
        return cmap
    cells = np.unique(np.floor(est.points[:, :2] / cell_m).astype(np.int64), axis=0)
    grow = int(math.ceil(grow_m / cell_m))
    offsets = np.array([(i, j) for i in range(-grow, grow + 1) for j in range(-grow, grow + 1)])
    near = {tuple(c) for c in (cells[:, None, :] + offsets[None, :, :]).reshape(-1, 2)}
    map_cells = np.floor(cmap[:, :2] / cell_m).astype(np.int64)
    inside = np.fromiter((tuple(c) in near for c in map_cells), dtype=bool, count=len(cmap))
    band = (cmap[:, 2] > perceived.table_z + 0.01) & (cmap[:, 2] < est.top_z + 0.05)
    return cmap[~(inside & band)]


def _solid_to_table(cmap, table_z, leaf_m=0.02):
    """The map with what stands on the table taken as solid down to it: the camera sees the tops and front faces
    of the objects; their backs, and what they hide, are out of sight, and the arm must not pass there. Points
    over the table (cells holding table points) are extended down to it in leaf_m steps."""
    if not len(cmap):
        return cmap
    on_table = np.abs(cmap[:, 2] - table_z) < 0.01
    cells = {tuple(c) for c in np.floor(cmap[on_table, :2] / leaf_m).astype(np.int64)}
    above = cmap[(cmap[:, 2] > table_z + 1.5 * leaf_m)]
    mine = np.fromiter((tuple(c) in cells for c in np.floor(above[:, :2] / leaf_m).astype(np.int64)), dtype=bool,
                       count=len(above))
    fill = []
    for x, y, z in above[mine]:
        levels = np.arange(z - leaf_m, table_z + 0.5 * leaf_m, -leaf_m)
        fill.append(np.column_stack([np.full(len(levels), x), np.full(len(levels), y), levels]))
    return np.vstack([cmap] + fill) if fill else cmap


def _held_span(estimate):
    """The widest the object is across, at any yaw (its footprint's diagonal, at least 3 cm): the sweeps of a held
    object (carries, turns, drawing in) are circles of half this round the tool. Half its length had left the
    corners of a snack box out: turning back with it from the pick, it pushed the book beside it 9 cm
    (layouts_bench layout 29)."""
    return max(math.hypot(estimate.width, estimate.length), 0.03)


def _footprint(estimate, grasp):
    """(half along, half across) a dropbox of the object held by `grasp` when its fingers close across the box:
    its extent across the fingers goes across the box."""
    across, along, _ = G.extents_along(estimate.points[:, :2], grasp.yaw) if len(estimate.points) else (
        grasp.expected_width, estimate.length, None)
    return 0.5 * float(along), 0.5 * float(across)


def _minus(value, offset):
    return None if value is None else float(value) - float(offset)


def _rotate_xy(point, yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    x, y, z = point
    return (c * x - s * y, s * x + c * y, z)


def _box_key(box):
    return (round(box.centre[0], 2), round(box.centre[1], 2))


def _release_heights(box, under_top, hang, carry_z):
    """Tool heights to let go at over a slot, lowest first: from RELEASE_GAP_M over what is under it (under_top
    over the box's floor) up to RELEASE_ABOVE_RIM_M over the rim, in 5 cm steps, none above the carry."""
    low = box.inner_floor_z + under_top + RELEASE_GAP_M + hang
    high = box.rim_z + RELEASE_ABOVE_RIM_M + hang
    return sorted({min(z, carry_z) for z in np.append(np.arange(low, high, 0.05), high)})


def _drop_yaws(turned, along_box, across_box, grip_yaw):
    """The gripper's yaws to let go at: a quarter-turned slot with the fingers closing along the box, else across
    it or as the gripper already is."""
    return (along_box, along_box + math.pi) if turned else (across_box, across_box + math.pi, grip_yaw)


def run_scene(sim, requests: Sequence[Tuple], collision_map, logger=None, executor=None) -> List[PickPlaceOutcome]:
    """Execute (object_name, arm, pick_position, place_position[, grasp_yaw]) requests in order, all planned in
    the same collision map."""
    executor = executor or PickPlaceExecutor(sim, logger=logger)
    return [executor.execute(r[0], r[1], r[2], r[3], collision_map, *r[4:]) for r in requests]
