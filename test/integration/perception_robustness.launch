<launch>
  <!-- The hostile-input suite against perception_node (bad_cloud_check.py): bad clouds of every kind, wrong-typed
       /test_scene_num, an output file of another scene; afterwards a good cloud still gives the right objects.
       Run by test_perception_robustness.py: rostest perception_robustness.launch model:=MODEL.npz output_dir:=DIR -->
  <arg name="model"/>
  <arg name="output_dir"/>
  <rosparam command="load" file="$(find pr2_perception)/config/pick_list_2.yaml"/>
  <rosparam command="load" file="$(find pr2_perception)/config/dropbox.yaml"/>
  <node pkg="pr2_perception" type="perception_node" name="perception_node" output="screen" required="true">
    <rosparam command="load" file="$(find pr2_perception)/config/perception.yaml"/>
    <param name="model_path" value="$(arg model)"/>
    <param name="output_dir" value="$(arg output_dir)"/>
    <param name="max_input_points" value="400000"/>
    <param name="warn_period_s" value="0.1"/>
    <param name="stable_frames" value="2"/>
  </node>
  <test test-name="perception_robustness" pkg="pr2_perception" type="bad_cloud_check.py" time-limit="300">
    <param name="output_dir" value="$(arg output_dir)"/>
  </test>
</launch>
