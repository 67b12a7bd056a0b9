"""The package as ROS deploys it: `catkin_make install` into a temporary workspace, then scene 1 run from the
install space alone (no source checkout on any path), and catkin_lint clean at its default level."""
import os
import shutil
import subprocess
import time

import pytest

from ros_helpers import ROOT, free_port, needs_workspace

pytestmark = needs_workspace
# what a clone holds, without this checkout's build products
SKIP = {".ws", ".venv", "results", ".git", "__pycache__", ".pytest_cache"}


def _clean_env(tmp_path):
    """The environment of a new shell with only the venv on PATH: no devel space, no checkout on PYTHONPATH."""
    venv = ROOT / ".venv"
    site = [str(p) for p in (venv / "lib").glob("python3*/site-packages")]
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("ROS_", "CMAKE_", "PYTHON", "CATKIN", "PKG_CONFIG", "LD_LIBRARY"))}
    env.update(PATH=f"{venv / 'bin'}:/usr/bin:/bin", PYTHONPATH=":".join(site), ROS_HOME=str(tmp_path / "ros_home"),
               ROS_IP="127.0.0.1", PYTHONDONTWRITEBYTECODE="1", OMP_NUM_THREADS="1")
    return env


def _bash(command, env, cwd, timeout):
    return subprocess.run(["bash", "-c", command], env=env, cwd=cwd, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def install_space(tmp_path_factory):
    ws = tmp_path_factory.mktemp("install_ws")
    pkg = ws / "src" / "pr2_perception"
    shutil.copytree(ROOT, pkg, ignore=lambda folder, names: [n for n in names if n in SKIP])
    env = _clean_env(ws)
    proc = _bash(f"catkin_make install -DPYTHON_EXECUTABLE={ROOT / '.venv' / 'bin' / 'python3'} "
                 "-DCATKIN_ENABLE_TESTING=OFF", env, ws, timeout=900)
    assert proc.returncode == 0, proc.stdout[-4000:]
    shutil.rmtree(pkg)  # nothing may come from the sources once installed
    return ws / "install", env


def test_install_space_holds_the_package(install_space):
    install, env = install_space
    share = install / "share" / "pr2_perception"
    for part in ("package.xml", "config/perception.yaml", "config/worlds/test1.yaml",
                 "launch/pick_place_project.launch"):
        assert (share / part).is_file(), part
    assert (install / "lib" / "pr2_perception" / "pr2_sim").is_file()
    proc = _bash(f"source {install}/setup.bash && cd / && python3 -c 'import pr2_perception.resources as r, "
                 "pr2_perception.sim.world as w; print(r.share_dir()); print(w.world_path(1))'", env, "/", 120)
    assert proc.returncode == 0, proc.stdout
    assert f"{share}\n" in proc.stdout and f"{share}/config/worlds/test1.yaml" in proc.stdout, proc.stdout


def test_scene_runs_from_the_install_space(install_space, trained_model, tmp_path):
    install, env = install_space
    out = tmp_path / "out"
    port = free_port()
    env = dict(env, ROS_MASTER_URI=f"http://127.0.0.1:{port}")
    launch = subprocess.Popen(
        ["bash", "-c", f"source {install}/setup.bash && exec roslaunch -p {port} pr2_perception "
                       f"pick_place_project.launch scene:=1 model:={trained_model} output_dir:={out} rate:=4.0"],
        env=env, cwd="/", stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    path = out / "output_1.yaml"
    try:
        deadline = time.time() + 240
        while not path.exists() and time.time() < deadline and launch.poll() is None:
            time.sleep(1.0)
    finally:
        os.killpg(launch.pid, 2)
        try:
            log = launch.communicate(timeout=60)[0]
        except subprocess.TimeoutExpired:
            os.killpg(launch.pid, 9)
            log = launch.communicate()[0]
    assert path.exists(), log[-4000:]
    from pr2_perception.manipulation.pick_list import read_pick_list
    from pr2_perception.yaml_file import read_yaml
    written = [e["object_name"] for e in read_yaml(path)["object_list"]]
    assert written == [i.name for i in read_pick_list(ROOT / "config" / "pick_list_1.yaml")], log[-4000:]
    assert str(ROOT) not in log  # nothing ran from the checkout


def test_catkin_lint_is_clean():
    proc = subprocess.run(["catkin_lint", str(ROOT)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          timeout=120)
    assert proc.returncode == 0 and "found 0 problems" in proc.stdout, proc.stdout
