<launch>
  <!-- The whole flow for one scene: pr2_sim + perception_node (pick_place_project.launch), then scene_check judges
       output_<scene>.yaml against the simulator's ground truth. Run by test_scenes.py with a trained model:
       rostest scene_flow.launch scene:=N model:=MODEL.npz output_dir:=DIR [layout:=SEED] [execute:=true] -->
  <arg name="scene" default="1"/>
  <arg name="layout" default=""/>
  <arg name="model"/>
  <arg name="output_dir"/>
  <arg name="execute" default="false"/>
  <include file="$(find pr2_perception)/launch/pick_place_project.launch">
    <arg name="scene" value="$(arg scene)"/>
    <arg name="layout" value="$(arg layout)"/>
    <arg name="model" value="$(arg model)"/>
    <arg name="output_dir" value="$(arg output_dir)"/>
    <arg name="rate" value="4.0"/>
    <!-- tests do not time the planner: a loaded machine plans slower than the 6 s a user gets -->
    <arg name="planning_budget_s" value="120.0"/>
    <arg name="execute" value="$(arg execute)"/>
    <arg name="report_dir" value="$(arg output_dir)" if="$(arg execute)"/>
  </include>
  <test test-name="scene_$(arg scene)$(arg layout)" pkg="pr2_perception" type="scene_check.py" time-limit="720">
    <!-- a layout's test_scene_num is 100 + its seed (pr2_perception.sim.layouts) -->
    <param name="scene" value="$(eval 100 + int(layout) if str(layout) else int(scene))"/>
    <param name="world" value="$(eval 'layout_' + str(layout) if str(layout) else 'test' + str(scene))"/>
    <param name="output_dir" value="$(arg output_dir)"/>
    <param name="execute" value="$(arg execute)"/>
  </test>
</launch>
