#!/usr/bin/env python3
"""Generate pr2_standin.urdf: a primitives-only PR2 stand-in for the pybullet world.

Run from anywhere: ``python make_pr2_standin.py`` rewrites ``pr2_standin.urdf`` next to this script. The URDF is what
ships; this script only exists so the numbers (offsets, inertias) are computed instead of hand-copied.

Kinematics follow the PR2 (pr2_description) where it matters for reach and for the sensor:
  * base 0.65 x 0.65 x 0.30, base_link 0.051 above the floor, torso_lift_link at (-0.05, 0, 0.739675) with the torso
    fully down (the perception pose), lifting up to TORSO_TRAVEL;
  * shoulders 0.188 either side of the torso, shoulder_lift 0.1 ahead of the pan axis, upper arm 0.4, forearm 0.321,
    gripper_tool_frame 0.18 ahead of the wrist, PR2 joint axes and limits;
  * the head chain is placed so that head_camera_link sits exactly where the RoboND RGBD camera is (REFERENCE below).
Deviation from the PR2: the shoulder pan axes sit at x = 0.0 rather than -0.05 (a little more reach over the table),
and the gripper is a two-finger prismatic parallel gripper with stepped jaws (see WIDE_JAW_STEP) instead of the
PR2's linkage.
"""
import math
import os
from dataclasses import dataclass, field
from typing import List, Optional, Tuple

# --- reference geometry (world frame, robot at the origin facing +x, world_joint = 0) ---------------------------
CAMERA_XYZ = (0.015, 0.022, 1.38)     # optical centre of the head RGBD camera
CAMERA_PITCH = 0.75                   # pitched down (rotation about +y)

BASE_LINK_Z = 0.051                   # PR2 base_footprint -> base_link
BASE_SIZE = (0.65, 0.65, 0.30)        # box, bottom 0.01 above the floor
BASE_BOTTOM_Z = 0.01
TORSO_XYZ = (-0.05, 0.0, 0.739675)    # base_link -> torso_lift_link (PR2, torso down)
# The torso lifts (PR2: a prismatic torso_lift_joint, 0.31 m of travel). The RoboND perception pose is the torso
# down; the arm raises it to carry a tall object over a dropbox rim at 0.805 m (the gripper pointing down reaches no
# higher than ~1.0 m with the shoulders at 0.79 m). Faster than the PR2's 0.013 m/s, so a pick stays short.
TORSO_TRAVEL = 0.2
TORSO_VELOCITY = 0.05
SHOULDER_XYZ = (0.05, 0.188, 0.0)     # torso_lift_link -> shoulder pan axis (y mirrored for the right arm)
HEAD_PAN_XYZ = (-0.01707, 0.0, 0.38145)   # torso_lift_link -> head_pan_link (PR2)
CAMERA_AHEAD_OF_HEAD = 0.06           # the camera sits this far in front of head_tilt_link, so the head is behind it

SHOULDER_LIFT_OFFSET = 0.1
UPPER_ARM = 0.4
FOREARM = 0.321
TOOL_OFFSET = 0.18                    # wrist roll / palm -> gripper_tool_frame
FINGER_BASE = 0.14                    # palm -> finger joints (just ahead of the palm box)
FINGER_TRAVEL = 0.045                 # per finger: 0..0.09 m total opening
FINGER_GAP = 0.001                    # pads' inner faces at +-(q + gap): closed fingers never interpenetrate
# Stepped jaws (as on industrial parallel grippers): 0.09 m of travel cannot span the RoboND objects (glue 0.043 m to
# biscuits 0.147 m across), so each finger has two gripping faces. The narrow pad next to the palm closes to
# 0.002..0.092 m; the wide jaw at the fingertip sits WIDE_JAW_STEP further out and spans 0.082..0.172 m. Small items
# are held between the narrow pads (the fingertips pass by them), large ones by their top few cm between the wide
# jaws (the narrow pads stay above them). Lengths are along the approach axis, from the finger joint.
PAD_THICKNESS = 0.01                  # narrow pad and step
JAW_THICKNESS = 0.008                 # wide jaw: thin, it passes close by the neighbours of a small item
PAD_WIDTH = 0.035                     # across the closing direction
NARROW_PAD_LENGTH = 0.05              # finger x 0 .. 0.05 (the tool frame, finger x 0.04, is on it)
WIDE_JAW_STEP = 0.04                  # wide jaw inner face at +-(q + gap + step)
WIDE_JAW_LENGTH = 0.035               # finger x 0.05 .. 0.085
FINGER_EFFORT = 40.0                  # N: the squeeze, plenty for <= 0.4 kg with the friction below
FINGER_CONTACT = {"lateral_friction": 1.5, "spinning_friction": 0.003, "rolling_friction": 0.0}

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "pr2_standin.urdf")


