"""pybullet stand-in for the RoboND Gazebo world (ROS-free)."""
