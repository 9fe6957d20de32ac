"""ROS-free analyses of recorded demonstrations (the export's arrays in, verdicts out)."""
