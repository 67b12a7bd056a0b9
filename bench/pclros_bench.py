#!/usr/bin/env python3
"""Debian's pcl_ros nodelet chain (C++) against our perception_node, on the same recorded cloud, through ROS.

    cd /work/main && source tools/env.sh
    python3 bench/pclros_bench.py [--cloud DIR/cloud_640x480.bin] [--model results/model.npz] [--n 30] [--rate 2]
                                  [--voxel-min-points 1] [--only pclros|ours] [--keep-temp]

    # the cloud (else the bench renders the same one itself, through callback_bench.scene_message(3, 640, 480)):
    python3 bench/callback_bench.py --record DIR --no-scaling --no-seed --repeats 3

What runs (a private rosmaster on a free 127.0.0.1 port; every process is started in its own session and its
process group is stopped at the end, on Ctrl-C and on errors too):

  (a) pcl_ros nodelets (C++), the chain a ROS user would pick, all in one nodelet manager (bench/pclros/launch/
      chain.launch): VoxelGrid (leaf 0.01; its field filter crops y -0.5..0.5) -> PassThrough (z 0.6..1.1)
      -> SACSegmentation (plane, 0.01, RANSAC) -> ExtractIndices (negative) -> EuclideanClusterExtraction
      (0.02, 8..25000; its output queue raised from 3 to 100, else bursts of clusters lose some). VoxelGrid keeps
      pcl_ros' min_points_per_voxel 1 unless --voxel-min-points (config/perception.yaml uses 3: with 1, noise
      voxels can join two objects into one cluster). Debian's plugin XML is not visible to pluginlib, so the bench
      builds the shim package bench/pclros/ (exports the XML, links the unversioned lib*.so) with catkin_make in a
      temporary workspace under /tmp, chained onto ours.
  (b) pr2_perception perception_node (rosrun pr2_perception perception_node _model_path:=MODEL), which publishes one
      /detected_objects (pr2_perception/DetectedObjectsArray) per cloud on /pr2/world/points. It runs with
      _test_scene_num:=3 _stable_frames:=1000000 (no YAML is ever written) and _warn_period_s:=0.05, so its
      throttled "detected N objects: [...] (X ms)" line is logged for every cloud.

What is measured, per chain, over --n clouds (after warm-up clouds): the same cloud is published --rate times a
second with fresh stamps rounded to whole microseconds (else ExtractIndices' ExactTime sync never fires), each one
only after the previous cloud's result is in, so nothing queues.
  end-to-end   time from publish() (which serializes and writes the cloud) to receipt of the LAST output message of
               that cloud: the chain publishes one message per cluster (cluster i stamped input + i ms; how many is
               learnt from the warm-up clouds), perception_node one /detected_objects; median / p90.
  floor        the same, through a probe that does nothing: for (a) a PassThrough nodelet in the same manager that
               keeps no point (rospy serialize + TCP + roscpp deserialize + one pass + tiny reply), for (b) a rospy
               node that subscribes like perception_node and answers with an empty cloud (bench/pclros/scripts/
               rospy_probe.py).
  compute      (a) in the manager: VoxelGrid's callback -> last cluster published, from the nodelets' DEBUG log
               timestamps (ROSCONSOLE_CONFIG_FILE with log4j.logger.ros.pcl_ros=DEBUG); (b) recognition, as the
               node logs it (whole ms).
It also prints what each produced (the cluster sizes of (a), the objects and labels of (b)) and how much CPU the
rest of the machine used meanwhile (busy time minus this bench's processes): on a shared machine, read the numbers
with it. The logs and the temporary workspace are deleted after a complete run, kept otherwise (or --keep-temp).

Apt packages for (a) (the bench installs nothing: if something is missing it says what and prints the apt-get
line, and still benchmarks (b)):
  Debian 12: libpcl-ros-filters0d libpcl-ros-segmentation0d libnodeletlib-tools
  Debian 13: libpcl-ros-filters0t64 libpcl-ros-segmentation0t64 libnodeletlib-tools
"""
import argparse
import os
import re
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import sysconfig
import tempfile
import threading
import time
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SHIM = HERE / "pclros"
SHIM_NAME = "pclros_bench"
PLUGIN_DIR = Path("/usr/share/pcl_ros/plugins/nodelet")
PLUGIN_XML = ("libpcl_ros_filters.xml", "libpcl_ros_segmentation.xml")
NODELET_LIBS = ("pcl_ros_filters", "pcl_ros_segmentation")
NODELET_EXE = Path("/usr/lib/nodelet/nodelet")
CHAIN_IN, CHAIN_OUT = "/bench/cloud_in", "/clusters/output"
CHAIN_PROBE_IN, CHAIN_PROBE_OUT = "/bench/probe_in", "/probe/output"
NODE_IN, NODE_OUT = "/pr2/world/points", "/detected_objects"
PY_PROBE_IN, PY_PROBE_OUT = "/rospy_probe/input", "/rospy_probe/output"
ROSCONSOLE_CONFIG = "log4j.logger.ros=INFO\nlog4j.logger.ros.pcl_ros=DEBUG\n"
ROSCONSOLE_FORMAT = "${time} [${severity}] [${logger}] ${message}"
QUIET_S = 0.3          # warm-up: a cloud's clusters are complete once none came for this long
CLUSTER_WINDOW_US = 500_000   # cluster i of a cloud is stamped cloud + i ms: far fewer than 500 clusters


