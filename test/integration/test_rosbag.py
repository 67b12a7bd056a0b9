"""Recorded data works like the live camera: record /pr2/world/points from pr2_sim (scene 2) with `rosbag record`,
stop the simulator, replay the bag to perception_node alone, and get the same, correct pick-list result."""
import os
import signal
import subprocess
import time

import yaml

from ros_helpers import ROOT, needs_workspace

from pr2_perception.manipulation.pick_list import read_dropboxes, read_pick_list
from pr2_perception.manipulation.pick_place import output_filename
from pr2_perception.evaluation.scenes import judge_output, true_surface_centroids
from pr2_perception.sim.camera import CameraConfig
from pr2_perception.sim.world import Simulator

SCENE = 2


def _start(env, *cmd):
    return subprocess.Popen(list(cmd), env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)


def _stop(proc):
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.stdout.read() if proc.stdout else ""


@needs_workspace
def test_bag_round_trip(master, trained_model, tmp_path):
    env = master
    bag = tmp_path / "scene2.bag"
    sim = _start(env, "rosrun", "pr2_perception", "pr2_sim", f"_world:=test{SCENE}", "_rate:=4")
    try:
        record = subprocess.run(["rosbag", "record", "-q", "-l", "4", "-O", str(bag), "/pr2/world/points"],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=180)
        assert record.returncode == 0, record.stdout
    finally:
        sim_log = _stop(sim)
    assert bag.exists(), sim_log[-3000:]
    info = subprocess.run(["rosbag", "info", "--yaml", str(bag)], env=env, stdout=subprocess.PIPE, text=True)
    topics = yaml.safe_load(info.stdout)["topics"]
    assert topics[0]["topic"] == "/pr2/world/points" and topics[0]["messages"] == 4

    # the simulator is gone: only the bag feeds the perception node now
    out = tmp_path / "out"
    for name in (f"pick_list_{SCENE}.yaml", "dropbox.yaml", "perception.yaml"):
        ns = "/perception_node" if name == "perception.yaml" else "/"
        subprocess.run(["rosparam", "load", str(ROOT / "config" / name), ns], env=env, check=True)
    subprocess.run(["rosparam", "set", "/test_scene_num", str(SCENE)], env=env, check=True)
    node = _start(env, "rosrun", "pr2_perception", "perception_node", f"_model_path:={trained_model}",
                  f"_output_dir:={out}")
    play = _start(env, "rosbag", "play", "-q", "-l", "-r", "2", str(bag))
    path = output_filename(SCENE, out)
    try:
        deadline = time.time() + 120
        while not path.exists() and time.time() < deadline and node.poll() is None:
            time.sleep(0.5)
    finally:
        _stop(play)
        node_log = _stop(node)
    assert path.exists(), node_log[-4000:]

    dropboxes = read_dropboxes(ROOT / "config" / "dropbox.yaml")
    pick_list = read_pick_list(ROOT / "config" / f"pick_list_{SCENE}.yaml", dropboxes)
    with Simulator(camera=CameraConfig(noise=False)) as sim:
        sim.load_scene(SCENE)
        truth = true_surface_centroids(sim, sim.object_names())
    score = judge_output(path, SCENE, pick_list, dropboxes, truth)
    assert score.n_correct == len(pick_list) == 5, [vars(i) for i in score.items]
    assert score.n_wrong == 0
