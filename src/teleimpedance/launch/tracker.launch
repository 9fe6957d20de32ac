<launch>
  <!-- The cube tracker and its camera: camera/image_raw + camera/camera_info -> interface/pose,
       interface/tracking, interface/debug_image, TF human_world -> interface. -->
  <arg name="camera" default="virtual" doc="image source: virtual (virtual_webcam renders operator/hand_pose), webcam (a USB camera) or topic (an existing camera driver, see image_topic)"/>
  <arg name="fusion" default="rigid" doc="tracker fusion: rigid (one PnP over all corners, filtered) or paper (the paper's weighted per-marker fusion)"/>
  <arg name="filter" default="kalman" doc="rigid fusion's temporal filter: kalman, one_euro or none"/>
  <arg name="cube_file" default="$(find teleimpedance)/config/cube.yaml" doc="cube geometry YAML"/>
  <arg name="extrinsics_file" default="$(find teleimpedance)/config/camera_extrinsics.yaml" doc="camera pose in human_world (T_WhC) YAML"/>
  <arg name="device" default="0" doc="webcam: video device index or path"/>
  <arg name="calibration_file" default="$(optenv TELEIMPEDANCE_ROOT .)/camera.yaml" doc="webcam: ROS calibration YAML, written by camera_calibration's COMMIT (until it exists: a nominal pinhole, with a warning)"/>
  <arg name="image_topic" default="camera/image_raw" doc="topic: the driver's image topic"/>
  <arg name="camera_info_topic" default="camera/camera_info" doc="topic: the driver's camera_info topic"/>
  <arg name="tracker_overlay" default="none" doc="optional YAML overriding some aruco_tracker keys (none: no overlay)"/>
  <arg name="machine" default="local" doc="machine tag to run the camera and tracker on (local: this host; operator, robot: see launch/machines.launch)"/>
  <!-- machine:=local (the default) runs here; a named machine is defined by the including file. -->
  <machine name="local" address="localhost" default="never"/>

  <node if="$(eval camera == 'virtual')" pkg="teleimpedance" type="virtual_webcam" name="virtual_webcam"
        output="screen" respawn="true" respawn_delay="1" machine="$(arg machine)">
    <rosparam command="load" file="$(find teleimpedance)/config/virtual_webcam.yaml" subst_value="true"/>
    <param name="cube_file" value="$(arg cube_file)"/>
    <param name="extrinsics_file" value="$(arg extrinsics_file)"/>
  </node>

  <node if="$(eval camera == 'webcam')" pkg="teleimpedance" type="webcam" name="webcam"
        output="screen" respawn="true" respawn_delay="1" machine="$(arg machine)">
    <rosparam command="load" file="$(find teleimpedance)/config/webcam.yaml" subst_value="true"/>
    <param name="device" value="$(arg device)" type="str"/>
    <param name="calibration_file" value="$(arg calibration_file)"/>
  </node>

  <node pkg="teleimpedance" type="aruco_tracker" name="aruco_tracker" output="screen"
        respawn="true" respawn_delay="1" machine="$(arg machine)">
    <rosparam command="load" file="$(find teleimpedance)/config/aruco_tracker.yaml" subst_value="true"/>
    <rosparam if="$(eval tracker_overlay not in ('', 'none'))" command="load" file="$(arg tracker_overlay)" subst_value="true"/>
    <param name="fusion" value="$(arg fusion)"/>
    <param name="filter" value="$(arg filter)"/>
    <param name="cube_file" value="$(arg cube_file)"/>
    <param name="extrinsics_file" value="$(arg extrinsics_file)"/>
    <remap if="$(eval camera == 'topic')" from="camera/image_raw" to="$(arg image_topic)"/>
    <remap if="$(eval camera == 'topic')" from="camera/camera_info" to="$(arg camera_info_topic)"/>
  </node>
</launch>
