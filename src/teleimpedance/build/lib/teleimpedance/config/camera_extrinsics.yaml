# The camera's extrinsic calibration: pose of the camera optical frame (z forward, x right, y down)
# in human_world (REP 103: x forward, y left, z up), used by aruco_tracker and virtual_webcam.
# parent_frame: the world frame; child_frame: the camera optical frame (images' frame_id)
# T_WhC: translation [m], quaternion_xyzw [1]
# Default (a virtual camera): at [0.5, 0.182, 0.433] m, in front of the origin, 20 deg to its left and
# 35 deg above, 0.65 m from the point 6 cm above the origin that it looks at (between the hand and
# the cube), so hand poses within about +-0.15 m of the origin are in view with two or three faces
# visible. Measure a real camera with calibrate_camera_extrinsics (see README), which rewrites this file.
parent_frame: human_world
child_frame: camera
T_WhC:
  translation: [0.5, 0.182, 0.433]
  quaternion_xyzw: [-0.508829689, -0.726704432, 0.378051702, 0.264707248]
