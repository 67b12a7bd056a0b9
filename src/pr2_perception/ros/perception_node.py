"""perception_node: the seed's pcl_callback and pr2_mover as a ROS node.

The subscriber callback only hands the newest cloud to a worker thread (queue size 1, older clouds dropped);
the worker converts it, runs recognition (pipeline + classifier), publishes each stage's cloud, RViz labels and
/detected_objects, and feeds the pick-and-place planner, which writes output_<scene>.yaml once the result is
stable and, with ~execute, calls pick_place_routine. A bad cloud costs a rate-limited warning, never the node.
"""
import dataclasses
import gc
import os
import sys
import threading
from dataclasses import dataclass
from typing import Optional

import numpy as np
import rospy
from geometry_msgs.msg import Point
from sensor_msgs.msg import JointState, PointCloud2
from visualization_msgs.msg import Marker, MarkerArray

from ..compute_threads import limit_threads
from ..perception.classifier import ClassifierError
from ..perception.cloud import (CloudFormatError, array_to_cloud_msg, cloud_msg_columns, make_points)
from ..perception.backends import BackendUnavailable
from ..perception.config import ConfigError, PipelineConfig, flat_parameters, from_flat, to_flat
from ..perception.model_file import load_model
from ..perception.pipeline import PerceptionPipeline
from ..perception.recognition import ObjectRecognizer
from ..manipulation.pick_session import ORDERS
from ..process_memory import keep_freed_memory
from ..validation import Checked, InputError, spec
from .pr2_mover import Pr2Mover

USAGE = """usage: rosrun pr2_perception perception_node _model_path:=MODEL.npz [_backend:=auto] [_min_confidence:=0.6]
             [_output_dir:=DIR] [_stable_frames:=3] [_execute:=false] [_pick_order:=tallest_first|pick_list]
             [_frame_id:=world] [_compute_threads:=1] [pipeline params...]

Subscribes /pr2/world/points (remappable: /pr2/world/points:=/your/points). Publishes /pcl_noise_filtered,
/pcl_downsampled, /pcl_passthrough, /pcl_table, /pcl_objects, /pcl_cluster, /object_markers (MarkerArray) and
/detected_objects.
Reads /object_list, /dropbox and /test_scene_num, and writes <output_dir>/output_<scene>.yaml once the labels are
stable for ~stable_frames clouds. Pipeline params (see config/perception.yaml) are read from the private namespace."""

STAGE_TOPICS = {"noise_filtered": "/pcl_noise_filtered", "downsampled": "/pcl_downsampled",
                "passthrough": "/pcl_passthrough", "table": "/pcl_table", "objects": "/pcl_objects",
                "cluster": "/pcl_cluster"}
# distinct, saturated colours for /pcl_cluster (RViz shows one per cluster)
CLUSTER_COLOURS = np.array([[230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48],
                            [145, 30, 180], [70, 240, 240], [240, 50, 230], [210, 245, 60], [250, 190, 212]],
                           dtype=np.uint8)


@dataclass(frozen=True)
class PerceptionNodeConfig(Checked):
    """The node's private params (read once at start-up); every other private param is a pipeline param."""
    error = ConfigError

    model_path: str = spec(nonempty=True)
    pipeline: PipelineConfig = PipelineConfig()
    min_confidence: float = spec(0.6, ge=0.0, le=1.0)
    output_dir: str = "."
    stable_frames: int = spec(3, ge=1)
    execute: bool = False
    frame_id: str = spec("world", nonempty=True)
    test_scene_num: Optional[int] = spec(None, ge=1)   # default: the global /test_scene_num the launch file sets
    warn_period_s: float = spec(5.0, gt=0)
    slow_cloud_s: float = spec(0.5, gt=0)  # a cloud taking longer is logged with where its time went
    look_around: bool = True       # with execute: turn to the side tables for the collision map first
    pick_order: str = spec(ORDERS[0], choices=ORDERS)   # with execute: manipulation.pick_session's order
    turn_tolerance_rad: float = spec(0.01, gt=0)
    turn_timeout_s: float = spec(60.0, gt=0)
    compute_threads: int = spec(1, ge=0)   # BLAS/OpenMP threads (0: one per core); see compute_threads.py

    @classmethod
    def from_params(cls, private):
        """From rospy.get_param("~"): ConfigError naming the param (e.g. `~min_confidence = 2.0: must be <= 1.0`)."""
        private = dict(private or {})
        if not private.get("model_path"):
            raise ConfigError("~model_path is not set: train a model (rosrun pr2_perception train_svm.py) and pass "
                              "_model_path:=... or the launch file's model:=... argument")
        node_keys = {f.name for f in dataclasses.fields(cls)} - {"pipeline"}
        # the flat names are dynamic_reconfigure's mirror of the last live tuning: start-up reads the nested ones
        # (backend and max_input_points are both at once, with the same meaning)
        mirror = {name for name, *_ in flat_parameters()} - {"backend", "max_input_points"}
        node = {k: v for k, v in private.items() if k in node_keys}
        pipeline = PipelineConfig.from_dict({k: v for k, v in private.items() if k not in node_keys | mirror}, "~")
        for key in ("model_path", "output_dir"):
            if isinstance(node.get(key), str):
                node[key] = os.path.expanduser(node[key])
        return cls.from_dict(dict(node, pipeline=pipeline), "~")


