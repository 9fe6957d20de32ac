"""ROS node classes: each reads its ``~`` parameters once, converts messages and calls a core."""
