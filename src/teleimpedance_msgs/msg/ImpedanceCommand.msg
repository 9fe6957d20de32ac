# The VICES action: a desired end-effector pose and a diagonal Cartesian impedance.
#
# Frames: header.frame_id is the robot base (panda_link0). The pose is that of the
# end-effector frame (panda_hand) expressed in the base frame; the six stiffness and
# damping entries are along/about the axes of the base frame, in the order
# x, y, z, rx, ry, rz (translations first, then rotations).
#
# Damping is the damping of a unit task-space inertia (1 kg, 1 kg m^2): the teleop sends
# d = 2 zeta sqrt(k). The controller scales it by the arm's task-space inertia L (double
# diagonalisation, D = L^1/2 diag(d/2) + diag(d/2) L^1/2 [N s/m, Nm s/rad]), so the damping
# ratio is d / (2 sqrt(k)) on every axis whatever the arm's pose.
Header header
geometry_msgs/Pose pose   # desired end-effector pose in header.frame_id [m, unit quaternion x y z w]
float64[6] stiffness      # x y z [N/m], rx ry rz [Nm/rad]
float64[6] damping        # x y z [N s/m], rx ry rz [Nm s/rad], of a unit inertia (above)
