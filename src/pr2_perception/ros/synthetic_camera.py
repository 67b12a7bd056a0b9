"""synthetic_camera node: publishes a synthetic noisy tabletop cloud on /pr2/world/points (world frame).

A stand-in RGBD sensor for trying the perception stack without a simulator or robot; the pybullet world replaces it
for the real scenes.
"""
from dataclasses import dataclass

import rospy
from sensor_msgs.msg import PointCloud2

from ..perception.cloud import array_to_cloud_msg
from ..perception.config import ConfigError
from ..sim.synthetic import CameraModel, render_tabletop
from ..validation import Checked, InputError, spec


@dataclass(frozen=True)
class SyntheticCameraConfig(Checked):
    error = ConfigError

    rate_hz: float = spec(1.0, gt=0)
    frame_id: str = spec("world", nonempty=True)
    width: int = spec(640, ge=1)
    height: int = spec(480, ge=1)
    noise: bool = True
    seed: int = spec(0, ge=0)


class SyntheticCameraNode:
    def __init__(self, config: SyntheticCameraConfig):
        self.config = config
        self.pub = rospy.Publisher("/pr2/world/points", PointCloud2, queue_size=1)
        self.camera = CameraModel(width=config.width, height=config.height)
        self.frame_index = 0

    def publish_once(self):
        # a new noise draw per frame, as a real sensor would give, but repeatable from ~seed
        frame = render_tabletop(camera=self.camera, noise=self.config.noise, seed=self.config.seed + self.frame_index)
        self.frame_index += 1
        self.pub.publish(array_to_cloud_msg(frame.points, self.config.frame_id, rospy.Time.now()))

    def spin(self):
        rate = rospy.Rate(self.config.rate_hz)
        rospy.loginfo("synthetic_camera: publishing %dx%d tabletop clouds on %s at %.1f Hz",
                      self.config.width, self.config.height, self.pub.resolved_name, self.config.rate_hz)
        while not rospy.is_shutdown():
            self.publish_once()
            try:
                rate.sleep()
            except rospy.ROSInterruptException:
                break


def main(argv=None):
    import sys
    argv = rospy.myargv(argv if argv is not None else sys.argv)
    if any(a in ("-h", "--help") for a in argv[1:]):
        print("usage: rosrun pr2_perception synthetic_camera [_rate_hz:=1.0] [_width:=640] [_height:=480] "
              "[_noise:=true] [_seed:=0] [_frame_id:=world]\n\n"
              "Publishes a synthetic noisy tabletop cloud (sensor_msgs/PointCloud2) on /pr2/world/points.")
        return 0
    rospy.init_node("synthetic_camera")
    try:
        config = SyntheticCameraConfig.from_dict(rospy.get_param("~", {}), "~")
    except InputError as exc:
        rospy.logfatal("synthetic_camera: bad parameter: %s", exc)
        return 1
    SyntheticCameraNode(config).spin()
    return 0
