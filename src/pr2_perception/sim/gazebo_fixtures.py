"""A Gazebo-format fixture library laid out like the course's model folder (ROS-free): `table` (the course's
short_table: top 0.54 x 0.914 m at z 0.61, origin on the floor) and `dropbox` (an open box 0.30 x 0.60 x 0.20 m in
its mesh frame, origin at the bottom centre, its SDF link yawed -1.5687 rad inside the model, a concave open-box
mesh for its collision), each a folder with model.config, model.sdf and meshes/.

It stands in for the course's own models (not shipped here) wherever a test or a bench needs another library that
overrides the built-in fixtures: the world files place these models exactly as the course's worlds do, and they
must come out the same as the built-in ones (the long side of each dropbox along x).
"""
import os

from .model_mesh import Mesh, write_obj
from .procedural import DROPBOX_WALL, MAIN_TABLE_TOP, MAIN_TABLE_TOP_Z, box_mesh, dropbox_walls

COURSE_DROPBOX_MESH_SIZE = (0.30, 0.60, 0.20)   # x, y, z in the mesh frame (the course's dropbox.dae)
COURSE_DROPBOX_LINK_YAW = -1.5687               # the link pose inside the course's dropbox model.sdf

_CONFIG = """<?xml version="1.0"?>
<model>
  <name>{name}</name>
  <version>1.0</version>
  <sdf version="1.5">model.sdf</sdf>
  <description>{description}</description>
</model>
"""


def _write(path, text):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)


def _open_box_mesh(size, wall):
    """The open box as one triangle mesh (bottom and four walls, each a closed box): concave, like the course's."""
    whole = (0.0, 0.0, 1.0, 1.0)
    return Mesh.concat([box_mesh(s, c, lambda f: whole) for s, c in dropbox_walls(size, wall)])


def _table_sdf():
    """short_table: a top slab and four legs as primitive boxes, in one link raised inside the model (the link
    pose must be applied: the geometry's poses are given in the link frame)."""
    sx, sy = MAIN_TABLE_TOP
    top_z, thickness, leg = MAIN_TABLE_TOP_Z, 0.04, 0.05
    link_z = 0.3                                    # the link 0.3 m up; every pose below is relative to it
    boxes = [("top", (sx, sy, thickness), (0.0, 0.0, top_z - thickness / 2 - link_z))]
    for k, (ix, iy) in enumerate(((-1, -1), (-1, 1), (1, -1), (1, 1))):
        x, y = ix * (sx / 2 - leg), iy * (sy / 2 - leg)
        boxes.append((f"leg{k}", (leg, leg, top_z - thickness), (x, y, (top_z - thickness) / 2 - link_z)))
    parts = []
    for name, size, xyz in boxes:
        geometry = "<geometry><box><size>{:.4f} {:.4f} {:.4f}</size></box></geometry>".format(*size)
        pose = "<pose>{:.4f} {:.4f} {:.4f} 0 0 0</pose>".format(*xyz)
        parts.append(f"      <collision name=\"{name}\">{pose}{geometry}</collision>")
        parts.append(f"      <visual name=\"{name}\">{pose}{geometry}<material><script>"
                     "<name>Gazebo/Wood</name></script></material></visual>")
    body = "\n".join(parts)
    return f"""<?xml version="1.0"?>
<sdf version="1.5">
  <model name="short_table">
    <static>true</static>
    <link name="link">
      <pose>0 0 {link_z} 0 0 0</pose>
{body}
    </link>
  </model>
</sdf>
"""


def _dropbox_sdf():
    return f"""<?xml version="1.0"?>
<sdf version="1.5">
  <model name="dropbox">
    <static>true</static>
    <link name="link">
      <pose>0 0 0 0 0 {COURSE_DROPBOX_LINK_YAW}</pose>
      <collision name="collision">
        <geometry><mesh><uri>model://dropbox/meshes/dropbox.obj</uri></mesh></geometry>
      </collision>
      <visual name="visual">
        <geometry><mesh><uri>model://dropbox/meshes/dropbox.obj</uri></mesh></geometry>
        <material><script><name>Gazebo/Grey</name></script></material>
      </visual>
    </link>
  </model>
</sdf>
"""


def write_course_fixtures(folder):
    """Write the library into `folder` (created if needed); returns the folder."""
    folder = os.path.abspath(folder)
    _write(os.path.join(folder, "table", "model.config"),
           _CONFIG.format(name="table", description="the course's short_table: main table and side tables"))
    _write(os.path.join(folder, "table", "model.sdf"), _table_sdf())
    _write(os.path.join(folder, "dropbox", "model.config"),
           _CONFIG.format(name="dropbox", description="an open box, its link yawed inside the model"))
    _write(os.path.join(folder, "dropbox", "model.sdf"), _dropbox_sdf())
    mesh_path = os.path.join(folder, "dropbox", "meshes", "dropbox.obj")
    os.makedirs(os.path.dirname(mesh_path), exist_ok=True)
    write_obj(mesh_path, _open_box_mesh(COURSE_DROPBOX_MESH_SIZE, DROPBOX_WALL), with_normals=False)
    return folder


__all__ = ["write_course_fixtures", "COURSE_DROPBOX_MESH_SIZE", "COURSE_DROPBOX_LINK_YAW"]
