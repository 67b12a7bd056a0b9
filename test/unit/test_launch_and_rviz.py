"""The launch file's arguments and the RViz layout: the layout parses, shows the world frame, and every topic it
displays is one a node of this package publishes (so a renamed topic cannot leave RViz showing nothing)."""
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
LAUNCH = REPO / "launch" / "pick_place_project.launch"
RVIZ = REPO / "config" / "pr2_perception.rviz"


def published_topics():
    """Every topic string given to a rospy.Publisher, or listed as a stage topic, in the package's nodes."""
    topics = set()
    for path in (REPO / "src" / "pr2_perception" / "ros").glob("*.py"):
        text = path.read_text()
        topics.update(re.findall(r'rospy\.Publisher\(\s*"(/[^"]+)"', text))
        topics.update(re.findall(r':\s*"(/pcl_[a-z_]+)"', text))   # STAGE_TOPICS
    return topics


def displayed_topics(node, out):
    if isinstance(node, dict):
        for key, value in node.items():
            if key.endswith("Topic") and isinstance(value, str):
                out.add(value)
            displayed_topics(value, out)
    elif isinstance(node, list):
        for item in node:
            displayed_topics(item, out)
    return out


def test_rviz_layout_shows_topics_that_exist():
    layout = yaml.safe_load(RVIZ.read_text())
    manager = layout["Visualization Manager"]
    assert manager["Global Options"]["Fixed Frame"] == "world"
    shown = displayed_topics(layout, set())
    published = published_topics()
    assert {"/pr2/world/points", "/pcl_cluster", "/object_markers", "/pr2/3d_map/points"} <= shown
    assert shown <= published, f"RViz shows topics nobody publishes: {sorted(shown - published)}"
    names = [d["Name"] for d in manager["Displays"]]
    assert len(names) == len(set(names))


def test_launch_arguments_for_own_scenes_and_rviz():
    root = ET.parse(LAUNCH).getroot()
    args = {a.get("name"): a.get("default") for a in root.findall("arg")}
    for name in ("scene", "world", "pick_list", "dropbox", "width", "height", "rviz", "sim", "perception_config"):
        assert name in args, name
    assert args["rviz"] == "false"   # nothing needs a display by default
    rviz = [n for n in root.iter("node") if n.get("pkg") == "rviz"]
    assert len(rviz) == 1 and rviz[0].get("if") == "$(arg rviz)"
    assert "config/pr2_perception.rviz" in rviz[0].get("args")
    sim = next(n for n in root.iter("node") if n.get("type") == "pr2_sim")
    assert {p.get("name"): p.get("value") for p in sim.findall("param")}["world"] == "$(arg world)"
    loads = [r.get("file") for r in root.findall("rosparam")]
    assert "$(arg pick_list)" in loads and "$(arg dropbox)" in loads


def test_the_pick_order_is_a_launch_arg_the_node_checks():
    from pr2_perception.manipulation.pick_session import ORDERS
    from pr2_perception.perception.config import ConfigError
    from pr2_perception.ros.perception_node import PerceptionNodeConfig
    root = ET.parse(LAUNCH).getroot()
    default = {a.get("name"): a.get("default") for a in root.findall("arg")}["pick_order"]
    node = next(n for n in root.iter("node") if n.get("type") == "perception_node")
    assert {p.get("name"): p.get("value") for p in node.findall("param")}["pick_order"] == "$(arg pick_order)"
    assert default in ORDERS and PerceptionNodeConfig.from_params({"model_path": "m.npz"}).pick_order == default
    assert PerceptionNodeConfig.from_params({"model_path": "m.npz", "pick_order": "pick_list"}).pick_order == \
        "pick_list"
    with pytest.raises(ConfigError, match="pick_order"):
        PerceptionNodeConfig.from_params({"model_path": "m.npz", "pick_order": "shortest_first"})
