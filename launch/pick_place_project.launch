<launch>
  <!-- The RoboND pick-and-place project in pybullet: scene:=1|2|3 loads config/worlds/test<scene>.yaml, the
       matching pick list into /object_list and the dropboxes into /dropbox. Your own scene: world:= (a name in
       config/worlds or a path), pick_list:= and dropbox:= (YAML files), scene:= its test_scene_num (output_<n>). -->
  <arg name="scene" default="1"/>
  <!-- layout:=<seed>: a seeded random layout instead (pr2_perception.sim.layouts); pr2_sim sets its pick list and
       its test_scene_num (100 + seed) -->
  <arg name="layout" default=""/>
  <arg name="world" default="$(eval 'layout_' + str(layout) if str(layout) else 'test' + str(scene))"/>
  <arg name="pick_list" default="$(find pr2_perception)/config/pick_list_$(arg scene).yaml"/>
  <arg name="dropbox" default="$(find pr2_perception)/config/dropbox.yaml"/>
  <!-- sim:=false: no simulator, perception on whatever publishes /pr2/world/points (a camera, a rosbag) -->
  <arg name="sim" default="true"/>
  <arg name="rviz" default="false"/>
  <!-- the pipeline's parameters (e.g. a YAML that tools/tune_pipeline wrote) -->
  <arg name="perception_config" default="$(find pr2_perception)/config/perception.yaml"/>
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
  <!-- with execute, the order picks are made in: tallest_first (items hemmed in by neighbours last, then the tallest
       first: packs the boxes) or pick_list -->
  <arg name="pick_order" default="tallest_first"/>
  <arg name="backend" default="auto"/>
  <arg name="min_confidence" default="0.6"/>
  <!-- BLAS/OpenMP threads perception_node may use (0: one per core; more only spin on a frame's small algebra) -->
  <arg name="compute_threads" default="1"/>
  <!-- evaluation: pr2_sim writes pick outcomes (simulator truth) and an overhead PNG after each pick here -->
  <arg name="report_dir" default=""/>
  <!-- wall time pick_place_routine may spend planning one request (s); the world keeps stepping meanwhile -->
  <arg name="planning_budget_s" default="6.0"/>

  <rosparam unless="$(eval bool(str(layout)))" command="load" file="$(arg pick_list)"/>
  <rosparam command="load" file="$(arg dropbox)"/>
  <param unless="$(eval bool(str(layout)))" name="test_scene_num" value="$(arg scene)"/>

  <node if="$(arg sim)" pkg="pr2_perception" type="pr2_sim" name="pr2_sim" output="screen" required="true">
    <param name="world" value="$(arg world)"/>
    <param name="models_dir" value="$(arg models_dir)"/>
    <param name="rate" value="$(arg rate)"/>
    <param name="noise" value="$(arg noise)"/>
    <param name="width" value="$(arg width)"/>
    <param name="height" value="$(arg height)"/>
    <param name="seed" value="$(arg seed)"/>
    <param name="report_dir" value="$(arg report_dir)"/>
    <param name="planning_budget_s" value="$(arg planning_budget_s)"/>
  </node>

  <node if="$(arg perception)" pkg="pr2_perception" type="perception_node" name="perception_node" output="screen"
        required="true">
    <rosparam command="load" file="$(arg perception_config)"/>
    <param name="model_path" value="$(arg model)"/>
    <param name="backend" value="$(arg backend)"/>
    <param name="output_dir" value="$(arg output_dir)"/>
    <param name="execute" value="$(arg execute)"/>
    <param name="pick_order" value="$(arg pick_order)"/>
    <param name="min_confidence" value="$(arg min_confidence)"/>
    <param name="compute_threads" value="$(arg compute_threads)"/>
  </node>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find pr2_perception)/config/pr2_perception.rviz"/>
</launch>
