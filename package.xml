<?xml version="1.0"?>
<package format="3">
  <name>pr2_perception</name>
  <version>0.1.0</version>
  <description>
    Tabletop perception for a PR2 (RoboND "3D Perception", made fast and tested): filter an RGBD cloud,
    segment the table, cluster and recognise objects, and turn a pick list into PickPlace requests.
    A pybullet world stands in for Gazebo.
  </description>
  <maintainer email="dev@pr2-perception.invalid">pr2_perception developers</maintainer>
  <license>MIT</license>

  <buildtool_depend>catkin</buildtool_depend>
  <build_depend>message_generation</build_depend>
  <build_export_depend>message_runtime</build_export_depend>
  <exec_depend>message_runtime</exec_depend>

  <depend>dynamic_reconfigure</depend>
  <depend>std_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>visualization_msgs</depend>

  <exec_depend>rospy</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-open3d</exec_depend>
  <exec_depend>python3-sklearn</exec_depend>

  <test_depend>rostest</test_depend>
  <test_depend>python3-pytest</test_depend>
</package>
