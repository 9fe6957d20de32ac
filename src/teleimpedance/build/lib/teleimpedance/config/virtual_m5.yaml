# virtual_m5: emulated M5Stack Core2 handle (teleimpedance.nodes.virtual_m5.VirtualM5Config).
host: 127.0.0.1             # m5_bridge address
port: 11411                 # [TCP port] m5_bridge port
rate: 100.0                 # [Hz] InterfaceState rate
reconnect_interval: 0.5     # [s] wait between connection attempts
connect_timeout: 3.0        # [s] blocking connect timeout (as the ESP32 WiFiClient)
nodelay: true               # TCP_NODELAY on the device socket (the firmware sets it)
frame_id: m5                # InterfaceState header frame_id
interactive: false          # read keys from the terminal (see README); needs a tty on stdin
scaling: 0.5                # [0..1] initial motion-scaling slider
battery: 4.1                # [V] reported battery voltage
scaling_step: 0.05          # [0..1] slider change per +/- key
fsr_step: 410               # [ADC counts] FSR change per q/a/w/s key
