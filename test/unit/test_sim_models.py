"""Tests for pr2_perception.sim.models / procedural: model libraries (Gazebo, OBJ, URDF), built-in models, textures
as TinyRenderer really renders them."""
import itertools
import logging
import os
import warnings

import numpy as np
import pytest

p = pytest.importorskip("pybullet")
collada = pytest.importorskip("collada")
from PIL import Image  # noqa: E402

from pr2_perception.sim import procedural  # noqa: E402
from pr2_perception.sim.models import (  # noqa: E402
    ModelError, ModelLibrary, builtin_library_dir, model_pose, reset_model_pose)
from pr2_perception.sim.procedural import OBJECTS, box_mesh  # noqa: E402

QUADRANTS = {"red": (230, 30, 30), "blue": (30, 30, 230), "green": (30, 200, 30), "yellow": (230, 220, 30)}


# ----------------------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="session")
def cache(tmp_path_factory):
    """One cache (built-in library + converted meshes) for the session, away from the user's ~/.cache."""
    return str(tmp_path_factory.mktemp("model-cache"))


@pytest.fixture(scope="session")
def builtin(cache):
    return ModelLibrary(cache_dir=cache)


@pytest.fixture
def client():
    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(cid)


def render(client, eye, target, up=(0, 0, 1), size=96, fov=30.0):
    view = p.computeViewMatrix(eye, target, up, physicsClientId=client)
    proj = p.computeProjectionMatrixFOV(fov, 1.0, 0.05, 5.0, physicsClientId=client)
    _, _, rgb, _, seg = p.getCameraImage(size, size, view, proj, renderer=p.ER_TINY_RENDERER,
                                         physicsClientId=client)
    return np.reshape(rgb, (size, size, 4))[:, :, :3].astype(int), np.reshape(seg, (size, size))


def hsv(rgb):
    """(hue in [0, 1), saturation, value) of uint8 RGB pixels, vectorised (matplotlib's formula)."""
    rgb = np.asarray(rgb, float).reshape(-1, 3) / 255.0
    mx, mn = rgb.max(1), rgb.min(1)
    d = mx - mn
    r, g, b = rgb.T
    h = np.zeros_like(mx)
    rm = (d > 0) & (mx == r)
    gm = (d > 0) & (mx == g) & ~rm
    bm = (d > 0) & ~rm & ~gm
    h[rm] = ((g - b)[rm] / d[rm]) % 6
    h[gm] = (b - r)[gm] / d[gm] + 2
    h[bm] = (r - g)[bm] / d[bm] + 4
    return h / 6, np.where(mx > 0, d / np.maximum(mx, 1e-9), 0), mx


def closest(px):
    return min(QUADRANTS, key=lambda k: np.abs(np.asarray(QUADRANTS[k]) - px).sum())


def quadrant_texture(path):
    """Top-left red, top-right blue, bottom-left green, bottom-right yellow (as the image is viewed)."""
    a = np.zeros((64, 64, 3), np.uint8)
    a[:32, :32], a[:32, 32:] = QUADRANTS["red"], QUADRANTS["blue"]
    a[32:, :32], a[32:, 32:] = QUADRANTS["green"], QUADRANTS["yellow"]
    os.makedirs(os.path.dirname(path), exist_ok=True)
    Image.fromarray(a).save(path)


def write_dae(path, size=(0.1, 0.1, 0.05), centre=None, unit=None, up_axis="Z_UP", texture_ref=None,
              colour=(0.2, 0.6, 0.2, 1.0), translate=None):
    """A box written with pycollada: every face maps the whole texture (or has a plain colour)."""
    from collada import asset, geometry, material, scene, source

    centre = (0, 0, size[2] / 2) if centre is None else centre
    mesh = box_mesh(size, centre, lambda face: (0, 0, 1, 1))
    dae = collada.Collada()
    if unit:
        dae.assetInfo.unitname, dae.assetInfo.unitmeter = unit
    dae.assetInfo.upaxis = getattr(asset.UP_AXIS, up_axis)
    if texture_ref:
        img = material.CImage("img0", texture_ref)
        surface = material.Surface("img0-surface", img)
        sampler = material.Sampler2D("img0-sampler", surface)
        effect = material.Effect("effect0", [surface, sampler], "lambert", diffuse=material.Map(sampler, "UVSET0"))
        dae.images.append(img)
    else:
        effect = material.Effect("effect0", [], "lambert", diffuse=colour)
    mat = material.Material("material0", "material0", effect)
    dae.effects.append(effect)
    dae.materials.append(mat)
    srcs = [source.FloatSource("pos", mesh.positions.ravel(), ("X", "Y", "Z")),
            source.FloatSource("nrm", mesh.normals.ravel(), ("X", "Y", "Z")),
            source.FloatSource("uv", mesh.uvs.ravel(), ("S", "T"))]
    geom = geometry.Geometry(dae, "geom0", "box", srcs)
    inputs = source.InputList()
    inputs.addInput(0, "VERTEX", "#pos")
    inputs.addInput(0, "NORMAL", "#nrm")
    inputs.addInput(0, "TEXCOORD", "#uv", set="0")
    geom.primitives.append(geom.createTriangleSet(mesh.triangles.ravel(), inputs, "matref"))
    dae.geometries.append(geom)
    transforms = [scene.TranslateTransform(*translate)] if translate else []
    node = scene.Node("node0", children=[scene.GeometryNode(geom, [scene.MaterialNode("matref", mat, [])])],
                      transforms=transforms)
    dae.scenes.append(scene.Scene("scene0", [node]))
    dae.scene = dae.scenes[0]
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with warnings.catch_warnings():   # pycollada 0.7 still builds numpy.matrix objects internally
        warnings.simplefilter("ignore", PendingDeprecationWarning)
        dae.write(path)


