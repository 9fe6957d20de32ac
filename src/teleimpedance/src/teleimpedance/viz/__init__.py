"""ROS-free drawing for rviz: what the inspection markers are, as plain data."""