# --- small URDF model ----------------------------------------------------------------------------------------
@dataclass
class Shape:
    kind: str                          # box | cylinder
    size: Tuple[float, ...]            # box (x, y, z); cylinder (radius, length)
    xyz: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: str = "z"                    # cylinder axis in the link frame
    material: str = "grey"
    collide: bool = True


@dataclass
class Link:
    name: str
    mass: float = 0.0
    shapes: List[Shape] = field(default_factory=list)
    contact: Optional[dict] = None     # pybullet <contact> values (lateral_friction, spinning_friction, ...)


@dataclass
class Joint:
    name: str
    type: str
    parent: str
    child: str
    xyz: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: Optional[Tuple[float, float, float]] = None
    lower: float = 0.0
    upper: float = 0.0
    effort: float = 0.0
    velocity: float = 0.0
    damping: float = 0.0


_AXIS_RPY = {"z": (0.0, 0.0, 0.0), "x": (0.0, math.pi / 2, 0.0), "y": (math.pi / 2, 0.0, 0.0)}


def _shape_inertia(s: Shape, m: float):
    """Principal inertia (ixx, iyy, izz) of a solid primitive of mass m about its own centre, in the link axes."""
    if s.kind == "box":
        x, y, z = s.size
        return (m * (y * y + z * z) / 12, m * (x * x + z * z) / 12, m * (x * x + y * y) / 12)
    r, h = s.size
    axial, radial = m * r * r / 2, m * (3 * r * r + h * h) / 12
    return {"x": (axial, radial, radial), "y": (radial, axial, radial), "z": (radial, radial, axial)}[s.axis]


def _volume(s: Shape):
    return s.size[0] * s.size[1] * s.size[2] if s.kind == "box" else math.pi * s.size[0] ** 2 * s.size[1]


def _inertial(link: Link):
    """Mass split over the link's shapes by volume; inertia about the common centre of mass (parallel axis)."""
    if not link.shapes:                # frame-only link: tiny but valid inertia (pybullet rejects zero on movers)
        return (0.0, 0.0, 0.0), (1e-5, 1e-5, 1e-5)
    vols = [_volume(s) for s in link.shapes]
    total = sum(vols)
    masses = [link.mass * v / total for v in vols]
    com = tuple(sum(m * s.xyz[i] for m, s in zip(masses, link.shapes)) / link.mass for i in range(3))
    ixx = iyy = izz = 0.0
    for m, s in zip(masses, link.shapes):
        a, b, c = _shape_inertia(s, m)
        dx, dy, dz = (s.xyz[i] - com[i] for i in range(3))
        ixx += a + m * (dy * dy + dz * dz)
        iyy += b + m * (dx * dx + dz * dz)
        izz += c + m * (dx * dx + dy * dy)
    return com, (ixx, iyy, izz)


def _f(v):
    return " ".join(f"{x:.9g}" for x in v)


def _geometry(s: Shape):
    if s.kind == "box":
        return f'<box size="{_f(s.size)}"/>'
    return f'<cylinder radius="{s.size[0]:.6g}" length="{s.size[1]:.6g}"/>'


