cmake_minimum_required(VERSION 3.7)
project(pclros_bench)
find_package(catkin REQUIRED)
catkin_package()

# Debian ships the pcl_ros nodelet libraries only versioned (libpcl_ros_filters.so.0d; the unversioned .so is in
# the heavy libpcl-ros-dev). pluginlib looks for <CMAKE_PREFIX_PATH entry>/lib/libpcl_ros_filters.so (the XML says
# path="lib/libpcl_ros_filters"), so link the unversioned names into this workspace's devel/lib. Whatever the
# package suffix (0d on Debian 12, 0t64 on Debian 13), take the versioned file that exists.
set(_libdir /usr/lib/${CMAKE_LIBRARY_ARCHITECTURE})
file(MAKE_DIRECTORY ${CATKIN_DEVEL_PREFIX}/lib)
foreach(_lib pcl_ros_filters pcl_ros_segmentation)
  file(GLOB _found ${_libdir}/lib${_lib}.so.*)
  if(_found)
    list(SORT _found)
    list(GET _found 0 _target)
    execute_process(COMMAND ${CMAKE_COMMAND} -E create_symlink ${_target} ${CATKIN_DEVEL_PREFIX}/lib/lib${_lib}.so)
    message(STATUS "pclros_bench: lib${_lib}.so -> ${_target}")
  else()
    message(WARNING "pclros_bench: no ${_libdir}/lib${_lib}.so.* (apt-get install the pcl_ros library packages)")
  endif()
endforeach()
