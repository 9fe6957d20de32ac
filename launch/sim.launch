<launch>
  <!-- The whole tele-impedance system against the simulated Panda:
       camera -> aruco_tracker -> teleop -> sim_robot, M5 (or its emulator) -> m5_bridge -> teleop,
       the operator's screen, the demonstration recorder and, with operator:=scripted, the expert
       that plays the peg-in-hole demonstration with no human.
       Run: ./catkin_ws.sh launch sim [operator:=scripted] [rviz:=true] ... -->
  <arg name="operator" default="scripted" doc="scripted (the expert script drives the virtual camera and the virtual M5) or human (a person at the handle)"/>
  <arg name="camera" default="virtual" doc="virtual (render the cube at operator/hand_pose), webcam (a USB camera) or topic (an existing driver, see image_topic)"/>
  <arg name="interface" default="virtual" doc="virtual (virtual_m5 emulator) or device (a real M5Stack Core2 connects to the bridge)"/>
  <arg name="rviz" default="false" doc="start rviz with rviz/teleimpedance.rviz"/>
  <arg name="markers" default="$(arg rviz)" doc="publish the inspection markers (scene, poses, wrench, stiffness ellipsoid) on visualization/markers; default: with rviz"/>
  <arg name="record" default="true" doc="start demo_recorder (one bag per teleop-on ... teleop-off)"/>
  <arg name="gui" default="true" doc="start feedback_gui (the operator's screen on feedback/image)"/>
  <arg name="seed" default="-1" doc="seed of the peg/hole start poses and of the scripted operator's variations; -1 = nominal"/>
  <arg name="real_time" default="true" doc="pace the simulation to the wall clock"/>
  <arg name="cameras" default="true" doc="render the simulated static and wrist cameras"/>
  <arg name="camera_renderer" default="config" doc="the simulated cameras' renderer: raster (numba rasteriser), tiny (TinyRenderer) or egl (EGL plugin); config: from config/sim_cameras.yaml"/>
  <arg name="output_dir" default="$(dirname)/../demos" doc="directory for the demonstration bags (default: demos/ of the workspace)"/>
  <arg name="m5_port" default="11411" doc="TCP port of the m5_bridge (the virtual or real device connects to it)"/>
  <arg name="m5_bind" default="$(eval '127.0.0.1' if arg('interface') == 'virtual' else '0.0.0.0')" doc="listen address of the m5_bridge (default: 127.0.0.1, this machine only, for the virtual device; 0.0.0.0, all interfaces, for interface:=device)"/>
  <arg name="interactive" default="false" doc="operator:=human with interface:=virtual: virtual_m5 reads keys from this terminal (t teleop, g gripper, q/a w/s FSRs, +/- scaling; Ctrl-C stops the launch)"/>
  <arg name="device" default="0" doc="camera:=webcam: video device index or path"/>
  <arg name="calibration_file" default="$(dirname)/../camera.yaml" doc="camera:=webcam: ROS camera calibration YAML, written by camera_calibration's COMMIT (until it exists: a nominal pinhole, with a warning)"/>
  <arg name="image_topic" default="camera/image_raw" doc="camera:=topic: the driver's image topic"/>
  <arg name="camera_info_topic" default="camera/camera_info" doc="camera:=topic: the driver's camera_info topic"/>
  <arg name="teleop_overlay" default="none" doc="optional YAML overriding some teleop keys, also read by the screen and the scripted operator (none: no overlay)"/>
  <arg name="operator_overlay" default="none" doc="optional YAML overriding some scripted_operator keys (none: no overlay)"/>
  <arg name="exit_when_done" default="false" doc="operator:=scripted: stop the whole launch when the script has finished"/>
  <arg name="operator_address" default="localhost" doc="this host's address as robot_address reaches it (needed when robot_address is another host); see launch/machines.launch"/>
  <arg name="robot_address" default="localhost" doc="host to run the simulated robot on (sim_robot, robot_state_publisher) over SSH; localhost: here"/>
  <arg name="robot_user" default="$(optenv USER root)" doc="ssh user on robot_address"/>
  <arg name="robot_workspace" default="$(optenv TELEIMPEDANCE_ROOT /opt/teleimpedance)" doc="this workspace's path on robot_address"/>
  <arg name="machine_timeout" default="20.0" doc="seconds to wait for the remote roslaunch to come up"/>

  <include file="$(dirname)/machines.launch">
    <arg name="operator_address" value="$(arg operator_address)"/>
    <arg name="robot_address" value="$(arg robot_address)"/>
    <arg name="robot_user" value="$(arg robot_user)"/>
    <arg name="robot_workspace" value="$(arg robot_workspace)"/>
    <arg name="timeout" value="$(arg machine_timeout)"/>
  </include>

  <param name="/use_sim_time" value="true"/>

  <include file="$(find teleimpedance)/launch/sim_robot.launch">
    <arg name="real_time" value="$(arg real_time)"/>
    <arg name="seed" value="$(arg seed)"/>
    <arg name="cameras" value="$(arg cameras)"/>
    <arg name="camera_renderer" value="$(arg camera_renderer)"/>
    <arg name="use_sim_time" value="true"/>
    <arg name="teleop_overlay" value="$(arg teleop_overlay)"/>
    <arg name="machine" value="robot"/>
  </include>

  <include file="$(find teleimpedance)/launch/tracker.launch">
    <arg name="camera" value="$(arg camera)"/>
    <arg name="device" value="$(arg device)"/>
    <arg name="calibration_file" value="$(arg calibration_file)"/>
    <arg name="image_topic" value="$(arg image_topic)"/>
    <arg name="camera_info_topic" value="$(arg camera_info_topic)"/>
  </include>

  <include file="$(find teleimpedance)/launch/m5_bridge.launch">
    <arg name="interface" value="$(arg interface)"/>
    <arg name="port" value="$(arg m5_port)"/>
    <arg name="bind" value="$(arg m5_bind)"/>
    <arg name="interactive" value="$(arg interactive)"/>
  </include>

  <include file="$(find teleimpedance)/launch/teleop.launch">
    <arg name="overlay" value="$(arg teleop_overlay)"/>
  </include>

  <include if="$(arg record)" file="$(find teleimpedance)/launch/recorder.launch">
    <arg name="output_dir" value="$(arg output_dir)"/>
    <arg name="operator" value="$(eval 'scripted_operator' if arg('operator') == 'scripted' else optenv('USER', 'operator'))"/>
  </include>

  <include if="$(arg gui)" file="$(find teleimpedance)/launch/feedback_gui.launch">
    <arg name="teleop_overlay" value="$(arg teleop_overlay)"/>
  </include>

  <node if="$(eval operator == 'scripted')" pkg="teleimpedance" type="scripted_operator"
        name="scripted_operator" output="screen" required="$(arg exit_when_done)"
        respawn="$(eval not exit_when_done)" respawn_delay="1">
    <rosparam command="load" file="$(find teleimpedance)/config/scripted_operator.yaml" subst_value="true"/>
    <rosparam command="load" file="$(find teleimpedance)/config/teleop.yaml" ns="teleop"/>
    <rosparam if="$(eval teleop_overlay not in ('', 'none'))" command="load" file="$(arg teleop_overlay)" ns="teleop"/>
    <rosparam if="$(eval operator_overlay not in ('', 'none'))" command="load" file="$(arg operator_overlay)" subst_value="true"/>
    <param name="seed" value="$(arg seed)"/>
    <param name="exit_when_done" value="$(arg exit_when_done)"/>
  </node>

  <include if="$(arg markers)" file="$(find teleimpedance)/launch/rviz_markers.launch"/>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz"
        args="-d $(find teleimpedance)/rviz/teleimpedance.rviz"/>
</launch>
