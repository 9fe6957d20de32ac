# m5_bridge: rosserial protocol v2 host (teleimpedance.nodes.m5_bridge.BridgeConfig).
transport: tcp              # "tcp" (server, the Core2 over WiFi) or "serial" (USB-UART)
port: 11411                 # [TCP port] rosserial's usual port
bind: ""                    # listen address; "" = all interfaces (the device comes over WiFi)
allowed_addresses: []       # peer IPv4 addresses allowed to connect; [] = anyone (restrict it on a shared network)
max_devices: 1              # simultaneous TCP sessions; a newcomer replaces only a live session silent for takeover_silence
serial_port: /dev/ttyUSB0   # serial device (transport: serial)
baud: 115200                # [baud] serial rate (must match nh.getHardware()->setBaud on the device)
serial_boot_delay: 0.5      # [s] wait after opening the port (opening may reset the ESP32)
device_name: m5             # prefix of forwarded device logs and of the diagnostics entry
max_payload: 8192           # [bytes] largest device->host payload accepted (protocol limit 65535)
frame_timeout: 1.0          # [s] a frame still incomplete this long after its start is dropped
topic_request_interval: 1.5 # [s] topic request re-sent this often until a TopicInfo arrives
silent_timeout: 8.0         # [s] no time request for this long ends the session (device: 2.5 s period, 11 s give-up)
send_timeout: 1.0           # [s] a TCP/serial write blocked this long ends the session
keepalive_idle: 2           # [s] TCP keepalive: idle time before the first probe
keepalive_interval: 1       # [s] TCP keepalive: time between probes
keepalive_count: 3          # [1] TCP keepalive: unanswered probes before the link is dead
queue_size: 1000            # [messages] queue of each publisher and subscriber created for the device
validate_payloads: true     # deserialize each device payload once before publishing it (bad ones dropped, counted)
batch_publish: true         # all messages of one read go to each subscriber connection in one write (false: one publish each)
diagnostics_rate: 1.0       # [Hz] diagnostics (counters) rate
admission_timeout: 3.0      # [s] a connection that has not declared an endpoint the contract allows (and been admitted) by then is closed
takeover_silence: 1.0       # [s] a live session that sent no valid frame for this long may be replaced by an admitted newcomer
max_pending: 8              # [connections] candidates waiting for admission at once; more are closed at once
# What a device may do (anything else is refused, warned once and counted in diagnostics). Topics
# are resolved in the bridge's namespace; ranges are the documented range of each field [its unit];
# parameters are read only under param_namespace (relative and ~ names are read inside it).
# Lists of {topic, type}: the parameter server would read a "/" in a key as a namespace.
contract:
  publish:
    - topic: interface/state
      type: teleimpedance_msgs/InterfaceState
      ranges:
        fsr_translational: [0, 4095]  # [12-bit ADC counts]
        fsr_rotational: [0, 4095]     # [12-bit ADC counts]
        scaling: [0.0, 1.0]           # [1] slider position
  subscribe:
    - topic: interface/haptic
      type: std_msgs/Float32
  param_namespace: "~device"