def write_gazebo_model(lib, name, dae_name="mesh.dae", collision="mesh", mass=0.3, **dae_kw):
    folder = os.path.join(lib, name)
    os.makedirs(folder, exist_ok=True)
    if dae_kw.get("texture_ref") == "default":
        quadrant_texture(os.path.join(folder, "materials", "textures", "quad.png"))
        dae_kw["texture_ref"] = "../materials/textures/quad.png"
    if dae_name:
        write_dae(os.path.join(folder, "meshes", dae_name), **dae_kw)
    with open(os.path.join(folder, "model.config"), "w") as fh:
        fh.write(f'<?xml version="1.0"?>\n<model><name>{name}</name><version>1.0</version>'
                 f'<sdf version="1.4">model.sdf</sdf></model>\n')
    geom = {"mesh": f"<mesh><uri>model://{name}/meshes/{dae_name}</uri></mesh>",
            "box": "<box><size>0.1 0.1 0.05</size></box>"}[collision]
    # a blank line before <?xml ...?>, as in RoboND's own model.sdf files
    sdf = f"""
<?xml version="1.0" ?>
<sdf version="1.4">
  <model name="{name}">
    <link name="{name}_link">
      <inertial><pose>0 0 0.025 0 0 0</pose><mass>{mass}</mass></inertial>
      <visual name="v"><pose>0 0 0 0 0 0</pose>
        <geometry><mesh><uri>model://{name}/meshes/{dae_name}</uri></mesh></geometry></visual>
      <collision name="c"><pose>0 0 0 0 0 0</pose>
        <geometry>{geom}</geometry>
        <surface><friction><ode><mu>0.7</mu><mu2>0.7</mu2></ode></friction></surface></collision>
    </link>
  </model>
</sdf>
"""
    with open(os.path.join(folder, "model.sdf"), "w") as fh:
        fh.write(sdf)
    return folder


