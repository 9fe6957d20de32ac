# sim_robot: simulated Franka Panda (pybullet) under Cartesian impedance control, peg-in-hole scene.
# All lengths in m, angles in rad, masses in kg, forces in N, torques in Nm, times in s (sim time
# unless said otherwise). Frame of every pose: panda_link0 (the robot base = pybullet world origin).

real_time: false          # true: pace the simulation to the wall clock; false: as fast as possible
real_time_factor: 1.0     # with real_time: sim seconds per wall second [1]
seed: -1                  # start-pose randomisation seed; -1 = nominal poses from `scene`, >= 0 = random
publish_rate: 100.0       # joint_states, robot/ee_pose, robot/wrench [Hz, sim time]
objects_rate: 50.0        # sim/objects, sim/task and the peg/hole TF [Hz, sim time]
clock_period: 0.005       # /clock is published every this much sim time [s] (>= time_step)
robot_description_param: robot_description  # where the URDF (file:// mesh paths) is stored [param name]
publisher_queue_size: 0   # rospy queue_size of the publishers; 0 = synchronous (no writer threads) [msgs]
profile_period: 0.0       # log the loop's wall time per stage (inputs, step, clock, topics, pacing) this often; 0 = off [s of wall time]

physics:
  time_step: 0.001        # physics and control period [s] (1 kHz)
  solver_iterations: 50   # pybullet constraint solver iterations [1]
  gravity: -9.81          # along base z [m/s^2]

scene:
  table:
    size: [1.2, 1.4, 0.05]        # box x y z [m]; its top face is at z = 0 (the robot's mounting plane)
    center_xy: [0.35, 0.0]        # table centre in the base frame [m]
    lateral_friction: 0.6         # [1]
  robot:
    urdf: franka_panda/panda.urdf # relative to pybullet_data
    ready_joints: [0.0, -0.7854, 0.0, -2.3562, 0.0, 1.5708, 0.7854]  # panda_joint1..7 at start [rad]
    finger_width: 0.08            # opening at start, distance between the fingers [m]
    finger_lateral_friction: 1.5  # finger pad friction (bullet multiplies the two bodies' values) [1]
  peg:
    size: [0.05, 0.05, 0.15]      # x y z [m] (paper: 50 x 50 x 150 mm)
    mass: 0.3                     # [kg]
    lateral_friction: 0.8         # [1]
    spinning_friction: 0.002      # [m]
    position: [0.5, -0.2]         # nominal centre x y on the table [m] (it stands upright on the table)
    yaw: 0.0                      # nominal rotation about z [rad]
    rgba: [0.85, 0.45, 0.1, 1.0]  # colour for rendering
  hole:
    inner_size: [0.056, 0.056]    # opening x y [m] (paper: 56 x 56 mm)
    depth: 0.15                   # from the rim down to the floor's top face [m] (paper: 150 mm)
    wall_thickness: 0.012         # [m]
    floor_thickness: 0.01         # [m]
    lateral_friction: 0.5         # [1]
    position: [0.5, 0.2]          # nominal centre x y of the fixture on the table [m]
    yaw: 0.0                      # nominal rotation about z [rad]
    rgba: [0.2, 0.4, 0.8, 1.0]    # colour for rendering
  randomization:                  # used when seed >= 0: uniform offsets added to the nominal poses
    peg_xy: 0.05                  # +- [m] per axis
    peg_yaw: 0.3                  # +- [rad]
    hole_xy: 0.05                 # +- [m] per axis
    hole_yaw: 0.3                 # +- [rad]
  grasp_height: 0.075             # hand origin (panda_hand) above the peg's top face for a grasp [m]
  success_depth: 0.1              # insertion depth counted as success [m]

controller:
  # Stiffness and damping until the first valid command arrives (hold the ready pose).
  default_stiffness: [600.0, 600.0, 600.0, 30.0, 30.0, 30.0]   # x y z [N/m], rx ry rz [Nm/rad]
  default_damping: [34.6, 34.6, 34.6, 7.7, 7.7, 7.7]           # of a unit task-space inertia (docs/messages.md) [N s/m, Nm s/rad]
  max_stiffness: [3000.0, 3000.0, 3000.0, 300.0, 300.0, 300.0] # clamp of the commanded stiffness (min 0)
  max_damping: [300.0, 300.0, 300.0, 60.0, 60.0, 60.0]         # clamp of the commanded damping (min 0)
  damping_uses_inertia: true      # true: D = L^1/2 diag(d/2) + diag(d/2) L^1/2 (L task-space inertia); false: D = diag(d)
  target_filter_time_constant: 0.05   # first-order filter of the target pose [s]
  stiffness_filter_time_constant: 0.05  # first-order filter of stiffness and damping [s]
  max_torque_rate: 1000.0         # |d tau/dt| limit per joint [Nm/s] (franka_ros: 1 Nm per ms)
  torque_limits: [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]  # joints 1..7 [Nm]
  nullspace_stiffness: 10.0       # posture term towards ready_joints [Nm/rad]
  nullspace_damping: 2.0          # [Nm s/rad]
  inertia_update_steps: 5         # recompute mass matrix / task inertia every N control steps [1]

gripper:
  max_width: 0.08                 # [m]
  open_force: 20.0                # force limit while moving to an opening [N per finger]
  max_force: 70.0                 # clamp of the commanded grasp force [N]
  default_grasp_force: 30.0       # used when a closed command has force <= 0 [N]
  max_speed: 0.1                  # finger speed [m/s]

safety:
  command_timeout: 0.25           # a command older than this (sim time since it arrived) -> hold [s]
  workspace_min: [0.05, -0.7, 0.03]  # box for the commanded hand position, x y z [m]
  workspace_max: [0.9, 0.7, 1.0]
  max_target_distance: 0.3        # a commanded position farther than this from the hand -> hold [m]

wrench:
  filter_time_constant: 0.01      # first-order filter of the estimated external wrench [s]
