# Overlay of teleop.yaml for the real Panda (launch/real.launch): the stiffness ranges of franka's
# cartesian_impedance_example_controller (0..400 N/m, 0..30 Nm/rad), slower motion, a real webcam
# and the M5 over WiFi (longer timeouts than the emulator needs).
fsr_translational:
  rest: 200.0                  # [counts] calibrate on the device: reading untouched
  full: 3800.0                 # [counts] reading at a full press
  deadband: 0.03               # [1]
  gamma: 1.0                   # [1]
  k_min: 100.0                 # [N/m]
  k_max: 400.0                 # [N/m]
fsr_rotational:
  rest: 200.0                  # [counts]
  full: 3800.0                 # [counts]
  deadband: 0.03               # [1]
  gamma: 1.0                   # [1]
  k_min: 5.0                   # [Nm/rad]
  k_max: 30.0                  # [Nm/rad]
stiffness_rate_translational: 1000.0  # [N/m/s]
stiffness_rate_rotational: 50.0       # [Nm/rad/s]
max_speed: 0.25                # [m/s]
max_angular_speed: 1.0         # [rad/s]
pose_timeout: 0.3              # [s]
state_timeout: 0.5             # [s] WiFi
workspace_min: [0.25, -0.45, 0.05]  # [m] measure your cell
workspace_max: [0.75, 0.45, 0.7]    # [m]