class BenchError(Exception):
    """A chain that cannot be measured: the message says why (the other chain is still measured)."""


def log(text):
    print(f"[pclros_bench] {text}", file=sys.stderr, flush=True)


# --- prerequisites of the pcl_ros chain ---

def debian_major():
    try:
        for line in Path("/etc/os-release").read_text().splitlines():
            if line.startswith("VERSION_ID="):
                return int(line.split("=", 1)[1].strip().strip('"').split(".")[0])
    except (OSError, ValueError):
        pass
    return None


def chain_packages():
    major = debian_major()
    if major is None or major >= 13:
        return ["libpcl-ros-filters0t64", "libpcl-ros-segmentation0t64", "libnodeletlib-tools"], major
    return ["libpcl-ros-filters0d", "libpcl-ros-segmentation0d", "libnodeletlib-tools"], major


def missing_for_chain():
    """What the pcl_ros chain needs and this machine lacks (files, then the apt-get line); [] if nothing."""
    libdir = Path("/usr/lib") / (sysconfig.get_config_var("MULTIARCH") or "x86_64-linux-gnu")
    missing = [f"{PLUGIN_DIR / xml} (pcl_ros nodelet plugin XML)" for xml in PLUGIN_XML
               if not (PLUGIN_DIR / xml).is_file()]
    missing += [f"{libdir}/lib{lib}.so.* (pcl_ros nodelet library)" for lib in NODELET_LIBS
                if not list(libdir.glob(f"lib{lib}.so.*"))]
    if not NODELET_EXE.is_file():
        missing.append(f"{NODELET_EXE} (nodelet manager/loader)")
    if not shutil.which("catkin_make"):
        missing.append("catkin_make (catkin; source tools/env.sh)")
    if not missing:
        return []
    packages, major = chain_packages()
    not_installed = [p for p in packages if subprocess.run(
        ["dpkg-query", "-W", "-f=${Status}", p], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
        text=True).stdout.strip() != "install ok installed"]
    if not_installed:
        state = f"apt packages not installed: {' '.join(not_installed)}"
        line = f"sudo apt-get install {' '.join(not_installed)}"
    else:
        state = "dpkg lists every package as installed, yet files are missing: reinstall them"
        line = f"sudo apt-get install --reinstall {' '.join(packages)}"
    if major is None:
        line += "   (Debian 12: libpcl-ros-filters0d libpcl-ros-segmentation0d instead)"
    return missing + [state, line]


# --- processes ---

def _proc_table():
    """{pid: (ppid, start time)} of every process (from /proc)."""
    table = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()
        table[int(entry)] = (int(fields[1]), fields[19])
    return table


def descendants(pid):
    """(pid, start time) of every process below pid: roslaunch starts each node in a session of its own."""
    table = _proc_table()
    found, todo = [], [pid]
    while todo:
        parent = todo.pop()
        for child, (ppid, started) in table.items():
            if ppid == parent:
                found.append((child, started))
                todo.append(child)
    return found


