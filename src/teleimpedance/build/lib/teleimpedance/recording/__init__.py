"""Demonstration recording logic (ROS-free): start/stop state machine, naming, disk, metadata."""
