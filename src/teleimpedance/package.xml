<?xml version="1.0"?>
<package format="3">
  <name>teleimpedance</name>
  <version>0.1.0</version>
  <description>Open tele-impedance framework: an ArUco-cube handle tracked by one RGB camera commands
    the end-effector pose, two FSRs on an M5Stack Core2 command the Cartesian stiffness, a Franka
    Panda (pybullet or real) follows under Cartesian impedance control, and every demonstration is
    logged to a bag and exported as a VICES-action dataset.</description>
  <maintainer email="maintainers@teleimpedance.invalid">teleimpedance maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>
  <build_depend>python3-setuptools</build_depend>

  <depend>teleimpedance_msgs</depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>rosbag</exec_depend>
  <exec_depend>roslaunch</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>robot_state_publisher</exec_depend>
  <exec_depend>rviz</exec_depend>
  <exec_depend>camera_calibration</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-serial</exec_depend>
</package>
