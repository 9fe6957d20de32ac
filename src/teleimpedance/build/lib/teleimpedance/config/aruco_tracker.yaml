# aruco_tracker: the ArUco cube -> interface/pose (teleimpedance.tracking.tracker).
# Loaded inside the node with subst_value="true"; tests check these values against the code's defaults.
cube_file: $(find teleimpedance)/config/cube.yaml                      # cube geometry (ids, sizes, T_AiI)
extrinsics_file: $(find teleimpedance)/config/camera_extrinsics.yaml   # T_WhC, camera pose in human_world
world_frame: human_world        # frame of interface/pose and parent of the TF
interface_frame: interface      # child frame of the TF (the handle's grasp point)
publish_tf: true                # broadcast world_frame -> interface_frame with every pose
publish_camera_tf: true         # static world_frame -> camera optical frame from extrinsics_file

# Fusion
fusion: rigid                   # rigid (one PnP over all corners, default) | paper (the paper's weighted per-marker fusion)
alpha_threshold: 0.6427876096865394   # paper: keep markers with alpha_i = cos(theta_i) above this [1] (cos 50 deg)
edge_refinement: true           # rigid: refine corners by fitting lines to the marker edges (removes the detector's sub-pixel bias)
max_reprojection_error: 4.0     # rigid: reject a pose whose RMS reprojection error is above [px]
reject_ambiguous: false         # rigid: no pose for a single-face ambiguity that neither visibility nor history resolves

# Gating against the last accepted pose (rigid)
gate_translation: 0.05          # largest jump [m] ...
gate_speed: 3.0                 # ... plus this speed [m/s] times the time since the last pose
gate_rotation_deg: 30.0         # largest rotation jump [deg] ...
gate_angular_speed_deg: 720.0   # ... plus this angular speed [deg/s] times the time since the last pose
gate_timeout: 0.5               # after this long with no accepted pose the gate opens [s]
gate_reacquire_frames: 5        # this many consecutive gated frames agreeing with each other are accepted [1]
prior_memory: 2.0               # the last pose helps resolve ambiguities for this long [s]

# Temporal filter (rigid)
filter: kalman                  # kalman (constant velocity) | one_euro | none
filter_reset_gap: 0.3           # a gap between poses longer than this restarts the filter [s]
kalman:
  accel_noise: 8.0              # hand acceleration noise density, position [m/s^2/sqrt(Hz)]
  angular_accel_noise: 40.0     # the same for rotation [rad/s^2/sqrt(Hz)]
  position_noise: 0.001         # measurement std of the position [m]
  rotation_noise: 0.005         # measurement std of the orientation [rad]
one_euro:
  min_cutoff: 1.5               # cutoff at rest [Hz]
  beta: 40.0                    # cutoff increase per speed [Hz per m/s]
  d_cutoff: 10.0                # cutoff of the speed estimate [Hz]

# Detector (cv2.aruco.ArucoDetector)
corner_refinement: subpix       # none | subpix | contour | apriltag
subpix_window: 4                # half window of the sub-pixel corner refinement [px]
aruco3: false                   # ArUco3 fast mode (detection on a downscaled image)
min_marker_length_ratio: 0.04   # ArUco3: smallest marker side as a fraction of the image side [1]

# Rigid solver
max_candidates: 3               # distinct initial poses refined by Levenberg-Marquardt [1]
refine_ratio: 3.0               # only initial poses with RMS <= ratio * best + refine_px are refined [1] ...
refine_px: 2.0                  # ... [px]
ambiguity_ratio: 1.5            # candidates with RMS <= ratio * best + ambiguity_px are a tie [1] ...
ambiguity_px: 0.3               # ... [px]; ties are broken by visibility, then by the last pose
visibility_alpha: 0.45          # a face facing the camera more than this (cos of the view angle) should be detected [1]
marker_outlier_px: 3.0          # a marker missing the joint pose by more (RMS) is dropped [px]
min_alpha: 0.3                  # a marker seen more edge-on than this (cos of the view angle, joint pose) is dropped when better ones are seen [1]
max_marker_error: 1.5           # a marker whose own IPPE fit leaves more RMS error is no image of a square (corner merged with the background): dropped [px]
track_px: 1.0                   # while tracking, the last pose refined over all corners is kept if every marker fits within this RMS, else the full search runs [px]; 0 = always full
