# What the hand-held interface (M5Stack Core2) reports, raw: the calibration of the
# force-sensitive resistors (FSR) and the scaling map live on the host.
Header header
uint16 fsr_translational  # FSR driving the translational stiffness [12-bit ADC counts, 0..4095]
uint16 fsr_rotational     # FSR driving the rotational stiffness [12-bit ADC counts, 0..4095]
float32 scaling           # motion-scaling slider position [1, 0..1]; mapped to a factor on the host
bool teleop_enabled       # teleoperation toggle on the touch screen
bool gripper_closed       # gripper toggle on the touch screen (true = closed)
uint32 seq                # device-side message counter [1], increments by one per message
float32 battery           # battery voltage [V]; 0 when unknown
