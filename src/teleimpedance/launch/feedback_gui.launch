<launch>
  <!-- The operator's screen (paper Fig. 2c) on feedback/image. -->
  <arg name="config" default="$(find teleimpedance)/config/feedback_gui.yaml" doc="YAML with the feedback_gui parameters"/>
  <arg name="teleop_config" default="$(find teleimpedance)/config/teleop.yaml" doc="teleop YAML whose fsr_*/k_min, k_max give the stiffness bars' ranges (the teleop's own file)"/>
  <arg name="teleop_overlay" default="none" doc="the teleop's overlay YAML, loaded over teleop_config as the teleop node loads it (none: no overlay)"/>
  <arg name="static_image_topic" default="robot/static_camera/image_raw" doc="image topic of the static camera view"/>
  <arg name="wrist_image_topic" default="robot/wrist_camera/image_raw" doc="image topic of the wrist camera view"/>
  <arg name="machine" default="local" doc="machine tag to run on (local: this host; operator, robot: see launch/machines.launch)"/>
  <!-- machine:=local (the default) runs here; a named machine is defined by the including file. -->
  <machine name="local" address="localhost" default="never"/>
  <node pkg="teleimpedance" type="feedback_gui" name="feedback_gui" output="screen" respawn="true" respawn_delay="1" machine="$(arg machine)">
    <rosparam command="load" file="$(arg config)" subst_value="true"/>
    <rosparam command="load" file="$(arg teleop_config)" ns="teleop"/>
    <rosparam if="$(eval teleop_overlay not in ('', 'none'))" command="load" file="$(arg teleop_overlay)" ns="teleop"/>
    <remap from="robot/static_camera/image_raw" to="$(arg static_image_topic)"/>
    <remap from="robot/wrist_camera/image_raw" to="$(arg wrist_image_topic)"/>
  </node>
</launch>
