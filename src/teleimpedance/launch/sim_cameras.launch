<launch>
  <!-- The simulated static and wrist RGB-D cameras: a process of its own that mirrors the sim scene
       (joint_states, sim/objects) into a render-only pybullet client, so physics never waits for
       rendering. Publishes robot/{static,wrist}_camera/{image_raw,depth,camera_info} and their TF. -->
  <arg name="config" default="$(find teleimpedance)/config/sim_cameras.yaml"
       doc="YAML with the sim_cameras parameters (renderer, resolution, rate, camera mounts)"/>
  <arg name="scene_config" default="sim_robot"
       doc="sim_robot YAML whose 'scene' section the mirror loads; sim_robot: the running sim_robot's scene parameter (else the package's config/sim_robot.yaml)"/>
  <arg name="renderer" default="config" doc="override: raster (numba rasteriser), tiny (TinyRenderer) or egl (EGL plugin); config: from the config file"/>
  <arg name="width" default="config" doc="override: image width of both cameras [px]; config: from the config file"/>
  <arg name="height" default="config" doc="override: image height of both cameras [px]; config: from the config file"/>
  <arg name="rate_hz" default="config" doc="override: frame rate of both cameras [Hz of sim time]; config: from the config file"/>
  <arg name="enabled" default="true" doc="start the camera renderer at all"/>
  <arg name="split" default="true"
       doc="true: one renderer process per camera (uses two cores when free); false: one process, cameras in turn"/>

  <group if="$(arg enabled)">
    <node unless="$(arg split)" name="sim_cameras" pkg="teleimpedance" type="sim_cameras"
          output="screen" respawn="true" respawn_delay="1">
      <!-- The node runs on message stamps only: keep rospy's /clock subscription (under
           use_sim_time) away from it, which also spares sim_robot sending /clock to it. -->
      <remap from="/clock" to="sim_cameras_clock_unused"/>
      <rosparam command="load" file="$(arg config)" subst_value="true"/>
      <param name="scene_config" value="$(eval '' if arg('scene_config') in ('', 'sim_robot') else arg('scene_config'))"/>
      <param if="$(eval arg('renderer') not in ('', 'config'))" name="renderer" value="$(arg renderer)"/>
      <param if="$(eval arg('width') not in ('', 'config'))" name="width" type="int" value="$(arg width)"/>
      <param if="$(eval arg('height') not in ('', 'config'))" name="height" type="int" value="$(arg height)"/>
      <param if="$(eval arg('rate_hz') not in ('', 'config'))" name="rate_hz" type="double" value="$(arg rate_hz)"/>
    </node>
    <group if="$(arg split)">
      <node name="sim_cameras_static" pkg="teleimpedance" type="sim_cameras" output="screen" respawn="true" respawn_delay="1">
        <!-- The node runs on message stamps only: keep rospy's /clock subscription (under
           use_sim_time) away from it, which also spares sim_robot sending /clock to it. -->
      <remap from="/clock" to="sim_cameras_clock_unused"/>
      <rosparam command="load" file="$(arg config)" subst_value="true"/>
        <rosparam param="cameras">[static_camera]</rosparam>
        <param name="scene_config" value="$(eval '' if arg('scene_config') in ('', 'sim_robot') else arg('scene_config'))"/>
        <param if="$(eval arg('renderer') not in ('', 'config'))" name="renderer" value="$(arg renderer)"/>
        <param if="$(eval arg('width') not in ('', 'config'))" name="width" type="int" value="$(arg width)"/>
        <param if="$(eval arg('height') not in ('', 'config'))" name="height" type="int" value="$(arg height)"/>
        <param if="$(eval arg('rate_hz') not in ('', 'config'))" name="rate_hz" type="double" value="$(arg rate_hz)"/>
      </node>
      <node name="sim_cameras_wrist" pkg="teleimpedance" type="sim_cameras" output="screen" respawn="true" respawn_delay="1">
        <!-- The node runs on message stamps only: keep rospy's /clock subscription (under
           use_sim_time) away from it, which also spares sim_robot sending /clock to it. -->
      <remap from="/clock" to="sim_cameras_clock_unused"/>
      <rosparam command="load" file="$(arg config)" subst_value="true"/>
        <rosparam param="cameras">[wrist_camera]</rosparam>
        <param name="scene_config" value="$(eval '' if arg('scene_config') in ('', 'sim_robot') else arg('scene_config'))"/>
        <param if="$(eval arg('renderer') not in ('', 'config'))" name="renderer" value="$(arg renderer)"/>
        <param if="$(eval arg('width') not in ('', 'config'))" name="width" type="int" value="$(arg width)"/>
        <param if="$(eval arg('height') not in ('', 'config'))" name="height" type="int" value="$(arg height)"/>
        <param if="$(eval arg('rate_hz') not in ('', 'config'))" name="rate_hz" type="double" value="$(arg rate_hz)"/>
      </node>
    </group>
  </group>
</launch>
