<launch>
  <!-- The inspection markers for rviz (scene, desired vs measured pose, wrench, stiffness
       ellipsoid) on visualization/markers, from sim/objects, teleop/command, robot/ee_pose,
       robot/wrench and sim/task. -->
  <arg name="config" default="$(find teleimpedance)/config/rviz_markers.yaml" doc="YAML with the rviz_markers parameters"/>
  <arg name="draw_table" default="true" doc="draw the sim scene's table (false for a real cell)"/>
  <arg name="machine" default="local" doc="machine tag to run on (local: this host; operator, robot: see launch/machines.launch)"/>
  <!-- machine:=local (the default) runs here; a named machine is defined by the including file. -->
  <machine name="local" address="localhost" default="never"/>
  <node pkg="teleimpedance" type="rviz_markers" name="rviz_markers" output="screen"
        respawn="true" respawn_delay="2" machine="$(arg machine)">
    <rosparam command="load" file="$(arg config)" subst_value="true"/>
    <param name="draw_table" value="$(arg draw_table)"/>
  </node>
</launch>
