cmake_minimum_required(VERSION 3.10)
project(pr2_perception)

find_package(catkin REQUIRED COMPONENTS
  dynamic_reconfigure
  geometry_msgs
  message_generation
  sensor_msgs
  std_msgs
)

# The ROS-free library lives in src/pr2_perception; generated messages are merged into the same package.
catkin_python_setup()

add_message_files(FILES DetectedObject.msg DetectedObjectsArray.msg)
add_service_files(FILES PickPlace.srv SpawnModel.srv CaptureSample.srv DeleteModel.srv)
generate_messages(DEPENDENCIES geometry_msgs sensor_msgs std_msgs)
# perception_node's live tuning (pr2_perception.cfg.PerceptionConfig); before catkin_package()
generate_dynamic_reconfigure_options(cfg/Perception.cfg)

catkin_package(CATKIN_DEPENDS dynamic_reconfigure geometry_msgs message_runtime sensor_msgs std_msgs)

catkin_install_python(PROGRAMS
  scripts/evaluate_scenes
  scripts/feature_capture.py
  scripts/perception_node
  scripts/pr2_sim
  scripts/render_scene
  scripts/run_challenge
  scripts/run_pipeline
  scripts/synthetic_camera
  scripts/train_svm.py
  scripts/tune_pipeline.py
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})

install(DIRECTORY launch config
  DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})

if(CATKIN_ENABLE_TESTING)
  find_package(rostest REQUIRED)
  file(GLOB PR2_PERCEPTION_ROSTESTS ${PROJECT_SOURCE_DIR}/test/integration/*.test)
  foreach(T ${PR2_PERCEPTION_ROSTESTS})
    add_rostest(${T})
  endforeach()
endif()