class _Latest:
    """A one-slot mailbox: put() replaces what is there, take() waits for something new."""

    def __init__(self):
        self._cond = threading.Condition()
        self._item = None

    def put(self, item):
        with self._cond:
            self._item = item
            self._cond.notify()

    def take(self, timeout):
        with self._cond:
            if self._item is None:
                self._cond.wait(timeout)
            item, self._item = self._item, None
            return item


class PerceptionNode:
    def __init__(self, config: PerceptionNodeConfig):
        from ..msg import DetectedObjectsArray
        self.config = config
        classifier = load_model(config.model_path)  # ModelFileError: fatal in main()
        pipeline = PerceptionPipeline(config.pipeline, logger=_RosLogger())
        self.recognizer = ObjectRecognizer(pipeline, classifier, config.min_confidence)
        self.inbox = _Latest()
        self.stage_pubs = {stage: rospy.Publisher(topic, PointCloud2, queue_size=1)
                           for stage, topic in STAGE_TOPICS.items()}
        self.marker_pub = rospy.Publisher("/object_markers", MarkerArray, queue_size=1)
        self.detected_pub = rospy.Publisher("/detected_objects", DetectedObjectsArray, queue_size=1)
        self.world_yaw = None          # from /joint_states; clouds are ignored while the robot is turned/turning
        self.mover = Pr2Mover(config, self)
        rospy.Subscriber("/joint_states", JointState, self._on_joint_states, queue_size=1)
        self.sub = rospy.Subscriber("/pr2/world/points", PointCloud2, self.pcl_callback, queue_size=1,
                                    buff_size=2 ** 26)
        self.worker = threading.Thread(target=self._work, name="perception_worker", daemon=True)
        # live tuning: every pipeline parameter, flat (dynamic_reconfigure cannot nest names), seeded with the
        # start-up config so the server starts from config/perception.yaml and not from the .cfg's defaults
        from dynamic_reconfigure.server import Server
        from ..cfg import PerceptionConfig
        generated = {p["name"] for p in PerceptionConfig.config_description["parameters"]}
        stale = [name for name, *_ in flat_parameters() if name not in generated]
        self.reconfigure_server = None
        if stale:
            # a workspace built before these parameters existed: perception still runs, without live tuning
            rospy.logerr("perception_node: live tuning is off: the generated dynamic_reconfigure module lacks %s "
                         "(a stale build; `make build` regenerates it)", ", ".join(stale))
        else:
            for name, value in to_flat(config.pipeline).items():
                rospy.set_param(f"~{name}", value)
            self.reconfigure_server = Server(PerceptionConfig, self._on_reconfigure)
        rospy.loginfo("perception_node: model %s (%s), backend %s, unknown below confidence %.2f",
                      config.model_path, ", ".join(classifier.classes_), pipeline.backend.name,
                      config.min_confidence)

    def _on_reconfigure(self, values, level):
        """dynamic_reconfigure: a valid set of values applies from the next cloud; an invalid one is refused with
        one message naming the parameter, and the previous values stay (the server keeps what this returns)."""
        current = self.recognizer.pipeline.config
        flat = {name: values[name] for name, *_ in flat_parameters()}
        if flat == to_flat(current):
            return values
        try:
            pipeline = PerceptionPipeline(from_flat(flat), logger=_RosLogger())
        except (InputError, BackendUnavailable, ValueError) as exc:
            rospy.logerr(f"perception_node: reconfigure refused: {exc}; the previous values stay")
            values.update(to_flat(current))
            return values
        changed = {k: v for k, v in to_flat(pipeline.config).items() if to_flat(current)[k] != v}
        self.recognizer.pipeline = pipeline   # one assignment: the worker's next cloud uses the new pipeline
        rospy.loginfo(f"perception_node: reconfigured {changed} (backend {pipeline.backend.name}), from the next "
                      "cloud")
        return values

    def start(self):
        self.worker.start()

    def pcl_callback(self, msg):
        self.inbox.put(msg)  # only hand over: the work happens in the worker, newest cloud wins

    def _on_joint_states(self, msg):
        if "world_joint" in msg.name:
            self.world_yaw = float(msg.position[msg.name.index("world_joint")])

    def _turned(self):
        return self.world_yaw is not None and abs(self.world_yaw) > self.config.turn_tolerance_rad

    # --- worker ---

    def _work(self):
        while not rospy.is_shutdown():
            msg = self.inbox.take(timeout=0.5)
            if msg is None:
                continue
            try:
                self.process(msg)
            except Exception as exc:  # whatever one cloud does, the node keeps serving the next
                rospy.logerr_throttle(self.config.warn_period_s, f"perception_node: cloud dropped: "
                                      f"{type(exc).__name__}: {exc}")

    def process(self, msg):
        warn = self.config.warn_period_s
        if self._turned():  # the table is not where the robot looks: these clouds would only confuse the result
            rospy.loginfo_throttle(warn, "perception_node: robot turned (world_joint %.2f rad); cloud ignored"
                                   % self.world_yaw)
            return None
        if msg.header.frame_id.lstrip("/") != self.config.frame_id:
            rospy.logwarn_throttle(warn, f"perception_node: cloud in frame {msg.header.frame_id!r}, expected "
                                         f"{self.config.frame_id!r}; skipped")
            return None
        try:
            points = cloud_msg_columns(msg)   # views of the message buffer: the crop copies only what it keeps
        except CloudFormatError as exc:
            rospy.logwarn_throttle(warn, f"perception_node: unreadable cloud skipped: {exc}")
            return None
        recognition = self.recognizer.recognize(points)
        total = recognition.timings.get("total", 0.0)
        if total > self.config.slow_cloud_s:
            stages = ", ".join(f"{k} {v * 1000:.0f} ms" for k, v in recognition.timings.items() if k != "total")
            rospy.logwarn_throttle(warn, f"perception_node: a cloud of {len(points)} points took {total:.2f} s "
                                         f"({stages}); ~max_input_points and the crop bound the work")
        result = recognition.pipeline
        if result.reason and not result.clusters:
            rospy.logwarn_throttle(warn, f"perception_node: nothing found in this cloud: {result.reason}")
        self._publish(msg.header, recognition)
        self.mover.update(recognition, msg.header.stamp)
        return recognition

    def _publish(self, header, recognition):
        stamp, frame = header.stamp, header.frame_id
        result = recognition.pipeline
        markers, detected = result_messages(recognition, frame, stamp)
        self.detected_pub.publish(detected)   # the result first; markers and stage clouds are for RViz
        self.marker_pub.publish(markers)
        for stage, pub in self.stage_pubs.items():
            if stage == "cluster":
                continue
            cloud = result.stages.get(stage)
            if cloud is not None and pub.get_num_connections():
                pub.publish(array_to_cloud_msg(cloud, frame, stamp))
        if self.stage_pubs["cluster"].get_num_connections() and result.clusters:
            colours = np.repeat(CLUSTER_COLOURS[np.arange(len(result.clusters)) % len(CLUSTER_COLOURS)],
                                [len(c) for c in result.clusters], axis=0)
            coloured = make_points(np.vstack(result.clusters)[:, :3], colours)
            self.stage_pubs["cluster"].publish(array_to_cloud_msg(coloured, frame, stamp))
        rospy.loginfo_throttle(self.config.warn_period_s, "perception_node: detected %d objects: %s (%.0f ms)",
                               len(recognition.objects), recognition.labels,
                               recognition.timings.get("total", 0.0) * 1000)

