# Overlay of teleop.yaml for the real Panda (launch/real.launch's teleop_overlay, its default):
# only the keys that differ for the robot. The FSR calibration (rest, full, deadband, gamma) stays
# in teleop.yaml, so calibrating there is not overridden here. Teleop, feedback_gui and
# franka_adapter all read teleop.yaml + this file; teleop_overlay:=none uses teleop.yaml alone.
fsr_translational:
  k_min: 100.0                 # [N/m] franka's cartesian_impedance_example_controller: 0..400
  k_max: 400.0                 # [N/m]
fsr_rotational:
  k_min: 5.0                   # [Nm/rad] the controller: 0..30
  k_max: 30.0                  # [Nm/rad]
stiffness_rate_translational: 1000.0  # [N/m/s]
stiffness_rate_rotational: 50.0       # [Nm/rad/s]
max_speed: 0.25                # [m/s]
max_angular_speed: 1.0         # [rad/s]
pose_timeout: 0.3              # [s]
state_timeout: 0.5             # [s] WiFi
workspace_min: [0.25, -0.45, 0.05]  # [m] measure your cell
workspace_max: [0.75, 0.45, 0.7]    # [m]
