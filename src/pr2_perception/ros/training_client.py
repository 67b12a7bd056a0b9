"""Training clouds from the pr2_sim node's training services (launch/training.launch): feature_capture's default
source, as the seed's sensor_stick. Orientations and noise come from the node's own ~seed, so rng is not used."""
import numpy as np
import rospy

from ..perception.cloud import cloud_msg_to_array
from ..training.capture import CaptureError

SIM_NAMESPACE = "/pr2_sim"


class RosServiceSource:
    """A cloud source (see sim.training_source.InProcessSource) over ~spawn_model, ~capture_sample, ~delete_model."""
    name = "ros"

    def __init__(self, namespace=SIM_NAMESPACE, timeout_s=30.0):
        from ..srv import CaptureSample, DeleteModel, SpawnModel
        proxies = {}
        for name, kind in (("spawn_model", SpawnModel), ("capture_sample", CaptureSample),
                           ("delete_model", DeleteModel)):
            service = f"{namespace.rstrip('/')}/{name}"
            try:
                rospy.wait_for_service(service, timeout=timeout_s)
            except rospy.ROSException:
                raise CaptureError(f"service {service} not available after {timeout_s:.0f} s: "
                                   "is `roslaunch pr2_perception training.launch` running?") from None
            proxies[name] = rospy.ServiceProxy(service, kind)
        self._spawn, self._capture, self._delete = (proxies[n] for n in ("spawn_model", "capture_sample",
                                                                         "delete_model"))

    def check_models(self, models):
        pass  # the node refuses unknown models at spawn_model

    def capture(self, model, rng=None):
        try:
            spawned = self._spawn(model)
            if not spawned.success:
                raise CaptureError(f"spawn_model {model!r} failed: {spawned.message}")
            response = self._capture()
        except rospy.ServiceException as exc:  # the node went away or failed
            raise CaptureError(f"simulator service call failed: {exc}") from None
        if not response.success:
            return np.empty((0, 4), dtype=np.float32)  # an invalid sample: retried
        return cloud_msg_to_array(response.cloud)

    def end_model(self):
        try:
            self._delete()
        except rospy.ServiceException as exc:
            raise CaptureError(f"simulator service call failed: {exc}") from None

    def close(self):
        pass


def start_client_node(name="feature_capture"):
    """A ROS node for a command-line tool (no signal handlers: the tool handles Ctrl-C itself)."""
    rospy.init_node(name, disable_signals=True)
