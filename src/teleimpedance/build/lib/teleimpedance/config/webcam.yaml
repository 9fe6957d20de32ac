# webcam: a USB camera through cv2.VideoCapture.
# Loaded inside the node with subst_value="true"; tests check these values against the code's defaults.
device: "0"                     # video device: index ("0") or path ("/dev/video0")
width: 640                      # requested width [px]
height: 480                     # requested height [px]
fps: 30.0                       # requested frame rate [Hz]
fourcc: ""                      # requested pixel format, e.g. MJPG ("" = driver default)
frame_id: camera                # optical frame of the images (must match camera_extrinsics.yaml's child_frame)
calibration_file: ""            # ROS calibration YAML (camera_calibration's ost.yaml); "" = nominal pinhole + warning
nominal_fx: 600.0               # focal length of the nominal pinhole [px]