class Processes:
    """Children in their own sessions; stop() ends a child's process group (and what it started), SIGINT first."""

    def __init__(self, log_dir):
        self.log_dir = Path(log_dir)
        self.running = []   # (name, Popen, log file, known descendants)

    def start(self, name, cmd, env, cwd=None):
        path = self.log_dir / f"{name}.log"
        out = open(path, "wb")
        proc = subprocess.Popen(cmd, env=env, cwd=cwd, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                start_new_session=True)
        self.running.append([name, proc, out, []])
        return proc, path

    def remember_descendants(self, proc):
        for entry in self.running:
            if entry[1] is proc:
                entry[3] = sorted(set(entry[3]) | set(descendants(proc.pid)))

    def stop(self, proc, grace=20.0):
        for entry in list(self.running):
            if entry[1] is not proc:
                continue
            name, proc, out, known = entry
            self.remember_descendants(proc)
            known = entry[3]
            for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
                if proc.poll() is not None:
                    break
                if sig != signal.SIGINT:
                    log(f"{name} still running: {sig.name}")
                _signal_group(proc.pid, sig)
                try:
                    proc.wait(wait)
                except subprocess.TimeoutExpired:
                    pass
            _signal_group(proc.pid, signal.SIGKILL)   # whatever is left in its group
            table = _proc_table()
            for pid, started in known:                # nodes roslaunch put in sessions of their own
                if pid in table and table[pid][1] == started:
                    log(f"{name}: child {pid} still running after its parent stopped: SIGKILL")
                    _signal_pid(pid, signal.SIGKILL)
            out.close()
            self.running.remove(entry)

    def stop_all(self):
        for entry in reversed(list(self.running)):
            self.stop(entry[1], grace=10.0)


