<launch>
  <!-- Bad clouds never kill perception_node: empty, all-NaN, no z field, truncated data, wrong frame, too many
       points; afterwards a good cloud is still processed. Run by test_perception_robustness.py:
       rostest perception_robustness.launch model:=MODEL.npz output_dir:=DIR -->
  <arg name="model"/>
  <arg name="output_dir"/>
  <node pkg="pr2_perception" type="perception_node" name="perception_node" output="screen" required="true">
    <rosparam command="load" file="$(find pr2_perception)/config/perception.yaml"/>
    <param name="model_path" value="$(arg model)"/>
    <param name="output_dir" value="$(arg output_dir)"/>
    <param name="max_input_points" value="400000"/>
    <param name="warn_period_s" value="0.1"/>
  </node>
  <test test-name="perception_robustness" pkg="pr2_perception" type="bad_cloud_check.py" time-limit="180"/>
</launch>
