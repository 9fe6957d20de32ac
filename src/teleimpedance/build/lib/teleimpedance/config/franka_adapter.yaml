# franka_adapter: teleop/command -> franka_ros cartesian_impedance_example_controller (real Panda).
base_frame: panda_link0            # frame of the equilibrium pose, robot/ee_pose and robot/wrench
controller_ns: /cartesian_impedance_example_controller   # the controller's namespace
equilibrium_topic: ""              # "" = <controller_ns>/equilibrium_pose (geometry_msgs/PoseStamped)
reconfigure_server: ""             # "" = <controller_ns>/dynamic_reconfigure_compliance_param_node
franka_state_topic: /franka_state_controller/franka_states  # franka_msgs/FrankaState (O_T_EE, O_F_ext_hat_K)
f_ext_topic: /franka_state_controller/F_ext  # geometry_msgs/WrenchStamped in the K frame (fallback)
wrench_source: franka_state        # franka_state (O_F_ext_hat_K, base frame) or f_ext (K frame, rotated by TF)
gripper_ns: /franka_gripper        # franka_gripper action servers (grasp, move); "" = no gripper
grasp_width: 0.05                  # [m] expected object width for franka_gripper/Grasp (the peg: 50 mm)
grasp_epsilon: 0.03                # [m] inner and outer tolerance of the grasp width
gripper_speed: 0.1                 # [m/s]
check_period: 2.0                  # [s] how often a missing controller is looked for again (and reported)
reconfigure_rate: 10.0             # [Hz] at most this many stiffness updates (service calls)
# Mapping (teleimpedance.teleop.franka.FrankaMapping):
ee_offset: [0.0, 0.0, 0.1034]      # [m] franka's EE frame (NE_T_EE, the hand TCP) in panda_hand
ee_rpy: [0.0, 0.0, 0.0]            # [rad] its orientation in panda_hand
reduction: min                     # stiffness 3-vector -> one scalar per group: min, mean or max
translational_range: [0.0, 400.0]  # [N/m] the controller's dynamic_reconfigure range
rotational_range: [0.0, 30.0]      # [Nm/rad]
nullspace_stiffness: 0.5           # [Nm/rad] sent with every update
min_relative_change: 0.02          # [1] send an update when a scalar changes by this fraction
