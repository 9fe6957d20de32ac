# sim_cameras: simulated RealSense-D435-like RGB-D cameras rendered from a mirror of the sim scene.
renderer: raster          # "raster" (numba rasteriser, TinyRenderer's look, ~25x cheaper), "tiny" (pybullet TinyRenderer, CPU) or "egl" (pybullet EGL plugin; Mesa llvmpipe here)
simplified_robot: true    # render the Panda with its collision meshes (3.4k triangles) instead of ~100k-triangle visuals
publish_depth: true       # also render and publish robot/<camera>/depth (32FC1, metres)
width: 320                # default image width (px) of every camera
height: 240               # default image height (px) of every camera
rate_hz: 30.0             # default publishing rate (Hz) of every camera (cameras are rendered in turn)
cameras: [static_camera, wrist_camera]   # cameras to render, in turn; each has a section below
reuse_tolerance: 1.0e-5   # state unchanged by more than this (rad, m) since a camera's last frame -> republish that frame (0 = always render)
nice: 10                  # niceness (0..19) added to the renderer process: physics gets the CPU first, frame rate gives way
scene_param: sim_robot/scene  # parameter with the scene sim_robot loaded (used when it exists and scene_config is "")
scene_config: ""          # YAML file whose "scene" section describes the scene ("" = scene_param, else config/sim_robot.yaml of this package)

static_camera:            # fixed camera facing the robot and its workspace
  frame_id: static_camera # optical frame (z forward, x right, y down) in headers and TF
  parent_frame: panda_link0   # frame the camera is fixed to (static TF parent_frame -> frame_id)
  position: [1.5, 0.55, 0.85] # optical centre (m) in parent_frame (in front of the robot, to its left)
  look_at: [0.35, 0.0, 0.30]  # point (m) in parent_frame on the optical axis
  up: [0.0, 0.0, 1.0]         # direction in parent_frame that points up in the image
  vertical_fov_deg: 42.5      # full vertical field of view (deg), D435 colour; fx = fy (square pixels)
  near: 0.05                  # near clipping plane (m) = minimum depth
  far: 5.0                    # far clipping plane (m); nothing beyond -> NaN depth

wrist_camera:             # camera on the hand, looking along the fingers
  frame_id: wrist_camera
  parent_frame: panda_hand    # moves with the hand (static TF panda_hand -> wrist_camera)
  position: [0.065, 0.0, 0.03]  # optical centre (m) in panda_hand (on the hand's +x side)
  look_at: [0.0, 0.0, 0.18]     # point (m) in panda_hand the camera looks at (past the fingertips)
  up: [1.0, 0.0, 0.0]           # hand +x is up in the image (fingers appear in the lower half)
  vertical_fov_deg: 42.5
  near: 0.01
  far: 3.0