def link_xml(link: Link):
    out = [f'  <link name="{link.name}">']
    if link.name != "world":           # the fixed root carries nothing
        com, (ixx, iyy, izz) = _inertial(link)
        mass = link.mass if link.shapes else 0.01
        out += ['    <inertial>', f'      <origin xyz="{_f(com)}" rpy="0 0 0"/>', f'      <mass value="{mass:.6g}"/>',
                f'      <inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>',
                '    </inertial>']
    if link.contact:
        out.append('    <contact>')
        out += [f'      <{k} value="{v:.6g}"/>' for k, v in link.contact.items()]
        out.append('    </contact>')
    for s in link.shapes:
        origin = f'<origin xyz="{_f(s.xyz)}" rpy="{_f(_AXIS_RPY[s.axis] if s.kind == "cylinder" else (0, 0, 0))}"/>'
        out += ['    <visual>', f'      {origin}', f'      <geometry>{_geometry(s)}</geometry>',
                f'      <material name="{s.material}"/>', '    </visual>']
        if s.collide:
            out += ['    <collision>', f'      {origin}', f'      <geometry>{_geometry(s)}</geometry>',
                    '    </collision>']
    out.append('  </link>')
    return "\n".join(out)


def joint_xml(j: Joint):
    out = [f'  <joint name="{j.name}" type="{j.type}">', f'    <parent link="{j.parent}"/>',
           f'    <child link="{j.child}"/>', f'    <origin xyz="{_f(j.xyz)}" rpy="{_f(j.rpy)}"/>']
    if j.type != "fixed":
        out.append(f'    <axis xyz="{_f(j.axis)}"/>')
        lim = f'effort="{j.effort:.6g}" velocity="{j.velocity:.6g}"'
        if j.type != "continuous":
            lim = f'lower="{j.lower:.6g}" upper="{j.upper:.6g}" ' + lim
        out.append(f'    <limit {lim}/>')
        out.append(f'    <dynamics damping="{j.damping:.6g}" friction="0"/>')
    out.append('  </joint>')
    return "\n".join(out)


# --- the robot -----------------------------------------------------------------------------------------------
def build():
    links: List[Link] = []
    joints: List[Joint] = []

    def add(link, joint=None):
        links.append(link)
        if joint is not None:
            joints.append(joint)

    add(Link("world"))
    # world_joint turns the whole robot in place (the original's /pr2/world_joint_controller/command)
    add(Link("base_footprint"), Joint("world_joint", "continuous", "world", "base_footprint", axis=(0, 0, 1),
                                      effort=5000.0, velocity=1.0, damping=50.0))
    base_centre_z = BASE_BOTTOM_Z + BASE_SIZE[2] / 2 - BASE_LINK_Z
    add(Link("base_link", 116.0, [Shape("box", BASE_SIZE, (0, 0, base_centre_z), material="white")]),
        Joint("base_footprint_joint", "fixed", "base_footprint", "base_link", xyz=(0, 0, BASE_LINK_Z)))

    # torso column: from the base top to just under the head, narrow enough (y +-0.1) to clear the shoulders
    torso_z0 = BASE_LINK_Z + TORSO_XYZ[2]               # world height of torso_lift_link (= shoulder height)
    bottom, top = BASE_BOTTOM_Z + BASE_SIZE[2] - torso_z0, 1.15 - torso_z0
    add(Link("torso_lift_link", 36.0,
             [Shape("box", (0.26, 0.2, top - bottom), (-0.08, 0, (top + bottom) / 2), material="grey")]),
        Joint("torso_lift_joint", "prismatic", "base_link", "torso_lift_link", xyz=TORSO_XYZ, axis=(0, 0, 1),
              lower=0.0, upper=TORSO_TRAVEL, effort=10000.0, velocity=TORSO_VELOCITY, damping=1000.0))

    # head: pan/tilt fixed; head_tilt_link carries the camera pitch so head_camera_link is the camera pose exactly
    add(Link("head_pan_link", 6.0, [Shape("cylinder", (0.05, 0.2), (0, 0, 0.1), material="dark")]),
        Joint("head_pan_joint", "fixed", "torso_lift_link", "head_pan_link", xyz=HEAD_PAN_XYZ))
    head_pan_world = (TORSO_XYZ[0] + HEAD_PAN_XYZ[0], 0.0, torso_z0 + HEAD_PAN_XYZ[2])
    fwd = (math.cos(CAMERA_PITCH), 0.0, -math.sin(CAMERA_PITCH))
    # tilt link on the optical axis behind the camera (the camera's y offset goes into head_camera_joint)
    tilt_world = (CAMERA_XYZ[0] - CAMERA_AHEAD_OF_HEAD * fwd[0], 0.0, CAMERA_XYZ[2] - CAMERA_AHEAD_OF_HEAD * fwd[2])
    add(Link("head_tilt_link", 2.0, [Shape("box", (0.08, 0.30, 0.14), material="dark")]),
        Joint("head_tilt_joint", "fixed", "head_pan_link", "head_tilt_link",
              xyz=tuple(tilt_world[i] - head_pan_world[i] for i in range(3)), rpy=(0, CAMERA_PITCH, 0)))
    # camera body behind the optical centre (negative x): nothing of the robot's head is in front of the lens
    add(Link("head_camera_link", 0.2, [Shape("box", (0.03, 0.2, 0.04), (-0.02, 0, 0), material="black")]),
        Joint("head_camera_joint", "fixed", "head_tilt_link", "head_camera_link",
              xyz=(CAMERA_AHEAD_OF_HEAD, CAMERA_XYZ[1], 0.0)))
    add(Link("head_camera_optical_frame"),
        Joint("head_camera_optical_joint", "fixed", "head_camera_link", "head_camera_optical_frame",
              rpy=(-math.pi / 2, 0, -math.pi / 2)))

    for side, sign in (("left", 1.0), ("right", -1.0)):
        _arm(add, side, sign)
    return links, joints


