# virtual_webcam: renders the marker cube at operator/hand_pose (teleimpedance.tracking.render).
# Loaded inside the node with subst_value="true"; tests check these values against the code's defaults.
rate: 30.0                      # frame rate [Hz]
width: 640                      # image width [px]
height: 480                     # image height [px]
fx: 600.0                       # focal length x [px] (principal point at the image centre)
fy: 600.0                       # focal length y [px]
calibration_file: ""            # optional ROS calibration YAML to take K and the size from ("" = the values above)
cube_file: $(find teleimpedance)/config/cube.yaml                      # cube geometry
extrinsics_file: $(find teleimpedance)/config/camera_extrinsics.yaml   # camera pose T_WhC (same file as the tracker's)
blur_sigma: 0.6                 # Gaussian blur [px]; 0 = off
noise_sigma: 2.0                # Gaussian pixel noise [grey levels]; 0 = off
gain: 1.0                       # lighting gain [1]
background: 110                 # grey level of the empty scene [0..255]
shading: true                   # per-face Lambert shading
seed: 0                         # noise seed
hand_pose_timeout: 1.0          # hand poses older than this are not drawn [s]; <= 0 = never stale
encoding: mono8                 # mono8 | bgr8: the scene is grey, so both carry the same image (mono8: a third of the bytes)