def write_obj_model(folder, stem="model", texture=True, colour=(1, 0, 1), sidecar=None):
    """A 0.2 x 0.1 x 0.05 box OBJ (origin bottom centre); optional texture file (solid `colour`)."""
    os.makedirs(folder, exist_ok=True)
    mesh = box_mesh((0.2, 0.1, 0.05), (0, 0, 0.025), lambda face: (0, 0, 1, 1))
    lines = [f"mtllib {stem}.mtl"]
    lines += ["v %.4f %.4f %.4f" % tuple(v) for v in mesh.positions]
    lines += ["vt %.4f %.4f" % tuple(t) for t in mesh.uvs]
    lines += ["usemtl paint"] + ["f %d/%d %d/%d %d/%d" % (a, a, b, b, c, c) for a, b, c in mesh.triangles + 1]
    with open(os.path.join(folder, f"{stem}.obj"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    with open(os.path.join(folder, f"{stem}.mtl"), "w") as fh:
        fh.write("newmtl paint\nKd %g %g %g\n" % colour + ("map_Kd paint.png\n" if texture else ""))
    if texture == "write":
        Image.new("RGB", (8, 8), tuple(int(255 * c) for c in colour)).save(os.path.join(folder, "paint.png"))
    if sidecar:
        with open(os.path.join(folder, "model.yaml"), "w") as fh:
            fh.write(sidecar)
    return folder


def aabb_size(client, body):
    lo, hi = p.getAABB(body, physicsClientId=client)
    return np.subtract(hi, lo), np.asarray(lo), np.asarray(hi)


# ----------------------------------------------------------------------------------------------- built-ins
@pytest.mark.parametrize("name", list(OBJECTS))
def test_builtin_object_spawns_at_reference_size(builtin, client, name):
    body = builtin.spawn(client, name, (0.6, 0.0, 0.61))
    size, lo, _ = aabb_size(client, body)
    # the glue's convex-hull collision AABB carries pybullet's margin: up to 2 mm larger
    assert np.allclose(size, OBJECTS[name].size, atol=0.003), (name, size)
    assert abs(lo[2] - 0.61) < 0.0015, "origin must be the bottom centre"
    assert np.allclose(builtin.info(name).extents, OBJECTS[name].size, atol=1e-4)
    assert 0.05 <= builtin.info(name).mass <= 0.5
    assert builtin.info(name).texture and os.path.isfile(builtin.info(name).texture)


def test_builtin_furniture_in_the_courses_model_frames(builtin, client):
    """`table` is the course's short_table (top 0.54 x 0.914 at 0.61, origin on the floor); `dropbox` the course's
    open box as its SDF makes it: at model yaw 0 its long side runs along x (0.60 x 0.30 x 0.20, origin at the
    bottom centre), so the worlds place both libraries' boxes the same way."""
    table = builtin.spawn(client, "table", (0.6, 0, 0))
    size, lo, hi = aabb_size(client, table)
    assert np.allclose(size, (0.54, 0.914, 0.61), atol=1e-3) and abs(hi[2] - 0.61) < 1e-4 and abs(lo[2]) < 1e-4
    assert p.getDynamicsInfo(table, -1, physicsClientId=client)[0] == 0.0, "tables are static by default"
    box = builtin.spawn(client, "dropbox", (0, 0.71, 0.605))
    size, lo, hi = aabb_size(client, box)
    np.testing.assert_allclose(size, (0.60, 0.30, 0.20), atol=2e-3)
    np.testing.assert_allclose(lo, (-0.30, 0.56, 0.605), atol=2e-3)
    walls = builtin.info("dropbox").collisions
    assert len(walls) == 5 and all(c.kind == "box" for c in walls)
    assert "side_table" not in builtin.names(), "the side tables are the main table's model, as in the course"


def test_dropbox_is_hollow_and_objects_rest_on_the_table(builtin, client):
    p.setGravity(0, 0, -9.81, physicsClientId=client)
    builtin.spawn(client, "dropbox", (0, 0, 0))
    falling = builtin.spawn(client, "soap2", (0.02, 0.1, 0.35))
    builtin.spawn(client, "table", (1.0, 0, 0))
    resting = {n: builtin.spawn(client, n, (1.0 + dx, 0.2 * k - 0.3, 0.61))
               for k, (n, dx) in enumerate([("biscuits", 0.0), ("glue", 0.05), ("book", -0.1), ("eraser", 0.1)])}
    for _ in range(480):
        p.stepSimulation(physicsClientId=client)
    assert aabb_size(client, falling)[1][2] < procedural.DROPBOX_WALL + 0.005, "soap2 must fall inside the box"
    for name, body in resting.items():
        lo = aabb_size(client, body)[1]
        assert abs(model_pose(client, body)[0][2] - 0.61) < 0.0025, name
        assert abs(lo[2] - 0.61) < 0.0025, name


def test_builtin_generation_is_idempotent_and_uses_the_cache_env(tmp_path, monkeypatch):
    monkeypatch.setenv("PR2_PERCEPTION_CACHE", str(tmp_path))
    first = builtin_library_dir()
    assert first.startswith(str(tmp_path)) and f"builtin-v{procedural.GENERATOR_VERSION}" in first
    stamp = os.path.getmtime(os.path.join(first, "biscuits", "texture.png"))
    assert builtin_library_dir() == first
    assert os.path.getmtime(os.path.join(first, "biscuits", "texture.png")) == stamp    # not generated again
    assert not [n for n in os.listdir(tmp_path) if n.startswith(".")], "no temp folders left behind"
    assert set(procedural.BUILTIN_NAMES) <= set(os.listdir(first))


def test_builtin_textures_are_deterministic_and_distinguishable():
    hists = {}
    for name in OBJECTS:
        a, b = np.asarray(procedural.object_texture(name)), np.asarray(procedural.object_texture(name))
        assert np.array_equal(a, b), name
        h, s, _ = hsv(a)
        hists[name] = np.histogram(h, 32, (0, 1))[0] / h.size
        peak = (np.argmax(hists[name]) + 0.5) * 360 / 32
        assert min(abs(peak - OBJECTS[name].primary[0]), 360 - abs(peak - OBJECTS[name].primary[0])) < 12, name
    # measured: the closest pair (sticky_notes vs snacks, whose secondary is yellow) is at L1 = 0.95 (max 2)
    for a, b in itertools.combinations(hists, 2):
        assert np.abs(hists[a] - hists[b]).sum() > 0.8, (a, b)


@pytest.mark.parametrize("name", list(OBJECTS))
def test_builtin_texture_reaches_tinyrenderer(builtin, client, name):
    body = builtin.spawn(client, name, (0, 0, 0))
    h = OBJECTS[name].size[2]
    rgb, seg = render(client, (0.45, 0.2, h + 0.25), (0, 0, h / 2))
    px = rgb[seg == body]
    assert len(px) > 200
    hue, sat, _ = hsv(px)
    hue_deg = hue[sat > 0.3] * 360
    peak = (np.argmax(np.histogram(hue_deg, 36, (0, 360))[0]) + 0.5) * 10
    primary = OBJECTS[name].primary[0]
    assert min(abs(peak - primary), 360 - abs(peak - primary)) <= 15, (name, peak)
    assert (sat > 0.3).mean() > 0.4, "a white (untextured) body would have no saturated pixels"


# ----------------------------------------------------------------------------------------------- Gazebo
def test_gazebo_textured_dae_renders_its_texture(tmp_path, cache, client):
    lib = str(tmp_path / "lib")
    write_gazebo_model(lib, "quadbox", texture_ref="default")
    models = ModelLibrary([lib], cache_dir=cache)
    info = models.info("quadbox")
    assert info.kind == "gazebo" and info.visual_mesh.endswith(".obj") and info.texture.endswith(".png")
    assert np.allclose(info.extents, (0.1, 0.1, 0.05), atol=1e-6)
    assert info.mass == pytest.approx(0.3) and info.friction == pytest.approx(0.7)
    assert info.collision.kind == "mesh" and info.inertial_origin[0] == (0, 0, 0.025)
    body = models.spawn(client, "quadbox", (0, 0, 0.61))
    assert abs(aabb_size(client, body)[1][2] - 0.61) < 0.0025
    # look straight down with +y up in the image: the top face shows the texture as the image is viewed
    rgb, seg = render(client, (0, 0, 1.2), (0, 0, 0.61), up=(0, 1, 0), size=64, fov=8.0)
    assert (seg == body).mean() > 0.5
    q = {(r, c): closest(rgb[r, c]) for r in (12, 52) for c in (12, 52)}
    assert q == {(12, 12): "red", (12, 52): "blue", (52, 12): "green", (52, 52): "yellow"}, q
    assert all(np.abs(rgb[r, c] - QUADRANTS[q[r, c]]).max() < 60 for r, c in q)


def test_gazebo_dae_units_up_axis_and_node_transform(tmp_path, cache):
    lib = str(tmp_path / "lib")
    # 10 x 20 x 30 cm box centred on its origin, lifted by a node <translate> of 15 cm, tagged Y_UP
    write_gazebo_model(lib, "cm_box", size=(10, 20, 30), centre=(0, 0, 0), unit=("centimeter", 0.01),
                       up_axis="Y_UP", translate=(0, 0, 15))
    gz = ModelLibrary([lib], cache_dir=cache).info("cm_box")          # Gazebo classic: <up_axis> ignored
    assert np.allclose(gz.bounds, ((-0.05, -0.1, 0.0), (0.05, 0.1, 0.3)), atol=1e-6)
    spec = ModelLibrary([lib], cache_dir=cache, collada_up_axis="respect").info("cm_box")
    # Y_UP -> Z_UP: (x, y, z) -> (x, -z, y): the 30 cm (z) becomes y, the 20 cm (y) becomes z
    assert np.allclose(spec.bounds, ((-0.05, -0.3, -0.1), (0.05, 0.0, 0.1)), atol=1e-6)
    assert spec.visual_mesh != gz.visual_mesh


def test_conversion_is_cached_by_content(tmp_path, cache):
    lib = str(tmp_path / "lib")
    write_gazebo_model(lib, "quadbox", texture_ref="default")
    first = ModelLibrary([lib], cache_dir=cache).info("quadbox")
    stamp = os.path.getmtime(first.visual_mesh)
    again = ModelLibrary([lib], cache_dir=cache).info("quadbox")
    assert again.visual_mesh == first.visual_mesh and os.path.getmtime(again.visual_mesh) == stamp  # cached
    # a changed texture gives a new cache folder: pybullet caches files by path, so old paths must not change
    Image.new("RGB", (4, 4), (0, 255, 0)).save(os.path.join(lib, "quadbox", "materials", "textures", "quad.png"))
    changed = ModelLibrary([lib], cache_dir=cache).info("quadbox")
    assert changed.visual_mesh != first.visual_mesh and os.path.isfile(first.visual_mesh)


def test_gazebo_primitive_collision_and_lookup_across_libraries(tmp_path, cache, client):
    lib = str(tmp_path / "lib")
    write_gazebo_model(lib, "plain", collision="box", colour=(0.1, 0.2, 0.9, 1.0))
    info = ModelLibrary([lib], cache_dir=cache).info("plain")
    assert info.collision.kind == "box" and np.allclose(info.collision.size, (0.05, 0.05, 0.025))
    assert info.texture is None and np.allclose(info.rgba, (0.1, 0.2, 0.9, 1.0))
    body = ModelLibrary([lib], cache_dir=cache).spawn(client, "plain", (0, 0, 0))
    rgb, seg = render(client, (0, 0, 1.0), (0, 0, 0), up=(0, 1, 0), size=32, fov=4.0)
    assert closest(rgb[16, 16]) == "blue" and seg[16, 16] == body


# ----------------------------------------------------------------------------------------------- OBJ, URDF
def test_obj_model_with_sidecar(tmp_path, cache, client):
    lib = tmp_path / "lib"
    write_obj_model(str(lib / "crate"), texture="write", colour=(1.0, 0.0, 1.0),
                    sidecar="mass: 0.35\nscale: 0.5\nfriction: 0.6\ncollision: box\n")
    models = ModelLibrary([str(lib)], cache_dir=cache)
    info = models.info("crate")
    assert info.kind == "obj" and info.mass == 0.35 and info.friction == 0.6
    assert np.allclose(info.extents, (0.1, 0.05, 0.025)) and info.collision.kind == "box"
    body = models.spawn(client, "crate", (0, 0, 0.61))
    size, lo, _ = aabb_size(client, body)
    assert np.allclose(size, (0.1, 0.05, 0.025), atol=1e-4) and abs(lo[2] - 0.61) < 1e-4
    rgb, seg = render(client, (0, 0, 1.2), (0, 0, 0.61), up=(0, 1, 0), size=32, fov=3.0)
    assert seg[16, 16] == body and rgb[16, 16, 0] > 180 and rgb[16, 16, 2] > 180 and rgb[16, 16, 1] < 60


def test_obj_y_up_and_two_textured_materials(tmp_path, cache, client):
    """pybullet textures a whole OBJ with its first material: the loader splits materials into parts."""
    folder = tmp_path / "lib" / "duo"
    folder.mkdir(parents=True)
    Image.new("RGB", (4, 4), QUADRANTS["red"]).save(folder / "r.png")
    Image.new("RGB", (4, 4), QUADRANTS["blue"]).save(folder / "b.png")
    # two quads facing the OBJ's up axis (+y, Y_UP), left one red, right one blue
    (folder / "duo.obj").write_text(
        "mtllib duo.mtl\nv -0.1 0 -0.05\nv 0 0 -0.05\nv 0 0 0.05\nv -0.1 0 0.05\nv 0.1 0 -0.05\nv 0.1 0 0.05\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 1 0\n"
        "usemtl R\nf 1/1/1 4/4/1 3/3/1 2/2/1\nusemtl B\nf 2/1/1 3/4/1 6/3/1 5/2/1\n")
    (folder / "duo.mtl").write_text("newmtl R\nKd 1 1 1\nmap_Kd r.png\nnewmtl B\nKd 1 1 1\nmap_Kd b.png\n")
    (folder / "model.yaml").write_text("up_axis: Y\n")
    models = ModelLibrary([str(tmp_path / "lib")], cache_dir=cache)
    info = models.info("duo")
    assert len(info.visuals) == 2 and np.allclose(info.bounds, ((-0.1, -0.05, 0), (0.1, 0.05, 0)), atol=1e-6)
    models.spawn(client, "duo", (0, 0, 0), fixed=True)
    rgb, _ = render(client, (0, 0, 1.0), (0, 0, 0), up=(0, 1, 0), size=64, fov=14.0)
    assert closest(rgb[32, 16]) == "red" and closest(rgb[32, 48]) == "blue"


URDF = """<?xml version="1.0"?>
<robot name="thing">
  <link name="base">
    <inertial><origin xyz="0 0 0.05"/><mass value="0.25"/>
      <inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.05"/><geometry><box size="0.1 0.06 0.1"/></geometry></visual>
    <collision><origin xyz="0 0 0.05"/><geometry><box size="0.1 0.06 0.1"/></geometry></collision>
  </link>
</robot>
"""


def test_urdf_model(tmp_path, cache, client):
    folder = tmp_path / "lib" / "thing"
    folder.mkdir(parents=True)
    (folder / "model.urdf").write_text(URDF)
    models = ModelLibrary([str(tmp_path / "lib")], cache_dir=cache)
    info = models.info("thing")
    assert info.kind == "urdf" and info.mass == pytest.approx(0.25)
    assert np.allclose(info.extents, (0.1, 0.06, 0.1), atol=1e-3)
    body = models.spawn(client, "thing", (0.5, 0, 0.61))
    size, lo, _ = aabb_size(client, body)
    assert np.allclose(size, (0.1, 0.06, 0.1), atol=1e-3) and abs(lo[2] - 0.61) < 1e-3


# ----------------------------------------------------------------------------------------------- lookup, poses
def test_user_library_overrides_builtin_and_keeps_furniture(tmp_path, cache, client):
    lib = tmp_path / "lib"
    write_obj_model(str(lib / "soap"), texture="write", colour=(0.0, 1.0, 0.0))
    write_obj_model(str(lib / "mything"), stem="mything", texture="write")
    models = ModelLibrary([str(lib)], cache_dir=cache)
    assert models.info("soap").folder == str(lib / "soap")
    assert {"soap", "mything", "table", "dropbox", "glue"} <= set(models.names())
    for name in ("mything", "table", "dropbox"):
        assert models.spawn(client, name) >= 0
    only_mine = ModelLibrary([str(tmp_path / "nothing-here")], cache_dir=cache)
    assert only_mine.info("table").folder.startswith(builtin_library_dir(cache))


def test_model_pose_round_trip(builtin, client):
    orn = p.getQuaternionFromEuler((0, 0, 0.8))
    body = builtin.spawn(client, "snacks", (0.5, -0.2, 0.61), orn)
    pos, q = model_pose(client, body)
    assert np.allclose(pos, (0.5, -0.2, 0.61), atol=1e-9) and abs(abs(np.dot(q, orn)) - 1) < 1e-9
    # pybullet's own base pose is the centre of mass, half the height up
    assert p.getBasePositionAndOrientation(body, physicsClientId=client)[0][2] == pytest.approx(0.61 + 0.233 / 2)
    reset_model_pose(client, body, (0.3, 0.1, 0.8), p.getQuaternionFromEuler((0, 0, -0.3)))
    assert abs(aabb_size(client, body)[1][2] - 0.8) < 1e-9
    assert np.allclose(model_pose(client, body)[0], (0.3, 0.1, 0.8), atol=1e-9)


# ----------------------------------------------------------------------------------------------- errors
def test_unknown_model_lists_available(builtin):
    with pytest.raises(ModelError) as err:
        builtin.info("cookies")
    assert "cookies" in str(err.value) and "biscuits" in str(err.value) and "dropbox" in str(err.value)


def test_missing_mesh_names_the_file(tmp_path, cache):
    lib = str(tmp_path / "lib")
    folder = write_gazebo_model(lib, "ghost", dae_name="ghost.dae", texture_ref="default")
    os.remove(os.path.join(folder, "meshes", "ghost.dae"))
    with pytest.raises(ModelError) as err:
        ModelLibrary([lib], cache_dir=cache).info("ghost")
    assert os.path.join(folder, "meshes", "ghost.dae") in str(err.value)


@pytest.mark.parametrize("victim", ["model.sdf", "meshes/mesh.dae", "model.config"])
def test_corrupt_file_names_the_file(tmp_path, cache, victim):
    lib = str(tmp_path / "lib")
    folder = write_gazebo_model(lib, "broken", texture_ref="default")
    with open(os.path.join(folder, victim), "w") as fh:
        fh.write("<?xml version='1.0'?>\n<sdf><model name='x'><link>" if victim != "meshes/mesh.dae"
                 else "this is not COLLADA at all <<<")
    with pytest.raises(ModelError) as err:
        ModelLibrary([lib], cache_dir=cache).info("broken")
    assert os.path.join(folder, victim) in str(err.value)


@pytest.mark.parametrize("content", ["v 0 0 0\nv 1 0 0\nf 1 2 7\n", "v zero 0 0\nf 1 1 1\n", "# empty\n"])
def test_corrupt_obj_names_the_file(tmp_path, cache, content):
    folder = tmp_path / "lib" / "bad"
    folder.mkdir(parents=True)
    (folder / "model.obj").write_text(content)
    with pytest.raises(ModelError) as err:
        ModelLibrary([str(tmp_path / "lib")], cache_dir=cache).info("bad")
    assert str(folder / "model.obj") in str(err.value)


def test_corrupt_urdf_names_the_file(tmp_path, cache):
    folder = tmp_path / "lib" / "bad"
    folder.mkdir(parents=True)
    (folder / "bad.urdf").write_text("<robot name='x'><link name='a'>")
    with pytest.raises(ModelError) as err:
        ModelLibrary([str(tmp_path / "lib")], cache_dir=cache).info("bad")
    assert str(folder / "bad.urdf") in str(err.value)


def test_missing_texture_falls_back_to_material_colour(tmp_path, cache, client, caplog):
    lib = tmp_path / "lib"
    write_obj_model(str(lib / "notex"), texture=True, colour=(0.0, 0.8, 0.0))      # map_Kd paint.png: absent
    models = ModelLibrary([str(lib)], cache_dir=cache, logger=logging.getLogger("test.models"))
    with caplog.at_level(logging.WARNING, logger="test.models"):
        info = models.info("notex")
    assert info.texture is None and np.allclose(info.rgba, (0.0, 0.8, 0.0, 1.0))
    assert any("paint.png" in r.getMessage() and "not found" in r.getMessage() for r in caplog.records)
    body = models.spawn(client, "notex", (0, 0, 0))
    rgb, seg = render(client, (0, 0, 1.0), (0, 0, 0), up=(0, 1, 0), size=32, fov=4.0)
    assert seg[16, 16] == body and closest(rgb[16, 16]) == "green"


def test_missing_dae_texture_warns_and_loads(tmp_path, cache, client, caplog):
    lib = str(tmp_path / "lib")
    folder = write_gazebo_model(lib, "fade", texture_ref="default")
    os.remove(os.path.join(folder, "materials", "textures", "quad.png"))
    with caplog.at_level(logging.WARNING):
        info = ModelLibrary([lib], cache_dir=cache).info("fade")
    assert info.texture is None and any("quad.png" in r.getMessage() for r in caplog.records)
    assert ModelLibrary([lib], cache_dir=cache).spawn(client, "fade") >= 0


# ----------------------------------------------------------------------------------------------- scans, clients
def test_scan_like_polylist_dae(tmp_path, cache, client):
    """A RoboND-like scanned mesh: MeshLab-style Y_UP tag on Z-up data, <polylist> quads without normals, a
    texture in ../materials/textures. Dynamic bodies get a thinned convex hull (pybullet rebuilds hulls per spawn)."""
    from collada import geometry, material, scene, source

    n = 60
    th, ph = np.meshgrid(np.linspace(0, 2 * np.pi, n), np.linspace(0, np.pi, n))
    pos = np.stack([0.07 * np.sin(ph) * np.cos(th), 0.08 * np.sin(ph) * np.sin(th), 0.078 - 0.078 * np.cos(ph)], -1)
    uv = np.stack([th / (2 * np.pi), ph / np.pi], -1)
    idx = np.arange(n * n).reshape(n, n)
    quads = np.stack([idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]], -1).reshape(-1, 4)
    folder = tmp_path / "lib" / "scan"
    quadrant_texture(str(folder / "materials" / "textures" / "scan.png"))
    dae = collada.Collada()
    dae.assetInfo.upaxis = "Y_UP"
    img = material.CImage("texture0", "../materials/textures/scan.png")
    surf = material.Surface("t-surface", img)
    samp = material.Sampler2D("t-sampler", surf)
    eff = material.Effect("fx", [surf, samp], "blinn", diffuse=material.Map(samp, "UVSET0"))
    mat = material.Material("material0", "material0", eff)
    dae.images.append(img)
    dae.effects.append(eff)
    dae.materials.append(mat)
    geom = geometry.Geometry(dae, "shape0", "shape0", [source.FloatSource("pos", pos.ravel(), ("X", "Y", "Z")),
                                                       source.FloatSource("uv", uv.ravel(), ("S", "T"))])
    inputs = source.InputList()
    inputs.addInput(0, "VERTEX", "#pos")
    inputs.addInput(1, "TEXCOORD", "#uv", set="0")
    geom.primitives.append(geom.createPolylist(np.stack([quads, quads], -1).ravel(), np.full(len(quads), 4),
                                               inputs, "mref"))
    dae.geometries.append(geom)
    node = scene.Node("n", children=[scene.GeometryNode(geom, [scene.MaterialNode("mref", mat, [])])])
    dae.scenes.append(scene.Scene("s", [node]))
    dae.scene = dae.scenes[0]
    (folder / "meshes").mkdir()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PendingDeprecationWarning)
        dae.write(str(folder / "meshes" / "scan.dae"))
    (folder / "model.sdf").write_text(
        '<sdf version="1.4"><model name="scan"><link name="l"><inertial><mass>0.08</mass></inertial>'
        '<visual name="v"><geometry><mesh><uri>model://scan/meshes/scan.dae</uri></mesh></geometry></visual>'
        '<collision name="c"><geometry><mesh><uri>model://scan/meshes/scan.dae</uri></mesh></geometry></collision>'
        '</link></model></sdf>')
    models = ModelLibrary([str(tmp_path / "lib")], cache_dir=cache)
    info = models.info("scan")
    assert np.allclose(info.extents, (0.14, 0.16, 0.156), atol=2e-3) and info.bounds[0][2] == pytest.approx(0, abs=1e-6)
    assert info.texture is not None and info.collision.hull
    hull_vertices = sum(1 for line in open(info.collision.hull) if line.startswith("v "))
    assert 8 <= hull_vertices <= 400 < (n - 2) * n
    body = models.spawn(client, "scan", (0, 0, 0.61))
    size, lo, _ = aabb_size(client, body)
    assert np.allclose(size, (0.14, 0.16, 0.156), atol=5e-3) and abs(lo[2] - 0.61) < 3e-3


