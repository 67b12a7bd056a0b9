"""Read a Gazebo model folder (model.config + model.sdf) into plain data, the way Gazebo classic places it.

Covered: every <link> of the <model> (merged into ONE rigid body at their poses: joints are not simulated), each
link's <inertial> (<pose>, <mass>, <inertia> diagonal), <visual>/<collision> with <pose> and <geometry> box /
cylinder / sphere / mesh (<uri>, <scale>), a visual's <material> colour (<diffuse>/<ambient>, or the common
Gazebo/<Colour> script names), a collision's <surface><friction><ode><mu>, and <static>. The model's own <pose> is
ignored, as Gazebo replaces it by the spawn pose. Not covered (warned): <include>d sub-models, <plane>/<heightmap>
geometry, OGRE material scripts (a mesh's own COLLADA material is used instead).
"""
import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from typing import List, Optional, Tuple

from ..transforms import IDENTITY_POSE as _IDENTITY, compose, quat_from_rpy
from .model_mesh import ModelError

GAZEBO_DEFAULT_MASS = 1.0        # what Gazebo assumes for a link without <inertial><mass>
_SCRIPT_COLOURS = {              # Gazebo's stock gazebo.material names -> diffuse rgba
    "Gazebo/White": (1, 1, 1, 1), "Gazebo/Black": (0, 0, 0, 1), "Gazebo/Grey": (0.7, 0.7, 0.7, 1),
    "Gazebo/DarkGrey": (0.3, 0.3, 0.3, 1), "Gazebo/Red": (1, 0, 0, 1), "Gazebo/Green": (0, 1, 0, 1),
    "Gazebo/Blue": (0, 0, 1, 1), "Gazebo/Yellow": (1, 1, 0, 1), "Gazebo/Orange": (1, 0.5, 0.05, 1),
    "Gazebo/Purple": (1, 0, 1, 1), "Gazebo/Turquoise": (0, 1, 1, 1), "Gazebo/Wood": (0.6, 0.45, 0.3, 1),
}


@dataclass
class SdfGeometry:
    name: str
    origin: tuple                  # pose in the model frame (link pose composed with the element's pose)
    kind: str                      # "box" | "cylinder" | "sphere" | "mesh"
    size: tuple = ()               # box: full size (x, y, z); cylinder: (radius, length); sphere: (radius,)
    mesh: Optional[str] = None     # absolute path of the mesh file (may not exist: the caller reports it)
    uri: Optional[str] = None
    scale: tuple = (1.0, 1.0, 1.0)
    rgba: Optional[tuple] = None
    friction: Optional[float] = None


@dataclass
class SdfModel:
    name: str
    sdf_path: str
    static: bool = False
    mass: float = 0.0
    inertial_origin: tuple = _IDENTITY
    inertia: Optional[Tuple[float, float, float]] = None
    visuals: List[SdfGeometry] = field(default_factory=list)
    collisions: List[SdfGeometry] = field(default_factory=list)
    warnings: List[str] = field(default_factory=list)


def _parse_xml(path):
    try:
        with open(path, "rb") as fh:
            data = fh.read()
        # real model files (RoboND's among them) start with a blank line before <?xml ...?>, which a strict XML
        # parser rejects; Gazebo's TinyXML accepts it, so strip it
        return ET.fromstring(data.lstrip(b"\xef\xbb\xbf \t\r\n"))
    except (OSError, ET.ParseError) as exc:
        raise ModelError(f"{path}: not a readable XML file: {exc}") from exc


def sdf_file_of(folder):
    """model.config's <sdf> entry (highest version), else model.sdf. Raises ModelError naming the bad file."""
    config = os.path.join(folder, "model.config")
    if os.path.isfile(config):
        root = _parse_xml(config)
        entries = [(e.get("version", "0"), (e.text or "").strip()) for e in root.iter("sdf") if (e.text or "").strip()]
        if entries:
            best = max(entries, key=lambda e: tuple(int(x) if x.isdigit() else 0 for x in e[0].split(".")))
            return os.path.join(folder, best[1])
    return os.path.join(folder, "model.sdf")


def _floats(text, n, where, positive=False):
    """n finite numbers from an SDF text (positive: each > 0); ModelError naming `where` otherwise."""
    try:
        vals = tuple(float(x) for x in (text or "").split())
    except ValueError as exc:
        raise ModelError(f"{where}: bad number in {text!r}") from exc
    if len(vals) != n:
        raise ModelError(f"{where}: expected {n} numbers, got {text!r}")
    if not all(math.isfinite(v) for v in vals):
        raise ModelError(f"{where} = {text!r}: not a finite number")
    if positive and not all(v > 0 for v in vals):
        raise ModelError(f"{where} = {text!r}: must be > 0")
    return vals


def _number(elem, path, where, default, positive=False, non_negative=False):
    """One finite number at elem/path (default when absent), checked; ModelError naming the field."""
    text = _text(elem, path)
    if text is None:
        return default
    (value,) = _floats(text, 1, f"{where} <{path}>")
    if positive and not value > 0 or non_negative and not value >= 0:
        raise ModelError(f"{where} <{path}> = {text!r}: must be {'> 0' if positive else '>= 0'}")
    return value


