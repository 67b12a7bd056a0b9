#!/usr/bin/env python3
"""Transport floor of a rospy node such as perception_node (started by bench/pclros_bench.py).

Subscribes ~input (PointCloud2) the way perception_node subscribes /pr2/world/points (queue_size 1, 64 MB buffer,
no tcp_nodelay) and answers each cloud with an empty PointCloud2 carrying the cloud's header on ~output: rospy's
deserialization of the cloud + loopback TCP both ways + a tiny reply, and none of the node's work.
"""
import rospy
from sensor_msgs.msg import PointCloud2


def main():
    rospy.init_node("rospy_probe")
    pub = rospy.Publisher("~output", PointCloud2, queue_size=10)

    def reply(msg):
        pub.publish(PointCloud2(header=msg.header, fields=msg.fields, point_step=msg.point_step, height=1))

    rospy.Subscriber("~input", PointCloud2, reply, queue_size=1, buff_size=2 ** 26)
    rospy.spin()


if __name__ == "__main__":
    main()
