# demo_recorder: one bag per demonstration (teleimpedance.nodes.demo_recorder).
output_dir: ""            # [path] where bags go; "" = $TELEIMPEDANCE_ROOT/demos (or ./demos)
prefix: demo              # file names: <prefix>_<YYYYmmdd_HHMMSS>_<index>.bag (.bag.active while recording)
topics:                   # recorded raw (any type), relative names (resolved in the node's namespace)
  - joint_states
  - robot/ee_pose
  - robot/wrench
  - teleop/command
  - teleop/gripper
  - teleop/status
  - interface/state
  - interface/tracking
  - interface/pose
  - interface/connected
  - sim/objects
  - sim/task
image_topics:             # camera images (sensor_msgs/Image), recorded raw unless image_downscale > 1
  - robot/static_camera/image_raw
  - robot/wrist_camera/image_raw
image_downscale: 2        # [1] keep every n-th row and column of the images: 2 = 320x240 -> 160x120 (default; 4x less disk,
                          #     13 instead of 51 GB per hour), 1 = full resolution (recorded raw)
compression: none         # bag chunk compression: none, lz4 (fast) or bz2 (small, CPU-heavy)
chunk_threshold: 262144   # [bytes] a chunk is written once this much data is buffered
flush_period: 0.5         # [s, wall clock] open chunk flushed to the kernel this often (SIGKILL loses at most this)
min_free_space_mb: 500    # [MB] refuse to start below this much free disk space; a recording stops cleanly below 1/4 of it
queue_size: 2000          # [messages] subscriber queue for the state/command topics (no drops at 250 Hz)
image_queue_size: 100     # [messages] subscriber queue for each camera
status_rate: 2.0          # [Hz, wall clock] recorder/status publication rate (also on every change)
record_tf: false          # also record /tf and /tf_static (robot_state_publisher can rebuild them from joint_states)
task: peg_in_hole         # task name written into the metadata
operator: ""              # who demonstrates (metadata)
config: {}                # free-form settings stored in the metadata as is
config_params:            # parameter namespaces snapshotted into the metadata's config at each start (provenance:
  - sim_robot             #     seed, scene, controller; replay reads them); a missing one is left out
  - teleop
  - scripted_operator
  - sim_cameras
  - sim_cameras_static    #     the cameras as sim_cameras.launch runs them by default (split: one process each)
  - sim_cameras_wrist
  - m5_bridge
  - aruco_tracker
