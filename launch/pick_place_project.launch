<launch>
  <!-- The RoboND pick-and-place project in pybullet: scene:=1|2|3 loads config/worlds/test<scene>.yaml, the
       matching pick list into /object_list and the dropboxes into /dropbox. -->
  <arg name="scene" default="1"/>
  <arg name="models_dir" default=""/>
  <arg name="rate" default="2.0"/>
  <arg name="noise" default="true"/>
  <arg name="width" default="640"/>
  <arg name="height" default="480"/>
  <arg name="seed" default="0"/>
  <!-- perception: off unless a trained model is given (rosrun pr2_perception train_svm.py) -->
  <arg name="model" default=""/>
  <arg name="perception" default="$(eval model != '')"/>
  <arg name="output_dir" default="."/>
  <arg name="execute" default="false"/>
  <arg name="backend" default="auto"/>
  <arg name="min_confidence" default="0.6"/>
  <!-- evaluation: pr2_sim writes pick outcomes (simulator truth) and an overhead PNG after each pick here -->
  <arg name="report_dir" default=""/>

  <rosparam command="load" file="$(find pr2_perception)/config/pick_list_$(arg scene).yaml"/>
  <rosparam command="load" file="$(find pr2_perception)/config/dropbox.yaml"/>
  <param name="test_scene_num" value="$(arg scene)"/>

  <node pkg="pr2_perception" type="pr2_sim" name="pr2_sim" output="screen" required="true">
    <param name="world" value="test$(arg scene)"/>
    <param name="models_dir" value="$(arg models_dir)"/>
    <param name="rate" value="$(arg rate)"/>
    <param name="noise" value="$(arg noise)"/>
    <param name="width" value="$(arg width)"/>
    <param name="height" value="$(arg height)"/>
    <param name="seed" value="$(arg seed)"/>
    <param name="report_dir" value="$(arg report_dir)"/>
  </node>

  <node if="$(arg perception)" pkg="pr2_perception" type="perception_node" name="perception_node" output="screen"
        required="true">
    <rosparam command="load" file="$(find pr2_perception)/config/perception.yaml"/>
    <param name="model_path" value="$(arg model)"/>
    <param name="backend" value="$(arg backend)"/>
    <param name="output_dir" value="$(arg output_dir)"/>
    <param name="execute" value="$(arg execute)"/>
    <param name="min_confidence" value="$(arg min_confidence)"/>
  </node>
</launch>
