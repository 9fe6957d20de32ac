# The camera's extrinsic calibration: pose of the camera optical frame (z forward, x right, y down)
# in human_world (REP 103: x forward, y left, z up), used by aruco_tracker and virtual_webcam.
# parent_frame: the world frame; child_frame: the camera optical frame (images' frame_id)
# T_WhC: translation [m], quaternion_xyzw [1]
# Default: 0.6 m from the origin (0.55 m along x, 0.25 m up), looking at the origin, so the virtual
# camera sees a hand held near the origin. Measure a real camera with calibrate_camera_extrinsics
# (see README), which rewrites this file.
parent_frame: human_world
child_frame: camera
T_WhC:
  translation: [0.55, 0.0, 0.25]
  quaternion_xyzw: [-0.594517229, -0.594517229, 0.382817533, 0.382817533]
