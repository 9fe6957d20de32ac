<launch>
  <!-- The operator's screen (paper Fig. 2c) on feedback/image. -->
  <arg name="config" default="$(find teleimpedance)/config/feedback_gui.yaml" doc="YAML with the feedback_gui parameters"/>
  <arg name="teleop_config" default="$(find teleimpedance)/config/teleop.yaml" doc="teleop YAML: the stiffness bars' ranges"/>
  <node pkg="teleimpedance" type="feedback_gui" name="feedback_gui" output="screen">
    <rosparam command="load" file="$(arg config)" subst_value="true"/>
    <rosparam command="load" file="$(arg teleop_config)" ns="teleop"/>
  </node>
</launch>
