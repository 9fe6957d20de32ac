<launch>
  <!-- The teleop node: interface/pose + interface/state -> teleop/command, teleop/gripper, interface/haptic. -->
  <arg name="config" default="$(find teleimpedance)/config/teleop.yaml" doc="YAML with the teleop parameters"/>
  <arg name="overlay" default="none" doc="optional second YAML overriding some keys (none: no overlay)"/>
  <arg name="machine" default="local" doc="machine tag to run on (local: this host; operator, robot: see launch/machines.launch)"/>
  <!-- machine:=local (the default) runs here; a named machine is defined by the including file. -->
  <machine name="local" address="localhost" default="never"/>
  <node pkg="teleimpedance" type="teleop" name="teleop" output="screen" respawn="true" respawn_delay="1"
        machine="$(arg machine)">
    <rosparam command="load" file="$(arg config)" subst_value="true"/>
    <rosparam if="$(eval overlay not in ('', 'none'))" command="load" file="$(arg overlay)" subst_value="true"/>
  </node>
</launch>
