<launch>
  <!-- Two machines: the operator side (camera, tracker, M5 bridge, teleop, screen) and the robot
       side (the robot: franka_ros + franka_adapter). Included by real.launch; nodes choose one with
       machine="operator" or machine="robot". An address that is this host runs locally.
       Each remote machine needs this workspace built at <workspace>, and ssh access for <user>
       (docs/real_session.md). -->
  <arg name="operator_address" default="localhost" doc="host name or IP of the operator-side machine"/>
  <arg name="operator_user" default="$(optenv USER root)" doc="ssh user on the operator-side machine"/>
  <arg name="operator_workspace" default="$(optenv TELEIMPEDANCE_ROOT /opt/teleimpedance)" doc="this workspace's path on the operator-side machine"/>
  <arg name="robot_address" default="localhost" doc="host name or IP of the robot-side machine (the one with the FCI connection)"/>
  <arg name="robot_user" default="$(optenv USER root)" doc="ssh user on the robot-side machine"/>
  <arg name="robot_workspace" default="$(optenv TELEIMPEDANCE_ROOT /opt/teleimpedance)" doc="this workspace's path on the robot-side machine"/>
  <arg name="timeout" default="20.0" doc="seconds to wait for a remote roslaunch to come up"/>

  <arg name="master" default="$(optenv ROS_MASTER_URI http://localhost:11311)" doc="the master's URI as the launching host knows it (a loopback host in it is replaced by operator_address for the remote side)"/>

  <!-- launch/env_loader.sh gives the remote roslaunch the master on the operator host and its
       own address (ROS_IP or ROS_HOSTNAME), sources the workspace, and stops what it started
       when the SSH session ends. The launching host is the operator host. -->
  <machine name="operator" address="$(arg operator_address)" user="$(arg operator_user)"
           env-loader="$(arg operator_workspace)/launch/env_loader.sh --master $(arg master) --master-host $(arg operator_address) --address $(arg operator_address)"
           timeout="$(arg timeout)"/>
  <machine name="robot" address="$(arg robot_address)" user="$(arg robot_user)"
           env-loader="$(arg robot_workspace)/launch/env_loader.sh --master $(arg master) --master-host $(arg operator_address) --address $(arg robot_address)"
           timeout="$(arg timeout)"/>
</launch>