def _arm(add, side, sign):
    """One PR2 arm. PR2 limits (pr2_description); the right arm's pan and roll ranges mirror the left's."""
    n = lambda s: f"{side}_{s}"        # noqa: E731
    pan_lo, pan_hi = (-0.714602, 2.285398) if sign > 0 else (-2.285398, 0.714602)
    roll_lo, roll_hi = (-0.65, 3.75) if sign > 0 else (-3.75, 0.65)
    torso = "torso_lift_link"

    add(Link(n("shoulder_pan_link"), 25.8, [Shape("cylinder", (0.075, 0.25), (0, 0, -0.05), material="white")]),
        Joint(n("shoulder_pan_joint"), "revolute", torso, n("shoulder_pan_link"),
              xyz=(SHOULDER_XYZ[0], sign * SHOULDER_XYZ[1], SHOULDER_XYZ[2]), axis=(0, 0, 1),
              lower=pan_lo, upper=pan_hi, effort=30.0, velocity=2.088, damping=10.0))
    add(Link(n("shoulder_lift_link"), 2.75, [Shape("cylinder", (0.06, 0.12), axis="y", material="grey")]),
        Joint(n("shoulder_lift_joint"), "revolute", n("shoulder_pan_link"), n("shoulder_lift_link"),
              xyz=(SHOULDER_LIFT_OFFSET, 0, 0), axis=(0, 1, 0),
              # effort above the PR2's 30 Nm: the sim has no gravity counterbalance spring to carry the arm
              lower=-0.5236, upper=1.3963, effort=120.0, velocity=2.082, damping=10.0))
    add(Link(n("upper_arm_roll_link"), 0.1),
        Joint(n("upper_arm_roll_joint"), "revolute", n("shoulder_lift_link"), n("upper_arm_roll_link"),
              axis=(1, 0, 0), lower=roll_lo, upper=roll_hi, effort=30.0, velocity=3.27, damping=0.1))
    add(Link(n("upper_arm_link"), 6.0, [Shape("cylinder", (0.055, 0.3), (0.2, 0, 0), axis="x", material="white")]),
        Joint(n("upper_arm_joint"), "fixed", n("upper_arm_roll_link"), n("upper_arm_link")))
    add(Link(n("elbow_flex_link"), 1.9, [Shape("cylinder", (0.05, 0.1), axis="y", material="grey")]),
        Joint(n("elbow_flex_joint"), "revolute", n("upper_arm_link"), n("elbow_flex_link"),
              xyz=(UPPER_ARM, 0, 0), axis=(0, 1, 0),
              lower=-2.3213, upper=0.0, effort=60.0, velocity=3.3, damping=1.0))
    add(Link(n("forearm_roll_link"), 0.1),
        Joint(n("forearm_roll_joint"), "continuous", n("elbow_flex_link"), n("forearm_roll_link"),
              axis=(1, 0, 0), effort=30.0, velocity=3.6, damping=0.1))
    add(Link(n("forearm_link"), 2.5, [Shape("cylinder", (0.045, 0.23), (0.16, 0, 0), axis="x", material="white")]),
        Joint(n("forearm_joint"), "fixed", n("forearm_roll_link"), n("forearm_link")))
    add(Link(n("wrist_flex_link"), 0.6, [Shape("cylinder", (0.035, 0.07), axis="y", material="grey")]),
        Joint(n("wrist_flex_joint"), "revolute", n("forearm_link"), n("wrist_flex_link"),
              xyz=(FOREARM, 0, 0), axis=(0, 1, 0),
              lower=-2.18, upper=0.0, effort=20.0, velocity=3.078, damping=0.1))
    add(Link(n("wrist_roll_link"), 0.1),
        Joint(n("wrist_roll_joint"), "continuous", n("wrist_flex_link"), n("wrist_roll_link"),
              axis=(1, 0, 0), effort=20.0, velocity=3.6, damping=0.1))
    add(Link(n("gripper_palm_link"), 0.6, [Shape("box", (0.1, 0.1, 0.05), (0.08, 0, 0), material="dark")]),
        Joint(n("gripper_palm_joint"), "fixed", n("wrist_roll_link"), n("gripper_palm_link")))
    for finger, fsign in (("l", 1.0), ("r", -1.0)):
        add(Link(n(f"gripper_{finger}_finger_link"), 0.1, _finger_shapes(fsign), dict(FINGER_CONTACT)),
            Joint(n(f"gripper_{finger}_finger_joint"), "prismatic", n("gripper_palm_link"),
                  n(f"gripper_{finger}_finger_link"), xyz=(FINGER_BASE, 0, 0), axis=(0, fsign, 0),
                  lower=0.0, upper=FINGER_TRAVEL, effort=FINGER_EFFORT, velocity=0.2, damping=1.0))
    add(Link(n("gripper_tool_frame")),
        Joint(n("gripper_tool_joint"), "fixed", n("gripper_palm_link"), n("gripper_tool_frame"),
              xyz=(TOOL_OFFSET, 0, 0)))


