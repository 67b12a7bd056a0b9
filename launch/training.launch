<launch>
  <!-- The training world: an empty scene in which feature_capture spawns one model at a time in front of the
       camera through /pr2_sim/spawn_model, /pr2_sim/capture_sample and /pr2_sim/delete_model. -->
  <arg name="models_dir" default=""/>
  <arg name="noise" default="true"/>
  <arg name="seed" default="0"/>
  <node pkg="pr2_perception" type="pr2_sim" name="pr2_sim" output="screen" required="true">
    <param name="world" value="training"/>
    <param name="models_dir" value="$(arg models_dir)"/>
    <param name="rate" value="1.0"/>
    <param name="noise" value="$(arg noise)"/>
    <param name="seed" value="$(arg seed)"/>
  </node>
</launch>
