<launch>
  <!-- The simulated static and wrist RGB-D cameras: a process of its own that mirrors the sim scene
       (joint_states, sim/objects) into a render-only pybullet client, so physics never waits for
       rendering. Publishes robot/{static,wrist}_camera/{image_raw,depth,camera_info} and their TF. -->
  <arg name="config" default="$(find teleimpedance)/config/sim_cameras.yaml"
       doc="YAML with the sim_cameras parameters (renderer, resolution, rate, camera mounts)"/>
  <arg name="scene_config" default=""
       doc="sim_robot YAML whose 'scene' section the mirror loads; empty = the package's config/sim_robot.yaml"/>
  <arg name="renderer" default="" doc="override: tiny (TinyRenderer) or egl (EGL plugin); empty = from config"/>
  <arg name="width" default="" doc="override: image width of both cameras [px]; empty = from config"/>
  <arg name="height" default="" doc="override: image height of both cameras [px]; empty = from config"/>
  <arg name="rate_hz" default="" doc="override: frame rate of both cameras [Hz of sim time]; empty = from config"/>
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
      <param name="scene_config" value="$(arg scene_config)"/>
      <param if="$(eval arg('renderer') != '')" name="renderer" value="$(arg renderer)"/>
      <param if="$(eval arg('width') != '')" name="width" type="int" value="$(arg width)"/>
      <param if="$(eval arg('height') != '')" name="height" type="int" value="$(arg height)"/>
      <param if="$(eval arg('rate_hz') != '')" name="rate_hz" type="double" value="$(arg rate_hz)"/>
    </node>
    <group if="$(arg split)">
      <node name="sim_cameras_static" pkg="teleimpedance" type="sim_cameras" output="screen" respawn="true" respawn_delay="1">
        <!-- The node runs on message stamps only: keep rospy's /clock subscription (under
           use_sim_time) away from it, which also spares sim_robot sending /clock to it. -->
      <remap from="/clock" to="sim_cameras_clock_unused"/>
      <rosparam command="load" file="$(arg config)" subst_value="true"/>
        <rosparam param="cameras">[static_camera]</rosparam>
        <param name="scene_config" value="$(arg scene_config)"/>
        <param if="$(eval arg('renderer') != '')" name="renderer" value="$(arg renderer)"/>
        <param if="$(eval arg('width') != '')" name="width" type="int" value="$(arg width)"/>
        <param if="$(eval arg('height') != '')" name="height" type="int" value="$(arg height)"/>
        <param if="$(eval arg('rate_hz') != '')" name="rate_hz" type="double" value="$(arg rate_hz)"/>
      </node>
      <node name="sim_cameras_wrist" pkg="teleimpedance" type="sim_cameras" output="screen" respawn="true" respawn_delay="1">
        <!-- The node runs on message stamps only: keep rospy's /clock subscription (under
           use_sim_time) away from it, which also spares sim_robot sending /clock to it. -->
      <remap from="/clock" to="sim_cameras_clock_unused"/>
      <rosparam command="load" file="$(arg config)" subst_value="true"/>
        <rosparam param="cameras">[wrist_camera]</rosparam>
        <param name="scene_config" value="$(arg scene_config)"/>
        <param if="$(eval arg('renderer') != '')" name="renderer" value="$(arg renderer)"/>
        <param if="$(eval arg('width') != '')" name="width" type="int" value="$(arg width)"/>
        <param if="$(eval arg('height') != '')" name="height" type="int" value="$(arg height)"/>
        <param if="$(eval arg('rate_hz') != '')" name="rate_hz" type="double" value="$(arg rate_hz)"/>
      </node>
    </group>
  </group>
</launch>