def _finger_shapes(fsign):
    """Narrow pad (palm end), the step joining it to the wide jaw, and the wide jaw (fingertip); y is outward."""
    t, w = PAD_THICKNESS, PAD_WIDTH
    narrow_y = FINGER_GAP + t / 2
    wide_y = FINGER_GAP + WIDE_JAW_STEP + JAW_THICKNESS / 2
    step_lo, step_hi = FINGER_GAP, FINGER_GAP + WIDE_JAW_STEP + JAW_THICKNESS   # the step spans both faces
    return [Shape("box", (NARROW_PAD_LENGTH, t, w), (NARROW_PAD_LENGTH / 2, fsign * narrow_y, 0), material="black"),
            Shape("box", (t, step_hi - step_lo, w), (NARROW_PAD_LENGTH - t / 2, fsign * (step_lo + step_hi) / 2, 0),
                  material="black"),
            Shape("box", (WIDE_JAW_LENGTH, JAW_THICKNESS, w),
                  (NARROW_PAD_LENGTH + WIDE_JAW_LENGTH / 2, fsign * wide_y, 0),
                  material="black")]


MATERIALS = {"white": (0.9, 0.9, 0.9), "grey": (0.55, 0.55, 0.58), "dark": (0.25, 0.25, 0.28),
             "black": (0.08, 0.08, 0.08)}


def render():
    links, joints = build()
    out = ['<?xml version="1.0"?>',
           '<!-- GENERATED by make_pr2_standin.py: edit the script, not this file. -->',
           '<robot name="pr2_standin">']
    out += [f'  <material name="{k}"><color rgba="{_f(v)} 1"/></material>' for k, v in MATERIALS.items()]
    out += [link_xml(link) for link in links] + [joint_xml(j) for j in joints]
    out.append('</robot>')
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    with open(OUT, "w") as f:
        f.write(render())
    print(f"wrote {OUT}")
