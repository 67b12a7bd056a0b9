"""The package layout is the architecture: imports only go one way (parsed with ast, so an import added inside a
function counts as much as one at the top).

    light modules (validation, labels, head_camera, resources, atomic, yaml_file, transforms)
      <- perception <- manipulation      run-time path: no pybullet, no rospy, no sim / evaluation / ros
      <- training, evaluation, sim       offline: the simulator, ground truth
      <- ros                             every rospy import
      <- cli                             the argparse mains behind scripts/
"""
import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src"
PACKAGE = "pr2_perception"
ROS_MODULES = {"rospy", "rostest", "rosbag", "roslaunch", "rosgraph", "rospkg_ros", "tf2_ros", "dynamic_reconfigure",
               "actionlib", "message_filters"}
LIGHT = {f"{PACKAGE}.{m}" for m in ("validation", "labels", "head_camera", "resources", "atomic", "yaml_file",
                                    "transforms")}


def module_name(path):
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules():
    return {module_name(p): p for p in (SRC / PACKAGE).rglob("*.py")}


def imports_of(name, path):
    """Absolute names of everything the module imports (relative imports resolved), anywhere in the file."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module
            found.add(stem)
            found.update(f"{stem}.{alias.name}" for alias in node.names)  # `from . import grasp` is a module
    return found


@pytest.fixture(scope="module")
def graph():
    mods = modules()
    return {name: imports_of(name, path) for name, path in mods.items()}, set(mods)


def internal(names, known):
    return {n for n in names if n in known}


def closure(start, graph):
    edges, known = graph
    seen, todo = set(), [start]
    while todo:
        mod = todo.pop()
        if mod in seen:
            continue
        seen.add(mod)
        todo.extend(internal(edges.get(mod, ()), known))
    return seen


def external(mods, graph):
    edges, _ = graph
    return {n.split(".")[0] for m in mods for n in edges[m] if not n.startswith(PACKAGE)}


def in_package(mod, sub):
    return mod == f"{PACKAGE}.{sub}" or mod.startswith(f"{PACKAGE}.{sub}.")


def test_the_graph_is_read(graph):
    """The parser sees the imports it should (so the rules below cannot pass vacuously)."""
    edges, known = graph
    assert len(known) > 40
    assert "rospy" in edges[f"{PACKAGE}.ros.perception_node"]
    assert f"{PACKAGE}.perception.pipeline" in edges[f"{PACKAGE}.perception.recognition"]
    assert f"{PACKAGE}.manipulation.grasp" in edges[f"{PACKAGE}.sim.pick_place_executor"]  # `from .. import grasp`
    assert "pybullet" in external(closure(f"{PACKAGE}.sim.world", graph), graph)


def test_only_ros_imports_rospy(graph):
    edges, _ = graph
    offenders = {m: sorted(n for n in names if n.split(".")[0] in ROS_MODULES | {f"{PACKAGE}.msg", f"{PACKAGE}.srv"}
                           or n.startswith((f"{PACKAGE}.msg", f"{PACKAGE}.srv")))
                 for m, names in edges.items() if not in_package(m, "ros")}
    assert {m: v for m, v in offenders.items() if v} == {}


def test_only_sim_imports_pybullet(graph):
    edges, _ = graph
    offenders = [m for m, names in edges.items() if "pybullet" in {n.split(".")[0] for n in names}
                 and not in_package(m, "sim")]
    assert offenders == []


@pytest.mark.parametrize("layer", ["perception", "manipulation"])
def test_the_run_time_path_needs_no_simulator_ground_truth_or_ros(graph, layer):
    edges, known = graph
    for mod in sorted(m for m in known if in_package(m, layer)):
        reach = closure(mod, graph)
        bad = sorted(m for m in reach if any(in_package(m, sub) for sub in ("sim", "evaluation", "ros", "cli",
                                                                             "training")))
        assert bad == [], f"{mod} reaches {bad}"
        assert not external(reach, graph) & ({"pybullet"} | ROS_MODULES), mod


def test_perception_does_not_know_about_manipulation(graph):
    """Data flows one way: cloud -> clusters -> labels (perception) -> requests -> motions (manipulation)."""
    edges, known = graph
    for mod in (m for m in known if in_package(m, "perception")):
        assert not [m for m in closure(mod, graph) if in_package(m, "manipulation")], mod


def test_the_perception_node_runs_without_the_simulator(graph):
    """perception_node is what runs on a real robot or a rosbag: no pybullet, no sim, no ground truth."""
    reach = closure(f"{PACKAGE}.ros.perception_node", graph)
    assert not [m for m in reach if in_package(m, "sim") or in_package(m, "evaluation")]
    assert "pybullet" not in external(reach, graph)


def test_light_modules_import_no_subpackage(graph):
    edges, known = graph
    for mod in LIGHT:
        assert internal(edges[mod], known) <= LIGHT, mod


def test_cli_holds_the_argparse_mains(graph):
    """argparse (and so the mains and their printed tables) lives in cli/ only."""
    edges, _ = graph
    offenders = [m for m, names in edges.items() if "argparse" in names and not in_package(m, "cli")]
    assert offenders == []
