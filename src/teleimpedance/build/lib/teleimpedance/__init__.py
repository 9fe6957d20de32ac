"""Open tele-impedance framework (ROS 1).

Sub-packages hold ROS-free cores; ``teleimpedance.nodes`` holds the thin ROS node classes.
"""