def test_convex_hull_thinning_keeps_the_bounding_box():
    from pr2_perception.sim.model_mesh import convex_hull

    rng = np.random.default_rng(1)
    pts = rng.normal(size=(20000, 3))
    pts = pts / np.linalg.norm(pts, axis=1, keepdims=True) * (0.05, 0.07, 0.09)
    hull = convex_hull(pts, max_points=300)
    assert len(hull.positions) <= 300 and len(hull.triangles) >= 2 * len(hull.positions) - 4
    assert np.allclose(hull.positions.min(0), pts.min(0)) and np.allclose(hull.positions.max(0), pts.max(0))


def test_every_call_uses_the_given_client(builtin, cache, tmp_path):
    """A model spawned into one client must not touch another (e.g. pybullet's default client 0)."""
    lib = str(tmp_path / "lib")
    write_gazebo_model(lib, "quadbox", texture_ref="default")
    folder = tmp_path / "lib" / "thing"
    folder.mkdir()
    (folder / "model.urdf").write_text(URDF)
    models = ModelLibrary([lib], cache_dir=cache)
    other, mine = p.connect(p.DIRECT), p.connect(p.DIRECT)
    try:
        names = models.names()
        bodies = [models.spawn(mine, n) for n in names]
        assert p.getNumBodies(physicsClientId=other) == 0
        assert p.getNumBodies(physicsClientId=mine) == len(names) == len(set(bodies))
    finally:
        p.disconnect(mine)
        p.disconnect(other)


