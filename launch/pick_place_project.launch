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
  </node>
</launch>
