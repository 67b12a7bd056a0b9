"""Hostile model libraries: a non-positive mass, inertia, scale or size, or a number that is not a finite number,
in a Gazebo SDF, an OBJ's model.yaml or a URDF, is a ModelError naming the file and the field, before anything is
spawned (it used to load silently: the object hung in mid-air and slid when pushed)."""
import os

import pytest

from pr2_perception.sim.models import ModelError, ModelLibrary
from pr2_perception.validation import InputError

BOX_OBJ = """v -0.05 -0.05 0
v 0.05 -0.05 0
v 0.05 0.05 0
v -0.05 0.05 0
v -0.05 -0.05 0.1
v 0.05 -0.05 0.1
v 0.05 0.05 0.1
v -0.05 0.05 0.1
f 1 3 2
f 1 4 3
f 5 6 7
f 5 7 8
f 1 2 6
f 1 6 5
f 2 3 7
f 2 7 6
f 3 4 8
f 3 8 7
f 4 1 5
f 4 5 8
"""


def sdf_model(lib, name, mass="0.2", inertia="0.001", pose="0 0 0.05 0 0 0", size="0.1 0.1 0.1", static=False):
    folder = os.path.join(lib, name)
    os.makedirs(folder)
    with open(os.path.join(folder, "model.config"), "w") as fh:
        fh.write(f'<?xml version="1.0"?><model><name>{name}</name><sdf version="1.4">model.sdf</sdf></model>\n')
    with open(os.path.join(folder, "model.sdf"), "w") as fh:
        fh.write(f"""<?xml version="1.0"?><sdf version="1.4"><model name="{name}">
<static>{str(static).lower()}</static><link name="body">
<inertial><pose>0 0 0.05 0 0 0</pose><mass>{mass}</mass>
<inertia><ixx>{inertia}</ixx><iyy>0.001</iyy><izz>0.001</izz></inertia></inertial>
<collision name="c"><pose>{pose}</pose><geometry><box><size>{size}</size></box></geometry></collision>
<visual name="v"><pose>{pose}</pose><geometry><box><size>{size}</size></box></geometry></visual>
</link></model></sdf>""")
    return folder


def obj_model(lib, name, sidecar):
    folder = os.path.join(lib, name)
    os.makedirs(folder)
    with open(os.path.join(folder, "model.obj"), "w") as fh:
        fh.write(BOX_OBJ)
    with open(os.path.join(folder, "model.yaml"), "w") as fh:
        fh.write(sidecar)
    return folder


def urdf_model(lib, name, mass="0.2", ixx="0.001"):
    folder = os.path.join(lib, name)
    os.makedirs(folder)
    with open(os.path.join(folder, "model.urdf"), "w") as fh:
        fh.write(f"""<?xml version="1.0"?><robot name="{name}"><link name="base">
<inertial><mass value="{mass}"/><inertia ixx="{ixx}" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
<collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link></robot>""")
    return folder


def _refused(lib, name, *words):
    with pytest.raises(ModelError) as info:
        ModelLibrary([str(lib)]).info(name)
    for word in words:
        assert word in str(info.value), str(info.value)
    assert isinstance(info.value, InputError)


@pytest.mark.parametrize("kind, kwargs, words", [
    ("sdf", {"mass": "-1"}, ["model.sdf", "link 'body'", "<mass> = '-1'", "must be > 0"]),
    ("sdf", {"mass": "0"}, ["<mass> = '0'", "must be > 0"]),
    ("sdf", {"mass": "heavy"}, ["<mass>", "bad number in 'heavy'"]),
    ("sdf", {"mass": "nan"}, ["<mass>", "not a finite number"]),
    ("sdf", {"inertia": "-0.001"}, ["<inertia/ixx> = '-0.001'", "must be > 0"]),
    ("sdf", {"pose": "0 0 nan 0 0 0"}, ["model.sdf", "<pose> = '0 0 nan 0 0 0'", "not a finite number"]),
    ("sdf", {"size": "0.1 0 0.1"}, ["<box><size>", "must be > 0"]),
    ("obj", {"sidecar": "mass: -1\n"}, ["model.yaml", "mass = -1.0: must be > 0"]),
    ("obj", {"sidecar": "mass: 0\n"}, ["mass = 0.0: must be > 0"]),
    ("obj", {"sidecar": "scale: 0\n"}, ["model.yaml", "scale = [0.0, 0.0, 0.0]: must be > 0"]),
    ("obj", {"sidecar": "scale: [1, -1, 1]\n"}, ["scale = [1.0, -1.0, 1.0]: must be > 0"]),
    ("obj", {"sidecar": "com: [0, .nan, 0]\n"}, ["com[1] = nan", "expected a finite number"]),
    ("obj", {"sidecar": "friction: -0.5\n"}, ["friction = -0.5: must be >= 0"]),
    ("obj", {"sidecar": "weight: 2\n"}, ["model.yaml", "unknown key weight"]),
    ("obj", {"sidecar": "mass: [1\n"}, ["model.yaml", "not valid YAML"]),
    ("urdf", {"mass": "-1"}, ["model.urdf", "link 'base'", "<mass value> = '-1'"]),
    ("urdf", {"ixx": "nan"}, ["<inertia ixx> = 'nan'"]),
])
def test_bad_physical_values_are_model_errors(tmp_path, kind, kwargs, words):
    {"sdf": sdf_model, "obj": obj_model, "urdf": urdf_model}[kind](str(tmp_path), "thing", **kwargs)
    _refused(tmp_path, "thing", *words)


def test_good_values_still_load(tmp_path):
    sdf_model(str(tmp_path), "box_sdf")
    sdf_model(str(tmp_path), "fixture", mass="0", inertia="0", static=True)   # a static model's mass is unused
    obj_model(str(tmp_path), "box_obj", "mass: 0.3\nscale: 2\ncom: [0, 0, 0.05]\n")
    urdf_model(str(tmp_path), "box_urdf")
    lib = ModelLibrary([str(tmp_path)])
    assert lib.info("box_sdf").mass == pytest.approx(0.2)
    assert lib.info("fixture").static
    assert lib.info("box_obj").mass == pytest.approx(0.3) and lib.info("box_obj").scale == (2.0, 2.0, 2.0)
    assert lib.info("box_urdf").mass == pytest.approx(0.2)
