<?xml version="1.0"?>
<package format="3">
  <name>teleimpedance_msgs</name>
  <version>0.1.0</version>
  <description>Messages of the open tele-impedance framework: impedance commands (VICES action),
    the hand-held interface's state, tracking and task status, gripper commands.</description>
  <maintainer email="maintainers@teleimpedance.invalid">teleimpedance maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>
  <build_depend>message_generation</build_depend>
  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <exec_depend>message_runtime</exec_depend>
</package>
