# scripted_operator: the expert that plays the peg-in-hole demonstration (teleimpedance.operator).
rate: 30.0                  # [Hz, ROS time] hand poses and interface inputs (the virtual camera's rate)
frame_id: human_world       # frame of operator/hand_pose
exit_when_done: false       # shut the node down once the script has finished
seed: -1                    # variations of the hand start, heights, speeds, dwell times; -1 = none

fsr_low: 200                # [counts] FSR reading not pressed
fsr_high: 3800              # [counts] FSR reading pressed
scaling_slider: 1.0         # [0..1] slider position the expert uses
# The teleop node's mapping (scaling_min, scaling_max, alignment_rpy) is read from ~teleop/*,
# which the launch file loads from config/teleop.yaml; these are the fallbacks.
scaling_min: 0.2            # [1] teleop's factor at slider 0
scaling_max: 2.0            # [1] teleop's factor at slider 1
alignment_rpy: [0.0, 0.0, 0.0]  # [rad] teleop's human_world -> panda_link0 rotation

hand_start: [-0.06, 0.0, 0.08]  # [m] hand (interface frame) in human_world when teleop goes on
hand_start_rpy: [0.0, 0.0, 0.0] # [rad] its orientation
speed: 0.15                 # [m/s] robot-space speed of the expert's motions
angular_speed: 0.6          # [rad/s] yaw rate
approach_height: 0.08       # [m] above the grasp height when arriving over the peg
grasp_height: 0.075         # [m] panda_hand origin above the peg's top face when grasping
peg_length: 0.15            # [m]
carry_clearance: 0.05       # [m] peg bottom above the hole's rim while carrying
align_clearance: 0.03       # [m] peg bottom above the rim while aligning at low stiffness (sag!)
entry_clearance: 0.003      # [m] peg bottom above the rim after stiffening, before the descent
insert_depth: 0.13          # [m] depth the expert pushes towards
release_depth: 0.102        # [m] depth at which the gripper opens
withdraw_height: 0.12       # [m] hand lift after the release
max_push: 0.012             # [m] while inserting, lead of the reference below the hand (force bound)
entry_lock_depth: 0.003     # [m] deeper than this the hole guides the peg: no more sideways correction
stuck_time: 1.5             # [s] inserting without entering the hole this long = stuck: re-align
max_retries: 4              # [1] re-alignments before giving up
position_tolerance: 0.006   # [m] settled at a target
align_tolerance: 0.0008     # [m] peg axis to hole axis before descending into the hole
correction_gain: 1.5        # [1/s] integral gain of the error the expert sees
correction_limit: 0.15      # [m] bound of that correction per axis
yaw_correction_limit: 0.1   # [rad] bound of the peg-yaw correction while aligning
settle_time: 0.4            # [s] minimum dwell at each target
stage_timeout: 10.0         # [s] a step gives up and the script moves on
start_delay: 1.5            # [s] hand still in front of the camera before teleop goes on
grasp_time: 0.8             # [s] gripper closing / opening time