def _signal_group(pgid, sig):
    try:
        os.killpg(pgid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _signal_pid(pid, sig):
    try:
        os.kill(pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _jiffies(pid):
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return 0
    fields = stat[stat.rindex(")") + 2:].split()
    return int(fields[11]) + int(fields[12])   # utime + stime


class OtherLoad:
    """CPU the rest of the machine used while a chain ran (in CPUs): all busy time minus this bench's processes."""

    def __init__(self, procs):
        self.procs = procs
        self.start = self._sample()

    def _sample(self):
        cpu = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
        busy = sum(cpu[:3]) + sum(cpu[5:8])    # user nice system (idle iowait) irq softirq steal
        ours = {os.getpid()}
        for _, proc, _, _ in self.procs.running:
            ours |= {proc.pid} | {pid for pid, _ in descendants(proc.pid)}
        return time.time(), busy, sum(_jiffies(pid) for pid in ours)

    def cpus(self):
        (t0, busy0, ours0), (t1, busy1, ours1) = self.start, self._sample()
        # our processes started after the first sample count from 0; the rest were measured at both ends
        return max(0.0, ((busy1 - busy0) - (ours1 - ours0)) / os.sysconf("SC_CLK_TCK") / max(t1 - t0, 1e-3))


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_master(procs, env):
    import rosgraph
    for _ in range(3):
        port = free_port()
        uri = f"http://127.0.0.1:{port}"
        proc, path = procs.start(f"rosmaster_{port}", ["rosmaster", "--core", "-p", str(port)],
                                 dict(env, ROS_MASTER_URI=uri))
        deadline = time.time() + 20
        while time.time() < deadline and proc.poll() is None:
            try:
                rosgraph.Master("/pclros_bench_probe", master_uri=uri).getPid()
                return uri
            except Exception:  # not up yet: connection refused
                time.sleep(0.1)
        procs.stop(proc)
        log(f"rosmaster on port {port} did not come up ({path}); trying another port")
    raise SystemExit("pclros_bench: could not start a rosmaster on 127.0.0.1 (see the logs in the temp dir)")


def sourced_env(setup_bash, env):
    """env after `source setup_bash --extend` (catkin chains the temporary workspace onto the current one)."""
    out = subprocess.run(["bash", "-c", 'set +u; source "$1" --extend >/dev/null && env -0', "bash", str(setup_bash)],
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, timeout=60)
    if out.returncode:
        raise BenchError(f"sourcing {setup_bash} failed: {out.stderr.decode(errors='replace').strip()}")
    result = dict(item.split("=", 1) for item in out.stdout.decode().split("\0") if "=" in item)
    # both packages must be findable whatever the setup scripts did with ROS_PACKAGE_PATH
    paths = result.get("ROS_PACKAGE_PATH", "").split(":")
    for path in [str(Path(setup_bash).parent.parent / "src")] + env.get("ROS_PACKAGE_PATH", "").split(":"):
        if path and path not in paths:
            paths.append(path)
    result["ROS_PACKAGE_PATH"] = ":".join(p for p in paths if p)
    return result


def build_shim(tmp, env, procs):
    """catkin_make bench/pclros in tmp/ws (its files linked, plugins/ -> Debian's XML); the env that sees it."""
    pkg = tmp / "ws" / "src" / SHIM_NAME
    pkg.mkdir(parents=True)
    for entry in SHIM.iterdir():
        if entry.name != "CATKIN_IGNORE":   # keeps the main workspace and catkin_lint out, not this one
            (pkg / entry.name).symlink_to(entry)
    (pkg / "plugins").symlink_to(PLUGIN_DIR)
    python = shutil.which("python3", path=env.get("PATH"))
    log(f"building the shim package in {tmp / 'ws'} (catkin_make -DPYTHON_EXECUTABLE={python})")
    # -C: catkin_make takes the workspace from $PWD, not from the working directory it is given
    make, build_log = procs.start("catkin_make", ["catkin_make", "-C", str(tmp / "ws"),
                                                  f"-DPYTHON_EXECUTABLE={python}"],
                                  dict(env, PWD=str(tmp / "ws")), cwd=tmp / "ws")
    try:
        returncode = make.wait(600)
    except subprocess.TimeoutExpired:
        raise BenchError(f"catkin_make took over 600 s ({build_log})") from None
    finally:
        procs.stop(make)
    if returncode:
        tail = build_log.read_text(errors="replace").splitlines()[-15:]
        raise BenchError(f"catkin_make failed ({build_log}):\n    " + "\n    ".join(tail))
    chained = sourced_env(tmp / "ws" / "devel" / "setup.bash", env)
    for package in (SHIM_NAME, "pr2_perception"):
        found = subprocess.run(["rospack", "find", package], env=chained, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
        if found.returncode:
            raise BenchError(f"rospack cannot find {package} after sourcing the temporary workspace: "
                             f"{found.stdout.strip()}")
    return chained


# --- clouds and timing ---

def load_cloud(path):
    from sensor_msgs.msg import PointCloud2
    msg = PointCloud2()
    msg.deserialize(Path(path).read_bytes())
    return msg


def record_cloud(tmp):
    """Scene 3 at 640x480 exactly as `callback_bench.py --record` writes it."""
    sys.path.insert(0, str(HERE))
    saved = os.environ.get("OMP_NUM_THREADS")   # callback_bench pins OMP_NUM_THREADS=1 at import: not for our nodes
    try:
        from callback_bench import scene_message
    finally:
        if saved is None:
            os.environ.pop("OMP_NUM_THREADS", None)
        else:
            os.environ["OMP_NUM_THREADS"] = saved
    import io
    log("no --cloud: rendering scene 3 at 640x480 (callback_bench.scene_message)")
    msg = scene_message(3, 640, 480)
    buffer = io.BytesIO()
    msg.serialize(buffer)
    path = tmp / "cloud_640x480.bin"
    path.write_bytes(buffer.getvalue())
    return load_cloud(path), path


def stamp_us(stamp):
    return stamp.secs * 1_000_000 + stamp.nsecs // 1000


def same_stamp(msg, us, t0, t_recv):
    """A probe's reply carries the cloud's stamp."""
    return stamp_us(msg.header.stamp) == us


def in_cluster(msg, us, t0, t_recv):
    """EuclideanClusterExtraction stamps cluster i of a cloud with the cloud's stamp + i ms."""
    return 0 <= stamp_us(msg.header.stamp) - us < CLUSTER_WINDOW_US


class Inbox:
    """What a subscriber received: (wall time at the callback, message)."""

    def __init__(self):
        self.cond = threading.Condition()
        self.items = []

    def callback(self, msg):
        now = time.time()
        with self.cond:
            self.items.append((now, msg))
            self.cond.notify_all()

    def clear(self):
        with self.cond:
            self.items = []

    def wait(self, select, done, timeout, quiet=None):
        """select(items) once done(selected) or timeout; with quiet, also wait until nothing new came for quiet s."""
        deadline = time.time() + timeout
        with self.cond:
            while True:
                got = select(self.items)
                now = time.time()
                if got and done(got):
                    settled = now - max(t for t, _ in got)
                    if quiet is None or settled >= quiet:
                        return got
                    self.cond.wait(quiet - settled)
                    continue
                if now >= deadline:
                    return got
                self.cond.wait(deadline - now)


class Target:
    """One thing to time: where the cloud goes, where its result comes from, which messages belong to a cloud."""

    def __init__(self, name, in_topic, out_topic, out_type, belongs):
        self.name, self.in_topic, self.out_topic, self.out_type = name, in_topic, out_topic, out_type
        self.belongs = belongs     # belongs(msg, stamp_us, t0, t_recv) -> bool
        self.pub = self.sub = None
        self.inbox = Inbox()

    def connect(self, timeout, alive):
        import rospy
        from sensor_msgs.msg import PointCloud2
        # subscribe to the output first: the pcl_ros nodelets are lazy and only then subscribe to their input
        self.sub = rospy.Subscriber(self.out_topic, self.out_type, self.inbox.callback, queue_size=1000,
                                    tcp_nodelay=True)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SyntaxWarning)
            # queue_size=None: publish() serializes and writes in the calling thread (what t0 .. receipt includes)
            self.pub = rospy.Publisher(self.in_topic, PointCloud2, queue_size=None, tcp_nodelay=True)
        deadline = time.time() + timeout
        while self.pub.get_num_connections() == 0 or self.sub.get_num_connections() == 0:
            alive()
            if time.time() > deadline:
                raise BenchError(f"{self.name}: nobody connected in {timeout:.0f} s (subscribers of {self.in_topic}: "
                                 f"{self.pub.get_num_connections()}, publishers of {self.out_topic} connected: "
                                 f"{self.sub.get_num_connections()})")
            time.sleep(0.05)
        time.sleep(1.0)   # the rest of a lazy chain connects behind the first stage

    def close(self):
        for handle in (self.sub, self.pub):
            if handle is not None:
                handle.unregister()
        self.sub = self.pub = None


def run_series(target, cloud, n, warmup, rate, timeout, expected=None, alive=lambda: None):
    """Publish the cloud warmup + n times; per measured cloud (t0, stamp, receipt of first and last output, msgs).

    expected: messages per cloud; None learns it from the warm-up clouds (waiting QUIET_S after the last message),
    repeating warm-ups until two agree (at most 10 more)."""
    import rospy
    period = 1.0 / rate
    samples, counts, failures = [], [], 0
    next_t = time.time()
    k, measured = 0, 0
    while measured < n:
        alive()
        learning = expected is None
        if learning and k >= warmup + 10:
            raise BenchError(f"{target.name}: the number of output messages per cloud never settled: {counts}")
        time.sleep(max(0.0, next_t - time.time()))
        target.inbox.clear()
        t0 = time.time()
        stamp = rospy.Time.from_sec(t0)
        stamp = rospy.Time(stamp.secs, stamp.nsecs // 1000 * 1000)   # whole microseconds (ExactTime sync)
        cloud.header.stamp, cloud.header.seq = stamp, k
        target.pub.publish(cloud)
        next_t = t0 + period
        us = stamp_us(stamp)

        def select(items, us=us, t0=t0):
            return [(t, m) for t, m in items if target.belongs(m, us, t0, t)]

        if learning:
            got = target.inbox.wait(select, lambda g: True, timeout, quiet=QUIET_S)
        else:
            got = target.inbox.wait(select, lambda g, e=expected: len(g) >= e, timeout)
        k += 1
        if k <= warmup or learning:
            counts.append(len(got))
            if learning and k >= warmup and len(counts) >= 2 and counts[-1] == counts[-2] and counts[-1] > 0:
                expected = counts[-1]
            continue
        if len(got) < expected:
            failures += 1
            log(f"{target.name}: cloud {k}: {len(got)} of {expected} output messages in {timeout:.0f} s")
            if failures > max(3, n // 5):
                raise BenchError(f"{target.name}: {failures} clouds without a complete result in {timeout:.0f} s")
            time.sleep(1.0)
            continue
        times = [t for t, _ in got]
        samples.append(dict(t0=t0, stamp_us=us, first=min(times), last=max(times), msgs=[m for _, m in got]))
        measured += 1
    return samples, expected


def stats(values):
    ordered = sorted(values)
    if not ordered:
        return None
    return dict(median=statistics.median(ordered), p90=ordered[int(round(0.9 * (len(ordered) - 1)))],
                min=ordered[0], max=ordered[-1], n=len(ordered))


def latencies_ms(samples):
    return [1000 * (s["last"] - s["t0"]) for s in samples]


# --- parsing the logs ---

ANSI = re.compile(r"\x1b\[[0-9;]*m")
ROSCONSOLE_LINE = re.compile(r"(\d{9,11}\.\d+) \[DEBUG\] \[[^\]]*\] ([^\n]*)")


def manager_compute_ms(log_path, samples):
    """Per measured cloud: VoxelGrid's callback -> last cluster published, from the manager's DEBUG lines."""
    text = ANSI.sub("", Path(log_path).read_text(errors="replace"))
    vg_in, cloud_start, last_out = None, {}, {}
    for match in ROSCONSOLE_LINE.finditer(text):
        t, message = float(match.group(1)), match.group(2)
        if "/voxel_grid::input_indices_callback" in message and "received" in message:
            vg_in = t
        elif "/planar_segmentation::input_indices_callback] PointCloud" in message and vg_in is not None:
            found = re.search(r"stamp (\d+\.\d+)", message)
            if found:
                cloud_start[round(float(found.group(1)) * 1e6)] = vg_in
        else:
            found = re.search(r"Published cluster (\d+) .*stamp (\d+\.\d+)", message)
            if found:
                base = round(float(found.group(2)) * 1e6) - 1000 * int(found.group(1))
                last_out[base] = max(t, last_out.get(base, t))
    return [1000 * (last_out[s["stamp_us"]] - cloud_start[s["stamp_us"]]) for s in samples
            if s["stamp_us"] in cloud_start and s["stamp_us"] in last_out]


NODE_LINE = re.compile(r"\[INFO\] \[(\d+\.\d+)\]: perception_node: detected (\d+) objects: (.*) \((\d+) ms\)")


def node_compute_ms(log_path, samples):
    """perception_node's own "(X ms)" per cloud, for the lines logged while the measured clouds ran."""
    if not samples:
        return []
    start, end = samples[0]["t0"], samples[-1]["last"] + 1.0
    values = []
    for match in NODE_LINE.finditer(Path(log_path).read_text(errors="replace")):
        if start <= float(match.group(1)) <= end:
            values.append(float(match.group(4)))
    return values


def launch_errors(log_path):
    text = ANSI.sub("", Path(log_path).read_text(errors="replace"))
    return [line.strip() for line in text.splitlines()
            if re.search(r"\[(ERROR|FATAL)\]|Failed to load nodelet|process has died|could not find", line)][:8]


# --- the two chains ---

def bench_chain(args, cloud, tmp, env, procs):
    from sensor_msgs.msg import PointCloud2
    missing = missing_for_chain()
    if missing:
        raise BenchError("missing for the pcl_ros chain:\n    " + "\n    ".join(missing))
    chained = build_shim(tmp, env, procs)
    config = tmp / "rosconsole_debug.config"
    config.write_text(ROSCONSOLE_CONFIG)
    launch_env = dict(chained, ROSCONSOLE_CONFIG_FILE=str(config), ROSCONSOLE_FORMAT=ROSCONSOLE_FORMAT)
    launch, launch_log = procs.start("chain_launch", [
        "roslaunch", "--no-summary", SHIM_NAME, "chain.launch", f"input:={CHAIN_IN}",
        f"min_points_per_voxel:={args.voxel_min_points}"], launch_env)

    def alive():
        if launch.poll() is not None:
            raise BenchError(f"roslaunch exited ({launch.returncode}); {launch_log}:\n    "
                             + "\n    ".join(launch_errors(launch_log)))
        errors = [e for e in launch_errors(launch_log) if "Failed to load" in e or "could not find" in e]
        if errors:
            raise BenchError(f"the nodelets did not load ({launch_log}):\n    " + "\n    ".join(errors))

    chain = Target("pcl_ros chain", CHAIN_IN, CHAIN_OUT, PointCloud2, in_cluster)
    probe = Target("pcl_ros probe", CHAIN_PROBE_IN, CHAIN_PROBE_OUT, PointCloud2, same_stamp)
    try:
        log(f"pcl_ros chain: roslaunch {SHIM_NAME} chain.launch (log {launch_log})")
        chain.connect(60, alive)
        procs.remember_descendants(launch)
        other = OtherLoad(procs)
        samples, clusters = run_series(chain, cloud, args.n, args.warmup, args.rate, args.timeout, alive=alive)
        chain.close()
        probe.connect(30, alive)
        floor, _ = run_series(probe, cloud, args.n, args.warmup, args.rate, args.timeout, expected=1, alive=alive)
        probe.close()
        other_cpus = other.cpus()
    finally:
        chain.close()
        probe.close()
        procs.stop(launch)
    sizes = sorted((m.width * m.height for m in samples[-1]["msgs"]), reverse=True)
    return dict(name="pcl_ros nodelets (C++)", output=f"{clusters} clusters", latency=latencies_ms(samples),
                floor=latencies_ms(floor), compute=manager_compute_ms(launch_log, samples),
                compute_what="in manager", other_cpus=other_cpus,
                produced=f"{clusters} clusters of {'/'.join(map(str, sizes))} points (1 cm voxels, VoxelGrid "
                         f"min_points_per_voxel {args.voxel_min_points}), one PointCloud2 each")


def bench_node(args, cloud, tmp, env, procs):
    from sensor_msgs.msg import PointCloud2

    from pr2_perception.msg import DetectedObjectsArray
    node, node_log = procs.start("perception_node", [
        "rosrun", "pr2_perception", "perception_node", f"_model_path:={args.model}", "_test_scene_num:=3",
        "_stable_frames:=1000000", f"_output_dir:={tmp}", "_warn_period_s:=0.05"], env)
    probe_proc, probe_log = procs.start("rospy_probe", [
        sys.executable, str(SHIM / "scripts" / "rospy_probe.py")], env)

    def alive():
        for proc, path in ((node, node_log), (probe_proc, probe_log)):
            if proc.poll() is not None:
                tail = Path(path).read_text(errors="replace").strip().splitlines()[-8:]
                raise BenchError(f"{path.stem} exited ({proc.returncode}); {path}:\n    " + "\n    ".join(tail))

    def belongs(msg, us, t0, t_recv):
        if msg.objects:   # every object's cloud carries the input's stamp
            return stamp_us(msg.objects[0].cloud.header.stamp) == us
        return t_recv >= t0   # nothing detected: no stamp to check; the first reply after publish()

    ours = Target("perception_node", NODE_IN, NODE_OUT, DetectedObjectsArray, belongs)
    probe = Target("rospy probe", PY_PROBE_IN, PY_PROBE_OUT, PointCloud2, same_stamp)
    try:
        log(f"perception_node: rosrun pr2_perception perception_node _model_path:={args.model} (log {node_log})")
        ours.connect(120, alive)
        other = OtherLoad(procs)
        samples, _ = run_series(ours, cloud, args.n, args.warmup, args.rate, args.timeout, expected=1, alive=alive)
        ours.close()
        probe.connect(60, alive)
        floor, _ = run_series(probe, cloud, args.n, args.warmup, args.rate, args.timeout, expected=1, alive=alive)
        probe.close()
        other_cpus = other.cpus()
    finally:
        ours.close()
        probe.close()
        procs.stop(probe_proc)
        procs.stop(node)
    labels = [sorted(o.label for o in s["msgs"][0].objects) for s in samples]
    counts = sorted({len(x) for x in labels})
    same = all(x == labels[-1] for x in labels)
    return dict(name="pr2_perception perception_node", output=f"{'/'.join(map(str, counts))} objects",
                latency=latencies_ms(samples), floor=latencies_ms(floor),
                compute=node_compute_ms(node_log, samples), compute_what="node log", other_cpus=other_cpus,
                produced=f"{len(labels[-1])} objects: {', '.join(labels[-1])}"
                         + ("" if same else " (labels differed between clouds)"))


# --- report ---

def fmt(values, p90=True):
    s = stats(values)
    if s is None:
        return "-"
    return f"{s['median']:.1f} / {s['p90']:.1f}" if p90 else f"{s['median']:.1f}"


def print_table(results, cloud, cloud_path, args):
    """results: [(name, row or None, why not measured)] in bench order."""
    print(f"\ncloud: {cloud_path}: {cloud.width * cloud.height} points ({len(cloud.data) / 1e6:.1f} MB), "
          f"frame {cloud.header.frame_id}; {args.n} clouds at {args.rate:g} Hz after {args.warmup} warm-up; "
          f"{os.cpu_count()} CPUs\n")
    columns = (32, 13, 17, 21)
    head = ("chain", "output", "end-to-end ms", "transport floor ms", "compute ms")
    sub = ("", "", "median / p90", "median / p90", "median")
    for line in (head, sub):
        print("".join(f"{cell:<{w}}" for cell, w in zip(line, columns)) + line[-1])
    for name, row, _ in results:
        if row is None:
            print(f"{name:<{columns[0]}}not measured (why: below)")
            continue
        compute = fmt(row["compute"], p90=False)
        if compute != "-":
            compute += f" ({row['compute_what']})"
        cells = (row["name"], row["output"], fmt(row["latency"]), fmt(row["floor"]))
        print("".join(f"{cell:<{w}}" for cell, w in zip(cells, columns)) + compute)
    print()
    for name, row, reason in results:
        if row is None:
            print(f"{name}: not measured: {reason}")
        else:
            print(f"{name}: {row['produced']} (compute: {len(row['compute'])} of {len(row['latency'])} clouds; "
                  f"other processes on the machine meanwhile: {row['other_cpus']:.2f} CPUs)")


def _interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cloud", help="a serialized sensor_msgs/PointCloud2 (callback_bench.py --record DIR writes "
                        "DIR/cloud_640x480.bin); default: render scene 3 at 640x480 now")
    parser.add_argument("--model", default=str(ROOT / "results" / "model.npz"),
                        help="perception_node's model (default: %(default)s)")
    parser.add_argument("--n", type=int, default=30, help="measured clouds per chain (default: %(default)s)")
    parser.add_argument("--rate", type=float, default=2.0, help="clouds per second, at most: each is published only "
                        "once the previous result is in (default: %(default)s)")
    parser.add_argument("--warmup", type=int, default=3, help="warm-up clouds per chain (default: %(default)s)")
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for one cloud's result "
                        "(default: %(default)s)")
    parser.add_argument("--voxel-min-points", type=int, default=1, metavar="N",
                        help="the chain's VoxelGrid min_points_per_voxel (default: %(default)s, pcl_ros' default; "
                        "config/perception.yaml uses 3)")
    parser.add_argument("--only", choices=("pclros", "ours"), help="measure only one of the two")
    parser.add_argument("--keep-temp", action="store_true", help="keep the temporary directory (logs, workspace)")
    args = parser.parse_args(argv)
    if args.n < 1 or args.rate <= 0 or args.warmup < 1 or args.timeout <= 0 or args.voxel_min_points < 1:
        parser.error("--n, --warmup and --voxel-min-points must be >= 1, --rate and --timeout > 0")
    return args


def main(argv=None):
    args = parse_args(argv)
    args.model = str(Path(args.model).resolve())
    if args.only != "pclros" and not Path(args.model).is_file():
        sys.exit(f"pclros_bench: no model at {args.model}: `make demo` trains one, or pass --model")
    for tool in ("rosmaster", "roslaunch", "rosrun"):
        if not shutil.which(tool):
            sys.exit(f"pclros_bench: {tool} not on PATH: `source tools/env.sh` first")
    try:
        import rospy
        from pr2_perception.msg import DetectedObjectsArray  # noqa: F401  (the built workspace)
    except ImportError as exc:
        sys.exit(f"pclros_bench: {exc}: run `source tools/env.sh` (the built catkin workspace) first")

    tmp = Path(tempfile.mkdtemp(prefix="pclros_bench_", dir="/tmp"))
    procs = Processes(tmp)
    # Ctrl-C and SIGTERM end the run through the finally below (also when started with SIGINT ignored, as
    # background jobs of a script are: the children would inherit the ignored SIGINT and only stop on SIGKILL)
    previous = {sig: signal.signal(sig, _interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    results = []
    try:
        if args.cloud:
            cloud_path = Path(args.cloud).resolve()
            try:
                cloud = load_cloud(cloud_path)
            except Exception as exc:  # whatever is wrong with the file: say which
                sys.exit(f"pclros_bench: cannot read {cloud_path} as a serialized PointCloud2: {exc}")
        else:
            cloud, cloud_path = record_cloud(tmp)
        names = [f.name for f in cloud.fields]
        if names[:3] != ["x", "y", "z"] or cloud.width * cloud.height == 0:
            sys.exit(f"pclros_bench: {cloud_path}: expected an x y z [rgb] cloud, got fields {names}")

        env = dict(os.environ, ROS_IP="127.0.0.1", ROS_LOG_DIR=str(tmp / "ros_log"), PYTHONUNBUFFERED="1")
        env.pop("ROS_HOSTNAME", None)
        uri = start_master(procs, env)
        env["ROS_MASTER_URI"] = uri
        os.environ.update(ROS_MASTER_URI=uri, ROS_IP="127.0.0.1", ROS_LOG_DIR=env["ROS_LOG_DIR"])
        os.environ.pop("ROS_HOSTNAME", None)
        log(f"rosmaster {uri}; logs in {tmp}")
        rospy.init_node("pclros_bench", anonymous=True, disable_signals=True)

        benches = [("pcl_ros nodelets (C++)", bench_chain, "pclros"),
                   ("pr2_perception perception_node", bench_node, "ours")]
        for name, bench, key in benches:
            if args.only and args.only != key:
                continue
            try:
                results.append((name, bench(args, cloud, tmp, env, procs), ""))
            except BenchError as exc:
                log(f"{name}: {exc}")
                results.append((name, None, str(exc)))
        print_table(results, cloud, cloud_path, args)
    except KeyboardInterrupt:
        log("interrupted")
        return 130
    finally:
        for sig in previous:   # a second Ctrl-C must not cut the clean-up short
            signal.signal(sig, lambda *_: log("stopping what the bench started; a moment"))
        if "rospy" in sys.modules:
            sys.modules["rospy"].signal_shutdown("pclros_bench done")
        procs.stop_all()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        complete = bool(results) and all(row is not None for _, row, _ in results)
        if args.keep_temp or not complete:
            log(f"kept {tmp} (logs, temporary workspace)")
        else:
            shutil.rmtree(tmp, ignore_errors=True)
    return 0 if complete else 1


if __name__ == "__main__":
    sys.exit(main())