def test_pybullet_obj_texture_facts_the_loader_relies_on(tmp_path, client):
    """What pybullet 3.2.7 + TinyRenderer do with OBJ + MTL (the reasons for model_mesh's canonical parts):
    map_Kd textures the mesh, but ONE texture is used for the whole file (the first or the last material's,
    depending on how it is grouped), Kd is ignored, and a texture changed on disk under the same path keeps
    rendering the old one."""
    Image.new("RGB", (4, 4), QUADRANTS["red"]).save(tmp_path / "r.png")
    Image.new("RGB", (4, 4), QUADRANTS["blue"]).save(tmp_path / "b.png")
    (tmp_path / "two.obj").write_text(
        "mtllib two.mtl\nv -0.1 -0.05 0\nv 0 -0.05 0\nv 0 0.05 0\nv -0.1 0.05 0\nv 0.1 -0.05 0\nv 0.1 0.05 0\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\n"
        "usemtl R\nf 1/1/1 2/2/1 3/3/1 4/4/1\nusemtl B\nf 2/1/1 5/2/1 6/3/1 3/4/1\n")
    (tmp_path / "two.mtl").write_text("newmtl R\nKd 1 1 1\nmap_Kd r.png\nnewmtl B\nKd 1 1 1\nmap_Kd b.png\n")
    (tmp_path / "kd.obj").write_text((tmp_path / "two.obj").read_text().replace("two.mtl", "kd.mtl"))
    (tmp_path / "kd.mtl").write_text("newmtl R\nKd 0 1 0\nnewmtl B\nKd 0 1 0\n")

    def show(obj):
        vis = p.createVisualShape(p.GEOM_MESH, fileName=str(tmp_path / obj), physicsClientId=client)
        body = p.createMultiBody(0, -1, vis, physicsClientId=client)
        rgb, _ = render(client, (0, 0, 1.0), (0, 0, 0), up=(0, 1, 0), size=64, fov=14.0)
        p.removeBody(body, physicsClientId=client)
        return rgb[32, 16], rgb[32, 48]

    left, right = show("two.obj")
    assert closest(left) == closest(right)            # one texture for both materials (here: the last one)
    assert all(np.all(px > 200) for px in show("kd.obj"))               # Kd green ignored: white
    for png in ("r.png", "b.png"):
        Image.new("RGB", (4, 4), QUADRANTS["green"]).save(tmp_path / png)
    assert closest(show("two.obj")[0]) == closest(left) != "green"      # stale: textures are cached by path


