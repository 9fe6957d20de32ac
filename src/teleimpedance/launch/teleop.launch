<launch>
  <!-- The teleop node: interface/pose + interface/state -> teleop/command, teleop/gripper, interface/haptic. -->
  <arg name="config" default="$(find teleimpedance)/config/teleop.yaml" doc="YAML with the teleop parameters"/>
  <arg name="overlay" default="" doc="optional second YAML overriding some keys (empty: none)"/>
  <arg name="machine" default="" doc="machine tag to run on (empty: local)"/>
  <node pkg="teleimpedance" type="teleop" name="teleop" output="screen" respawn="true" respawn_delay="1"
        machine="$(arg machine)">
    <rosparam command="load" file="$(arg config)" subst_value="true"/>
    <rosparam if="$(eval overlay != '')" command="load" file="$(arg overlay)" subst_value="true"/>
  </node>
</launch>
