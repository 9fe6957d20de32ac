<launch>
  <!-- The simulated Panda (pybullet, 1 kHz, headless) with the peg-in-hole scene, its
       robot_state_publisher (TF from joint_states) and, optionally, the simulated cameras. -->
  <arg name="real_time" default="true"
       doc="true: pace the simulation to the wall clock (a human in the loop); false: as fast as possible"/>
  <arg name="seed" default="-1" doc="start-pose randomisation seed; -1 = the nominal poses of the config"/>
  <arg name="cameras" default="true" doc="also start the simulated static and wrist cameras"/>
  <arg name="camera_renderer" default="config" doc="the cameras' renderer: raster (numba rasteriser), tiny (TinyRenderer) or egl (EGL plugin); config: from config/sim_cameras.yaml"/>
  <arg name="config" default="$(find teleimpedance)/config/sim_robot.yaml"
       doc="YAML with the sim_robot parameters (scene, controller, gripper, safety)"/>
  <arg name="use_sim_time" default="true" doc="set /use_sim_time (sim_robot publishes /clock)"/>
  <arg name="teleop_config" default="$(find teleimpedance)/config/teleop.yaml" doc="the teleop's YAML: sim_robot warns when its stiffness ranges go above controller/max_stiffness"/>
  <arg name="teleop_overlay" default="none" doc="the teleop's overlay YAML (none: no overlay)"/>
  <arg name="machine" default="local" doc="machine tag to run sim_robot and robot_state_publisher on (local: this host; robot: see launch/machines.launch)"/>
  <!-- machine:=local (the default) runs here; a named machine is defined by the including file. -->
  <machine name="local" address="localhost" default="never"/>

  <param name="/use_sim_time" value="$(arg use_sim_time)"/>
  <!-- Also set by the node at start-up; here so robot_state_publisher finds it at once. -->
  <param name="robot_description" command="python3 -m teleimpedance.sim.urdf"/>

  <node name="sim_robot" pkg="teleimpedance" type="sim_robot" output="screen" required="true"
        machine="$(arg machine)">
    <rosparam command="load" file="$(arg config)" subst_value="true"/>
    <param name="real_time" value="$(arg real_time)"/>
    <param name="seed" value="$(arg seed)"/>
    <rosparam command="load" file="$(arg teleop_config)" ns="teleop"/>
    <rosparam if="$(eval teleop_overlay not in ('', 'none'))" command="load" file="$(arg teleop_overlay)" ns="teleop"/>
  </node>

  <node name="robot_state_publisher" pkg="robot_state_publisher" type="robot_state_publisher"
        respawn="true" respawn_delay="1" machine="$(arg machine)">
    <param name="publish_frequency" value="50.0"/>
  </node>

  <include if="$(arg cameras)" file="$(find teleimpedance)/launch/sim_cameras.launch">
    <arg name="renderer" value="$(arg camera_renderer)"/>
  </include>
</launch>