def result_messages(recognition, frame, stamp):
    """(MarkerArray of labels, DetectedObjectsArray) of one recognition: what each cloud's callback publishes."""
    from ..msg import DetectedObject, DetectedObjectsArray
    markers = MarkerArray(markers=[Marker(action=Marker.DELETEALL)])  # stale labels go
    detected = DetectedObjectsArray()
    for i, obj in enumerate(recognition.objects):
        top = obj.full_cluster[:, 2].max()
        marker = Marker(type=Marker.TEXT_VIEW_FACING, action=Marker.ADD, id=i, text=obj.label, ns="labels")
        marker.header.frame_id, marker.header.stamp = frame, stamp
        marker.pose.position = Point(obj.centroid[0], obj.centroid[1], float(top) + 0.1)
        marker.pose.orientation.w = 1.0
        marker.scale.z = 0.05
        marker.color.r = marker.color.g = marker.color.b = marker.color.a = 1.0
        markers.markers.append(marker)
        detected.objects.append(DetectedObject(label=obj.label,
                                               cloud=array_to_cloud_msg(obj.full_cluster, frame, stamp)))
    return markers, detected


class _RosLogger:
    """The pipeline's injected logger: rospy's, rate-limited (the library itself never imports rospy)."""

    def warning(self, fmt, *args):
        rospy.logwarn_throttle(5.0, fmt % args)

    def info(self, fmt, *args):
        rospy.loginfo(fmt % args)

    def debug(self, fmt, *args):
        rospy.logdebug(fmt % args)


def main(argv=None):
    argv = rospy.myargv(argv if argv is not None else sys.argv)
    if any(a in ("-h", "--help") for a in argv[1:]):
        print(USAGE)
        return 0
    rospy.init_node("perception_node")
    try:
        node = PerceptionNode(PerceptionNodeConfig.from_params(rospy.get_param("~", {})))
    except (InputError, ClassifierError, OSError) as exc:
        rospy.logfatal(f"perception_node: cannot start: {exc}")
        return 1
    # what start-up loaded (libraries, the model) lives as long as the node: out of the collector's scans, whose
    # pauses would otherwise land on some clouds' latency
    gc.freeze()
    keep_freed_memory()   # each cloud's temporaries reuse the last one's memory instead of new pages
    limit_threads(node.config.compute_threads)   # a frame's linear algebra is small: spare threads only spin
    node.start()
    rospy.spin()
    return 0


__all__ = ["PerceptionNode", "PerceptionNodeConfig", "main"]
