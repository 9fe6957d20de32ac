# teleop node: interface pose + state -> ImpedanceCommand (teleimpedance.teleop.TeleopConfig).
base_frame: panda_link0        # frame_id of teleop/command (the robot base)
watchdog_rate: 50.0            # [Hz] command rate when no input arrives (holds are still published)
haptic_rate: 50.0              # [Hz] maximum rate of interface/haptic
status_rate: 2.0               # [Hz] teleop/status (also published on every hold/resume)

# FSR calibration: raw 12-bit ADC counts at rest and at a full press; stiffness range it drives.
fsr_translational:
  rest: 200.0                  # [counts] untouched
  full: 3800.0                 # [counts] full press
  deadband: 0.03               # [1] fraction of rest..full ignored near rest
  gamma: 1.0                   # [1] curve exponent (u ** gamma), 1 = linear
  k_min: 150.0                 # [N/m] x/y/z stiffness at rest
  k_max: 1200.0                # [N/m] x/y/z stiffness at full press
fsr_rotational:
  rest: 200.0                  # [counts]
  full: 3800.0                 # [counts]
  deadband: 0.03               # [1]
  gamma: 1.0                   # [1]
  k_min: 10.0                  # [Nm/rad] rx/ry/rz stiffness at rest
  k_max: 60.0                  # [Nm/rad] rx/ry/rz stiffness at full press
stiffness_rate_translational: 3000.0  # [N/m/s] rate limit of each translational stiffness
stiffness_rate_rotational: 100.0      # [Nm/rad/s] rate limit of each rotational stiffness
damping_ratio: 0.707           # [1] the command's damping d = 2 * ratio * sqrt(k): of a unit task-space inertia

scaling_min: 0.2               # [1] motion-scaling factor at slider 0
scaling_max: 2.0               # [1] motion-scaling factor at slider 1 (slider 0.444 -> 1.0)
scale_rotation: false          # also scale the hand's rotation
alignment_rpy: [0.0, 0.0, 0.0] # [rad] human_world orientation in panda_link0 (roll pitch yaw)

workspace_min: [0.2, -0.5, 0.02]  # [m] lower corner of the desired position box in panda_link0
workspace_max: [0.8, 0.5, 0.8]    # [m] upper corner
max_speed: 0.5                 # [m/s] maximum speed of the desired position
max_angular_speed: 2.0         # [rad/s] maximum angular speed of the desired orientation

pose_timeout: 0.3              # [s] hold when interface/pose is older
state_timeout: 0.4             # [s] hold when interface/state is older
robot_timeout: 1.0             # [s] max age of robot/ee_pose used to start holding
require_connected: true        # hold unless interface/connected said true
reengage_after_fault: true     # after a disconnect or a stale state/pose (a node died), hold until teleop is switched off and on
fault_hold_max_offset: 0.03    # [m] a fault hold stops at p_ee - F_ext/k; this bounds F_ext/k per axis
fault_stop_stiffness_translational: 1000.0  # [N/m] a fault while following brakes with at least this (capped at fsr_translational.k_max; 0: the operator's)
fault_stop_stiffness_rotational: 30.0       # [Nm/rad] the same for rx/ry/rz (capped at fsr_rotational.k_max)
fault_stop_damping_ratio: 3.0               # [1] damping ratio of a fault stop while following, the brake's and a tracking lost's (overdamped: no overshoot)

haptic_deadband: 2.0           # [N] contact force without vibration
haptic_saturation: 30.0        # [N] contact force at full vibration
haptic_gain_max: 1.0           # [1] vibration intensity at saturation

gripper_open_width: 0.08       # [m] finger distance when open
gripper_force: 40.0            # [N] grasp force when closed
