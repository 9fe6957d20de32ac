"""ROS message <-> bytes/core-type conversion (the only package that may import genpy classes)."""