def _pose(elem, where):
    """<pose>x y z roll pitch yaw</pose> of elem (identity if absent); honours degrees="true" (SDF 1.7+)."""
    pe = elem.find("pose")
    if pe is None or not (pe.text or "").strip():
        return _IDENTITY
    x, y, z, r, p, w = _floats(pe.text, 6, f"{where} <{elem.tag}> <pose>")
    if pe.get("degrees", "false").lower() in ("true", "1"):
        r, p, w = (v * 3.141592653589793 / 180.0 for v in (r, p, w))
    return (x, y, z), quat_from_rpy(r, p, w)


def _text(elem, path, default=None):
    e = elem.find(path)
    return e.text.strip() if e is not None and e.text and e.text.strip() else default


def parse_sdf(path, resolve_uri):
    """Parse model.sdf. resolve_uri(uri, sdf_dir) -> absolute path of a mesh (existing or not)."""
    if not os.path.isfile(path):
        raise ModelError(f"{path}: SDF file not found")
    root = _parse_xml(path)
    model = root if root.tag == "model" else root.find("model")
    if model is None:
        raise ModelError(f"{path}: no <model> element")
    out = SdfModel(name=model.get("name", ""), sdf_path=path,
                   static=(_text(model, "static", "false").lower() in ("true", "1")))
    if model.find("include") is not None:
        out.warnings.append(f"{path}: <include>d sub-models are not loaded")
    if model.find("joint") is not None:
        out.warnings.append(f"{path}: joints are not simulated; all links are merged into one rigid body")
    links = model.findall("link")
    if not links:
        raise ModelError(f"{path}: <model> has no <link>")
    inertials = []
    for link in links:
        lpose = _pose(link, path)
        inertial = link.find("inertial")
        where = f"{path} (link {link.get('name', '')!r})"
        # a dynamic body needs a positive mass and inertia (pybullet takes mass 0 as "fixed in space", and a
        # negative one makes the body float); a static model's mass is never used
        mass = (GAZEBO_DEFAULT_MASS if inertial is None else
                _number(inertial, "mass", where, GAZEBO_DEFAULT_MASS, positive=not out.static, non_negative=True))
        ipose = compose(lpose, _pose(inertial, path)) if inertial is not None else lpose
        diag = None
        if inertial is not None and inertial.find("inertia") is not None:
            diag = tuple(_number(inertial, f"inertia/{k}", where, 0.0, positive=not out.static, non_negative=True)
                         for k in ("ixx", "iyy", "izz"))
        inertials.append((mass, ipose, diag))
        for tag, dest in (("visual", out.visuals), ("collision", out.collisions)):
            for elem in link.findall(tag):
                geom = _geometry(elem, compose(lpose, _pose(elem, path)), path, resolve_uri, out.warnings)
                if geom is not None:
                    dest.append(geom)
    out.mass = sum(m for m, _, _ in inertials)
    if len(inertials) == 1:
        out.inertial_origin, out.inertia = inertials[0][1], inertials[0][2]
    else:  # merged links: mass-weighted centre of mass; let pybullet derive the inertia from the shapes
        com = [sum(m * ip[0][k] for m, ip, _ in inertials) / max(out.mass, 1e-12) for k in range(3)]
        out.inertial_origin = (tuple(com), (0.0, 0.0, 0.0, 1.0))
    return out


def _geometry(elem, origin, path, resolve_uri, warnings):
    name = elem.get("name", elem.tag)
    where = f"{path} ({elem.tag} {name!r})"
    g = elem.find("geometry")
    if g is None or len(g) == 0:
        raise ModelError(f"{where}: no <geometry>")
    shape = g[0]
    out = SdfGeometry(name=name, origin=origin, kind=shape.tag)
    if shape.tag == "box":
        out.size = _floats(_text(shape, "size"), 3, f"{where} <box><size>", positive=True)
    elif shape.tag == "cylinder":
        out.size = (_number(shape, "radius", where, None, positive=True),
                    _number(shape, "length", where, None, positive=True))
        if None in out.size:
            raise ModelError(f"{where}: <cylinder> needs <radius> and <length>")
    elif shape.tag == "sphere":
        out.size = (_number(shape, "radius", where, None, positive=True),)
        if None in out.size:
            raise ModelError(f"{where}: <sphere> needs <radius>")
    elif shape.tag == "mesh":
        out.uri = _text(shape, "uri")
        if not out.uri:
            raise ModelError(f"{where}: <mesh> without <uri>")
        out.mesh = resolve_uri(out.uri, os.path.dirname(path))
        if _text(shape, "scale"):
            out.scale = _floats(_text(shape, "scale"), 3, f"{where} <mesh><scale>", positive=True)
        if shape.find("submesh") is not None:
            warnings.append(f"{where}: <submesh> is ignored; the whole mesh is used")
    else:
        warnings.append(f"{where}: <{shape.tag}> geometry is not supported; skipped")
        return None
    mat = elem.find("material")
    if mat is not None:
        colour = _text(mat, "diffuse") or _text(mat, "ambient")
        if colour:
            vals = _floats(colour, len(colour.split()), f"{where} <material> colour")
            out.rgba = (vals + (1.0,))[:4]
        elif _text(mat, "script/name") in _SCRIPT_COLOURS:
            out.rgba = _SCRIPT_COLOURS[_text(mat, "script/name")]
    out.friction = _number(elem, "surface/friction/ode/mu", where, None, non_negative=True)
    return out
