# The marker cube on the handle (teleimpedance.tracking.cube.CubeModel); written by
# make_cube_sheet (python -m teleimpedance.tracking.sheet), which also prints it.
#
# dictionary:    OpenCV predefined ArUco dictionary of the markers
# marker_length: side of each black marker square [m]
# cube_size:     side of the cube, i.e. the face including its white margin [m]
# faces:         one entry per marker face (five: the sixth face, -z, holds the handle)
#   id:     ArUco id printed on the face
#   T_AiI:  pose of the interface frame I (the grasp point on the handle) in the marker frame A_i
#           (the paper's T_AiI): translation [m], quaternion_xyzw [1]. Marker frame: origin at the
#           marker's centre, z out of the face, x right and y up in the printed marker image.
#           This cube: 45 mm markers on a 60 mm cube (7.5 mm white margin) whose centre is 90 mm above the grasp point;
#           ids 0..3 on the side faces +x, +y, -x, -y of the cube (upright), id 4 on top.
dictionary: DICT_4X4_50
marker_length: 0.045
cube_size: 0.06
faces:
- id: 0
  T_AiI:
    translation: [0.0, -0.09, -0.03]
    quaternion_xyzw: [-0.5, -0.5, -0.5, 0.5]
- id: 1
  T_AiI:
    translation: [0.0, -0.09, -0.03]
    quaternion_xyzw: [0.0, 0.707106781, 0.707106781, 0.0]
- id: 2
  T_AiI:
    translation: [0.0, -0.09, -0.03]
    quaternion_xyzw: [-0.5, 0.5, 0.5, 0.5]
- id: 3
  T_AiI:
    translation: [0.0, -0.09, -0.03]
    quaternion_xyzw: [-0.707106781, -0.0, -0.0, 0.707106781]
- id: 4
  T_AiI:
    translation: [0.0, 0.0, -0.12]
    quaternion_xyzw: [0.0, 0.0, 0.707106781, 0.707106781]
