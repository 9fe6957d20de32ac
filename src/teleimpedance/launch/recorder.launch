<launch>
  <!-- demo_recorder: one bag per demonstration, started/stopped by interface/state.teleop_enabled. -->
  <arg name="config" default="$(find teleimpedance)/config/demo_recorder.yaml" doc="YAML with the demo_recorder parameters"/>
  <arg name="output_dir" default="$(optenv TELEIMPEDANCE_ROOT .)/demos" doc="directory for the demonstration bags (a relative path is the node's cwd, ROS_HOME)"/>
  <arg name="operator" default="$(optenv USER operator)" doc="operator name written into each bag's metadata"/>
  <arg name="task" default="peg_in_hole" doc="task name written into each bag's metadata"/>
  <arg name="compression" default="none" doc="bag chunk compression: none, lz4 or bz2"/>
  <node pkg="teleimpedance" type="demo_recorder" name="demo_recorder" output="screen" respawn="true" respawn_delay="1">
    <rosparam command="load" file="$(arg config)" subst_value="true"/>
    <param name="output_dir" value="$(arg output_dir)"/>
    <param name="operator" value="$(arg operator)"/>
    <param name="task" value="$(arg task)"/>
    <param name="compression" value="$(arg compression)"/>
  </node>
</launch>
