<?xml version="1.0"?>
<package format="2">
  <name>pclros_bench</name>
  <version>0.0.1</version>
  <description>Bench-only shim for bench/pclros_bench.py: exports Debian's pcl_ros nodelet plugin XML to pluginlib
    and runs a VoxelGrid -> PassThrough -> SACSegmentation -> ExtractIndices -> EuclideanClusterExtraction chain in
    one nodelet manager. Built by the bench in a temporary workspace, never installed.</description>
  <maintainer email="bench@example.invalid">bench</maintainer>
  <license>BSD</license>
  <buildtool_depend>catkin</buildtool_depend>
  <!-- rospack lists a package's nodelet plugins only if it depends directly on nodelet -->
  <exec_depend>nodelet</exec_depend>
  <export>
    <!-- plugins/ is a link to /usr/share/pcl_ros/plugins/nodelet that the bench makes in the temporary workspace -->
    <nodelet plugin="${prefix}/plugins/libpcl_ros_filters.xml"/>
    <nodelet plugin="${prefix}/plugins/libpcl_ros_segmentation.xml"/>
  </export>
</package>
