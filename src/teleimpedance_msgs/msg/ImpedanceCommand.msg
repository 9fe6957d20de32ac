# The VICES action: a desired end-effector pose and a diagonal Cartesian impedance.
#
# Frames: header.frame_id is the robot base (panda_link0). The pose is that of the
# end-effector frame (panda_hand) expressed in the base frame; the six stiffness and
# damping entries are along/about the axes of the base frame, in the order
# x, y, z, rx, ry, rz (translations first, then rotations).
Header header
geometry_msgs/Pose pose   # desired end-effector pose in header.frame_id [m, unit quaternion x y z w]
float64[6] stiffness      # x y z [N/m], rx ry rz [Nm/rad]
float64[6] damping        # x y z [N s/m], rx ry rz [Nm s/rad]
