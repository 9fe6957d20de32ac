<launch>
  <!-- The tele-impedance system with real hardware: a webcam tracks the cube, the M5Stack Core2
       (WiFi or USB) commands stiffness, a real Panda follows through franka_ros'
       cartesian_impedance_example_controller (started separately, or with start_franka:=true).
       Run: ./catkin_ws.sh launch real device:=/dev/video0 robot_ip:=172.16.0.2 ...
       Operator side / robot side on two machines: operator_address:=..., robot_address:=... -->
  <arg name="camera" default="webcam" doc="webcam (a USB camera via cv2) or topic (an existing ROS camera driver, see image_topic)"/>
  <arg name="device" default="0" doc="camera:=webcam: video device index or path"/>
  <arg name="calibration_file" default="$(dirname)/../camera.yaml" doc="camera:=webcam: ROS camera calibration YAML, written by camera_calibration's COMMIT (until it exists: a nominal pinhole, with a warning)"/>
  <arg name="image_topic" default="camera/image_raw" doc="camera:=topic: the driver's image topic"/>
  <arg name="camera_info_topic" default="camera/camera_info" doc="camera:=topic: the driver's camera_info topic"/>
  <arg name="interface" default="device" doc="device (the real Core2) or virtual (the emulator, for a dry run)"/>
  <arg name="transport" default="tcp" doc="M5 link: tcp (WiFi) or serial (USB)"/>
  <arg name="m5_port" default="11411" doc="TCP port of the m5_bridge"/>
  <arg name="allowed_addresses" default="[]" doc="YAML list of the Core2's addresses allowed to connect to the bridge, e.g. [192.168.1.42] ([]: any device on the network)"/>
  <arg name="serial_port" default="/dev/ttyUSB0" doc="transport:=serial: the Core2's serial device"/>
  <arg name="record" default="true" doc="record one bag per demonstration (teleop on ... off)"/>
  <arg name="output_dir" default="$(dirname)/../demos" doc="directory for the bags (default: demos/ of the workspace)"/>
  <arg name="gui" default="true" doc="start feedback_gui (the operator's screen on feedback/image)"/>
  <arg name="rviz" default="false" doc="start rviz with rviz/teleimpedance.rviz"/>
  <arg name="markers" default="$(arg rviz)" doc="publish the inspection markers (scene, poses, wrench, stiffness ellipsoid) on visualization/markers; default: with rviz"/>
  <arg name="static_image_topic" default="/static_camera/color/image_raw" doc="the static camera's image topic (e.g. a RealSense driver), shown on the screen as robot/static_camera/image_raw"/>
  <arg name="wrist_image_topic" default="/wrist_camera/color/image_raw" doc="the wrist camera's image topic, shown as robot/wrist_camera/image_raw"/>
  <arg name="teleop_overlay" default="$(find teleimpedance)/config/teleop_real.yaml" doc="YAML loaded over config/teleop.yaml, its keys win (default teleop_real.yaml: franka's stiffness ranges, slower motion, a tighter workspace, WiFi timeouts; FSR calibration stays in teleop.yaml); none: teleop.yaml alone. Teleop, the screen and franka_adapter all read the result"/>
  <arg name="start_franka" default="false" doc="also start franka_ros' cartesian_impedance_example_controller.launch (needs franka_ros installed)"/>
  <arg name="robot_ip" default="172.16.0.2" doc="start_franka:=true: the Panda's FCI address"/>
  <arg name="operator_address" default="localhost" doc="operator-side machine (camera, tracker, bridge, teleop); see machines.launch"/>
  <arg name="robot_address" default="localhost" doc="robot-side machine (franka_ros, franka_adapter)"/>
  <arg name="operator_user" default="$(optenv USER root)" doc="ssh user on the operator-side machine"/>
  <arg name="operator_workspace" default="$(optenv TELEIMPEDANCE_ROOT /opt/teleimpedance)" doc="this workspace's path on the operator-side machine"/>
  <arg name="robot_user" default="$(optenv USER root)" doc="ssh user on the robot-side machine"/>
  <arg name="robot_workspace" default="$(optenv TELEIMPEDANCE_ROOT /opt/teleimpedance)" doc="this workspace's path on the robot-side machine"/>
  <arg name="machine_timeout" default="20.0" doc="seconds to wait for a remote roslaunch to come up"/>

  <param name="/use_sim_time" value="false"/>

  <include file="$(dirname)/machines.launch">
    <arg name="operator_address" value="$(arg operator_address)"/>
    <arg name="robot_address" value="$(arg robot_address)"/>
    <arg name="operator_user" value="$(arg operator_user)"/>
    <arg name="operator_workspace" value="$(arg operator_workspace)"/>
    <arg name="robot_user" value="$(arg robot_user)"/>
    <arg name="robot_workspace" value="$(arg robot_workspace)"/>
    <arg name="timeout" value="$(arg machine_timeout)"/>
  </include>

  <include file="$(find teleimpedance)/launch/tracker.launch">
    <arg name="camera" value="$(arg camera)"/>
    <arg name="device" value="$(arg device)"/>
    <arg name="calibration_file" value="$(arg calibration_file)"/>
    <arg name="image_topic" value="$(arg image_topic)"/>
    <arg name="camera_info_topic" value="$(arg camera_info_topic)"/>
    <arg name="machine" value="operator"/>
  </include>

  <include file="$(find teleimpedance)/launch/m5_bridge.launch">
    <arg name="interface" value="$(arg interface)"/>
    <arg name="transport" value="$(arg transport)"/>
    <arg name="port" value="$(arg m5_port)"/>
    <arg name="allowed_addresses" value="$(arg allowed_addresses)"/>
    <arg name="serial_port" value="$(arg serial_port)"/>
    <arg name="machine" value="operator"/>
  </include>

  <include file="$(find teleimpedance)/launch/teleop.launch">
    <arg name="overlay" value="$(arg teleop_overlay)"/>
    <arg name="machine" value="operator"/>
  </include>

  <node pkg="teleimpedance" type="franka_adapter" name="franka_adapter" output="screen"
        required="true" machine="robot">
    <rosparam command="load" file="$(find teleimpedance)/config/franka_adapter.yaml" subst_value="true"/>
    <rosparam command="load" file="$(find teleimpedance)/config/teleop.yaml" ns="teleop"/>
    <rosparam if="$(eval teleop_overlay not in ('', 'none'))" command="load" file="$(arg teleop_overlay)" ns="teleop"/>
  </node>

  <include if="$(arg start_franka)"
           file="$(find franka_example_controllers)/launch/cartesian_impedance_example_controller.launch">
    <arg name="robot_ip" value="$(arg robot_ip)"/>
  </include>

  <include if="$(arg record)" file="$(find teleimpedance)/launch/recorder.launch">
    <arg name="output_dir" value="$(arg output_dir)"/>
  </include>

  <group if="$(arg gui)">
    <include file="$(find teleimpedance)/launch/feedback_gui.launch">
      <arg name="static_image_topic" value="$(arg static_image_topic)"/>
      <arg name="wrist_image_topic" value="$(arg wrist_image_topic)"/>
      <arg name="teleop_overlay" value="$(arg teleop_overlay)"/>
    </include>
  </group>

  <include if="$(arg markers)" file="$(find teleimpedance)/launch/rviz_markers.launch">
    <arg name="draw_table" value="false"/>
  </include>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz"
        args="-d $(find teleimpedance)/rviz/teleimpedance.rviz"/>
</launch>
