cmake_minimum_required(VERSION 3.0.2)
project(teleimpedance)

find_package(catkin REQUIRED)
catkin_python_setup()
catkin_package(CATKIN_DEPENDS teleimpedance_msgs)

# Every file in nodes/ is an executable shim that imports the package and calls main().
file(GLOB node_scripts RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/nodes/*)
catkin_install_python(PROGRAMS ${node_scripts}
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})

install(DIRECTORY config launch rviz
  DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION}
  OPTIONAL)
