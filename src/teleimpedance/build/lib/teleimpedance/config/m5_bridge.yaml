# m5_bridge: rosserial protocol v2 host (teleimpedance.nodes.m5_bridge.BridgeConfig).
transport: tcp              # "tcp" (server, the Core2 over WiFi) or "serial" (USB-UART)
port: 11411                 # [TCP port] rosserial's usual port
bind: ""                    # listen address; "" = all interfaces (the device comes over WiFi)
allowed_addresses: []       # peer IPv4 addresses allowed to connect; [] = anyone
max_devices: 1              # simultaneous TCP sessions; one more connection replaces the oldest (takeover)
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
