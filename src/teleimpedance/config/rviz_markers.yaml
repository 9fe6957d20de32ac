# rviz_markers: the inspection markers on visualization/markers (teleimpedance.viz.markers).
base_frame: panda_link0   # frame of every marker (the robot base)
rate: 20.0                # [Hz, ROS time] at most this many MarkerArrays (only when something changed)
scene_config: ""          # [path] sim_robot YAML whose `scene` gives table, peg and hole sizes; "" = the package's
requirements_config: ""   # [path] impedance requirements YAML whose `levels` colour the stiffness; "" = the package's
draw_table: true          # draw the table of the scene config (false for a real cell with another table)
ellipsoid_scale: 8.0e-5   # [m per N/m] semi-axis of the stiffness ellipsoid per unit of translational stiffness (1200 N/m -> 96 mm)
ring_scale: 0.002         # [m per Nm/rad] radius of each rotational-stiffness ring per unit of rotational stiffness (60 Nm/rad -> 120 mm)
force_scale: 0.01         # [m per N] length of the external force arrow (30 N -> 0.3 m)
torque_scale: 0.1         # [m per Nm] length of the external torque arrow
axes_length: 0.1          # [m] length of the measured pose's axes (the desired pose's are 1.3x longer and thinner)
ellipsoid_alpha: 0.35     # [1] opacity of the ellipsoid
