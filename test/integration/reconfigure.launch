<launch>
  <!-- Live tuning (dynamic_reconfigure) of perception_node while clouds flow (synthetic_camera): a new leaf size
       changes /pcl_downsampled from the next cloud; invalid values are refused by name and the old ones stay.
       Run by test_reconfigure.py: rostest reconfigure.launch model:=MODEL.npz -->
  <arg name="model"/>
  <node pkg="pr2_perception" type="synthetic_camera" name="synthetic_camera">
    <param name="rate_hz" value="4.0"/>
  </node>
  <node pkg="pr2_perception" type="perception_node" name="perception_node" output="screen" required="true">
    <rosparam command="load" file="$(find pr2_perception)/config/perception.yaml"/>
    <param name="model_path" value="$(arg model)"/>
  </node>
  <test test-name="reconfigure" pkg="pr2_perception" type="reconfigure_check.py" time-limit="180"/>
</launch>
