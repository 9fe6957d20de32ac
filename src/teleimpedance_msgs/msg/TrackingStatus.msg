# Status of the ArUco cube tracker for one camera frame.
Header header               # stamp = the camera frame's stamp; frame_id = camera optical frame
uint8 markers_detected      # markers of the cube found in the image [1]
uint8 markers_used          # markers that passed the gates and entered the pose [1]
int32[] marker_ids          # ids of the used markers
float32[] weights           # their normalised weights alpha_i [1, sum 1]
float32 reprojection_error  # RMS reprojection error of the used corners [px]
bool valid                  # false: no pose this frame (lost, gated or ambiguous)
float32 processing_time     # wall time spent on this frame [ms]
string reason               # why not valid ("" when valid): no markers | no consistent pose | reprojection error | ambiguous | gated, then ": " and details
