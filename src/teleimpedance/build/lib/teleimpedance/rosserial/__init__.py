"""rosserial protocol v2 (ROS 1), ROS-free: frame codec, system message layouts, the host session
state machine and a device emulator core."""
