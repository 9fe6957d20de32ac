"""ROS-free ArUco cube tracking: cube geometry, a renderer, per-marker IPPE, the paper's fusion,
a rigid-body fusion with ambiguity handling, gating and temporal filtering, and the tools' cores.

Transforms are 4x4 homogeneous numpy arrays named ``T_XY`` (the pose of frame Y in frame X, so
``p_X = T_XY @ p_Y``), lengths in metres, angles in radians unless the name says ``_deg``.
"""