def test_concurrent_generation_is_safe(tmp_path):
    """Several processes generating the built-in library at once: all get the same complete folder, no leftovers."""
    import subprocess
    import sys

    code = ("import sys; from pr2_perception.sim.procedural import builtin_library_dir; "
            "print(builtin_library_dir(sys.argv[1]))")
    src = os.path.normpath(os.path.join(os.path.dirname(procedural.__file__), "..", ".."))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [src, os.environ.get("PYTHONPATH")])))
    procs = [subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], stdout=subprocess.PIPE, env=env, text=True)
             for _ in range(3)]
    outs = {proc.communicate(timeout=120)[0].strip() for proc in procs}
    assert all(proc.returncode == 0 for proc in procs) and len(outs) == 1
    folder = outs.pop()
    assert os.path.isfile(os.path.join(folder, "COMPLETE")) and set(procedural.BUILTIN_NAMES) <= set(os.listdir(folder))
    assert not [n for n in os.listdir(tmp_path) if n.startswith(".")]


def test_sdf_poses_scale_and_primitive_visuals(tmp_path, cache, client):
    folder = tmp_path / "lib" / "posed"
    write_dae(str(folder / "meshes" / "m.dae"), size=(0.2, 0.1, 0.05))
    (folder / "model.sdf").write_text("""<?xml version="1.0"?>
<sdf version="1.6"><model name="posed"><static>true</static>
  <link name="l"><pose>0 0 0.1 0 0 0</pose>
    <visual name="mesh"><pose>0 0 0 0 0 1.5707963267948966</pose>
      <geometry><mesh><uri>model://posed/meshes/m.dae</uri><scale>2 2 2</scale></mesh></geometry></visual>
    <visual name="ball"><pose>0 0 0.3 0 0 0</pose><geometry><sphere><radius>0.02</radius></sphere></geometry>
      <material><diffuse>1 0 0 1</diffuse></material></visual>
    <collision name="c"><pose degrees="true">0 0 0.05 0 0 90</pose>
      <geometry><box><size>0.4 0.2 0.1</size></box></geometry></collision>
  </link></model></sdf>
""")
    models = ModelLibrary([str(tmp_path / "lib")], cache_dir=cache)
    info = models.info("posed")
    assert info.static and len(info.visuals) == 2 and info.visuals[1].kind == "sphere"
    assert info.visuals[1].rgba == (1.0, 0.0, 0.0, 1.0) and info.scale == (2.0, 2.0, 2.0)
    assert info.mass == 1.0, "Gazebo's default mass for a link without <inertial>"
    assert np.allclose(info.bounds, ((-0.1, -0.2, 0.1), (0.1, 0.2, 0.42)), atol=1e-6)
    body = models.spawn(client, "posed", (1, 0, 0))
    assert p.getDynamicsInfo(body, -1, physicsClientId=client)[0] == 0.0, "static -> fixed by default"
    size, lo, hi = aabb_size(client, body)
    assert np.allclose(lo, (0.9, -0.2, 0.1), atol=1e-4) and np.allclose(hi, (1.1, 0.2, 0.2), atol=1e-4)
