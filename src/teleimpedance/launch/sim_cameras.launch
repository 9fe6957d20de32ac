<launch>
  <!-- The simulated static and wrist cameras: a separate process that mirrors the sim scene
       (joint_states, sim/objects) into its own pybullet client and renders RGB + depth. -->
  <arg name="config" default="$(find teleimpedance)/config/sim_cameras.yaml"
       doc="YAML with the sim_cameras parameters (resolution, rates, intrinsics, camera poses)"/>
  <arg name="enabled" default="true" doc="start the camera renderer at all"/>

  <node if="$(arg enabled)" name="sim_cameras" pkg="teleimpedance" type="sim_cameras"
        output="screen">
    <rosparam command="load" file="$(arg config)" subst_value="true"/>
  </node>
</launch>
