# feedback_gui: the operator's screen (paper Fig. 2c) on feedback/image (teleimpedance.gui).
view_width: 320        # [px] width of each camera view on the screen
view_height: 240       # [px] height of each camera view
panel_width: 320       # [px] width of the stiffness / force panel
status_height: 56      # [px] height of the state strip below
max_rate: 30.0         # [Hz, ROS time] at most this many screens (one per static camera frame)
idle_rate: 5.0         # [Hz] screens drawn without camera images (so the state is always visible)
force_max: 30.0        # [N] contact force of a full force bar
# The bars' ranges are read from ~teleop/fsr_*/k_min, k_max (config/teleop.yaml loaded by the
# launch file); these are the fallbacks:
k_translational: [150.0, 1200.0]  # [N/m] translational bar range
k_rotational: [10.0, 60.0]       # [Nm/rad] rotational bar range
